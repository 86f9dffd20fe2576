"""inner_node: the 1 kHz inner loop (paper Sec. IV) as a ROS 2 node.

Subscribes imu, mocap/pose, mpc/horizon; publishes rotor_speed_cmd, odometry
(the estimate the NMPC starts from), inner/status (at status_rate) and /diagnostics.
One tick per IMU sample (1 kHz, stamped by the simulator's clock): the law
runs in the IMU callback, the command carries the IMU's stamp and goes out first; what can
wait (odometry, inner/status, the per-tick metrics, bookkeeping) comes after it (docs/realtime.md "The realtime tick").

The run's per-tick metrics (saturated ticks in metrics.window, input- and command-bound
violations, hover hold, horizon age and compute time percentiles) are computed here only, on
every tick, and reported in the summary (/diagnostics, key prefix `metrics.`), which
metrics.json reads (tdcqp_bringup.run_metrics): inner/status need not go at 1 kHz for them
(docs/time-and-lockstep.md "Rates").

Everything received is checked at this boundary; a malformed message is
rejected with a throttled log line and a counter, and never reaches a law.

Fault injection (docs/faults-and-failsafes.md "Faults"; default off), windows in s of sim time
[start, end, ...]: fault.cmd_nan publishes NaN rotor speeds instead of the command (a
corrupted link: the simulator must reject them); fault.qp_fail makes the QP report
failure on those ticks (InnerLoop.inject_qp_failure: the TDC fallback runs).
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
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from tdcqp_core import units
from tdcqp_core.ros import cdr, diagnostics, rosio
from tdcqp_core.metrics import command_bounds, input_bounds_sq
from tdcqp_core.samples import RECENT_TICKS, Samples
from tdcqp_core.rtclock import set_cpu_affinity
from tdcqp_core.lockstep import FusionDelay, InnerGate, horizon_lead
from tdcqp_core.time_windows import in_windows
from tdcqp_core.ros.node_util import (WRITER_DEPTH, BoundSenders, hold_cpu_dma_latency, reliable_qos, LiveParameters,
                                  RejectCounter, declare_spec, run_node, take_sched_fifo, watch_graph)
from tdcqp_core.stamp_guard import JumpGuard, StampGuard
from tdcqp_core.vehicle import load_vehicle
from tdcqp_msgs.msg import InnerLoopStatus, MpcHorizon, RotorEffectiveness, RotorSpeeds

from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import SPEC, inner_params_from_dict, node_values, profile_defaults


def _override(node, name: str):
    """The value given for `name` at start-up (params file, -p), None if none."""
    p = getattr(node, "_parameter_overrides", {}).get(name)
    return None if p is None else p.value


class InnerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("inner_node", **kwargs)
        # config/inner.yaml < its profile's values (PROFILES) < params files < -p
        values = declare_spec(self, SPEC, profile_defaults(_override(self, "profile")))
        self.p = node_p = node_values(values)
        self.fault_cmd_nan, self.fault_qp_fail = node_p["fault.cmd_nan"], node_p["fault.qp_fail"]
        self.cpu_affinity = set_cpu_affinity(node_p["cpu_affinity"])
        self.cpu_dma_latency = hold_cpu_dma_latency(self, node_p["realtime.cpu_dma_latency"])
        self.sched_fifo = take_sched_fifo(self, node_p["realtime.sched_fifo_priority"], "ticks' thread")
        self.params = inner_params_from_dict(values)
        self.vehicle = load_vehicle(self.params.vehicle_file or None)
        self.loop = InnerLoop(self.vehicle, self.params)
        self.n_rotors = self.vehicle.n_rotors
        self.dt = 1.0 / self.params.rate
        self.odom_every = max(1, rosio.tick_of(1.0 / self.params.odometry_rate, self.dt))
        self._odom_tick = None  # tick of the last odometry published
        self.status_every = max(1, rosio.tick_of(1.0 / node_p["status_rate"], self.dt))
        # the run's per-tick metrics, counted where the data is (docs/time-and-lockstep.md "Rates")
        self._u_sq_lo, self._u_sq_hi = input_bounds_sq(self.vehicle)   # (rad/s)^2, the law's input u = u0 + du
        self._cmd_lo, self._cmd_hi = command_bounds(self.vehicle)        # rad/s, the published command's
        self.tick_metrics = {"window_ticks": 0, "saturated_ticks": 0, "input_bound_violations": 0,
                             "command_bound_violations": 0}
        self._ages, self._qp_compute = Samples(), Samples()   # horizon age [s] (when used), QP compute time [s], per tick

        self.pub_cmd = self.create_publisher(RotorSpeeds, "rotor_speed_cmd", reliable_qos(WRITER_DEPTH))
        self.pub_odom = self.create_publisher(Odometry, "odometry", reliable_qos(WRITER_DEPTH))
        self.pub_status = self.create_publisher(InnerLoopStatus, "inner/status", reliable_qos(WRITER_DEPTH))
        # rotor_adapt: each rotor's effectiveness for the NMPC's model, sent with each odometry
        self.pub_rotor = (self.create_publisher(RotorEffectiveness, "inner/rotor_effectiveness", reliable_qos(WRITER_DEPTH))
                          if self.params.rotor_adapt else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos())
        # depth 2: a loop that falls behind works on the newest samples, not on a backlog
        # the 1 kHz topics go as serialized CDR (tdcqp_core.ros.cdr: rclpy's message objects cost
        # more than the law); the wire format is the same
        self.create_subscription(Imu, "imu", self._on_imu, reliable_qos(2), raw=True)
        self.create_subscription(PoseStamped, "mocap/pose", self._on_mocap, reliable_qos(100), raw=True)
        # horizons (and the gaps it announces) from one NMPC only (bound.mpc_horizon)
        self.senders = BoundSenders(self)
        self.senders.subscribe(MpcHorizon, "mpc/horizon", self._on_horizon, reliable_qos(), node_p["bound.mpc_horizon"])
        self.senders.subscribe(Float64MultiArray, "mpc/gaps", self._on_gaps, reliable_qos(), node_p["bound.mpc_horizon"])

        self.rejects = RejectCounter(self.get_logger())
        self._fusion = FusionDelay(node_p["mocap_fusion_delay"])
        self.gate = InnerGate(max(1, rosio.tick_of(node_p["nmpc_period"], self.dt)), self.dt, node_p["lockstep"],
                              node_p["lockstep.horizon_gaps"], node_p["lockstep.horizon_timeout"],
                              lead=horizon_lead(self.params.horizon_latency, self.dt))  # as the simulator's
        # a horizon's stamp against the loop's clock (its latest IMU tick): docs/faults-and-failsafes.md "Hostile stamps and publishers"
        self._horizon_guard = StampGuard(node_p["horizon_max_lead"], node_p["horizon_max_age"])
        self._mocap_guard = StampGuard(node_p["mocap_max_lead"], math.inf, monotonic=False)
        self._imu_guard = JumpGuard(node_p["imu_max_jump"])
        self._imu_jump_ticks = rosio.tick_of(node_p["imu_max_jump"], self.dt)
        # ros2 param set: live parameters checked by the start-up rules, applied at the next tick
        self.live = LiveParameters(self, SPEC, values, self._build_live)
        self.graph = watch_graph(self, ("mpc/horizon",))
        self._last_imu = None
        self._last_tick = None
        self._cmd_encoder = cdr.RotorSpeedsEncoder(self.p["frame_id.body"], self.n_rotors)
        self._rotor_encoder = cdr.RotorEffectivenessEncoder(self.p["frame_id.body"], self.n_rotors)
        self._cmd_msg = None            # the command last published, serialized (answers a re-sent tick)
        self._odom_encoder = cdr.OdometryEncoder(self.p["frame_id.world"], self.p["frame_id.body"])
        self._odom_msg = None           # the odometry last published, serialized
        self._status_encoder = cdr.InnerStatusEncoder(self.p["frame_id.body"])
        self._compute = Samples()       # s, the tick's estimator + law (w1 - w0)
        self.ticks = 0
        self.published = {"rotor_speed_cmd": 0, "odometry": 0, "inner/status": 0}
        if self.pub_rotor is not None:
            self.published["inner/rotor_effectiveness"] = 0
        self.qp_failures = 0
        self.hover_ticks = 0
        self.faults_injected = {"cmd_nan": 0, "qp_fail": 0}
        if self.fault_cmd_nan or self.fault_qp_fail:
            self.get_logger().warning(f"fault injection armed: cmd_nan {list(self.fault_cmd_nan)}, "
                                      f"qp_fail {list(self.fault_qp_fail)}")
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # while flying, percentiles of the recent ticks only; the last report (at the end) has the whole run's
        self.create_timer(node_p["diagnostics.period"], lambda: self.publish_diagnostics(recent=RECENT_TICKS),
                          clock=steady)
        if self.gate.enabled:
            self.create_timer(0.05, self._gate_watchdog, clock=steady)
        self.get_logger().info(f"inner_node ready: mode {self.params.inner_mode}")

    # --- inputs -------------------------------------------------------------
    def _on_mocap(self, raw: bytes) -> None:
        try:
            sec, nanosec, frame_id, p, (qx, qy, qz, qw) = cdr.decode_pose_stamped(raw)
        except ValueError as e:
            self.rejects.reject("mocap/pose", f"malformed message: {e}")
            return
        q = np.array((qw, qx, qy, qz))           # core [w, x, y, z]
        n = math.sqrt(q.dot(q))                  # = np.linalg.norm(q), to the bit (the estimator's input)
        if not all(map(math.isfinite, p + (qw, qx, qy, qz))) or abs(n - 1.0) > 1e-3:
            self.rejects.reject("mocap/pose", "non-finite or non-unit pose p={}, |q|={}", p, n)
            return
        if frame_id != self.p["frame_id.world"]:
            self.rejects.reject("mocap/pose", "frame_id {} is not the world frame {}", frame_id,
                                self.p["frame_id.world"])
            return
        t = sec + nanosec * 1e-9
        why = self._mocap_guard.check(t, None if self._last_tick is None else self._last_tick * self.dt)
        if why is not None and self._last_tick is not None:
            self.rejects.reject("mocap/pose", why)
            return
        self._fusion.push(t, p, (qw / n, qx / n, qy / n, qz / n))

    def _on_horizon(self, raw: bytes) -> None:
        try:
            msg = cdr.decode_mpc_horizon(raw)
        except ValueError as e:
            self.rejects.reject("mpc/horizon", f"malformed message: {e}")
            return
        # its arrival releases a tick held for it (valid or not: the simulator took it)
        stamp = msg["sec"] + msg["nanosec"] * 1e-9
        if self._last_tick is None or stamp - self._last_tick * self.dt <= self._horizon_guard.max_lead:
            run = self.gate.on_horizon(rosio.tick_of(stamp, self.dt))
        else:
            run = []   # from the future: not the horizon the simulator waits for (rejected below)
        self._on_horizon_msg(msg)
        self._run(run)

    def from_bound_sender(self, topic: str, raw: bytes) -> bool:
        """Did this mpc/horizon or mpc/gaps message come from the NMPC this loop is bound to
        (bound.mpc_horizon)?  The one place the sender is decided (BoundSenders); the subscription
        callbacks ask it first.  A transport that delivers only the bound node's messages (in
        memory) may replace it by one that returns True."""
        return self.senders.check(topic, raw)

    def _on_gaps(self, raw: bytes) -> None:
        """mpc/gaps: [start, end, ...] s of sim time in which the NMPC publishes no horizon (its
        stall, its kill): the lockstep gate does not hold a tick for a horizon there."""
        try:
            gaps = rosio.gaps_from_cdr(raw)
        except ValueError as e:
            self.rejects.reject("mpc/gaps", str(e))
            return
        self._run(self.gate.add_gaps(gaps))

    def _gate_watchdog(self) -> None:
        """A tick held for a horizon: released after lockstep.horizon_timeout (logged, counted),
        at once if nobody publishes mpc/horizon any more."""
        if self.gate.pending is None:
            return
        run = self.gate.expire(time.monotonic())
        if run:
            self.get_logger().warning(f"lockstep: no horizon for tick {run[0][0]} after "
                                      f"{self.gate.timeout} s (#{self.gate.timed_out}): ticking with the last one")
        elif self.count_publishers("mpc/horizon") == 0:
            self.get_logger().error("lockstep: nobody publishes mpc/horizon any more: no longer waiting for horizons")
            run = self.gate.stop_waiting()
        self._run(run)

    def _run(self, ticks) -> None:
        for tick, (t, f, w) in ticks:
            self._tick(t, tick, f, w)

    def _on_horizon_msg(self, msg: dict) -> None:
        """A horizon as cdr.decode_mpc_horizon reads it: checked, then to the loop."""
        try:
            h = rosio.horizon_from_cdr(msg, self.n_rotors)
        except ValueError as e:
            self.rejects.reject("mpc/horizon", str(e))
            return
        if msg["frame_id"] != self.p["frame_id.world"]:
            self.rejects.reject("mpc/horizon", "frame_id {} is not the world frame {}", msg["frame_id"],
                                self.p["frame_id.world"])
            return
        now = None if self._last_tick is None else self._last_tick * self.dt
        why = self._horizon_guard.check(h.t0, now)
        if why is None and self.loop.estimator.valid:
            # the NMPC starts from this loop's estimate: node 0 far from it is not a plan to follow
            off = float(np.linalg.norm(h.states[0, :3] - np.array(self.loop.estimator.p)))   # = estimate().p
            if off > self.p["horizon_max_offset"]:
                why = (f"node 0 at {off:.3f} m from the estimated position "
                       f"(allowed: {self.p['horizon_max_offset']} m)")
        if why is not None:
            self.rejects.reject("mpc/horizon", why)
            return
        if not self.loop.on_horizon(h):
            self.rejects.reject("mpc/horizon", f"stamp {h.t0:.6f} s: not taken by the loop")

    def _on_imu(self, raw: bytes) -> None:
        try:
            sec, nanosec, w, f = cdr.decode_imu(raw)
        except ValueError as e:
            self.rejects.reject("imu", f"malformed message: {e}")
            return
        t = sec + nanosec * 1e-9
        tick = rosio.tick_of(t, self.dt)
        if self.gate.pending is not None and tick == self.gate.pending[0]:
            return   # the simulator re-sent the tick held for its horizon: answered when it runs
        if self._last_tick is not None and tick <= self._last_tick:
            if tick == self._last_tick:  # the simulator re-sent this tick: answer it again
                self._publish(self.pub_cmd, "rotor_speed_cmd", self._cmd_msg)
                if tick == self._odom_tick:
                    self._publish(self.pub_odom, "odometry", self._odom_msg)
            else:
                self.rejects.reject("imu", f"stamp {t:.6f} s is older than the last tick")
            return
        if self._last_tick is not None and tick - self._last_tick > self._imu_jump_ticks:
            why = self._imu_guard.check(t, self._last_tick * self.dt)
            if why is not None:
                self.rejects.reject("imu", why)
                return
        if not all(map(math.isfinite, f + w)):     # tuples of floats: cheaper than numpy at 1 kHz
            self.rejects.reject("imu", "non-finite sample f={}, w={}", f, w)
            if self._last_imu is None:
                return
            f, w = self._last_imu  # hold the last good sample for this tick: the loop must still answer
        self._last_imu = (f, w)    # tuples of floats: what the estimator takes
        self._run(self.gate.admit(tick, (t, f, w), time.monotonic()))

    # --- the tick -----------------------------------------------------------
    def _tick(self, t: float, tick: int, f: tuple, w: tuple) -> None:
        if self.live._pending is not None:
            self._apply_live(self.live.take())
        w0 = time.perf_counter()
        self.loop.on_imu(t, f, w)
        if self._last_tick is None or tick != self._last_tick + 1:
            self._fuse_mocap(t)    # the first tick, or after a gap: what is due now (else fused last tick)
        if self.fault_qp_fail:
            self.loop.inject_qp_failure = inject = in_windows(t, self.fault_qp_fail)
            self.faults_injected["qp_fail"] += inject
        out = self.loop.step(t)
        w1 = time.perf_counter()
        sec, nanosec = rosio.sec_nanosec(t)
        speeds = out.command_rad_s.tolist()
        if self.fault_cmd_nan and in_windows(t, self.fault_cmd_nan):
            speeds = [float("nan")] * self.n_rotors      # injected: a corrupted command on the wire
            self.faults_injected["cmd_nan"] += 1
        self._cmd_msg = self._cmd_encoder.encode(sec, nanosec, speeds)
        self._publish(self.pub_cmd, "rotor_speed_cmd", self._cmd_msg)
        # the command is out: what follows can wait
        self._compute.append(w1 - w0)
        self._last_tick = tick
        self.ticks += 1
        self.qp_failures += out.qp_status == 3
        self._count_tick(t, out, speeds)
        if self._odom_tick is None or tick // self.odom_every != self._odom_tick // self.odom_every:
            self._odom_tick = tick  # first tick of each odometry period
            e = self.loop.estimate()
            if self.pub_rotor is not None:
                self._publish(self.pub_rotor, "inner/rotor_effectiveness",
                              self._rotor_encoder.encode(sec, nanosec, self.loop.rotor_effectiveness.tolist()))
            self._odom_msg = self._odom_encoder.encode(sec, nanosec, *rosio.odometry_fields(e.p, e.q, e.v, e.omega))
            self._publish(self.pub_odom, "odometry", self._odom_msg)
        if self.p["publish_status"] and tick % self.status_every == 0:
            self._publish_status(sec, nanosec, out)
        self._fuse_mocap(t + self.dt)

    def _fuse_mocap(self, t_next: float) -> None:
        """Fuse the mocap samples due at the tick of time t_next (FusionDelay), after this
        tick's command is out: the next command is the first to use them either way, and the
        fusion (the correction carried over ~7 stored estimates: +30 us in the running graph
        on each mocap tick) stays off the IMU -> command path."""
        for sample in self._fusion.due(t_next):
            self.loop.on_mocap(*sample)

    def _count_tick(self, t: float, out, speeds: list) -> None:
        """One tick into the run's metrics (metrics.json's, run_metrics.metrics_from_data): u = u0 + du
        in (rad/s)^2 against the vehicle's input bounds, the command `speeds` (rad/s, as published)
        against its speed bounds (tdcqp_core.metrics), a rotor at a limit inside metrics.window,
        hover held, the horizon's age and the law's compute time."""
        self.hover_ticks += bool(out.holding_hover)
        m = self.tick_metrics
        lo, hi = self._cmd_lo, self._cmd_hi
        for c in speeds:
            if c < lo or c > hi:
                m["command_bound_violations"] += 1
                break
        k, lo, hi = units.RAD2_PER_HZ2, self._u_sq_lo, self._u_sq_hi
        for a, b in zip(out.u0.tolist(), out.du.tolist()):     # floats: a few numpy calls cost more
            u = a * k + b * k
            if u < lo or u > hi:
                m["input_bound_violations"] += 1
                break
        for a, b in self.p["metrics.window"]:
            if a <= t < b:
                m["window_ticks"] += 1
                m["saturated_ticks"] += True in out.at_limit.tolist()
                break
        age = float(out.horizon_age)
        if math.isfinite(age) and age >= 0.0:
            self._ages.append(age)
        self._qp_compute.append(float(out.compute_time))

    def _publish_status(self, sec: int, nanosec: int, out) -> None:
        age = float(out.horizon_age)
        self._publish(self.pub_status, "inner/status", self._status_encoder.encode(
            sec, nanosec, self.params.inner_mode, out.nu.tolist(),
            out.acceleration.tolist(),
            (np.asarray(out.u0) * units.RAD2_PER_HZ2).tolist(),   # Hz^2 -> (rad/s)^2
            (np.asarray(out.du) * units.RAD2_PER_HZ2).tolist(), out.command_rad_s.tolist(),
            out.at_limit.tolist(), int(out.qp_status), int(out.qp_iterations), float(out.compute_time),
            age if math.isfinite(age) else -1.0, bool(out.holding_hover), out.status_message))

    def _publish(self, publisher, name: str, msg) -> None:
        publisher.publish(msg)
        self.published[name] += 1

    # --- ros2 param set ------------------------------------------------------------
    def _build_live(self, values: dict):
        """The start-up rules on a runtime set (LiveParameters): the loop's parameters and
        the node's, checked; the InnerLoop built for them (not yet in use)."""
        params = inner_params_from_dict(values)
        return params, node_values(values), self.loop.apply_params(params, check_only=True)

    def _apply_live(self, built) -> None:
        """At a tick boundary: the new parameters replace the old; the loop's filters,
        estimate and last input carry on (a mode switch is bumpless)."""
        params, node_p, _ = built
        self.loop.apply_params(params)
        self.params, self.p = params, node_p
        self._horizon_guard.max_lead, self._horizon_guard.max_age = node_p["horizon_max_lead"], node_p["horizon_max_age"]
        self._mocap_guard.max_lead = node_p["mocap_max_lead"]

    def summary(self, recent: int | None = None) -> dict:
        """The node's counters and the run's per-tick metrics; percentiles over the kept samples
        (tdcqp_core.samples: the whole flight up to 65 s), or the last `recent` ticks' (the 1 Hz
        /diagnostics while flying: this runs in the ticks' thread)."""
        c = self._compute.values(recent) * 1e6
        return {"mode": self.params.inner_mode, "ticks": self.ticks, "qp_failures": self.qp_failures,
                "published": dict(self.published),
                "hover_ticks": self.hover_ticks, "cpu_affinity": self.cpu_affinity, "sched_fifo": self.sched_fifo,
                "cpu_dma_latency": self.cpu_dma_latency.status, "rejected": dict(self.rejects.counts),
                "foreign_senders": self.senders.summary(),
                "graph": dict(self.graph.counts), "parameters": dict(self.live.counts),
                "loop": dict(self.loop.counters), "estimator": dict(self.loop.estimator.counters),
                "mocap_lost": self.loop.mocap_lost, "faults_injected": dict(self.faults_injected),
                "lockstep": {**self.gate.counters, "mocap_late": self._fusion.late},
                "metrics": {**self.tick_metrics, "hover_ticks": self.hover_ticks,
                            "window_start": self.p["metrics.window"][0][0] if self.p["metrics.window"] else None,
                            "window_end": self.p["metrics.window"][-1][1] if self.p["metrics.window"] else None,
                            **{f"horizon_age_ms_{k}": v for k, v in self._ages.percentiles(1e3, recent).items()},
                            **{f"inner_compute_us_{k}": v for k, v in self._qp_compute.percentiles(1e6, recent).items()}},
                "tick_us_p50": float(np.percentile(c, 50)) if c.size else 0.0,
                "tick_us_p99": float(np.percentile(c, 99)) if c.size else 0.0}

    def publish_diagnostics(self, recent: int | None = None) -> None:
        self.graph.check()
        s = self.summary(recent)
        c = self.loop.counters
        level = 1 if (self.rejects.total or self.qp_failures or c["qp_fallbacks"] or c["mocap_dropouts"]
                      or c["late_horizon_ticks"] or self.loop.mocap_lost) else 0
        msg = f"{s['mode']}: {s['ticks']} ticks" + ("; IMU-only estimate (no motion capture)"
                                                    if self.loop.mocap_lost else "")
        self.pub_diag.publish(diagnostics.diagnostic_array(self, self.get_clock().now().to_msg(), diagnostics.INNER,
                                                           level, msg, s))

    def destroy_node(self):
        self.senders.destroy()
        self.cpu_dma_latency.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(InnerNode, "inner_node", args)


if __name__ == "__main__":
    sys.exit(main())
