"""sim_node's clock drivers (hexa_sim.clock_drivers): one per clock_mode, each owning what
makes the physics step; the node built in a context of its own with DDS discovery off, its
callbacks called directly.  The realtime tick itself: tests/integration/test_hostile.py."""
import re
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from hexa_sim.clock_drivers import CLOCK_DRIVERS, LockstepClock, RealtimeClock  # noqa: E402
from hexa_sim.params import SPEC  # noqa: E402
from hexa_sim.sim_node import SimNode  # noqa: E402
from tdcqp_core.ros import cdr, rosio  # noqa: E402
from tdcqp_core.ros.node_util import init_undiscoverable  # noqa: E402


@pytest.fixture
def sim_node():
    """make(**parameters) -> a SimNode; every node made is destroyed at the end."""
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    context = Context()
    init_undiscoverable([], context)
    switch_interval = sys.getswitchinterval()     # a realtime node lowers it for the process
    made = []

    def make(**parameters):
        made.append(SimNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()]))
        return made[-1]
    yield make
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=context)
    sys.setswitchinterval(switch_interval)


def answer(node, tick):
    """The inner loop's command for the IMU sample stamped `tick`."""
    raw = cdr.RotorSpeedsEncoder(node.p["frame_id.body"], node.n_rotors).encode(
        *rosio.sec_nanosec(tick * node.dt), [300.0] * node.n_rotors)
    node.on_cmd(raw)


def test_every_clock_mode_has_its_driver():
    assert set(CLOCK_DRIVERS) == set(SPEC["clock_mode"].choices)


def test_hexa_sim_uses_no_private_rclpy_api():
    """Only rclpy's public modules and names: no rclpy.impl, no rclpy._x, no _rclpy handle."""
    import hexa_sim
    private = re.compile(r"rclpy\.impl|implementation_singleton|rclpy\._|\b_rclpy\b")
    found = [f"{path.name}:{i}" for path in sorted(Path(hexa_sim.__file__).parent.glob("*.py"))
             for i, line in enumerate(path.read_text().splitlines(), 1) if private.search(line)]
    assert found == []


def test_lockstep_steps_on_each_answer_and_only_then(sim_node):
    node = sim_node(**{"lockstep.wait_for_horizon": False})
    clock = node.clock_driver
    assert isinstance(clock, LockstepClock) and node.esc.timeout_ticks == 0   # no gap can occur
    topics = {s.topic_name for s in node.subscriptions}
    assert {"/rotor_speed_cmd", "/mpc/horizon", "/mpc/gaps"} <= topics
    clock.start()
    j = node.gate.awaited
    assert node.running and node.ticks_stepped == 1 and j is not None
    assert clock.waiting_for_command()
    answer(node, j)
    assert node.ticks_stepped == 2 and node.gate.awaited == j + 1 and node.cmd.tolist() == [300.0] * 6
    answer(node, j)                                  # the same answer again: not the next tick's
    assert node.ticks_stepped == 2 and clock.waiting_for_command()
    answer(node, j + 1)
    assert node.ticks_stepped == 3
    s = node.summary()
    assert s["deadline_misses"] == s["early_steps"] == 0 and "latency_us_p50" not in s
    assert "stepped early" not in node.final_log_line()


def test_lockstep_watchdog_resends_an_unanswered_sample(sim_node):
    node = sim_node(**{"lockstep.wait_for_horizon": False, "lockstep.resend_period": 0.05})
    node.clock_driver.start()
    sent = node.published["imu"]
    node.last_progress -= 1.0                         # no answer for a second
    node.clock_driver._on_watchdog()
    assert node.published["imu"] == sent + 1 and node.ticks_stepped == 1


def test_lockstep_watchdog_fails_a_start_that_never_comes(sim_node):
    node = sim_node(**{"startup.timeout": 0.5})
    node.clock_driver._on_watchdog()
    assert node.waiting
    node.wall_start -= 1.0                            # a second without the controllers
    node.clock_driver._on_watchdog()
    assert node.state == "failed" and node.exit_code == 3


def test_realtime_takes_commands_on_its_own_and_keeps_the_esc_timeout(sim_node):
    node = sim_node(clock_mode="realtime", **{"esc.timeout": 0.1})
    clock = node.clock_driver
    assert isinstance(clock, RealtimeClock)
    assert node.esc.timeout_ticks == round(0.1 / node.dt)
    # its commands are read by the clock thread's own node; horizons are not watched at all
    assert not {"/rotor_speed_cmd", "/mpc/horizon", "/mpc/gaps"} & {s.topic_name for s in node.subscriptions}
    assert clock.waiting_for_command()               # every tick wants one, answered or not
    s = node.summary()
    assert {"latency_us_p50", "wake_late_us_p99", "imu_out_us_p50", "timer_slack_ns"} <= set(s)
