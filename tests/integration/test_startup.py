"""sim_node's start-up hold: with startup.wait_for_start it publishes nothing until its
std_srvs/Trigger ~/start is called (the run monitor does so once it has matched every
publisher of the graph, so that a recording starts at tick 0)."""
import os
import time

import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from hexa_sim.sim_node import SimNode  # noqa: E402
from tdcqp_core.ros.node_util import make_executor  # noqa: E402
from tdcqp_msgs.msg import MpcHorizon, RotorSpeeds  # noqa: E402
from domains import domain

os.environ.setdefault("ROS_DOMAIN_ID", domain(3))


def _spin(executor, seconds, until=lambda: False):
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end and not until():
        executor.spin_once(timeout_sec=0.02)


def test_sim_holds_tick0_until_start_is_called():
    context = Context()
    rclpy.init(context=context)
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter("startup.wait_for_start", value=True), Parameter("startup.settle", value=0.1),
            Parameter("clock_mode", value="lockstep")])
        peer = rclpy.create_node("inner_node", context=context)   # the controllers (the motors obey inner_node)
        peer.create_publisher(RotorSpeeds, "rotor_speed_cmd", 10)   # the controllers are "present"
        peer.create_publisher(MpcHorizon, "mpc/horizon", 10)
        imu = []
        peer.create_subscription(Imu, "imu", imu.append, 10)
        client = peer.create_client(Trigger, "sim_node/start")
        executor = make_executor("single", context)
        for n in (sim, peer):
            executor.add_node(n)

        _spin(executor, 1.5)                  # settle (0.1 s) long passed: still held
        assert imu == [] and sim.state == "waiting"

        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        _spin(executor, 10.0, until=lambda: future.done() and imu)
        assert future.result().success, future.result().message
        assert len(imu) >= 1 and sim.state == "running"   # tick 1 published, awaiting its command

        again = client.call_async(Trigger.Request())      # a second call says it has started
        _spin(executor, 5.0, until=again.done)
        assert not again.result().success and "running" in again.result().message
        executor.shutdown()
        sim.destroy_node()
        peer.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_node_that_fails_before_the_start_ends_the_run_at_once(tmp_path):
    """Separate processes: the NMPC refuses a bad parameter and exits 2 before tick 0; the run
    stops with it in failed_nodes (it used to wait for its horizons until the wall timeout)."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    from tdcqp_core.config import share_file
    text = share_file("tdcqp_bringup", "config/scenarios/hover.yaml").read_text()
    key = "/**/nmpc_node:\n  ros__parameters:\n"
    assert text.count(key) == 1
    scenario = tmp_path / "bad_nmpc.yaml"
    scenario.write_text(text.replace(key, key + "    solver.mode: fastest\n"))
    m = run(RunConfig(str(scenario), inner="tdcqp", duration=2.0), tmp_path / "run", wall_timeout=90.0)
    assert any(f.startswith("nmpc_node (exit 2)") for f in m["failed_nodes"]), m["failed_nodes"]
    assert m["end_state"] != "timeout" and m["duration_s"] == 0.0
    assert "solver.mode" in (tmp_path / "run" / "nmpc_node.log").read_text()
