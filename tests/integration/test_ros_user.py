"""The graph as a ROS user drives it: only the bound inner loop commands the motors (and only
the bound NMPC and inner loop feed each other), a dead node ends the run, a fault is set in
one place, parameters that cannot change while flying are refused, the launch file's
arguments.

Flights run in-process (the runner's graph, one context) beside a foreign node in a context
of its own (a participant of its own, as `ros2 topic pub` would be), or as separate
processes (`tdcqp run`) for the kill tests."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from domains import domain  # noqa: E402

DOMAIN = domain(1)


# =========================================================================== a foreign publisher
class Intruder:
    """A foreign node, in a process of its own (as `ros2 topic pub` would be), that publishes
    *valid* input: a command answering every IMU sample (same stamp, every rotor at
    `cmd_scale` x the hover speed), a hover horizon at the estimated position for every
    odometry on the NMPC grid (stamped as the estimate), and that odometry moved by
    `odom_offset` m.  Each would pass every stamp and value check of its receiver; only the
    sender binding stops it.  It keeps the last /diagnostics status of each node; `counts`
    and `diagnostics` are read when it has stopped."""

    def __init__(self, tmp_path, cmd_scale: float = 0.9, odom_offset: float = 0.3):
        self.out = tmp_path / "intruder.json"
        self.args = [sys.executable, __file__, str(self.out), str(cmd_scale), str(odom_offset)]
        self.counts, self.diagnostics = {}, {}

    def __enter__(self):
        self.proc = subprocess.Popen(self.args, env=dict(os.environ))
        t_end = time.monotonic() + 30.0
        while not self.out.with_suffix(".ready").exists() and time.monotonic() < t_end:
            time.sleep(0.1)
        return self

    def stop(self):
        """Stop it (after the run's last /diagnostics has reached it) and read what it saw."""
        time.sleep(1.5)
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(timeout=30.0)
        data = json.loads(self.out.read_text())
        self.counts, self.diagnostics = data["counts"], data["diagnostics"]

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        return False


def _intruder_main(out: str, cmd_scale: float, odom_offset: float) -> None:
    """The intruder's process (Intruder)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Imu
    from tdcqp_core import units
    from tdcqp_core.horizon import Horizon
    from tdcqp_core.ros import cdr, rosio
    from tdcqp_core.ros.node_util import reliable_qos
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_msgs.msg import MpcHorizon, RotorSpeeds
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("intruder")
    vehicle = load_vehicle()
    hover_speed = float(np.sqrt(np.mean(vehicle.hover_input()) * units.RAD2_PER_HZ2))
    counts = {"rotor_speed_cmd": 0, "mpc/horizon": 0, "odometry": 0}
    diags, last_t = {}, [-1.0]
    qos = reliable_qos(10)
    pub_cmd = node.create_publisher(RotorSpeeds, "rotor_speed_cmd", qos)
    pub_horizon = node.create_publisher(MpcHorizon, "mpc/horizon", qos)
    pub_odom = node.create_publisher(Odometry, "odometry", qos)
    cmd = cdr.RotorSpeedsEncoder("base_link", vehicle.n_rotors)
    odom = cdr.OdometryEncoder("world", "base_link")

    def on_imu(raw):
        sec, nanosec, _, _ = cdr.decode_imu(raw)
        pub_cmd.publish(cmd.encode(sec, nanosec, [hover_speed * cmd_scale] * vehicle.n_rotors))
        counts["rotor_speed_cmd"] += 1

    def on_odometry(raw):
        sec, nanosec, _, _, p, q, v, w = cdr.decode_odometry(raw)
        t = sec + nanosec * 1e-9
        if t <= last_t[0]:
            return                                   # its own copy, or a re-sent tick
        last_t[0] = t
        pub_odom.publish(odom.encode(sec, nanosec, tuple(np.asarray(p) + [odom_offset, 0.0, 0.0]), q, v, w))
        counts["odometry"] += 1
        if abs(t * 100 - round(t * 100)) > 1e-6:
            return
        x = np.concatenate((p, [1.0, 0.0, 0.0, 0.0], np.zeros(6)))
        h = Horizon(t0=t, dt=0.05, states=np.tile(x, (21, 1)), inputs=np.tile(vehicle.hover_input(), (20, 1)),
                    status=0, status_message="", cost=0.0, solve_time=0.0, iterations=1)
        pub_horizon.publish(rosio.horizon_to_msg(h, MpcHorizon()))
        counts["mpc/horizon"] += 1

    def on_diagnostics(msg):
        for st in msg.status:
            diags[st.name] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(Imu, "imu", on_imu, qos, raw=True)
    node.create_subscription(Odometry, "odometry", on_odometry, qos, raw=True)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, reliable_qos(100))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    Path(out).with_suffix(".ready").write_text("")
    while not stop:
        ex.spin_once(timeout_sec=0.05)
    Path(out).write_text(json.dumps({"counts": counts, "diagnostics": diags}))
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown()


def _fly(tmp_path, name, monkeypatch, scenario="S1", duration=3.0, clock="lockstep", extra=None, faults=(),
         processes=False):
    """One in-process flight (tdcqp run --in-process); `extra`: {node: {param: value}} added to
    the run's params file."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    cfg = RunConfig(scenario, inner="tdcqp", duration=duration, clock=clock, faults=faults)
    if extra:
        base = cfg.overrides

        def overrides(**kw):
            out = base(**kw)
            for node, params in extra.items():
                out[f"/**/{node}"]["ros__parameters"].update(params)
            return out
        monkeypatch.setattr(cfg, "overrides", overrides)
    m = run(cfg, tmp_path / name, in_process=not processes, wall_timeout=300.0)
    return m, np.load(tmp_path / name / "timeseries.npz")


def _commands(ts):
    """The inner loop's commands (the run monitor keeps the bound inner loop's only), one per
    tick: a tick the simulator re-sent (a lost sample on a loaded machine) is answered again with
    the same command."""
    _, first = np.unique(ts["cmd_t"], return_index=True)
    return ts["cmd_t"][first], ts["cmd_speeds"][first]


def _same_flight(a, b) -> bool:
    """timeseries.npz bit for bit: the vehicle's ground truth (200 Hz) and the commands."""
    return (all(np.array_equal(a[k], b[k]) for k in ("truth_t", "truth_p", "truth_q"))
            and all(np.array_equal(x, y) for x, y in zip(_commands(a), _commands(b))))


def test_lockstep_s1_with_a_foreign_publisher_of_valid_commands_horizons_and_odometry_is_the_same_flight(
        tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    m0, ref = _fly(tmp_path, "alone", monkeypatch)
    with Intruder(tmp_path) as intruder:
        m1, bound = _fly(tmp_path, "intruded", monkeypatch)
        intruder.stop()
    sent, diags = intruder.counts, intruder.diagnostics
    assert m0["end_state"] == m1["end_state"] == "finished"
    assert sent["rotor_speed_cmd"] > 1000 and sent["mpc/horizon"] > 100 and sent["odometry"] > 100, sent
    assert _same_flight(ref, bound), "the foreign publisher changed the flight"
    for k in ("rms_position_m", "rms_attitude_deg", "saturated_fraction", "hover_hold_s", "horizon_age_ms",
              "command_bound_violations"):
        assert m0[k] == m1[k], k
    assert m1["messages"]["rotor_speed_cmd"] >= 3000 and m1["messages"]["mpc/horizon"] >= 300   # the bound nodes' only
    assert len(_commands(bound)[0]) == 3000
    # /diagnostics: what each node rejected, with the sender's node name
    from tdcqp_core.ros import diagnostics as d
    for status, topic in ((d.SIM, "rotor_speed_cmd"), (d.INNER, "mpc/horizon"), (d.NMPC, "odometry")):
        key = f"foreign_senders.{topic} from /intruder"
        assert int(diags[status][key]) > 0, (status, sorted(k for k in diags[status] if "foreign" in k))


def test_without_the_binding_the_same_foreign_publisher_changes_the_flight(tmp_path, monkeypatch):
    """The control case of the test above: bound.* = '' (any publisher, the rule before the
    binding) lets the foreign commands reach the motors."""
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    m0, ref = _fly(tmp_path, "alone", monkeypatch, duration=1.5)
    off = {"sim_node": {"bound.rotor_speed_cmd": "", "bound.mpc_horizon": ""}, "inner_node": {"bound.mpc_horizon": ""},
           "nmpc_node": {"bound.odometry": ""}}
    with Intruder(tmp_path) as intruder:
        m1, unbound = _fly(tmp_path, "intruded", monkeypatch, duration=1.5, extra=off)
    assert not _same_flight(ref, unbound)


def test_realtime_hover_with_a_foreign_command_publisher_holds_its_height(tmp_path, monkeypatch):
    """The foreign node answers every IMU sample with 80 % of the hover speed on every rotor
    (with `ros2 topic pub` of such commands at 100 Hz the vehicle sank or crashed when the motors took
    such commands); the motors obey the inner loop only.  Realtime on a shared machine: the
    hover is held within 5 cm (lockstep flights are compared bit for bit above).  Separate
    processes, as a realtime flight is flown."""
    from tdcqp_bringup.scenario import RunConfig
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    with Intruder(tmp_path, cmd_scale=0.8) as intruder:
        m, ts = _fly(tmp_path, "rt", monkeypatch, scenario="hover", duration=None, clock="realtime", processes=True)
        intruder.stop()
    sent, diags = intruder.counts, intruder.diagnostics
    from tdcqp_core.ros import diagnostics as d
    # the clock thread takes the commands with their publisher's gid: every foreign one refused
    rejected = int(diags[d.SIM]["foreign_senders.rotor_speed_cmd from /intruder"])
    assert rejected > 0.9 * sent["rotor_speed_cmd"] > 1000, (rejected, sent)
    assert int(diags[d.INNER]["foreign_senders.mpc/horizon from /intruder"]) > 0.9 * sent["mpc/horizon"]
    assert int(diags[d.NMPC]["foreign_senders.odometry from /intruder"]) > 0.9 * sent["odometry"]
    late = m["deadline_miss_fraction"]
    if late > 0.2:
        pytest.skip(f"the foreign input was refused, but the machine is too loaded to judge a realtime hover: "
                    f"{100 * late:.0f} % late 1 kHz ticks (the same flight without the foreign node is as late)")
    assert m["end_state"] == "finished" and not m["crashed"]
    traj = RunConfig("hover").trajectory()
    t0, t1 = traj.tracking_interval
    keep = (ts["truth_t"] >= t0) & (ts["truth_t"] < t1)
    P, _, _ = traj.sample_array(ts["truth_t"][keep])
    err = float(np.max(np.linalg.norm(ts["truth_p"][keep] - P, axis=1)))
    assert keep.sum() > 500 and err < 0.05, err


# =========================================================================== a node lost mid-flight
def _children(pid: int) -> dict:
    """{pid: command line} of the processes whose parent is `pid` (Linux /proc)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
    return out


@pytest.mark.parametrize("victim", ["inner_node", "nmpc_node"])
def test_kill_9_of_a_controller_mid_flight_ends_the_lockstep_run_at_once_naming_it(victim, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN)
    out = tmp_path / "run"
    log = tmp_path / "tdcqp.log"
    with open(log, "w") as f:
        runner = subprocess.Popen([sys.executable, "-m", "tdcqp_bringup.cli", "run", "--scenario", "hover",
                                   "--duration", "60", "--out", str(out)], stdout=f, stderr=subprocess.STDOUT, env=env)
        try:
            t_end = time.monotonic() + 120.0
            while "run: started" not in log.read_text() and time.monotonic() < t_end and runner.poll() is None:
                time.sleep(0.2)
            assert runner.poll() is None, log.read_text()
            time.sleep(3.0)                                   # mid-flight
            pid = next(p for p, cmd in _children(runner.pid).items() if victim in cmd)
            os.kill(pid, signal.SIGKILL)
            t_kill = time.monotonic()
            code = runner.wait(timeout=60.0)
            wall = time.monotonic() - t_kill
        finally:
            if runner.poll() is None:
                runner.kill()
                runner.wait()
    text = log.read_text()
    m = json.loads((out / "metrics.json").read_text())
    print(f"{victim}: kill -9 -> tdcqp run exit {code} in {wall:.1f} s wall, at t = {m['duration_s']:.3f} s")
    assert code == 2, text
    assert f"FAILED NODE {victim} (exit -9)" in text and f"lost {victim}" in text, text
    assert wall < 10.0, wall
    assert m["duration_s"] < 30.0 and any(f.startswith(f"{victim} (exit -9)") for f in m["failed_nodes"])


def test_sim_node_ends_the_flight_as_lost_when_its_commands_stop(tmp_path):
    """sim_node alone (as `ros2 run` starts it); this process stands in for the inner loop (node
    name inner_node) and stops answering after 200 IMU samples: sim_node's watchdog ends the run
    with exit 4 and its summary line."""
    from standin import fly_sim_node_alone
    params = ["duration:=30.0", "lockstep.wait_for_horizon:=false", "startup.settle:=0.2", "watchdog.command_timeout:=1.5"]
    code, lines, answered = fly_sim_node_alone(tmp_path / "sim_node.log", DOMAIN, params, answers=200)
    assert code == 4, lines[-5:]
    assert "lost at t=" in lines[-1] and "LOST no rotor_speed_cmd from /inner_node for 1.5 s" in lines[-1], lines[-1]
    assert len(answered) == 200


if __name__ == "__main__":     # the Intruder's process
    _intruder_main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]))


# =========================================================================== a fault set in one place
def test_a_stall_set_on_the_nmpc_alone_flies_s1_through_it_in_lockstep_as_the_launchers_fault(tmp_path, monkeypatch):
    """`-p fault.stall:=[8.0,8.5]` on nmpc_node only (no lockstep.horizon_gaps on the others): the
    NMPC announces the gap on mpc/gaps as it begins, the simulator and the inner loop do not wait
    for those horizons; the flight is the one `tdcqp run --fault nmpc_stall@8:0.5` flies (which
    also sets the gaps on the others), bit for bit, with no lockstep timeout."""
    from tdcqp_bringup.scenario import RunConfig
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    m_run, ref = _fly(tmp_path, "launcher", monkeypatch, duration=9.0, faults=("nmpc_stall@8:0.5",))
    by_hand = {"nmpc_node": {"fault.stall": [8.0, 8.5]}}
    base = RunConfig("S1", duration=9.0).overrides()
    for node in ("sim_node", "inner_node"):       # the others are told nothing
        assert "lockstep.horizon_gaps" not in base[f"/**/{node}"]["ros__parameters"]
    m_hand, hand = _fly(tmp_path, "by_hand", monkeypatch, duration=9.0, extra=by_hand)
    assert m_hand["end_state"] == "finished" and m_hand["duration_s"] == 9.0
    assert _same_flight(ref, hand)
    assert m_run["end_state"] == "finished"
    wall = m_hand["wall_s"]
    assert wall < 120.0, wall          # a deadlock would wait for the wall timeout (300 s here)


# =========================================================================== read-only while flying
def _nodes(ctx):
    from rclpy.parameter import Parameter
    from hexa_sim.sim_node import SimNode
    from tdcqp_inner.inner_node import InnerNode
    from tdcqp_nmpc.nmpc_node import NmpcNode
    sim_time = [Parameter("use_sim_time", value=True)]
    return [InnerNode(context=ctx, parameter_overrides=sim_time), NmpcNode(context=ctx, parameter_overrides=sim_time),
            SimNode(context=ctx)]


@pytest.fixture
def ctx(monkeypatch):
    from rclpy.context import Context
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    c = Context()
    rclpy.init(args=[], context=c)
    yield c
    rclpy.shutdown(context=c)


def test_use_sim_time_and_every_read_only_parameter_are_refused_on_each_running_node(ctx):
    """Through each node's set_parameters service (as `ros2 param set` calls it)."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from tdcqp_core.param_spec import READ_ONLY_REASON
    from tdcqp_core.ros.node_util import make_executor
    nodes = _nodes(ctx)
    user = rclpy.create_node("ros2_param", context=ctx)
    executor = make_executor("single", ctx)
    for n in nodes + [user]:
        executor.add_node(n)
    read_only = {"inner_node": ("lockstep", True), "nmpc_node": ("trigger", "timer"), "sim_node": ("clock_mode", "realtime")}
    try:
        for node in nodes:
            name = node.get_name()
            client = AsyncParameterClient(user, name)
            assert client.wait_for_services(timeout_sec=10.0)
            before = node.get_parameter("use_sim_time").value
            for pname, value in (("use_sim_time", not before), read_only[name]):
                future = client.set_parameters([Parameter(pname, value=value)])
                executor.spin_until_future_complete(future, timeout_sec=10.0)
                result = future.result().results[0]
                assert not result.successful and READ_ONLY_REASON in result.reason, (name, pname, result.reason)
            assert node.get_parameter("use_sim_time").value == before
            assert node.get_clock().ros_time_is_active == before, name      # the clock did not switch
    finally:
        executor.shutdown()
        for n in nodes + [user]:
            n.destroy_node()


# =========================================================================== the launch file's arguments
def test_launch_arguments_give_the_nodes_the_parameters_of_tdcqp_run_and_unknown_ones_are_an_error():
    """tdcqp_bringup.launch_args, what launch/tdcqp.launch.py does with its arguments (ROS-free;
    the launch file itself needs a full ROS 2 install: tests/integration/test_sim_exit.py)."""
    from tdcqp_bringup.launch_args import ARGUMENTS, exit_reason, node_parameters, write_params_file
    from tdcqp_bringup.scenario import RunConfig
    import yaml
    args = {k: d for k, (d, _) in ARGUMENTS.items()}
    scenario, p = node_parameters({**args, "scenario": "S1", "fault": "nmpc_stall@8:0.5, mocap_dropout@12:0.5"})
    run = RunConfig("S1", faults=("nmpc_stall@8:0.5", "mocap_dropout@12:0.5")).overrides()
    latency = RunConfig("S1").base_parameters("inner_node")["horizon_latency"]   # the scenario's /** block:
    assert latency > 0.0 and RunConfig("S1").base_parameters("sim_node")["horizon_latency"] == latency  # both nodes
    assert p["nmpc_node"]["fault.stall"] == [8.0, 8.5] and p["sim_node"]["fault.mocap_dropout"] == [12.0, 12.5]
    for node in ("nmpc_node", "inner_node"):
        assert p[node] == run[f"/**/{node}"]["ros__parameters"], node
    sim = dict(run["/**/sim_node"]["ros__parameters"], **{"startup.wait_for_start": False, "duration": 0.0,
                                                           "startup.min_imu_subscribers": 1})
    assert p["sim_node"] == sim                       # no run monitor: no ~/start, until Ctrl-C
    path = write_params_file(p)
    try:
        assert yaml.safe_load(open(path))["/**/sim_node"]["ros__parameters"] == p["sim_node"]
    finally:
        os.unlink(path)
    for bad, words in (({"fualt": "nmpc_stall@8:0.5"}, ["unknown launch argument", "fualt", "fault"]),
                       ({"inner": "bogus"}, ["bogus", "tdcqp"]), ({"fault": "nmpc_hang@1"}, ["nmpc_hang"]),
                       ({"fault": "nmpc_stall@99:1", "duration": "10"}, ["before the end"])):
        with pytest.raises(ValueError) as e:
            node_parameters({**args, **bad})
        assert all(w in str(e.value) for w in words), str(e.value)
    assert "inner_node exited with code 2 (a bad parameter): the graph cannot fly without it" in exit_reason(
        "inner_node", 2)
    assert exit_reason("sim_node", 0) == "sim_node exited with code 0 (the run finished); shutting the graph down"
