"""Hostile input of a ROS graph and runtime parameter sets.

The nodes are built in-process in a private rclpy context and their callbacks are fed
messages directly (the stamps a `ros2 topic pub` would give; serialized for a subscription
that takes them raw), so each case is exact and
needs no spinning graph; the parameter tests go through the real set_parameters service
(an AsyncParameterClient in the same process).
"""
import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from domains import domain  # noqa: E402
from tdcqp_core.ros import cdr, rosio  # noqa: E402
from tdcqp_core.horizon import Horizon  # noqa: E402
from tdcqp_core.vehicle import load_vehicle  # noqa: E402

DT = 0.001
VEHICLE = load_vehicle()


@pytest.fixture
def ctx(monkeypatch):
    from rclpy.context import Context
    monkeypatch.setenv("ROS_DOMAIN_ID", domain(5))
    c = Context()
    rclpy.init(args=[], context=c)
    yield c
    rclpy.shutdown(context=c)


def make_node(cls, ctx, **overrides):
    from rclpy.parameter import Parameter
    return cls(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def inner_node(ctx, **overrides):
    from tdcqp_inner.inner_node import InnerNode
    overrides.setdefault("status_rate", 1000.0)      # every tick's status captured
    node = make_node(InnerNode, ctx, **overrides)
    node.outs = []
    node._publish_status = lambda sec, nanosec, out: node.outs.append(out)   # capture, not publish
    return node


_IMU = cdr.ImuEncoder("imu_link")


def feed_imu(node, tick):
    """One IMU sample at rest (specific force = g up) stamped tick * DT: one inner-loop tick."""
    sec, nanosec = rosio.sec_nanosec(tick * DT)
    node._on_imu(_IMU.encode(sec, nanosec, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))


def feed_mocap(node, t, p=(0.0, 0.0, 1.0)):
    from geometry_msgs.msg import PoseStamped
    m = PoseStamped()
    rosio.sec_to_stamp(t, m.header.stamp)
    m.header.frame_id = "world"
    rosio.set_vector3(m.pose.position, p)
    rosio.set_quaternion(m.pose.orientation, np.array([1.0, 0.0, 0.0, 0.0]))
    node._on_mocap(serialize_message(m))      # inner_node takes mocap/pose serialized (raw=True)


def hover_horizon(t0, N=20, dt=0.05, p=(0.0, 0.0, 1.0)):
    """A well-formed hover horizon stamped t0 (what `ros2 topic pub` of a valid one gives)."""
    from tdcqp_msgs.msg import MpcHorizon
    x = np.concatenate((p, [1.0, 0.0, 0.0, 0.0], np.zeros(6)))
    h = Horizon(t0=t0, dt=dt, states=np.tile(x, (N + 1, 1)),
                inputs=np.tile(VEHICLE.hover_input(), (N, 1)), status=0, status_message="", cost=0.0,
                solve_time=0.0, iterations=1)
    return rosio.horizon_to_msg(h, MpcHorizon())


# =========================================================================== stamps
def test_a_future_stamped_horizon_is_rejected_and_does_not_lock_out_the_nmpc(ctx):
    """One well-formed horizon stamped t0 = 100000 s is rejected: followed, it would make the
    inner loop drop every real horizon after it as "older than the one in use" (horizon_age
    -99984 s), silently."""
    node = inner_node(ctx)
    try:
        for k in range(1, 11):
            feed_imu(node, k)
        node._on_horizon(serialize_message(hover_horizon(100000.0)))           # hostile: far in the future
        node._on_horizon(serialize_message(hover_horizon(10 * DT)))            # the real NMPC, stamped at the loop's tick
        feed_imu(node, 11)
        age = node.outs[-1].horizon_age
        assert abs(age - DT) < 1e-9, f"the loop follows the hostile horizon: age {age} s"
        assert node.rejects.counts.get("mpc/horizon", 0) == 1
        for k in range(12, 30):                              # and it keeps taking real horizons
            node._on_horizon(serialize_message(hover_horizon((k - 1) * DT)))
            feed_imu(node, k)
            assert abs(node.outs[-1].horizon_age - DT) < 1e-9
    finally:
        node.destroy_node()


def test_past_and_backwards_horizon_stamps_are_rejected_and_counted(ctx):
    node = inner_node(ctx)
    try:
        for k in range(1, 2001):                             # 2 s of ticks
            feed_imu(node, k)
        node._on_horizon(serialize_message(hover_horizon(2.0)))
        node._on_horizon(serialize_message(hover_horizon(0.5)))                 # 1.5 s old: older than horizon_max_age
        node._on_horizon(serialize_message(hover_horizon(1.99)))                # backwards relative to the one in use
        assert node.rejects.counts["mpc/horizon"] == 2
        feed_imu(node, 2001)
        assert abs(node.outs[-1].horizon_age - DT) < 1e-9   # still the horizon stamped 2.0
    finally:
        node.destroy_node()


def test_reject_lines_print_plain_numbers():
    """Log lines said `np.float64(nan)`: RejectCounter prints plain numbers."""
    from tdcqp_core.ros.node_util import RejectCounter
    lines = []

    class Log:
        def warning(self, s):
            lines.append(s)
    r = RejectCounter(Log())
    r.reject("rotor_speed_cmd", "need 6 finite non-negative speeds, got {}", np.array([np.nan, 1.0]))
    assert lines == ["rejected rotor_speed_cmd (#1): need 6 finite non-negative speeds, got [nan, 1.0]"]


def test_a_future_stamped_imu_sample_or_mocap_sample_does_not_lock_out_the_loop(ctx):
    """The same class at the loop's own clock: one IMU sample stamped 100000 s made every real
    one "older than the last tick" (no command ever again); one mocap sample from the future
    sat at the head of the fusion buffer, so no later sample was fused (IMU-only for good)."""
    node = flying_inner(ctx, 300)
    try:
        sec, nanosec = rosio.sec_nanosec(100000.0)
        node._on_imu(_IMU.encode(sec, nanosec, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))
        feed_mocap(node, 100000.0)
        n = len(node.outs)
        fly(node, 100)
        assert len(node.outs) == n + 100                         # every real tick answered
        assert node.rejects.counts["imu"] == 1 and node.rejects.counts["mocap/pose"] == 1
        assert node.loop.counters["mocap_dropouts"] == 0           # mocap kept being fused
    finally:
        node.destroy_node()


def test_a_mocap_sample_is_fused_after_the_command_before_its_fusion_tick(ctx):
    """A mocap sample stamped t is for the first tick >= t + mocap_fusion_delay (7 ms): that
    tick's command is the first to differ from a twin's that never got the sample, and the
    sample is fused once the command of the tick before is out (off the IMU -> command path)."""
    nodes = [flying_inner(ctx, 300), flying_inner(ctx, 300)]
    try:
        t_s = 0.3035                                       # between two of fly()'s 200 Hz samples
        feed_mocap(nodes[0], t_s, p=(0.02, 0.0, 1.0))       # 2 cm off: a correction the law sees
        due = math.ceil(round((t_s + 0.007) / DT, 6))      # tick 311, the first at or after t + 7 ms
        cmds, extra_fused = ([], []), []
        for _ in range(due - 300 + 2):
            for i, node in enumerate(nodes):
                fly(node, 1)
                cmds[i].append((node.tick, node._cmd_msg))
            extra_fused.append(nodes[0].loop.estimator.counters["mocap"] - nodes[1].loop.estimator.counters["mocap"])
        same = [k for (k, a), (_, b) in zip(*cmds) if a == b]
        assert same == list(range(301, due)), same        # up to the tick before its fusion tick
        assert extra_fused.index(1) == due - 1 - 301       # fused in that tick, after its command
    finally:
        for node in nodes:
            node.destroy_node()


def test_malformed_serialized_input_is_rejected_and_counted(ctx):
    """inner_node takes imu, mocap/pose and mpc/horizon serialized (raw=True) and decodes them
    itself: bytes that are not the message (empty, another encapsulation, truncated, another
    type) are rejected with a counter, and the loop flies on."""
    from geometry_msgs.msg import PoseStamped
    node = flying_inner(ctx, 100)
    try:
        imu = _IMU.encode(0, 0, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81))
        pose = serialize_message(PoseStamped())
        horizon = serialize_message(hover_horizon(100 * DT))
        cases = {"imu": (node._on_imu, imu), "mocap/pose": (node._on_mocap, pose),
                 "mpc/horizon": (node._on_horizon, horizon)}
        for topic, (callback, good) in cases.items():
            for bad in (b"", b"\x01\x00\x00\x00" + good[4:], good[:30], good[:-9]):
                callback(bad)
        callback = node._on_mocap
        callback(cdr.RotorSpeedsEncoder("world", 2).encode(0, 0, [1.0, 2.0]))   # a RotorSpeeds: too short
        assert node.rejects.counts == {"imu": 4, "mocap/pose": 5, "mpc/horizon": 4}
        n = len(node.outs)
        fly(node, 50)
        assert len(node.outs) == n + 50 and node.rejects.counts["mocap/pose"] == 5
        assert node.loop.counters["mocap_dropouts"] == 0 and node.loop.counters["horizons"] >= 14
    finally:
        node.destroy_node()


def test_horizon_in_another_frame_or_far_from_the_estimate_is_rejected(ctx):
    node = flying_inner(ctx, 100)
    try:
        h = hover_horizon(100 * DT)
        h.header.frame_id = "map"
        node._on_horizon(serialize_message(h))
        assert node.rejects.counts["mpc/horizon"] == 1
        node._on_horizon(serialize_message(hover_horizon(100 * DT, p=(1000.0, 0.0, 1.0))))   # would ask for nu_x = 9000 m/s^2
        assert node.rejects.counts["mpc/horizon"] == 2
        assert abs(fly(node, 1).nu[0]) < 5.0
    finally:
        node.destroy_node()


def test_sim_node_rejects_commands_and_horizons_stamped_far_from_its_time(ctx):
    from hexa_sim.sim_node import SimNode
    node = make_node(SimNode, ctx)
    try:
        enc = cdr.RotorSpeedsEncoder("base_link", 6)
        node.k = 5000                                                 # sim time 5 s
        for t in (100000.0, 1.0):                                     # far future, 4 s old
            node.on_cmd(enc.encode(*rosio.sec_nanosec(t), [300.0] * 6))
        assert node.rejects.counts["rotor_speed_cmd"] == 2
        assert node.gate.cmd_tick == -1 and not np.any(node.cmd)      # neither applied nor an answer
        node.on_cmd(enc.encode(*rosio.sec_nanosec(5.0), [300.0] * 6))
        assert node.gate.cmd_tick == 5000 and np.all(node.cmd == 300.0)
        node.on_horizon(serialize_message(hover_horizon(100000.0)))   # lockstep would stop waiting for the NMPC
        assert node.rejects.counts["mpc/horizon"] == 1 and node.gate.horizon_tick == -1
        good = serialize_message(hover_horizon(5.0))                  # taken serialized: its stamp only
        for bad in (b"", b"\x01\x00\x00\x00" + good[4:], good[:10], good[:18]):   # not CDR, cut in the header
            node.on_horizon(bad)
        assert node.rejects.counts["mpc/horizon"] == 5 and node.gate.horizon_tick == -1
        node.on_horizon(good)
        assert node.gate.horizon_tick == 5000
    finally:
        node.destroy_node()


def test_second_publisher_and_clock_going_backwards_are_counted_and_said(ctx):
    """A second publisher on mpc/horizon is counted and named; /clock jumping back is counted."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from tdcqp_msgs.msg import MpcHorizon
    node = inner_node(ctx, use_sim_time=True)
    rogue = Node("rogue", context=ctx)
    pubs = [rogue.create_publisher(MpcHorizon, "mpc/horizon", 10) for _ in range(2)]
    clock = rogue.create_publisher(Clock, "/clock", 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(rogue)
    try:
        for t in (10.0, 11.0, 5.0):
            m = Clock()
            rosio.sec_to_stamp(t, m.clock)
            clock.publish(m)
            for _ in range(20):
                ex.spin_once(timeout_sec=0.01)
        assert node.graph.counts.get("clock_backwards") == 1
        assert len(node.get_publishers_info_by_topic("/mpc/horizon")) == len(pubs)
        node.graph.check()
        assert node.graph.counts["second_publisher.mpc/horizon"] == 1
    finally:
        ex.shutdown()
        rogue.destroy_node()
        node.destroy_node()


# =========================================================================== ros2 param set
class ParamClient:
    """A real set_parameters service call to `node`, from a client node in the same process."""

    def __init__(self, ctx, node):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        self.client_node = Node("param_client", context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.executor.add_node(self.client_node)
        self.client = AsyncParameterClient(self.client_node, node.get_fully_qualified_name())
        assert self._spin_until(lambda: self.client.services_are_ready(), 30.0)

    def _spin_until(self, done, timeout):
        import time
        t_end = time.monotonic() + timeout
        while not done() and time.monotonic() < t_end:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def set(self, **values):
        """(successful, reason) of one set_parameters call with `values` ('.' in names as '__')."""
        from rclpy.parameter import Parameter
        future = self.client.set_parameters([Parameter(k.replace("__", "."), value=v) for k, v in values.items()])
        assert self._spin_until(future.done, 30.0), "no answer from the set_parameters service"
        r = future.result().results[0]
        return r.successful, r.reason

    def close(self):
        self.executor.shutdown()
        self.client_node.destroy_node()


def flying_inner(ctx, ticks=300, **overrides):
    """inner_node at hover: mocap at (0, 0, 1), IMU at rest, a hover horizon at (0.1, 0, 1) on the NMPC grid."""
    node = inner_node(ctx, **overrides)
    node.tick = 0
    fly(node, ticks)
    return node


def fly(node, ticks, horizon_p=(0.1, 0.0, 1.0)):
    for _ in range(ticks):
        node.tick += 1
        k = node.tick
        if k % 5 == 0:
            feed_mocap(node, k * DT)
        feed_imu(node, k)
        if k % 10 == 0:
            node._on_horizon(serialize_message(hover_horizon(k * DT, p=horizon_p)))
    return node.outs[-1]


@pytest.mark.parametrize("values, words", [
    ({"k_v": -1.0}, ["Wrong parameter type"]),                        # was accepted and made the array a scalar
    ({"k_p": [-1.0, 9.0, 9.0]}, ["'k_p'", "[0.0, 10000.0]"]),          # the start-up rule
    ({"q2": [1.0] * 5}, ["'q2'", "exactly 6 entries"]),
    ({"inner_mode": "bogus"}, ["'inner_mode'", "none, tdc, tdcqp, indi"]),
    ({"u_max": -5.0}, ["u_max", "out of range"]),                       # rclpy's own range check
    ({"use_vehicle_u_bounds": False, "u_min": 9000.0, "u_max": 500.0}, ["u_min < u_max"]),
    ({"use_vehicle_u_bounds": False, "u_min": 400.0, "u_max": 1e6}, ["the vehicle's speed limits"]),
    ({"mocap_timeout": -0.1}, ["mocap_timeout"]),
    ({"rate": 500.0}, ["read-only while running: restart the node"]),
    ({"fault__qp_fail": [3.0, 4.0]}, ["read-only while running"]),
    ({"lpf_cutoff": 600.0}, ["read-only while running"]),
])
def test_inner_node_refuses_bad_or_read_only_sets_with_the_reason(ctx, values, words):
    node = flying_inner(ctx, 50)
    pc = ParamClient(ctx, node)
    try:
        if len(values) == 1:
            ok, reason = pc.set(**values)
        else:   # atomically, as one ros2 param load would
            from rclpy.parameter import Parameter
            fut = pc.client.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
            assert pc._spin_until(fut.done, 30.0)
            ok, reason = fut.result().result.successful, fut.result().result.reason
        assert not ok
        for w in words:
            assert w in reason, reason
        before = node.params
        fly(node, 5)
        assert node.params == before                                   # nothing changed
        assert list(node.get_parameter("k_v").value) == [4.242] * 3    # the declared type is kept
    finally:
        pc.close()
        node.destroy_node()


def test_inner_gain_change_is_applied_at_the_next_tick(ctx):
    node = flying_inner(ctx, 400)
    pc = ParamClient(ctx, node)
    try:
        e = 0.1 - node.loop.estimate().p[0]                            # the horizon is 0.1 m away in x
        nu_before = fly(node, 1).nu[0]
        ok, reason = pc.set(k_p=[20, 20, 20])                             # integers: taken as floats
        assert ok, reason
        nu_after = fly(node, 1).nu[0]
        # nu (12): K_p (p_ref - p) + ...; the rest of nu changes by far less in one tick
        assert nu_after - nu_before == pytest.approx((20.0 - 9.0) * e, rel=0.05, abs=1e-3)
        assert node.params.k_p == (20.0,) * 3 and node.live.counts["accepted"] == 1
    finally:
        pc.close()
        node.destroy_node()


def test_inner_mode_switch_in_flight_is_bumpless(ctx):
    node = flying_inner(ctx, 400)
    pc = ParamClient(ctx, node)
    try:
        outs = [fly(node, 1) for _ in range(3)]
        ok, reason = pc.set(inner_mode="tdc")
        assert ok, reason
        outs += [fly(node, 1) for _ in range(3)]
        assert [o.mode for o in outs] == ["tdcqp"] * 3 + ["tdc"] * 3
        cmd = np.array([o.command_rad_s for o in outs])
        u0 = np.array([o.u0 for o in outs])
        # the filters and u0 carry on (a loop built anew would restart them from u_min, a step of
        # hundreds of rad/s); what remains is the two laws' different answer to the same error
        steps = np.abs(np.diff(cmd, axis=0)).max(axis=1)
        assert steps[2] < 0.02 * VEHICLE.speed_max, steps                  # rad/s
        assert np.abs(u0[3] - u0[2]).max() < 1e-3 * VEHICLE.u_max
        ok, reason = pc.set(inner_mode="tdcqp")                          # and back, the QP built again
        assert ok, reason
        assert fly(node, 1).qp_status != 0
    finally:
        pc.close()
        node.destroy_node()


def test_sim_node_refuses_every_runtime_set(ctx):
    from hexa_sim.sim_node import SimNode
    node = make_node(SimNode, ctx)
    pc = ParamClient(ctx, node)
    try:
        ok, reason = pc.set(mismatch__mass_scale=1.5)
        assert not ok and "read-only while running: restart the node" in reason
    finally:
        pc.close()
        node.destroy_node()


def test_nmpc_weights_are_live_and_bad_ones_refused(ctx):
    from tdcqp_nmpc.nmpc_node import NmpcNode
    node = make_node(NmpcNode, ctx)          # the generated code from the shared cache
    pc = ParamClient(ctx, node)
    try:
        ok, reason = pc.set(weights__position=[-250.0, 250.0, 250.0])
        assert not ok and "weights.position" in reason and "[0.0, inf)" in reason
        ok, reason = pc.set(weights__input=[1e-8] * 4)                   # 6 rotors
        assert not ok and "weights.input" in reason
        ok, reason = pc.set(horizon__nodes=10)
        assert not ok and "read-only while running" in reason
        ok, reason = pc.set(weights__position=[100.0, 100.0, 100.0])
        assert ok, reason
        assert node.nmpc.W[0] == 250.0                                  # applied at the next solve, not now
        x = np.concatenate(([0.0, 0.0, 0.2], [1.0, 0.0, 0.0, 0.0], np.zeros(6)))
        node._solve(0.0, x, 0)
        assert node.nmpc.W[:3].tolist() == [100.0] * 3 and node.params.q_position == (100.0,) * 3
    finally:
        pc.close()
        node.destroy_node()


# =========================================================================== every trajectory type
TRAJECTORIES = {
    "hover": {"trajectory.duration": 5.0},
    "step": {"trajectory.duration": 5.0, "trajectory.step_time": 1.0, "trajectory.step_offset": [0.0, 0.5, 0.0]},
    "chirp": {"trajectory.duration": 20.0, "trajectory.amplitude": 0.5, "trajectory.peak_frequency": 0.3,
              "trajectory.axis": "x"},
    "figure_eight": {"trajectory.radius_x": 1.0, "trajectory.radius_y": 0.5, "trajectory.period": 8.0,
                     "trajectory.laps": 1, "trajectory.ramp_duration": 2.0},
}


def scenario_file(path, kind, extra):
    import yaml
    path.write_text(yaml.safe_dump({"/**/nmpc_node": {"ros__parameters": {"trajectory.type": kind, **extra}}}))
    return path


def test_every_trajectory_type_is_accepted_by_the_launcher():
    """`tdcqp run` flies every trajectory type, a figure-eight too, although nmpc.yaml names
    parameters (trajectory.duration) that a figure_eight trajectory does not have."""
    import tempfile
    from pathlib import Path
    from tdcqp_bringup.scenario import RunConfig
    with tempfile.TemporaryDirectory() as d:
        for kind, extra in TRAJECTORIES.items():
            cfg = RunConfig(str(scenario_file(Path(d) / f"{kind}.yaml", kind, extra)))
            assert cfg.trajectory().motion.name == kind
            assert cfg.sim_duration() > 5.0
        bad = scenario_file(Path(d) / "bad.yaml", "figure_eight", {"trajectory.amplitude": 1.0})
        with pytest.raises(ValueError, match="trajectory.amplitude is not a parameter of a figure_eight"):
            RunConfig(str(bad)).trajectory()      # a scenario's own names are still checked against its type


@pytest.mark.parametrize("kind", list(TRAJECTORIES))
def test_every_trajectory_type_flies_through_tdcqp_run_in_process(kind, tmp_path, monkeypatch):
    import json
    from tdcqp_bringup.cli import main
    monkeypatch.setenv("ROS_DOMAIN_ID", domain(6))
    f = scenario_file(tmp_path / f"{kind}.yaml", kind, TRAJECTORIES[kind])
    code = main(["run", "--scenario", str(f), "--inner", "tdcqp", "--in-process", "--duration", "1.0",
                 "--out", str(tmp_path / "run")])
    assert code == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["end_state"] == "finished" and not m["crashed"] and m["duration_s"] == pytest.approx(1.0)
    assert m["messages"]["mpc/horizon"] >= 95            # the NMPC flew it (100 Hz)


def test_the_loops_own_tick_counts_are_those_of_its_every_tick_status(ctx):
    """The run's per-tick metrics are the loop's counts (run_metrics.inner_tick_metrics, read
    from its report): the saturated_fraction, input-bound violations, hover hold and horizon
    age of its status on every tick; a loop that counted over another interval than the
    tracking phase gives no saturated_fraction."""
    from types import SimpleNamespace
    from tdcqp_bringup.run_metrics import inner_tick_metrics, saturated_fraction
    from tdcqp_core.metrics import percentiles
    from tdcqp_core.ros import diagnostics
    window = (0.004, 0.25)     # idle rotors at u_min before the first horizon, then hover
    node = flying_inner(ctx, 300, **{"metrics.window": list(window)})
    try:
        ts = [(k + 1) * DT for k in range(300)]
        in_window = [bool(np.any(o.at_limit)) for t, o in zip(ts, node.outs) if window[0] <= t < window[1]]
        report = diagnostics.parse_values((k, str(v)) for k, v in diagnostics.flat_summary(node.summary()).items())
        assert report == diagnostics.report(node.summary())     # as on /diagnostics, read back: the same values
        inner = inner_tick_metrics(report)
        frac = saturated_fraction(inner, SimpleNamespace(tracking_interval=window))
        assert frac > 0.0 and inner["window_ticks"] == len(in_window) < 300
        assert frac == sum(in_window) / len(in_window)
        assert saturated_fraction(inner, SimpleNamespace(tracking_interval=(0.0, 0.25))) is None
        assert inner["hover_ticks"] == sum(bool(o.holding_hover) for o in node.outs)
        ages = [o.horizon_age for o in node.outs if math.isfinite(o.horizon_age) and o.horizon_age >= 0.0]
        assert inner["horizon_age_ms_p99"] == percentiles(ages, 1e3)["p99"]
        u = [np.asarray(o.u0) + np.asarray(o.du) for o in node.outs]
        lo, hi = VEHICLE.speed_min ** 2 / 4 / math.pi ** 2, VEHICLE.speed_max ** 2 / 4 / math.pi ** 2   # Hz^2
        assert inner["input_bound_violations"] == sum(bool(x.min() < lo * (1 - 1e-6) or x.max() > hi * (1 + 1e-6))
                                                      for x in u) == 0
    finally:
        node.destroy_node()


def test_the_loops_command_bound_count_is_the_metrics_count_of_the_command_stream(ctx):
    """command_bound_violations (metrics.json's) is counted by the loop on the commands it
    publishes: a tick with a speed beyond [speed_min, speed_max] (1e-9 speed_max slack) counts
    once; NaN (a corrupted command) is not a bound violation."""
    node = flying_inner(ctx, 20)
    try:
        out = node.outs[-1]
        vmin, vmax = VEHICLE.speed_min, VEHICLE.speed_max
        ticks = [[vmax] * 6, [vmax * (1 + 2e-9)] + [vmax] * 5, [vmin * 0.99] * 6, [math.nan] * 6,
                 [vmin - 0.5e-9 * vmax, vmax + 0.5e-9 * vmax] * 3, [0.0, 1e9] * 3]
        before = node.tick_metrics["command_bound_violations"]
        for speeds in ticks:
            node._count_tick(0.0, out, speeds)
        cmds, tol = np.array(ticks), 1e-9 * vmax        # the same test on the published stream
        stream = int(np.sum(np.any((cmds < vmin - tol) | (cmds > vmax + tol), axis=1)))
        assert before == 0 and stream == 3
        assert node.tick_metrics["command_bound_violations"] == stream
        assert node.summary()["metrics"]["command_bound_violations"] == stream
    finally:
        node.destroy_node()


def test_inner_status_goes_at_status_rate(ctx):
    node = inner_node(ctx, status_rate=100.0)
    node.tick = 0
    fly(node, 100)
    try:
        assert len(node.outs) == 10 and node.status_every == 10
        assert node.summary()["metrics"]["window_ticks"] == 0     # metrics.window [] by default
    finally:
        node.destroy_node()


def test_realtime_sim_steps_a_tick_once_its_command_is_in_and_publishes_it_when_due(ctx):
    """Realtime (clock_drivers.RealtimeClock.tick): the command answering the last IMU sample is taken
    as soon as it comes and the next tick is stepped on it then, before its due time; its IMU
    sample goes out at the due time, not before.  Without a command by the due time the tick
    is a deadline miss, stepped then on the last command (the motors keep it)."""
    import time
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from hexa_sim.sim_node import STATE_RUNNING, SimNode
    from tdcqp_msgs.msg import RotorSpeeds
    node = make_node(SimNode, ctx, clock_mode="realtime")
    clock = node.clock_driver
    # stands in for the inner loop: the motors take commands from the node named inner_node only
    pub_node = rclpy.create_node("inner_node", context=ctx)
    pub = pub_node.create_publisher(RotorSpeeds, "rotor_speed_cmd", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    imu_sent = []
    publish_imu = node.pub_imu.publish
    node.pub_imu.publish = lambda raw: (imu_sent.append(time.monotonic()), publish_imu(raw))
    try:
        t_end = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
            time.sleep(0.01)
        node.state = STATE_RUNNING
        node.step_and_publish()                         # the first tick: its IMU sample out
        j = node.gate.awaited
        assert j is not None and node.ticks_stepped == 1
        cmd = RotorSpeeds()
        cmd.header.stamp.nanosec = j * 1_000_000        # its answer (dt 1 ms)
        cmd.speeds = [600.0] * 6
        pub.publish(cmd)
        due = time.monotonic() + 0.3
        clock.tick(due)
        assert clock.early_steps == 1 and clock.deadline_misses == 0 and node.ticks_stepped == 2
        assert node.cmd.tolist() == [600.0] * 6 and node.gate.awaited == j + 1
        assert len(imu_sent) == 2 and imu_sent[-1] >= due
        clock.tick(time.monotonic() + 0.01)             # nobody answers tick 2
        assert clock.early_steps == 1 and clock.deadline_misses == 1 and node.ticks_stepped == 3
        assert node.cmd.tolist() == [600.0] * 6 and len(imu_sent) == 3
    finally:
        node.state = "finished"
        pub_node.destroy_node()
        node.destroy_node()


def test_cpu_affinity_pins_every_thread_of_the_process():
    """In a child process (pinning this one would slow every later test)."""
    import subprocess
    import sys
    code = """
import os, threading
from tdcqp_core.rtclock import set_cpu_affinity
assert set_cpu_affinity(-1) == "off"
cpu = min(os.sched_getaffinity(0))
early = []
ev = threading.Event()
t0 = threading.Thread(target=lambda: (ev.wait(), early.append(os.sched_getaffinity(0))))
t0.start()                                  # a thread that was running before the call
assert set_cpu_affinity(cpu) == f"cpu {cpu}"
assert os.sched_getaffinity(0) == {cpu}
ev.set(); t0.join()
late = []
t1 = threading.Thread(target=lambda: late.append(os.sched_getaffinity(0)))
t1.start(); t1.join()                       # one started later inherits it
assert early == [{cpu}] and late == [{cpu}], (early, late)
assert set_cpu_affinity(10**6).startswith("refused")   # no such CPU: said, not raised
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_nmpc_node_takes_odometry_serialized_and_publishes_rclpys_messages(ctx):
    """nmpc_node takes odometry serialized (raw=True) and writes mpc/horizon and reference as
    CDR: malformed, non-finite or non-unit estimates are rejected and counted; a good one is
    solved from, the bytes published read back (rclpy's deserialisation) as the message objects
    rosio.horizon_to_msg / fill_odometry build from the same solve, with rclpy's layout; a
    re-sent tick is answered with the same bytes."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from tdcqp_msgs.msg import MpcHorizon
    from tdcqp_nmpc.nmpc_node import NmpcNode
    node = make_node(NmpcNode, ctx)
    sent = {"h": [], "r": []}
    node.pub_horizon.publish, node.pub_reference.publish = sent["h"].append, sent["r"].append
    solve, solved = node.nmpc.solve, []
    node.nmpc.solve = lambda t, x: solved.append(solve(t, x)) or solved[-1]
    try:
        def odometry(t, p=(0.0, 0.0, 1.0), q=(1.0, 0.0, 0.0, 0.0), v=(0.1, 0.0, 0.0)):
            return serialize_message(rosio.fill_odometry(Odometry(), t, np.array(p), np.array(q), np.array(v),
                                                         np.zeros(3)))
        good = odometry(0.0)
        for bad in (b"", b"\x01\x00\x00\x00" + good[4:], good[:40], good[:-1],
                    odometry(0.0, p=(math.nan, 0.0, 1.0)), odometry(0.0, q=(0.9, 0.0, 0.0, 0.0))):
            node._on_odometry(bad)
        assert node.rejects.counts == {"odometry": 6} and node.solves == 0 and not sent["h"]
        node._on_odometry(good)
        assert node.solves == 1 and len(sent["h"]) == len(sent["r"]) == 1
        t, x = rosio.odometry_to_state(deserialize_message(good, Odometry))
        assert node._x.tolist() == x.tolist() and node._t_x == t           # what the typed path read, bit for bit
        m = deserialize_message(sent["h"][0], MpcHorizon)
        assert m == rosio.horizon_to_msg(solved[0], MpcHorizon()) and len(sent["h"][0]) == len(serialize_message(m))
        assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.nx, m.nu) == (0, 0, "world", 13, 6)
        d = node.nmpc.reference_at(0.0)
        ref = rosio.fill_odometry(Odometry(), 0.0, d.p, np.array([1.0, 0.0, 0.0, 0.0]), d.v, np.zeros(3), "world",
                                  "reference")
        assert deserialize_message(sent["r"][0], Odometry) == ref and len(sent["r"][0]) == len(serialize_message(ref))
        node._on_odometry(good)                                                 # the simulator re-sent the tick
        assert node.solves == 1 and sent["h"][1] is sent["h"][0]
    finally:
        node.destroy_node()


def test_nmpc_node_plans_with_the_rotor_effectiveness_sent_before_its_odometry_and_refuses_bad_ones(ctx):
    """reach.rotor_effectiveness: inner/rotor_effectiveness messages of the wrong size, non-finite,
    non-positive or above 2, or not decodable, are rejected and counted, the plan keeps ones; a good
    one is planned with from the next odometry stamped after it, never from the one stamped with it
    (in lockstep that one may still be on its way)."""
    from nav_msgs.msg import Odometry
    from tdcqp_msgs.msg import RotorEffectiveness
    from tdcqp_nmpc.nmpc_node import NmpcNode
    node = make_node(NmpcNode, ctx, profile="robust")
    node.pub_horizon.publish = node.pub_reference.publish = lambda m: None
    try:
        def eff(t, k):
            m = RotorEffectiveness(effectiveness=[float(x) for x in k])
            m.header.stamp.sec, m.header.stamp.nanosec = rosio.sec_nanosec(t)
            return serialize_message(m)

        def odometry(t):
            return serialize_message(rosio.fill_odometry(Odometry(), t, np.array([0.0, 0.0, 1.0]),
                                                         np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)))
        for bad in (eff(0.0, [0.7] * 5), eff(0.0, [math.nan] + [1.0] * 5), eff(0.0, [0.0] + [1.0] * 5),
                    eff(0.0, [2.5] + [1.0] * 5), b"\x00\x01"):
            node._on_rotor_effectiveness(bad)
        assert node.rejects.counts == {"rotor_effectiveness": 5}
        node._on_odometry(odometry(0.0))
        assert node.solves == 1 and node.nmpc.rotor_effectiveness.tolist() == [1.0] * 6
        k1, k2 = [0.7, 1.0, 1.0, 1.0, 1.0, 1.0], [0.6, 1.0, 1.0, 0.9, 1.0, 1.0]
        node._on_rotor_effectiveness(eff(0.01, k1))
        node._on_odometry(odometry(0.01))                       # sent with this odometry: not yet
        assert node.nmpc.rotor_effectiveness.tolist() == [1.0] * 6
        node._on_rotor_effectiveness(eff(0.02, k2))
        node._on_odometry(odometry(0.02))                       # the one of 0.01
        assert node.solves == 3 and node.nmpc.rotor_effectiveness.tolist() == k1
        assert node.summary()["rotor_effectiveness"] == k1
    finally:
        node.destroy_node()
