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
On a thin link (docs/two-machines.md "A thin link"): horizon.nodes_sent publishes nodes 0..K-1 only,
horizon.writer_depth bounds the writer's queue (stale horizons dropped, not queued).

Fault injection (docs/faults-and-failsafes.md "Faults"; default off; windows [start, end, ...] in
s of sim time, tested against the stamp of the state solved from):
  fault.stall             no solve, no horizon (the NMPC hangs) in the windows;
  fault.kill_at           at the first estimate stamped >= this the process kills itself
                          (SIGKILL: a crash, no clean shutdown); < 0 = off;
  fault.horizon_nan       the horizon published carries NaN states;
  fault.horizon_bad_size  the horizon published is one state short (sizes inconsistent).
In lockstep the simulator and the inner loop must not wait for horizons in a stall or after a
kill: this node announces each window on mpc/gaps (std_msgs/Float64MultiArray [start, end], s
of sim time) as the stall begins and just before the kill, so the fault is set here only
(`tdcqp run --fault` also sets their lockstep.horizon_gaps).
Odometry is taken from the inner loop named by bound.odometry only (from_bound_sender).
With reach.rotor_effectiveness (profile robust) it also takes inner/rotor_effectiveness from that
node (tdcqp_msgs/RotorEffectiveness) and plans with the newest estimate stamped before the odometry
it solves from (the one sent with the previous odometry), so that a lockstep flight does not depend
on which of the two topics is delivered first.
"""
from __future__ import annotations

import collections
import math
import os
import signal
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from tdcqp_core.ros import cdr, diagnostics, rosio
from tdcqp_core.horizon import STATUS_OK
from tdcqp_core.time_windows import in_windows
from tdcqp_core.ros.node_util import (WRITER_DEPTH, BoundSenders, reliable_qos, LiveParameters, RejectCounter,
                                  declare_spec, run_node, take_sched_fifo, watch_graph)
from tdcqp_core.rtclock import set_cpu_affinity
from tdcqp_core.stamp_guard import StampGuard
from tdcqp_core.trajectories import trajectory_from_dict
from tdcqp_core.vehicle import load_vehicle
from tdcqp_msgs.msg import MpcHorizon, RotorEffectiveness

from tdcqp_nmpc.params import FAULT_WINDOWS, SPEC, nmpc_params_from_dict, node_values, profile_defaults
from tdcqp_nmpc.solver import Nmpc, first_nodes


class NmpcNode(Node):
    def __init__(self, **kwargs):
        super().__init__("nmpc_node", **kwargs)
        # config/nmpc.yaml < its profile's values (PROFILES) < params files < -p
        given = getattr(self, "_parameter_overrides", {}).get("profile")
        values = declare_spec(self, SPEC, profile_defaults(None if given is None else given.value))
        node_p = node_values(values)
        self.faults = {name[len("fault."):]: node_p[name] for name in FAULT_WINDOWS}
        self.kill_at = node_p["fault.kill_at"]
        self.params = nmpc_params_from_dict(values)
        self.p = dict(node_p, period=node_p["nmpc_period"])
        self.cpu_affinity = set_cpu_affinity(node_p["cpu_affinity"])
        self.sched_fifo = take_sched_fifo(self, node_p["realtime.sched_fifo_priority"], "solving thread")
        self.vehicle = load_vehicle(self.params.vehicle_file or None)
        self.trajectory = trajectory_from_dict(node_p["trajectory"], strict=False)
        self.nmpc = Nmpc(self.vehicle, self.params)
        self.nmpc.set_trajectory(self.trajectory)

        self.pub_horizon = self.create_publisher(MpcHorizon, "mpc/horizon",
                                                 reliable_qos(node_p["horizon.writer_depth"] or WRITER_DEPTH))
        self._nodes_sent = node_p["horizon.nodes_sent"]
        self.pub_reference = self.create_publisher(Odometry, "reference", reliable_qos(WRITER_DEPTH))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos())
        # odometry in, horizon and reference out as serialized CDR (tdcqp_core.ros.cdr: rclpy's
        # message objects cost ~40 us per odometry taken and ~70 us per message published); the
        # wire format is the same
        # the gaps it will leave (fault.stall, fault.kill_at), announced as each begins, so that a lockstep
        # graph does not wait for those horizons: the fault is set here only (docs/faults-and-failsafes.md "Faults")
        self.pub_gaps = self.create_publisher(Float64MultiArray, "mpc/gaps", reliable_qos())
        # odometry from one inner loop only (bound.odometry)
        self.senders = BoundSenders(self)
        self.senders.subscribe(Odometry, "odometry", self._on_odometry, reliable_qos(), node_p["bound.odometry"])
        # each rotor's effectiveness from the same inner loop (reach.rotor_effectiveness): (stamp, k), newest last
        self._rotor_k: collections.deque = collections.deque(maxlen=8)
        self.rotor_effectiveness_used = np.ones(self.vehicle.n_rotors)
        if self.params.rotor_effectiveness:
            self.senders.subscribe(RotorEffectiveness, "inner/rotor_effectiveness", self._on_rotor_effectiveness,
                                   reliable_qos(), node_p["bound.odometry"])
        self._ref_encoder = cdr.OdometryEncoder(node_p["frame_id.world"], "reference")
        self.rejects = RejectCounter(self.get_logger())
        # ros2 param set: the weights (and max_odometry_age) live, checked by the start-up rules
        self.live = LiveParameters(self, SPEC, values, self._build_live)
        self.graph = watch_graph(self, ("odometry",))
        # an estimate stamped ahead of /clock by more than odometry_max_lead is rejected
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._odom_guard = StampGuard(node_p["odometry_max_lead"], math.inf, monotonic=False)
        self._x = None
        self._t_x = None
        self._last_solved_tick = None
        self._horizon_msg = None         # the horizon last published, serialized (answers a re-sent tick)
        self.solves = 0
        self.published = {"mpc/horizon": 0, "reference": 0}
        self.failed = 0
        self.solve_times = []
        self.faults_injected = {"stall": 0, "horizon_nan": 0, "horizon_bad_size": 0}
        self.gaps_announced = 0
        self._stalled = False
        if any(self.faults.values()) or self.kill_at >= 0.0:
            self.get_logger().warning(f"fault injection armed: {dict((k, list(v)) for k, v in self.faults.items())}, "
                                      f"kill_at {self.kill_at}")
        if node_p["trigger"] == "timer":
            self.create_timer(self.p["period"], self._on_timer)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(f"nmpc_node ready: N={self.params.N}, dt={self.params.dt}, "
                               f"solver {self.params.mode}, trigger {node_p['trigger']}")

    def from_bound_sender(self, topic: str, raw: bytes) -> bool:
        """Did this odometry come from the inner loop this NMPC is bound to (bound.odometry)?  The
        one place the sender is decided (BoundSenders); the subscription callback asks it first.  A
        transport that delivers only the bound node's messages (in memory) may replace it by one
        that returns True."""
        return self.senders.check(topic, raw)

    def _announce_gap(self, start: float, end: float) -> None:
        """mpc/gaps [start, end]: no horizon in that window of sim time."""
        self.pub_gaps.publish(Float64MultiArray(data=[float(start), float(end)]))
        self.gaps_announced += 1

    def _on_rotor_effectiveness(self, raw: bytes) -> None:
        try:
            sec, nanosec, k = cdr.decode_rotor_effectiveness(raw)
        except ValueError as e:
            self.rejects.reject("rotor_effectiveness", f"malformed message: {e}")
            return
        k = np.asarray(k, float)
        if k.shape != (self.vehicle.n_rotors,) or not np.all(np.isfinite(k)) or np.any(k <= 0.0) or np.any(k > 2.0):
            self.rejects.reject("rotor_effectiveness", f"{k.size} values {k.tolist()[:8]}: need "
                                f"{self.vehicle.n_rotors} in (0, 2]")
            return
        self._rotor_k.append((sec + 1e-9 * nanosec, k))

    def _plan_rotor_effectiveness(self, t: float) -> None:
        """The newest estimate stamped before t (reach.rotor_effectiveness) into the model."""
        k = None
        for t_k, kk in self._rotor_k:
            if t_k < t - 1e-9:
                k = kk
        if k is not None and not np.array_equal(k, self.rotor_effectiveness_used):
            self.rotor_effectiveness_used = k
            self.nmpc.set_rotor_effectiveness(k)

    def _on_odometry(self, raw: bytes) -> None:
        try:
            sec, nanosec, _, _, p, q, v, w = cdr.decode_odometry(raw)
        except ValueError as e:
            self.rejects.reject("odometry", f"malformed message: {e}")
            return
        try:
            t, x = rosio.odometry_fields_to_state(sec, nanosec, p, q, v, w)
        except ValueError as e:
            self.rejects.reject("odometry", str(e))
            return
        if self._sim_time:
            why = self._odom_guard.check(t, self.get_clock().now().nanoseconds * 1e-9)
            if why is not None:   # a stamp from the future would stop every later solve (docs/faults-and-failsafes.md)
                self.rejects.reject("odometry", why)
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
        from rclpy.duration import Duration
        self._announce_gap(self.kill_at, 1e9)          # no horizon ever again
        self.pub_gaps.wait_for_all_acked(Duration(seconds=1.0))
        os.kill(os.getpid(), signal.SIGKILL)

    def _build_live(self, values: dict):
        params = nmpc_params_from_dict(values)
        params.U_diag(self.vehicle.n_rotors)          # one weight or one per rotor: ValueError otherwise
        return params, node_values(values)

    def _solve(self, t: float, x: np.ndarray, tick: int) -> None:
        if self.live._pending is not None:           # a runtime set, at a solve boundary
            self.params, node_p = self.live.take()
            self.nmpc.set_weights(self.params)
            self.p = dict(node_p, period=self.p["period"])
        if self.faults["stall"] and in_windows(t, self.faults["stall"]):
            if not self._stalled:
                self.get_logger().warning(f"fault.stall: no horizon from t = {t:.3f} s")
                start, end = next((a, b) for a, b in self.faults["stall"] if in_windows(t, ((a, b),)))
                self._announce_gap(start, end)
            self._stalled = True
            self._last_solved_tick = tick
            self.faults_injected["stall"] += 1
            return
        if self._stalled:
            self._stalled = False
            self.get_logger().warning(f"fault.stall over: solving again at t = {t:.3f} s")
        rejoins = self.nmpc.rejoins
        if self._rotor_k:
            self._plan_rotor_effectiveness(t)
        h = self.nmpc.solve(t, x)
        if self.nmpc.rejoins != rejoins:
            r = self.nmpc.rejoin
            self.get_logger().warning(f"rejoin at t = {t:.3f} s: {r.why}: a reference back onto the trajectory "
                                      f"in {r.T:.2f} s (adds <= {r.max_added_accel:.2f} m/s^2)")
        self._last_solved_tick = tick
        self.solves += 1
        self.solve_times.append(h.solve_time)
        if h.status != STATUS_OK:
            self.failed += 1
            self.rejects.reject("solve", f"status {h.status}: {h.status_message}")
        f = rosio.horizon_fields(first_nodes(h, self._nodes_sent), self.p["frame_id.world"])
        if self.faults["horizon_nan"] and in_windows(t, self.faults["horizon_nan"]):
            f["states"] = f["states"].copy()
            f["states"][0] = float("nan")                             # injected: corrupted on the wire
            self.faults_injected["horizon_nan"] += 1
        elif self.faults["horizon_bad_size"] and in_windows(t, self.faults["horizon_bad_size"]):
            f["states"] = f["states"][:-f["nx"]]                      # injected: one state short
            self.faults_injected["horizon_bad_size"] += 1
        self._horizon_msg = cdr.encode_mpc_horizon(**f)
        self.pub_horizon.publish(self._horizon_msg)
        d = self.nmpc.reference_at(t)
        self.pub_reference.publish(self._ref_encoder.encode(
            *rosio.sec_nanosec(t), *rosio.odometry_fields(d.p, np.array([1.0, 0.0, 0.0, 0.0]), d.v, np.zeros(3))))
        self.published["mpc/horizon"] += 1
        self.published["reference"] += 1

    def summary(self) -> dict:
        s = np.asarray(self.solve_times[-20000:]) * 1e3
        return {"solves": self.solves, "failed": self.failed, "rejoins": self.nmpc.rejoins,
                "rejected": dict(self.rejects.counts), "foreign_senders": self.senders.summary(),
                "gaps_announced": self.gaps_announced,
                "rotor_effectiveness": [float(x) for x in self.rotor_effectiveness_used],
                "graph": dict(self.graph.counts), "parameters": dict(self.live.counts),
                "published": dict(self.published), "faults_injected": dict(self.faults_injected),
                "cpu_affinity": self.cpu_affinity, "sched_fifo": self.sched_fifo,
                "solve_ms_p50": float(np.percentile(s, 50)) if s.size else 0.0,
                "solve_ms_p99": float(np.percentile(s, 99)) if s.size else 0.0}

    def publish_diagnostics(self) -> None:
        self.graph.check()
        s = self.summary()
        self.pub_diag.publish(diagnostics.diagnostic_array(self, self.get_clock().now().to_msg(), diagnostics.NMPC,
                                                           1 if self.failed else 0, f"{self.solves} solves", s))

    def destroy_node(self):
        self.senders.destroy()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(NmpcNode, "nmpc_node", args)


if __name__ == "__main__":
    sys.exit(main())
