"""The foundation: messages, install layout, ament index, executables start and stop.

These run against the built workspace (`make test` puts ros_ws/install on the path).
"""
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from domains import domain

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "ros_ws" / "install"
PACKAGES = ["tdcqp_msgs", "tdcqp_core", "hexa_sim", "tdcqp_nmpc", "tdcqp_inner", "tdcqp_bringup"]
EXECUTABLES = [("hexa_sim", "sim_node"), ("tdcqp_nmpc", "nmpc_node"), ("tdcqp_inner", "inner_node")]

rclpy = pytest.importorskip("rclpy")


def test_messages_round_trip_through_rclpy_serialization():
    from rclpy.serialization import deserialize_message, serialize_message
    from tdcqp_msgs.msg import InnerLoopStatus, MpcHorizon, RotorSpeeds

    rs = RotorSpeeds(speeds=[100.0, 200.5, 300.25, 1.0, 2.0, 3.0])
    rs.header.stamp.sec, rs.header.stamp.nanosec, rs.header.frame_id = 12, 345, "base_link"
    h = MpcHorizon(dt=0.05, nx=13, nu=6, states=[float(i) for i in range(21 * 13)],
                   inputs=[float(i) * 0.5 for i in range(20 * 6)], status=MpcHorizon.STATUS_FAILED,
                   status_message="max iter", cost=1.5, solve_time=0.0012, iterations=1)
    s = InnerLoopStatus(mode="tdcqp", nu=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], acceleration=[0.5] * 6,
                        u0=[1.0] * 6, du=[-1.0] * 6, command=[500.0] * 6, at_limit=[True, False] * 3,
                        qp_status=InnerLoopStatus.QP_SOLVED, qp_iterations=3, compute_time=4e-5,
                        horizon_age=0.004, holding_hover=False, status_message="")
    for msg in (rs, h, s):
        back = deserialize_message(serialize_message(msg), type(msg))
        assert back == msg


def test_every_package_is_in_the_ament_index():
    from ament_index_python.packages import get_packages_with_prefixes
    pkgs = get_packages_with_prefixes()
    for p in PACKAGES:
        assert p in pkgs, f"{p} not in the ament index"
        assert Path(pkgs[p]).resolve() == (INSTALL / p).resolve()


def test_config_files_are_found_through_ament_index():
    from ament_index_python.packages import get_package_share_directory
    expected = {
        "tdcqp_core": ["config/tilthex.yaml"],
        "hexa_sim": ["config/sim.yaml"],
        "tdcqp_nmpc": ["config/nmpc.yaml"],
        "tdcqp_inner": ["config/inner.yaml"],
        "tdcqp_bringup": ["config/scenarios/S1.yaml", "config/scenarios/S4.yaml", "launch/tdcqp.launch.py"],
        "tdcqp_msgs": ["msg/MpcHorizon.msg", "msg/RotorSpeeds.msg", "msg/InnerLoopStatus.msg"],
    }
    for pkg, files in expected.items():
        share = Path(get_package_share_directory(pkg))
        assert (share / "package.xml").exists()
        for f in files:
            assert (share / f).exists(), f"{pkg}: {f} not installed"


@pytest.mark.parametrize("pkg,exe", EXECUTABLES + [("tdcqp_bringup", "tdcqp")])
def test_executable_is_installed(pkg, exe):
    path = INSTALL / pkg / "lib" / pkg / exe
    assert path.exists() and os.access(path, os.X_OK), path


@pytest.mark.parametrize("pkg,exe", EXECUTABLES)
def test_node_starts_and_stops_on_sigint(pkg, exe, tmp_path):
    """`ros2 run PKG EXE` equivalent: it says it is ready, spins, exits 0 on SIGINT."""
    env = dict(os.environ, ROS_DOMAIN_ID=domain(7), PYTHONUNBUFFERED="1")
    log = tmp_path / "out.log"
    with open(log, "w") as f:
        p = subprocess.Popen([str(INSTALL / pkg / "lib" / pkg / exe)], stdout=f, stderr=subprocess.STDOUT, env=env)
    try:
        t_end = time.monotonic() + 240
        while time.monotonic() < t_end and "ready" not in log.read_text():
            assert p.poll() is None, f"{exe} died: {log.read_text()}"
            time.sleep(0.2)
        assert "ready" in log.read_text(), log.read_text()
        time.sleep(0.5)  # spinning
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=20) == 0, log.read_text()
    finally:
        if p.poll() is None:
            p.kill()


def test_node_rejects_a_bad_parameter_with_its_name(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=domain(8))
    r = subprocess.run([str(INSTALL / "hexa_sim" / "lib" / "hexa_sim" / "sim_node"), "--ros-args",
                        "-p", "clock_mode:=sometimes"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode != 0
    assert "clock_mode" in r.stderr + r.stdout
