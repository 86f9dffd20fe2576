"""nmpc_node: the 100 Hz NMPC outer loop (paper Sec. III) as a ROS 2 node.

Subscribes odometry (the inner loop's estimate); publishes mpc/horizon
(MpcHorizon, with status, cost and solve time), reference (the desired
state at node 0, nav_msgs/Odometry) and /diagnostics.

trigger:
  odometry  solve on each odometry stamped on the NMPC grid (lockstep: the
            horizon for tick k is computed from the estimate of tick k, so a
            run is repeatable);
  timer     a 100 Hz timer on sim time solves from the latest estimate (realtime).
A failed solve still publishes a bounded horizon with its status set, and is counted.

Fault injection (README "Faults and bad input"; default off; windows [start, end, ...] in
s of sim time, tested against the stamp of the state solved from):
  fault.stall             no solve, no horizon (the NMPC hangs) in the windows;
  fault.kill_at           at the first estimate stamped >= this the process kills itself
                          (SIGKILL: a crash, no clean shutdown); < 0 = off;
  fault.horizon_nan       the horizon published carries NaN states;
  fault.horizon_bad_size  the horizon published is one state short (sizes inconsistent).
In lockstep the simulator must be told not to wait for horizons in a stall or after a
kill (sim_node lockstep.horizon_gaps): `tdcqp run --fault` sets both.
"""
from __future__ import annotations

import math
import os
import signal
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from tdcqp_core import rosio
from tdcqp_core.config import ros_parameters, share_file
from tdcqp_core.horizon import STATUS_OK
from tdcqp_core.time_windows import in_windows, time_windows
from tdcqp_core.node_util import (WRITER_DEPTH, flat_summary, RejectCounter, declare_parameters_from_defaults, diagnostic_array,
                                  reject_unknown_overrides, run_node)
from tdcqp_core.trajectories import parameter_defaults, trajectory_from_dict
from tdcqp_core.vehicle import load_vehicle
from tdcqp_msgs.msg import MpcHorizon

from tdcqp_nmpc.params import nmpc_params_from_dict
from tdcqp_nmpc.solver import Nmpc

#: node-level parameters (the OCP's, solver.rate_hz and vehicle.description are in config/nmpc.yaml)
NODE_DEFAULTS = {
    "trigger": "odometry",         # odometry | timer
    "max_odometry_age": 0.05,      # s; an older estimate is not solved from (timer trigger)
    "frame_id.world": "world",
    "fault.stall": [],             # [start, end, ...] s: no solve, no horizon (fault injection)
    "fault.kill_at": -1.0,         # s: the process kills itself at this sim time (< 0: off)
    "fault.horizon_nan": [],       # [start, end, ...] s: publish horizons with NaN states
    "fault.horizon_bad_size": [],  # [start, end, ...] s: publish horizons one state short
}
NODE_DESCRIPTIONS = {
    "fault.stall": "fault injection: [start, end, ...] s of sim time without solve or horizon ([] = off)",
    "fault.kill_at": "fault injection: s of sim time at which the process kills itself with SIGKILL (< 0 = off)",
    "fault.horizon_nan": "fault injection: [start, end, ...] s of sim time whose horizons carry NaN ([] = off)",
    "fault.horizon_bad_size": "fault injection: [start, end, ...] s of sim time whose horizons lack the last "
                              "state ([] = off)",
}
FAULT_WINDOWS = ("fault.stall", "fault.horizon_nan", "fault.horizon_bad_size")


def _qos(depth=10):
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class NmpcNode(Node):
    def __init__(self, **kwargs):
        super().__init__("nmpc_node", **kwargs)
        defaults = {**parameter_defaults(), **ros_parameters(share_file("tdcqp_nmpc", "config/nmpc.yaml"), "nmpc_node")}
        node_p = declare_parameters_from_defaults(self, NODE_DEFAULTS, NODE_DESCRIPTIONS)
        solver_p = declare_parameters_from_defaults(self, defaults)
        reject_unknown_overrides(self, {**node_p, **solver_p})
        if node_p["trigger"] not in ("odometry", "timer"):
            raise ValueError(f"parameter trigger = {node_p['trigger']!r}; allowed: odometry, timer")
        self.faults = {name[len("fault."):]: time_windows(name, node_p[name]) for name in FAULT_WINDOWS}
        kill_at = node_p["fault.kill_at"]
        if isinstance(kill_at, bool) or not isinstance(kill_at, (int, float)) or not math.isfinite(kill_at):
            raise ValueError(f"parameter 'fault.kill_at' = {kill_at!r}; allowed: a finite number of s (< 0 = off)")
        self.kill_at = float(kill_at)
        self.params = nmpc_params_from_dict({k: v for k, v in solver_p.items() if not k.startswith("trajectory.")})
        self.p = dict(node_p, period=1.0 / self.params.rate_hz)
        self.vehicle = load_vehicle(solver_p.get("vehicle.description") or None)
        self.trajectory = trajectory_from_dict(solver_p, strict=False)
        self.nmpc = Nmpc(self.vehicle, self.params)
        self.nmpc.set_trajectory(self.trajectory)

        self.pub_horizon = self.create_publisher(MpcHorizon, "mpc/horizon", _qos(WRITER_DEPTH))
        self.pub_reference = self.create_publisher(Odometry, "reference", _qos(WRITER_DEPTH))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", _qos())
        self.create_subscription(Odometry, "odometry", self._on_odometry, _qos())
        self.rejects = RejectCounter(self.get_logger())
        self._x = None
        self._t_x = None
        self._last_solved_tick = None
        self._horizon_msg, self._ref_msg = MpcHorizon(), Odometry()
        self.solves = 0
        self.published = {"mpc/horizon": 0, "reference": 0}
        self.failed = 0
        self.solve_times = []
        self.faults_injected = {"stall": 0, "horizon_nan": 0, "horizon_bad_size": 0}
        self._stalled = False
        if any(self.faults.values()) or self.kill_at >= 0.0:
            self.get_logger().warning(f"fault injection armed: {dict((k, list(v)) for k, v in self.faults.items())}, "
                                      f"kill_at {self.kill_at}")
        if node_p["trigger"] == "timer":
            self.create_timer(self.p["period"], self._on_timer)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(f"nmpc_node ready: N={self.params.N}, dt={self.params.dt}, "
                               f"solver {self.params.mode}, trigger {node_p['trigger']}")

    def _on_odometry(self, msg: Odometry) -> None:
        try:
            t, x = rosio.odometry_to_state(msg)
        except ValueError as e:
            self.rejects.reject("odometry", str(e))
            return
        self._t_x, self._x = t, x
        if 0.0 <= self.kill_at <= t + 1e-6:
            self._die(t)
        if self.p["trigger"] != "odometry":
            return
        tick = rosio.tick_of(t, self.p["period"])
        if abs(t - tick * self.p["period"]) > 1e-6:
            return  # not on the NMPC grid
        if self._last_solved_tick is not None and tick <= self._last_solved_tick:
            if tick == self._last_solved_tick and not self._stalled:  # re-sent tick: answer it again
                self.pub_horizon.publish(self._horizon_msg)
                self.published["mpc/horizon"] += 1
            return
        self._solve(t, x, tick)

    def _on_timer(self) -> None:
        if self._x is None:
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        if now - self._t_x > self.p["max_odometry_age"]:
            self.rejects.reject("odometry", f"estimate is {now - self._t_x:.3f} s old; not solving")
            return
        self._solve(self._t_x, self._x, rosio.tick_of(now, self.p["period"]))

    def _die(self, t: float) -> None:
        """fault.kill_at: the process ends as a crash would end it (no clean shutdown)."""
        self.get_logger().error(f"fault.kill_at = {self.kill_at} s reached (t = {t:.3f} s): killing this process")
        os.kill(os.getpid(), signal.SIGKILL)

    def _solve(self, t: float, x: np.ndarray, tick: int) -> None:
        if self.faults["stall"] and in_windows(t, self.faults["stall"]):
            if not self._stalled:
                self.get_logger().warning(f"fault.stall: no horizon from t = {t:.3f} s")
            self._stalled = True
            self._last_solved_tick = tick
            self.faults_injected["stall"] += 1
            return
        if self._stalled:
            self._stalled = False
            self.get_logger().warning(f"fault.stall over: solving again at t = {t:.3f} s")
        h = self.nmpc.solve(t, x)
        self._last_solved_tick = tick
        self.solves += 1
        self.solve_times.append(h.solve_time)
        if h.status != STATUS_OK:
            self.failed += 1
            self.rejects.reject("solve", f"status {h.status}: {h.status_message}")
        msg = rosio.horizon_to_msg(h, self._horizon_msg, self.p["frame_id.world"])
        if self.faults["horizon_nan"] and in_windows(t, self.faults["horizon_nan"]):
            msg.states = [float("nan")] + list(msg.states[1:])        # injected: corrupted on the wire
            self.faults_injected["horizon_nan"] += 1
        elif self.faults["horizon_bad_size"] and in_windows(t, self.faults["horizon_bad_size"]):
            msg.states = list(msg.states[:-msg.nx])                   # injected: one state short
            self.faults_injected["horizon_bad_size"] += 1
        self.pub_horizon.publish(msg)
        d = self.nmpc.reference_at(t)
        rosio.fill_odometry(self._ref_msg, t, d.p, np.array([1.0, 0.0, 0.0, 0.0]), d.v, np.zeros(3),
                            self.p["frame_id.world"], "reference")
        self.pub_reference.publish(self._ref_msg)
        self.published["mpc/horizon"] += 1
        self.published["reference"] += 1

    def summary(self) -> dict:
        s = np.asarray(self.solve_times[-20000:]) * 1e3
        return {"solves": self.solves, "failed": self.failed, "rejected": dict(self.rejects.counts),
                "published": dict(self.published), "faults_injected": dict(self.faults_injected),
                "solve_ms_p50": float(np.percentile(s, 50)) if s.size else 0.0,
                "solve_ms_p99": float(np.percentile(s, 99)) if s.size else 0.0}

    def publish_diagnostics(self) -> None:
        s = self.summary()
        flat = flat_summary(s)
        self.pub_diag.publish(diagnostic_array(self, self.get_clock().now().to_msg(), "tdcqp_nmpc",
                                               1 if self.failed else 0, f"{self.solves} solves", flat))


def main(args=None) -> int:
    return run_node(NmpcNode, "nmpc_node", args)


if __name__ == "__main__":
    sys.exit(main())
