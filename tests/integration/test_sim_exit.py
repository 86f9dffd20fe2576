"""The sim_node executable ends by itself when its run is over: exit 0 when the
run finished, 1 when the vehicle crashed, the run's summary in its last log line, so that
`ros2 launch` (OnProcessExit -> Shutdown) ends like `tdcqp run`.

The simulator runs as its own process (as `ros2 run` starts it); this test process stands
in for the inner loop: it answers every IMU sample with a command of the same stamp."""
import pytest

pytest.importorskip("rclpy")

from domains import domain  # noqa: E402

DOMAIN = domain(7)


def _fly(tmp_path, speed: float, extra: list[str]):
    """sim_node in lockstep for 0.3 s of sim time, every rotor commanded at `speed` rad/s;
    returns (exit code, log lines, IMU samples answered)."""
    from standin import fly_sim_node_alone
    params = ["duration:=0.3", "lockstep.wait_for_horizon:=false", "startup.settle:=0.2",
              "startup.timeout:=60.0", *extra]
    return fly_sim_node_alone(tmp_path / "sim_node.log", DOMAIN, params, speed)


def test_sim_node_exits_0_when_the_run_finished(tmp_path):
    code, lines, answered = _fly(tmp_path, 0.0, [])      # motors off: the vehicle sits on the ground
    assert code == 0, lines
    assert "finished at t=0.300 s" in lines[-1], lines[-1]
    assert "300 ticks" in lines[-1], lines[-1]
    # every tick answered once (a loaded machine may make the watchdog re-send a tick: answered again)
    assert len(set(answered)) == 300, len(answered)


def test_sim_node_exits_1_when_the_vehicle_crashed(tmp_path):
    # every rotor at full speed: the vehicle climbs and passes crash.max_speed = 0.5 m/s
    code, lines, answered = _fly(tmp_path, 471.24, ["crash.max_speed:=0.5"])
    assert code == 1, lines
    assert lines[-1].count("crashed at t=") == 1 and "CRASH divergence: speed" in lines[-1], lines[-1]
    assert len(answered) < 300


def test_the_launch_file_shuts_the_graph_down_when_any_node_exits():
    launch = pytest.importorskip("launch")
    pytest.importorskip("launch_ros")
    from launch.event_handlers import OnProcessExit
    from tdcqp_core.config import share_file
    import importlib.util
    spec = importlib.util.spec_from_file_location("tdcqp_launch", share_file("tdcqp_bringup", "launch/tdcqp.launch.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ctx = launch.LaunchContext()
    for a in mod.generate_launch_description().entities:
        if isinstance(a, launch.actions.DeclareLaunchArgument):
            ctx.launch_configurations[a.name] = a.default_value[0].perform(ctx)
    entities = mod._nodes(ctx)
    handlers = [e for e in entities if isinstance(e, launch.actions.RegisterEventHandler)]
    nodes = [e for e in entities if type(e).__name__ == "Node"]
    # every node's exit shuts the graph down (tests/integration/test_ros_user.py: the launch's arguments)
    assert sum(isinstance(h.event_handler, OnProcessExit) for h in handlers) == len(nodes) == 3


def test_a_realtime_run_ends_with_one_line_of_late_ticks_latency_and_cpu():
    from tdcqp_bringup.run_metrics import realtime_line
    m = {"deadline_misses": 25, "deadline_miss_fraction": 0.0125, "latency_imu_cmd_us": {"p50": 310.0, "p99": 880.0},
         "cpu_percent_total": 92.5, "cpu_s": {"sim_node": 4.0, "inner_node": 6.0, "monitor": None}, "wall_s": 20.0,
         "sched_fifo": "priority 50", "sched_fifo_inner": "priority 49",
         "cpu_dma_latency": {"sim_node": "0 us", "inner_node": "off"}}
    line = realtime_line(m)
    assert "\n" not in line
    for part in ("late 1 kHz ticks 25 (1.25 %)", "p50 310 / p99 880 us", "CPU 92 % of a core", "sim_node 20",
                 "inner_node 30", "SCHED_FIFO sim priority 50, inner priority 49", "cpu_dma_latency sim 0 us, inner off"):
        assert part in line, (part, line)
    m["cpu_dma_latency"] = {"sim_node": "off", "inner_node": "off"}
    assert "cpu_dma_latency" not in realtime_line(m)     # none held: not mentioned


def test_sim_node_realtime_clock_thread_runs_the_ticks_and_exits(tmp_path):
    """clock_mode realtime: the clock thread steps 300 ticks at 1 kHz of wall time (the count
    is what is checked, never the timing) and takes the commands itself, from a subscription
    no executor spins: their latency (the DDS received timestamp against the IMU sample's
    publish) is measured, so they got there."""
    code, lines, answered = _fly(tmp_path, 0.0, ["clock_mode:=realtime"])
    assert code == 0, lines
    assert "finished at t=0.300 s: 300 ticks" in lines[-1] and "latency imu->cmd p50" in lines[-1], lines[-1]
    assert len(answered) > 0         # realtime does not wait for them: how many got here depends on the load
    latency = lines[-1].split("latency imu->cmd p50 ")[1].split(" us")[0]
    assert "nan" not in latency, lines[-1]
    assert "woke after the tick's due time p50" in lines[-1] and "IMU out p50" in lines[-1], lines[-1]
