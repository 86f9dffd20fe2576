"""sim_node's two clock modes (clock_mode; DESIGN.md "Time"), one driver object each.

A driver owns what makes the physics step in its mode: the subscriptions of what answers a
tick, its timers, its thread, its counters.  SimNode builds one in __init__
(`CLOCK_DRIVERS[clock_mode]`) and otherwise checks, steps, publishes and reports the same way
in both; only public rclpy API is used here (the wait for a command: node_util.message_waiter).

  LockstepClock  event driven: the node's callbacks step the next tick as soon as the IMU
                 sample last sent is answered (tdcqp_core.lockstep.SimGate); a watchdog timer
                 starts the run, re-sends an unanswered tick and stops waiting for a dead NMPC.
                 The whole graph can spin in one executor, or be fed by the direct engine.
  RealtimeClock  a thread of its own steps on the wall clock and takes the commands itself, just
                 before each step (docs/realtime.md "The realtime tick"); the executor thread
                 only starts it.

What the node calls: start(), command_taken(tick, received_ns) before a valid-stamped command
is applied, gate_changed() after a command, horizon or gaps reached the gate,
imu_publishing(tick) / imu_published() around each tick's IMU sample, waiting_for_command()
(the command watchdog), summary(recent), log_part(summary), destroy(); and it reads
esc_timeout, deadline_misses, early_steps, sched_fifo.
"""
from __future__ import annotations

import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Float64MultiArray

from tdcqp_core.ros.node_util import RclTake, message_waiter, reliable_qos
from tdcqp_core.rtclock import set_sched_fifo, set_sched_fifo_threads, set_timer_slack, wait_until
from tdcqp_core.samples import Samples
from tdcqp_msgs.msg import MpcHorizon, RotorSpeeds

#: s, sys.setswitchinterval of a realtime sim_node (tick 1 ms)
SWITCH_INTERVAL = 2e-4
#: s, realtime: the wait for a tick's command ends this long before the next tick's due time, to
#: which the clock thread then sleeps precisely (a command that comes in between is taken then)
EARLY_STEP_MARGIN = 1e-4


def _steady() -> Clock:
    """The wall clock of the drivers' timers (they run before and beside /clock)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


class LockstepClock:
    """clock_mode lockstep: the physics steps to the next tick only when the IMU sample last sent
    (stamped t_j) has been answered by a command stamped t_j and, where the gate awaits one, a
    horizon (tdcqp_core.lockstep.SimGate): results do not depend on the machine's speed."""

    #: every tick waits for its command: no gap for the ESCs to time out on (hexa_sim.esc_link)
    esc_timeout = 0.0
    deadline_misses = 0
    early_steps = 0
    sched_fifo = "off"

    def __init__(self, node):
        self.node = node
        p = node.p
        node.senders.subscribe(RotorSpeeds, "rotor_speed_cmd", node.on_cmd, reliable_qos(), p["bound.rotor_speed_cmd"])
        # only lockstep waits for horizons: in realtime the subscription would only cost a copy of
        # every horizon (across a link: docs/two-machines.md); serialized: lockstep needs its stamp
        # only (rclpy's message object of a 3.4 kB horizon cost ~50 us per horizon); the inner loop
        # checks the rest
        node.senders.subscribe(MpcHorizon, "mpc/horizon", node.on_horizon, reliable_qos(), p["bound.mpc_horizon"])
        # the NMPC announces where it will publish no horizon (its fault.stall, fault.kill_at)
        node.senders.subscribe(Float64MultiArray, "mpc/gaps", node.on_gaps, reliable_qos(), p["bound.mpc_horizon"])
        self._watchdog = node.create_timer(0.05, self._on_watchdog, clock=_steady())

    def start(self) -> None:
        """The run starts: tick 1 from the reset state, idle motors (the watchdog, once the
        controllers are present; the direct engine, at once)."""
        node = self.node
        node.begin_run()
        node.wall_start = time.monotonic()
        node.step_and_publish()

    def gate_changed(self) -> None:
        """Step every tick the gate lets through now."""
        node = self.node
        while node.running and node.gate.ready():
            node.step_and_publish()

    def command_taken(self, tick: int, received_ns: int | None) -> None:
        pass

    def imu_publishing(self, tick: int) -> None:
        pass

    def imu_published(self) -> None:
        pass

    def waiting_for_command(self) -> bool:
        """Is a tick waiting for its command? (the command watchdog counts only then)"""
        return not self.node.answered()

    def _on_watchdog(self) -> None:
        node = self.node
        now = time.monotonic()
        p = node.p
        if node.waiting:
            if node.may_start(now):
                self.start()
            elif now - node.wall_start > p["startup.timeout"]:
                waiting_for = ("a call of ~/start (startup.wait_for_start)"
                               if p["startup.wait_for_start"] and not node.start_requested else "the controllers")
                node.fail(f"no start after startup.timeout = {p['startup.timeout']} s: waited for {waiting_for}")
        elif (node.running and node.gate.waiting_only_for_horizon()
              and now - node.last_progress > p["lockstep.resend_period"]
              and node.count_publishers("mpc/horizon") == 0):
            # an NMPC died unannounced: do not wait for horizons that will never come
            node.get_logger().error(f"lockstep: nobody publishes mpc/horizon any more (t={node.k * node.dt:.3f} s): "
                                    f"no longer waiting for horizons")
            node.gate.wait_for_horizon = False
            node.last_progress = now
            self.gate_changed()
        elif node.running and now - node.last_progress > p["lockstep.resend_period"]:
            # a lost message must not stall the run: re-send the current tick
            node.get_logger().warning(f"lockstep: no answer to the IMU sample of tick {node.gate.awaited} "
                                      f"(t={node.k * node.dt:.3f} s), re-sending")
            node.resend_imu()
            node.last_progress = now

    def summary(self, recent: int | None) -> dict:
        return {}

    def log_part(self, s: dict) -> str:
        return ""

    def destroy(self) -> None:
        pass


class RealtimeClock:
    """clock_mode realtime: the physics follows the wall clock from a thread of its own, which
    also takes the commands, just before each step (a subscription on a node no executor spins):
    the 1 kHz path never crosses threads; a tick whose command has not arrived by then is a
    counted deadline miss.  The IMU sample goes out before the rest of the tick
    (HexaSim.finish_step, then the other topics)."""

    def __init__(self, node):
        self.node = node
        p = node.p
        self.esc_timeout = p["esc.timeout"]
        self.deadline_misses = 0
        self.early_steps = 0                 # ticks stepped before their due time (`tick`)
        self.sched_fifo = "off"
        self.timer_slack_ns = None
        # the clock thread takes the commands itself, just before each step (rclpy's executor
        # thread would have to win the GIL from it every tick, and CPython hands the GIL over
        # only when its holder blocks, or after 5 ms)
        # (no global arguments: a launch file's `-r __node:=sim_node` would give it this node's
        # name; the topic is this node's, namespace and remapping resolved)
        self._cmd_node = rclpy.create_node("sim_node_clock", namespace=node.get_namespace(),
                                           context=node.context, start_parameter_services=False,
                                           use_global_arguments=False)
        self._cmd_sub = self._cmd_node.create_subscription(
            RotorSpeeds, node.resolve_topic_name("rotor_speed_cmd"), lambda raw: None, reliable_qos(), raw=True)
        self._wait = message_waiter(self._cmd_sub.handle, node.context)   # the clock thread's wait for it
        # taken with each command's publisher gid (RclTake), checked by from_bound_sender
        node.senders.bind("rotor_speed_cmd", p["bound.rotor_speed_cmd"])
        self._rcl_take = RclTake.get()
        self._cmd_buf = self._rcl_take.buffer()
        self.tick_due = 0.0                  # time.monotonic() the current tick was due
        self._imu_sent_ns = {}               # tick -> time.time_ns() its IMU sample went out
        self._latency = Samples()            # s, IMU sample out -> its command received by DDS
        self._wake_late = Samples()          # s, how late the clock thread woke for each tick
        self._imu_out = Samples()            # s, each tick's due time -> its IMU sample published
        # the clock runs in a thread of its own with a precise wait (an rclpy timer jitters and
        # catches up in bursts) and takes the commands; the executor thread keeps what can wait
        # (the start service, diagnostics)
        self._stop = False
        # a thread that wants the GIL waits this long before it asks the holder to drop it
        # (CPython's default 5 ms): the clock thread must not wait 5 ms behind the executor's
        # diagnostics
        sys.setswitchinterval(SWITCH_INTERVAL)
        self._thread = threading.Thread(target=self._run, name="sim_clock", daemon=True)
        self._start_timer = node.create_timer(0.02, self._start_when_ready, clock=_steady())

    def _start_when_ready(self) -> None:
        if self.node.waiting and self.node.may_start(time.monotonic()):
            self.start()

    def start(self) -> None:
        """The run starts: the clock thread steps tick 1 at once, then one tick per dt."""
        node = self.node
        self._start_timer.cancel()
        prio = int(node.p["realtime.sched_fifo_priority"])
        if prio > 0:
            # this executor thread (it only blocks between short callbacks) one step below the
            # clock thread: under normal scheduling, preempted while it holds the GIL, it would
            # hold up the clock thread behind every other process on the machine
            node.get_logger().info(f"executor thread: SCHED_FIFO {set_sched_fifo(max(1, prio - 1))}")
        node.begin_run()
        self._thread.start()

    def _run(self) -> None:
        """Tick k at wall time start + k dt (`tick`); late ticks are stepped at once (sim time
        keeps up with the wall clock)."""
        node = self.node
        prio = int(node.p["realtime.sched_fifo_priority"])
        self.timer_slack_ns = set_timer_slack(1000)
        if prio > 0:
            self.sched_fifo = set_sched_fifo(prio)
            dds = set_sched_fifo_threads(prio)      # the threads that hand the commands to the reader
            node.get_logger().info(f"realtime clock thread: SCHED_FIFO {self.sched_fifo}; also {', '.join(dds) or 'no DDS thread'}")
        t_next = node.wall_start = self.tick_due = time.monotonic()
        node.step_and_publish()
        while node.running and not self._stop and node.context.ok():
            t_next += node.dt
            self.tick(t_next)

    def tick(self, due: float) -> None:
        """The tick due at `due` (time.monotonic).  The command answering the last IMU sample
        usually comes well before: the tick's physics is stepped as soon as it is here
        (`early_steps`), and its samples are published at the due time (sleeping to it: never
        spin, tdcqp_core.rtclock), so the IMU sample leaves on time, not a step later.  A command
        that has not come by the due time is a deadline miss: the tick is stepped then, on the
        commands taken by then (the last one wins).  Either way the step applies the command for
        the tick if it came in time, else the newest one."""
        node = self.node
        early = None
        while not node.answered() and self._wait_for_command(due - EARLY_STEP_MARGIN):
            self.take_commands()
        if node.answered():
            early = node.step_physics(whole=True)   # the IMU sample waits for its due time
            self.early_steps += 1
        self._wake_late.append(wait_until(due))
        self.tick_due = due
        if early is None:
            self.take_commands()
            if not node.answered():
                self.deadline_misses += 1
        node.step_and_publish(early)

    def _wait_for_command(self, until: float) -> bool:
        """Wait until a command is queued or `until` (time.monotonic); False once `until` has passed."""
        rest = until - time.monotonic()
        if rest <= 0.0:
            return False
        self._wait(int(rest * 1e9))
        return True

    def take_commands(self) -> None:
        """Every command queued since the last tick, in arrival order (the last one wins)."""
        node = self.node
        while (taken := self._rcl_take.take(self._cmd_sub.handle, *self._cmd_buf)) is not None:
            raw, gid, received_ns, _ = taken
            if node.from_bound_sender("rotor_speed_cmd", raw, gid):
                node.on_cmd(raw, received_ns)

    def command_taken(self, tick: int, received_ns: int | None) -> None:
        """The latency of the command answering `tick`: DDS's received timestamp against its IMU
        sample's publish (both CLOCK_REALTIME)."""
        sent = self._imu_sent_ns.pop(tick, None)
        if sent is not None and received_ns:
            self._latency.append((received_ns - sent) * 1e-9)

    def gate_changed(self) -> None:
        pass         # the clock thread asks the gate at each tick

    def imu_publishing(self, tick: int) -> None:
        # the clock of DDS's received timestamps (CLOCK_REALTIME), just before the publish
        self._imu_sent_ns[tick] = time.time_ns()
        if len(self._imu_sent_ns) > 1000:       # unanswered samples: keep the newest
            self._imu_sent_ns.pop(next(iter(self._imu_sent_ns)))

    def imu_published(self) -> None:
        self._imu_out.append(time.monotonic() - self.tick_due)

    def waiting_for_command(self) -> bool:
        return True  # every tick wants one

    def summary(self, recent: int | None) -> dict:
        return {**latency_summary(self._latency.values(recent)),
                **wake_summary(self._wake_late.values(recent), self._imu_out.values(recent)),
                "timer_slack_ns": self.timer_slack_ns}

    def log_part(self, s: dict) -> str:
        return (f"{s['early_steps']} stepped early, latency imu->cmd p50 {s['latency_us_p50']:.0f} / p99 "
                f"{s['latency_us_p99']:.0f} us, woke after the tick's due time p50 "
                f"{s['wake_late_us_p50']:.0f} / p99 {s['wake_late_us_p99']:.0f} us, "
                f"IMU out p50 {s['imu_out_us_p50']:.0f} / p99 {s['imu_out_us_p99']:.0f} us, "
                f"ESC timeouts {s['esc_timeouts']} (longest command gap "
                f"{s['longest_command_gap_ms']:.0f} ms), ")

    def destroy(self) -> None:
        if self._thread.is_alive():
            self._stop = True
            self._thread.join(timeout=1.0)
        self._cmd_node.destroy_node()


#: the driver of each clock_mode (hexa_sim.params SPEC's choices)
CLOCK_DRIVERS = {"lockstep": LockstepClock, "realtime": RealtimeClock}


def latency_summary(latency_s) -> dict:
    lat = np.asarray(latency_s) * 1e6
    return {"latency_us_p50": float(np.percentile(lat, 50)) if lat.size else float("nan"),
            "latency_us_p99": float(np.percentile(lat, 99)) if lat.size else float("nan"),
            "latency_samples": int(lat.size)}


def wake_summary(late_s, imu_out_s) -> dict:
    """How late the realtime clock thread woke for its ticks (rtclock.wait_until) and when
    the tick's IMU sample went out, from the tick's due time, µs."""
    out = {}
    for key, x in (("wake_late_us", late_s), ("imu_out_us", imu_out_s)):
        x = np.asarray(x) * 1e6
        out.update({f"{key}_p50": float(np.percentile(x, 50)) if x.size else float("nan"),
                    f"{key}_p99": float(np.percentile(x, 99)) if x.size else float("nan")})
    return out
