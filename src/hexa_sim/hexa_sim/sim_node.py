"""sim_node: the ROS 2 face of HexaSim (DESIGN.md "The graph", "Time").

Publishes /clock, imu, mocap/pose, rotor_speeds, ground_truth, /diagnostics;
subscribes rotor_speed_cmd (and, in lockstep, watches mpc/horizon).

clock_mode (hexa_sim.clock_drivers, one driver object each, chosen once in __init__):
  lockstep  the physics steps to the next tick only when the IMU sample last
            sent (stamped t_j, delivered at t_j + one tick) has been answered by
            a command stamped t_j (and, if t_j is on the NMPC grid, by a horizon
            stamped t_j): results do not depend on the machine's speed.  Event
            driven, so the whole graph can spin in one executor.
  realtime  the physics follows the wall clock from a thread of its own, which also
            takes the commands, just before each step; a tick whose command has not
            arrived by then is a counted deadline miss.
The node checks every input, steps, publishes and reports the same way in both.

lockstep.horizon_gaps [start, end, ...] (s of sim time): windows in which lockstep does
not wait for horizons, because the NMPC is known to be silent there (an injected stall,
or a kill: end = past the run); the NMPC also announces them itself on mpc/gaps.

The motors take commands from one node only (bound.rotor_speed_cmd, default inner_node), and
lockstep waits for the horizons of one NMPC (bound.mpc_horizon): from_bound_sender decides,
from each message's publisher gid (tdcqp_core.ros.node_util.BoundSenders).  The run ends as
lost (exit 4) when that inner loop has left the graph or gone silent (watchdog.command_timeout).  Should an NMPC die unannounced, the watchdog sees that
nobody publishes mpc/horizon any more and stops waiting for horizons (logged, counted).

Fault injection (docs/faults-and-failsafes.md "Faults"; default off; [start, end, ...] s):
fault.imu_nan publishes IMU samples full of NaN (a broken sensor driver); fault.mocap_dropout
publishes no motion capture (the markers are lost); fault.rotor_loss [T, I, FRACTION, ...] takes
FRACTION of rotor I's thrust and drag away from sim time T on (a chipped propeller).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from tdcqp_core.ros import cdr, diagnostics, rosio
from tdcqp_core.lockstep import SimGate, horizon_lead
from tdcqp_core.rtclock import set_cpu_affinity
from tdcqp_core.samples import RECENT_TICKS, Samples
from tdcqp_core.time_windows import in_windows
from tdcqp_core.ros.node_util import (WRITER_DEPTH, BoundSenders, hold_cpu_dma_latency, reliable_qos, LiveParameters,
                                  RejectCounter, declare_spec, run_node, watch_graph)
from tdcqp_core.stamp_guard import StampGuard
from tdcqp_core.vehicle import load_vehicle
from tdcqp_msgs.msg import RotorSpeeds

from hexa_sim.clock_drivers import CLOCK_DRIVERS
from hexa_sim.esc_link import EscLink
from hexa_sim.params import SPEC, node_values, sim_params_from_dict, yaml_defaults
from hexa_sim.sim import HexaSim

STATE_WAITING, STATE_RUNNING, STATE_FINISHED, STATE_CRASHED, STATE_FAILED, STATE_LOST = (
    "waiting", "running", "finished", "crashed", "failed", "lost")
#: exit status of the sim_node executable once the run has ended by itself (`ros2 run`,
#: `ros2 launch`: the launch file shuts the graph down when the simulator exits); lost: the
#: node whose commands move the motors died or went silent (watchdog.command_timeout)
EXIT_CODES = {STATE_FINISHED: 0, STATE_CRASHED: 1, STATE_FAILED: 3, STATE_LOST: 4}


class SimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("sim_node", **kwargs)
        values = declare_spec(self, SPEC, yaml_defaults())       # config/sim.yaml < params files < -p
        self.p = node_p = node_values(values)
        self.horizon_gaps = node_p["lockstep.horizon_gaps"]
        self.fault_imu_nan, self.fault_mocap_dropout = node_p["fault.imu_nan"], node_p["fault.mocap_dropout"]
        self.params = sim_params_from_dict(values)
        nominal = load_vehicle(node_p["vehicle_file"] or None)
        self.sim = HexaSim(nominal, self.params, seed=self.params.seed)
        for t_loss, rotor, fraction in node_p["fault.rotor_loss"]:   # a damaged rotor from t_loss on
            self.sim.schedule_rotor_loss(t_loss, rotor - 1, fraction)
        self.sim.reset()
        self.n_rotors = nominal.n_rotors
        self.dt = self.params.physics.dt
        self.nmpc_every = max(1, rosio.tick_of(node_p["nmpc_period"], self.dt))
        self.clock_every = max(1, rosio.tick_of(1.0 / node_p["clock_rate"], self.dt))
        self.cpu_affinity = set_cpu_affinity(node_p["cpu_affinity"])   # the clock thread inherits it
        self.cpu_dma_latency = hold_cpu_dma_latency(self, node_p["realtime.cpu_dma_latency"])

        self.pub_clock = self.create_publisher(ClockMsg, "/clock", reliable_qos(WRITER_DEPTH))
        self.pub_imu = self.create_publisher(Imu, "imu", reliable_qos(WRITER_DEPTH))
        self.pub_mocap = self.create_publisher(PoseStamped, "mocap/pose", reliable_qos(WRITER_DEPTH))
        self.pub_rotors = self.create_publisher(RotorSpeeds, "rotor_speeds", reliable_qos(WRITER_DEPTH))
        self.pub_truth = self.create_publisher(Odometry, "ground_truth", reliable_qos(WRITER_DEPTH))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos())
        # every topic of the tick goes as serialized CDR (tdcqp_core.ros.cdr: rclpy's message objects
        # cost more than the physics); the wire format is the same
        # the motors obey one node (bound.rotor_speed_cmd), lockstep waits for one NMPC (bound.mpc_horizon)
        self.senders = BoundSenders(self)
        self.clock_driver = CLOCK_DRIVERS[node_p["clock_mode"]](self)   # subscribes what answers a tick
        self._imu_encoder = cdr.ImuEncoder(node_p["frame_id.imu"],
                                           orientation_covariance=[-1.0] + [0.0] * 8)  # no orientation (REP 145)
        self._pose_encoder = cdr.PoseStampedEncoder(node_p["frame_id.world"])
        self._rotors_encoder = cdr.RotorSpeedsEncoder(node_p["frame_id.body"], self.n_rotors)
        self._truth_encoder = cdr.OdometryEncoder(node_p["frame_id.world"], node_p["frame_id.body"])
        self.start_requested = False
        self.create_service(Trigger, "~/start", self._on_start)

        self.rejects = RejectCounter(self.get_logger())
        # the stamps of what answers a tick (commands, horizons) against the sim time (docs/faults-and-failsafes.md "Hostile stamps and publishers"); every parameter is read-only while running
        self._cmd_guard = StampGuard(node_p["stamp_max_lead"], node_p["stamp_max_age"], monotonic=False)
        self._horizon_guard = StampGuard(node_p["stamp_max_lead"], node_p["stamp_max_age"], monotonic=False)
        self.live = LiveParameters(self, SPEC, values, lambda values: None)
        self.graph = watch_graph(self, {
            "rotor_speed_cmd": "the motors take every valid command, the last one received wins",
            "mpc/horizon": "lockstep waits for a horizon of each NMPC tick from any of them"})
        self.k = 0                                   # index of the tick last published (sim time k dt)
        self.cmd = np.zeros(self.n_rotors)           # rad/s, applied until replaced (or the ESCs time out)
        self.esc = EscLink(self.clock_driver.esc_timeout, node_p["esc.timeout_action"], self.dt, self.n_rotors)
        # the lockstep protocol (tdcqp_core.lockstep): which stamps answer the tick last sent
        self.gate = SimGate(self.nmpc_every, self.dt, node_p["lockstep.wait_for_horizon"], self.horizon_gaps,
                            lead=horizon_lead(node_p["horizon_latency"], self.dt))
        self.faults_injected = {"imu_nan": 0, "mocap_dropout": 0}
        self.ticks_stepped = 0
        self.state = STATE_WAITING
        self.lost_reason = ""
        self.published = {t: 0 for t in ("/clock", "imu", "mocap/pose", "rotor_speeds", "ground_truth")}
        self.wall_start = time.monotonic()            # when the run started (until then: when the node was built)
        self._wall_end = None                        # when the run ended (finished, crashed, failed)
        self._cpu_start = self._cpu_end = None       # this process's CPU time at the start and end of the run
        self.last_progress = time.monotonic()        # when the last tick was stepped
        self._last_cmd_wall = None                   # time.monotonic() of the last command taken from the bound node
        self._bound_absent_since = None              # the bound node's command publisher left the graph then
        self._last_outputs = None
        self._present_since = None
        self._step_wall = Samples()                  # s, the tick's HexaSim step (both parts)
        self._step_s = 0.0                           # s, the current tick's step before its publishing
        self._last_imu_msg = None                    # the IMU message last sent, serialized (re-sent by the watchdog)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics, clock=steady)
        self._cmd_watchdog = self.create_timer(0.25, self._command_watchdog, clock=steady)
        self.get_logger().info(
            f"sim_node ready: {node_p['clock_mode']}, dt={self.dt * 1e3:.1f} ms, duration={node_p['duration']} s, "
            f"true mass {self.sim.vehicle_true.mass:.3f} kg ({len(self.params.payloads)} payloads)")

    # --- inputs -------------------------------------------------------------
    def from_bound_sender(self, topic: str, raw: bytes, gid: bytes | None = None) -> bool:
        """Did this rotor_speed_cmd / mpc/horizon / mpc/gaps message come from the node this
        simulator is bound to (bound.*)?  The one place the sender is decided (BoundSenders: the
        publisher's gid from DDS, its node name from the graph); every subscription callback asks
        it first.  A transport that delivers only the bound nodes' messages (in memory) may
        replace it by one that returns True."""
        return self.senders.check(topic, raw) if gid is None else self.senders.check_gid(topic, gid)

    def on_gaps(self, raw: bytes) -> None:
        """mpc/gaps: [start, end, ...] s of sim time in which the NMPC publishes no horizon."""
        try:
            gaps = rosio.gaps_from_cdr(raw)
        except ValueError as e:
            self.rejects.reject("mpc/gaps", str(e))
            return
        self.gate.add_gaps(gaps)
        self.get_logger().info(f"lockstep: the NMPC announced no horizon in {gaps} s: not waiting for one there")
        self.clock_driver.gate_changed()

    def on_cmd(self, raw: bytes, received_ns: int | None = None) -> None:
        """rotor_speed_cmd (`received_ns`: DDS's received timestamp, where the clock driver takes it)."""
        self._last_cmd_wall = time.monotonic()
        try:
            sec, nanosec, speeds = cdr.decode_rotor_speeds(raw)
        except ValueError as e:
            self.rejects.reject("rotor_speed_cmd", f"malformed message: {e}")
            return
        stamp = sec + nanosec * 1e-9
        why = self._cmd_guard.check(stamp, self.k * self.dt)
        if why is not None:
            # far in the past or the future: not this tick's answer (a stray publisher, a replay)
            self.rejects.reject("rotor_speed_cmd", why)
            return
        tick = rosio.tick_of(stamp, self.dt)
        self.clock_driver.command_taken(tick, received_ns)
        self._apply_cmd(tick, speeds)
        self.clock_driver.gate_changed()

    def _apply_cmd(self, tick: int, speeds: tuple) -> None:
        # plain floats: numpy's checks cost more than the whole test on six numbers; a finite sum
        # means no NaN or Inf among them (else, or on overflow, each is checked: NaN fails 0 <= s)
        if len(speeds) != self.n_rotors or not (min(speeds) >= 0.0 if math.isfinite(sum(speeds)) else
                                                all(0.0 <= s < math.inf for s in speeds)):
            # the motors keep their last valid command; in lockstep the tick still counts as answered
            self.rejects.reject("rotor_speed_cmd", "need {} finite non-negative speeds, got {}", self.n_rotors, speeds)
        else:
            self.cmd = np.array(speeds, dtype=float)
            self.esc.on_command(self.k)
        self.gate.on_command(tick)

    def on_horizon(self, raw: bytes) -> None:
        try:
            sec, nanosec = cdr.header_stamp(raw)
        except ValueError as e:
            self.rejects.reject("mpc/horizon", f"malformed message: {e}")
            return
        stamp = sec + nanosec * 1e-9
        why = self._horizon_guard.check(stamp, self.k * self.dt)
        if why is not None:   # a future stamp would end lockstep's wait for the NMPC for good
            self.rejects.reject("mpc/horizon", why)
            return
        self.gate.on_horizon(rosio.tick_of(stamp, self.dt))
        self.clock_driver.gate_changed()

    def answered(self) -> bool:
        """Has the command for the IMU sample last sent come?"""
        return self.gate.awaited is None or self.gate.cmd_tick >= self.gate.awaited

    # --- the run's start and end ----------------------------------------------
    @property
    def waiting(self) -> bool:
        return self.state == STATE_WAITING

    @property
    def running(self) -> bool:
        return self.state == STATE_RUNNING

    def begin_run(self) -> None:
        """The clock driver starts the run (its first tick follows)."""
        self.state = STATE_RUNNING

    def _controllers_present(self) -> bool:
        if self.pub_imu.get_subscription_count() < self.p["startup.min_imu_subscribers"]:
            return False
        if not self.senders.bound_publisher_present("rotor_speed_cmd"):
            return False
        if self.p["lockstep.wait_for_horizon"] and self.count_publishers("mpc/horizon") < 1:
            return False
        return True

    def _on_start(self, request, response):
        """std_srvs/Trigger ~/start: release the start-up hold of startup.wait_for_start."""
        self.start_requested = True
        response.success = self.state == STATE_WAITING
        response.message = "starting" if response.success else f"already {self.state}"
        return response

    def may_start(self, now: float) -> bool:
        """The controllers have been present for startup.settle s (so that every publisher has
        matched every subscriber before the first tick) and, with startup.wait_for_start,
        ~/start has been called."""
        if self.p["startup.wait_for_start"] and not self.start_requested:
            return False
        if not self._controllers_present():
            self._present_since = None
            return False
        if self._present_since is None:
            self._present_since = now
        return now - self._present_since >= self.p["startup.settle"]

    def _command_watchdog(self) -> None:
        """The run ends as lost (exit 4) when the node whose commands move the motors has left the
        graph (for 0.5 s) or sent no command for watchdog.command_timeout s of wall time (lockstep:
        while a tick waits for it).  Wall time decides only that the run is over, never a result."""
        if self.state != STATE_RUNNING:
            return
        now = time.monotonic()
        bound = self.senders.bound.get("rotor_speed_cmd") or "any node"
        if self._last_cmd_wall is not None and not self.senders.bound_publisher_present("rotor_speed_cmd"):
            self._bound_absent_since = self._bound_absent_since or now
            if now - self._bound_absent_since >= 0.5:
                return self._lose(f"{bound} has left the ROS graph: nobody commands the motors")
        else:
            self._bound_absent_since = None
        timeout = self.p["watchdog.command_timeout"]
        if self.clock_driver.waiting_for_command() and now - max(self._last_cmd_wall or 0.0, self.wall_start) > timeout:
            self._lose(f"no rotor_speed_cmd from {bound} for {timeout:g} s of wall time")

    def _lose(self, why: str) -> None:
        self.state = STATE_LOST
        self._wall_end = time.monotonic()
        self.get_logger().error(f"LOST at t={self.k * self.dt:.3f} s: {why}; ending the run")
        self.lost_reason = why
        self.publish_diagnostics()

    def fail(self, why: str) -> None:
        self.state = STATE_FAILED
        self._wall_end = time.monotonic()
        self.get_logger().error(why)
        self.publish_diagnostics()

    # --- stepping -----------------------------------------------------------
    def step_physics(self, whole: bool = False):
        """HexaSim.step_imu of the next tick on the motors' command, and with `whole` its
        finish_step too (the whole step, before the tick is published), timed."""
        w0 = time.perf_counter()
        out = self.sim.step_imu(self.esc.motors(self.k, self.cmd))
        if whole:
            self.sim.finish_step(out)
        self._step_s = time.perf_counter() - w0
        return out

    def step_and_publish(self, out=None) -> None:
        """Step the next tick (`out`: stepped already, step_physics's outputs) and publish it."""
        if self._cpu_start is None:
            self._cpu_start = time.process_time()
        if out is None:     # the tick's second part (HexaSim.finish_step) after the IMU sample is out
            out = self.step_physics()
        self.k += 1
        self.ticks_stepped += 1
        self.last_progress = time.monotonic()
        self._publish_outputs(out)
        if self.sim.crashed:
            self.state = STATE_CRASHED
            self._wall_end = time.monotonic()
            self.get_logger().error(f"CRASH at t={self.sim.crash_time:.3f} s: {self.sim.crash_reason}")
            self.publish_diagnostics()
        elif self.p["duration"] > 0.0 and self.k * self.dt >= self.p["duration"] - 0.5 * self.dt:
            self.state = STATE_FINISHED
            self._wall_end = time.monotonic()
            self.get_logger().info(f"finished at t={self.k * self.dt:.3f} s")
            self.publish_diagnostics()

    def resend_imu(self) -> None:
        """The IMU sample last sent, again (lockstep: a lost message must not stall the run)."""
        out = self._last_outputs
        if out is not None and out.imu is not None:
            self.pub_imu.publish(self._last_imu_msg)
            self.published["imu"] += 1

    def _publish_outputs(self, out) -> None:
        self._last_outputs = out
        if out is None:
            return
        self.gate.sent(None)
        self._publish_imu(out)    # first: the inner loop steps on it while the rest of the tick is made
        self.clock_driver.imu_published()
        w0 = time.perf_counter()
        self.sim.finish_step(out)     # mocap, rotor speeds, ground truth, crash detection
        self._step_wall.append(self._step_s + time.perf_counter() - w0)
        self._publish_others(out)

    def _publish_others(self, out) -> None:
        t = self.k * self.dt
        if self.k % self.clock_every == 0 or self.k == 1:   # tick 1: the start is seen at once
            self.pub_clock.publish(cdr.encode_clock(*rosio.sec_nanosec(t)))
            self.published["/clock"] += 1
        if out.rotor_speeds is not None:
            ts, speeds = out.rotor_speeds
            self.pub_rotors.publish(self._rotors_encoder.encode(*rosio.sec_nanosec(ts), speeds))
            self.published["rotor_speeds"] += 1
        if out.ground_truth is not None:
            ts, p, q, v, w = out.ground_truth[:5]
            self.pub_truth.publish(self._truth_encoder.encode(*rosio.sec_nanosec(ts), *rosio.odometry_fields(p, q, v, w)))
            self.published["ground_truth"] += 1
        if out.mocap is not None and self.fault_mocap_dropout and in_windows(t, self.fault_mocap_dropout):
            self.faults_injected["mocap_dropout"] += 1      # injected: the sample is lost
        elif out.mocap is not None:
            ts, p, q = out.mocap
            self.pub_mocap.publish(self._pose_encoder.encode(*rosio.sec_nanosec(ts), *rosio.pose_fields(p, q)))
            self.published["mocap/pose"] += 1

    def _publish_imu(self, out) -> None:
        if out.imu is None:
            return
        t = self.k * self.dt
        ts, f, w = out.imu
        self.gate.sent(rosio.tick_of(ts, self.dt))
        if self.fault_imu_nan and in_windows(t, self.fault_imu_nan):
            f = w = (math.nan,) * 3                # injected: a broken driver's sample, same stamp
            self.faults_injected["imu_nan"] += 1
        sec, nanosec = rosio.sec_nanosec(ts)
        self._last_imu_msg = self._imu_encoder.encode(sec, nanosec, (0.0, 0.0, 0.0, 1.0), w, f)
        self.clock_driver.imu_publishing(self.gate.awaited)
        self.pub_imu.publish(self._last_imu_msg)
        self.published["imu"] += 1

    # --- diagnostics --------------------------------------------------------
    def destroy_node(self):
        self.clock_driver.destroy()
        self.senders.destroy()
        self.cpu_dma_latency.close()
        super().destroy_node()

    @property
    def exit_code(self) -> int | None:
        """The executable's exit status once the run has ended by itself (EXIT_CODES), else None.
        Only `main` exits on it (run_node); the in-process runner keeps the node."""
        return EXIT_CODES.get(self.state)

    def final_log_line(self) -> str:
        """The run's summary, the executable's last log line."""
        s = self.summary()
        line = (f"{s['state']} at t={s['sim_time']:.3f} s: {s['ticks']} ticks in {s['wall_time']:.1f} s wall "
                f"({s['realtime_factor']:.2f}x real time), {s['deadline_misses']} deadline misses, "
                + self.clock_driver.log_part(s) +
                f"rejected {sum(s['rejected'].values())}, published {s['published']}")
        return (line + (f"; CRASH {s['crash_reason']}" if s["crashed"] else "")
                + (f"; LOST {s['lost_reason']}" if s["lost_reason"] else ""))

    def summary(self) -> dict:
        wall = (self._wall_end or time.monotonic()) - self.wall_start
        if self._cpu_start is not None and self._cpu_end is None and self._wall_end is not None:
            self._cpu_end = time.process_time()
        cpu = ((self._cpu_end or time.process_time()) - self._cpu_start) if self._cpu_start is not None else 0.0
        t = self.k * self.dt
        # while running, the recent samples only: this runs in the executor thread and holds
        # the GIL the clock thread needs (tdcqp_core.samples)
        n = RECENT_TICKS if self.state == STATE_RUNNING else None
        steps = self._step_wall.values(n) * 1e6
        clock = self.clock_driver
        return {
            "state": self.state, "sim_time": t, "wall_time": wall,
            "realtime_factor": t / wall if wall > 0 else 0.0,
            "crashed": self.state == STATE_CRASHED,
            "crash_time": self.sim.crash_time if self.sim.crashed else None,
            "crash_reason": self.sim.crash_reason if self.sim.crashed else "",
            "deadline_misses": clock.deadline_misses, "ticks": self.ticks_stepped, "early_steps": clock.early_steps,
            "rejected": dict(self.rejects.counts), "foreign_senders": self.senders.summary(),
            "lost_reason": self.lost_reason,
            "graph": dict(self.graph.counts), "parameters": dict(self.live.counts),
            "horizon_ticks_not_awaited": self.gate.horizon_ticks_not_awaited,
            "faults_injected": dict(self.faults_injected), **self.esc.counters,
            "step_us_p50": float(np.percentile(steps, 50)) if steps.size else 0.0,
            "sched_fifo": clock.sched_fifo, "cpu_affinity": self.cpu_affinity,
            "cpu_dma_latency": self.cpu_dma_latency.status, "cpu_s": cpu, **clock.summary(n),
            "published": dict(self.published),
        }

    def publish_diagnostics(self) -> None:
        self.graph.check()
        s = self.summary()
        level = {STATE_CRASHED: 2, STATE_FAILED: 2, STATE_LOST: 2}.get(self.state, 0)
        msg = (f"{self.state} at t={s['sim_time']:.3f} s" + (f": CRASH {s['crash_reason']}" if s["crashed"] else "")
               + (f": LOST {s['lost_reason']}" if s["lost_reason"] else ""))
        self.pub_diag.publish(diagnostics.diagnostic_array(self, rosio.sec_to_stamp(s["sim_time"]), diagnostics.SIM,
                                                           level, msg, s))


def main(args=None) -> int:
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
