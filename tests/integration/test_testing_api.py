"""The testing API (tdcqp_bringup.testing) as users use it: docs/testing.md's first python
block, saved as a test file of its own and run by pytest in a process of its own, passes."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from domains import domain  # noqa: E402

DOC = Path(__file__).resolve().parents[2] / "docs" / "testing.md"


def test_the_user_test_of_docs_testing_md_passes_as_written(tmp_path):
    block = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    assert len(block.splitlines()) < 40
    test_file = tmp_path / "test_my_checker.py"
    test_file.write_text(block)
    env = dict(os.environ, ROS_DOMAIN_ID=domain(1))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(test_file)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "1 passed" in r.stdout


def test_a_flight_steps_to_a_time_and_shows_the_graph_between_steps(tmp_path):
    from tdcqp_bringup.testing import Flight
    with Flight("hover", inner="tdcqp", duration=3.0, out=tmp_path, watch=("mpc/horizon", "imu")) as flight:
        assert flight.latest("imu") is None
        flight.start()
        assert flight.step_until(1.0) and abs(flight.sim_time - 1.0) < 1e-9
        imu = flight.latest("imu")
        assert imu is not None and 0.9 <= imu.header.stamp.sec + imu.header.stamp.nanosec * 1e-9 <= 1.0
        assert flight.step_until(lambda f: f.latest("mpc/horizon") is not None)
        with pytest.raises(KeyError, match="not watched"):
            flight.latest("inner/status")
        assert flight.step_until(99.0) is False          # the run ends at 3 s first
        m = flight.finish()
    assert m["duration_s"] == pytest.approx(3.0) and m["end_state"] == "finished"
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "timeseries.npz").exists()
