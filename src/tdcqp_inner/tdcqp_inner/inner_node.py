"""inner_node: the 1 kHz inner loop (paper Sec. IV) as a ROS 2 node.

Subscribes imu, mocap/pose, mpc/horizon; publishes rotor_speed_cmd, odometry
(the estimate the NMPC starts from), inner/status and /diagnostics.
One tick per IMU sample (1 kHz, stamped by the simulator's clock): the law
runs in the IMU callback, the command carries the IMU's stamp.

Everything received is checked at this boundary; a malformed message is
rejected with a throttled log line and a counter, and never reaches a law.

Fault injection (README "Faults and bad input"; default off), windows in s of sim time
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
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from tdcqp_core import cdr, rosio, units
from tdcqp_core.lockstep import NMPC_PERIOD, FusionDelay, InnerGate
from tdcqp_core.config import ros_parameters, share_file
from tdcqp_core.time_windows import in_windows, time_windows
from tdcqp_core.node_util import (WRITER_DEPTH, flat_summary, RejectCounter, declare_parameters_from_defaults, diagnostic_array,
                                  reject_unknown_overrides, run_node)
from tdcqp_core.vehicle import load_vehicle
from tdcqp_msgs.msg import InnerLoopStatus, MpcHorizon, RotorSpeeds

from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import inner_params_from_dict

#: node-level parameters (the loop's own, with rate, odometry_rate and the vehicle, are in config/inner.yaml)
NODE_DEFAULTS = {
    "mocap_fusion_delay": 0.007,        # s; a mocap sample stamped t is fused at the first tick >= t + this
    "publish_status": True,             # inner/status every tick
    "lockstep": True,                   # sim_node runs in lockstep: wait for the horizon it waited for
    "lockstep.horizon_gaps": [],        # [start, end, ...] s: sim_node's (the NMPC is known to be silent)
    "lockstep.nmpc_period": NMPC_PERIOD,  # s: sim_node's
    "lockstep.horizon_timeout": 2.0,    # s wall a tick waits for that horizon at most (logged, counted)
    "frame_id.world": "world",
    "frame_id.body": "base_link",
    "fault.cmd_nan": [],                # [start, end, ...] s: publish NaN commands (fault injection)
    "fault.qp_fail": [],                # [start, end, ...] s: the QP reports failure (fault injection)
}
NODE_DESCRIPTIONS = {
    "fault.cmd_nan": "fault injection: [start, end, ...] s of sim time in which rotor_speed_cmd carries NaN "
                     "instead of the command ([] = off)",
    "fault.qp_fail": "fault injection: [start, end, ...] s of sim time in which the QP reports failure and the "
                     "inner loop's fallback (TDC (11) clipped to the bounds) runs ([] = off)",
    "lockstep": "true when sim_node's clock_mode is lockstep: the tick after an NMPC tick waits until the "
                "horizon the simulator waited for has arrived here too (repeatable separate-process runs)",
    "lockstep.horizon_gaps": "sim_node's lockstep.horizon_gaps: windows in which no horizon is awaited",
    "mocap_fusion_delay": "s; fuse a mocap sample at a fixed tick after its stamp so that lockstep runs "
                          "are repeatable (must exceed the mocap latency)",
}


def _qos(depth=10):
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class InnerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("inner_node", **kwargs)
        law_defaults = ros_parameters(share_file("tdcqp_inner", "config/inner.yaml"), "inner_node")
        node_p = declare_parameters_from_defaults(self, NODE_DEFAULTS, NODE_DESCRIPTIONS)
        law_p = declare_parameters_from_defaults(self, law_defaults)
        reject_unknown_overrides(self, {**node_p, **law_p})
        if not node_p["mocap_fusion_delay"] >= 0.0:
            raise ValueError(f"parameter mocap_fusion_delay = {node_p['mocap_fusion_delay']}; allowed: >= 0")
        self.p = node_p
        self.fault_cmd_nan = time_windows("fault.cmd_nan", node_p["fault.cmd_nan"])
        self.fault_qp_fail = time_windows("fault.qp_fail", node_p["fault.qp_fail"])
        self.params = inner_params_from_dict(law_p)
        self.vehicle = load_vehicle(self.params.nominal_vehicle_file or None)
        self.loop = InnerLoop(self.vehicle, self.params)
        self.n_rotors = self.vehicle.n_rotors
        self.dt = 1.0 / self.params.rate
        self.odom_every = max(1, rosio.tick_of(1.0 / self.params.odometry_rate, self.dt))
        self._odom_tick = None  # tick of the last odometry published

        self.pub_cmd = self.create_publisher(RotorSpeeds, "rotor_speed_cmd", _qos(WRITER_DEPTH))
        self.pub_odom = self.create_publisher(Odometry, "odometry", _qos(WRITER_DEPTH))
        self.pub_status = self.create_publisher(InnerLoopStatus, "inner/status", _qos(WRITER_DEPTH))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", _qos())
        # depth 2: a loop that falls behind works on the newest samples, not on a backlog
        # the 1 kHz topics go as serialized CDR (tdcqp_core.cdr: rclpy's message objects cost
        # more than the law); the wire format is the same
        self.create_subscription(Imu, "imu", self._on_imu, _qos(2), raw=True)
        self.create_subscription(PoseStamped, "mocap/pose", self._on_mocap, _qos(100))
        self.create_subscription(MpcHorizon, "mpc/horizon", self._on_horizon, _qos())

        self.rejects = RejectCounter(self.get_logger())
        self._fusion = FusionDelay(node_p["mocap_fusion_delay"])
        self.gate = InnerGate(max(1, rosio.tick_of(node_p["lockstep.nmpc_period"], self.dt)), self.dt, node_p["lockstep"],
                              time_windows("lockstep.horizon_gaps", node_p["lockstep.horizon_gaps"]),
                              node_p["lockstep.horizon_timeout"])
        self._last_imu = None
        self._last_tick = None
        self._cmd_encoder = cdr.RotorSpeedsEncoder(self.p["frame_id.body"], self.n_rotors)
        self._cmd_msg = None            # the command last published, serialized (answers a re-sent tick)
        self._odom_msg = Odometry()
        self._compute = []
        self.ticks = 0
        self.published = {"rotor_speed_cmd": 0, "odometry": 0, "inner/status": 0}
        self.qp_failures = 0
        self.hover_ticks = 0
        self.faults_injected = {"cmd_nan": 0, "qp_fail": 0}
        if self.fault_cmd_nan or self.fault_qp_fail:
            self.get_logger().warning(f"fault injection armed: cmd_nan {list(self.fault_cmd_nan)}, "
                                      f"qp_fail {list(self.fault_qp_fail)}")
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.publish_diagnostics, clock=steady)
        if self.gate.enabled:
            self.create_timer(0.05, self._gate_watchdog, clock=steady)
        self.get_logger().info(f"inner_node ready: mode {self.params.inner_mode}")

    # --- inputs -------------------------------------------------------------
    def _on_mocap(self, msg: PoseStamped) -> None:
        p = rosio.vector3(msg.pose.position)
        q = rosio.quaternion_from_msg(msg.pose.orientation)
        n = float(np.linalg.norm(q))
        if not rosio.finite(p, q) or abs(n - 1.0) > 1e-3:
            self.rejects.reject("mocap/pose", f"non-finite or non-unit pose p={p}, |q|={n}")
            return
        self._fusion.push(rosio.stamp_to_sec(msg.header.stamp), p, q / n)

    def _on_horizon(self, msg: MpcHorizon) -> None:
        # its arrival releases a tick held for it (valid or not: the simulator took it)
        run = self.gate.on_horizon(rosio.tick_of(rosio.stamp_to_sec(msg.header.stamp), self.dt))
        self._on_horizon_msg(msg)
        self._run(run)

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

    def _on_horizon_msg(self, msg: MpcHorizon) -> None:
        try:
            h = rosio.horizon_from_msg(msg, self.n_rotors)
        except ValueError as e:
            self.rejects.reject("mpc/horizon", str(e))
            return
        self.loop.on_horizon(h)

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
        f, w = np.array(f), np.array(w)
        if not rosio.finite(f, w):
            self.rejects.reject("imu", f"non-finite sample f={f}, w={w}")
            if self._last_imu is None:
                return
            f, w = self._last_imu  # hold the last good sample for this tick: the loop must still answer
        self._last_imu = (f, w)
        self._run(self.gate.admit(tick, (t, f, w), time.monotonic()))

    # --- the tick -----------------------------------------------------------
    def _tick(self, t: float, tick: int, f: np.ndarray, w: np.ndarray) -> None:
        w0 = time.perf_counter()
        self.loop.on_imu(t, f, w)
        for sample in self._fusion.due(t):
            self.loop.on_mocap(*sample)
        if self.fault_qp_fail:
            self.loop.inject_qp_failure = inject = in_windows(t, self.fault_qp_fail)
            self.faults_injected["qp_fail"] += inject
        out = self.loop.step(t)
        self._compute.append(time.perf_counter() - w0)
        self._last_tick = tick
        self.ticks += 1
        self.qp_failures += out.qp_status == 3
        self.hover_ticks += bool(out.holding_hover)

        sec, nanosec = rosio.sec_nanosec(t)
        speeds = out.command_rad_s.tolist()
        if self.fault_cmd_nan and in_windows(t, self.fault_cmd_nan):
            speeds = [float("nan")] * self.n_rotors      # injected: a corrupted command on the wire
            self.faults_injected["cmd_nan"] += 1
        self._cmd_msg = self._cmd_encoder.encode(sec, nanosec, speeds)
        self._publish(self.pub_cmd, "rotor_speed_cmd", self._cmd_msg)
        if self._odom_tick is None or tick // self.odom_every != self._odom_tick // self.odom_every:
            self._odom_tick = tick  # first tick of each odometry period
            e = self.loop.estimate()
            rosio.fill_odometry(self._odom_msg, t, e.p, e.q, e.v, e.omega,
                                self.p["frame_id.world"], self.p["frame_id.body"])
            self._publish(self.pub_odom, "odometry", self._odom_msg)
        if self.p["publish_status"]:
            self._publish_status(sec, nanosec, out)

    def _publish_status(self, sec: int, nanosec: int, out) -> None:
        age = float(out.horizon_age)
        self._publish(self.pub_status, "inner/status", cdr.encode_inner_status(
            sec, nanosec, self.p["frame_id.body"], self.params.inner_mode, out.nu.tolist(),
            out.acceleration.tolist(),
            (np.asarray(out.u0) * units.RAD2_PER_HZ2).tolist(),   # Hz^2 -> (rad/s)^2
            (np.asarray(out.du) * units.RAD2_PER_HZ2).tolist(), out.command_rad_s.tolist(),
            out.at_limit.tolist(), int(out.qp_status), int(out.qp_iterations), float(out.compute_time),
            age if math.isfinite(age) else -1.0, bool(out.holding_hover), out.status_message))

    def _publish(self, publisher, name: str, msg) -> None:
        publisher.publish(msg)
        self.published[name] += 1

    def summary(self) -> dict:
        c = np.asarray(self._compute[-20000:]) * 1e6
        return {"mode": self.params.inner_mode, "ticks": self.ticks, "qp_failures": self.qp_failures,
                "published": dict(self.published),
                "hover_ticks": self.hover_ticks, "rejected": dict(self.rejects.counts),
                "loop": dict(self.loop.counters), "estimator": dict(self.loop.estimator.counters),
                "mocap_lost": self.loop._mocap_lost, "faults_injected": dict(self.faults_injected),
                "lockstep": {**self.gate.counters, "mocap_late": self._fusion.late},
                "tick_us_p50": float(np.percentile(c, 50)) if c.size else 0.0,
                "tick_us_p99": float(np.percentile(c, 99)) if c.size else 0.0}

    def publish_diagnostics(self) -> None:
        s = self.summary()
        flat = flat_summary(s)
        c = self.loop.counters
        level = 1 if (self.rejects.total or self.qp_failures or c["qp_fallbacks"] or c["mocap_dropouts"]
                      or c["late_horizon_ticks"] or self.loop._mocap_lost) else 0
        msg = f"{s['mode']}: {s['ticks']} ticks" + ("; IMU-only estimate (no motion capture)"
                                                    if self.loop._mocap_lost else "")
        self.pub_diag.publish(diagnostic_array(self, self.get_clock().now().to_msg(), "tdcqp_inner", level,
                                               msg, flat))


def main(args=None) -> int:
    return run_node(InnerNode, "inner_node", args)


if __name__ == "__main__":
    sys.exit(main())
