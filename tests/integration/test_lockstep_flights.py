"""The lockstep protocol (tdcqp_core.lockstep, DESIGN.md "Time") flown: two separate-process runs of
one seed on a saturating scenario with both cores busy, bit for bit (the gates on their own:
src/tdcqp_core/test/test_lockstep.py)."""
import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest


# --- separate processes, both cores busy ----------------------------------------------
@pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="needs rclpy")
def test_separate_process_lockstep_runs_of_one_seed_are_identical_under_load(tmp_path):
    """S4 with 45 % more mass (a rotor at its upper limit on ~170 of the 4000 ticks) as
    separate processes, twice, with two busy-loop processes taking both cores: the commands
    and the vehicle's path are the same bit for bit.  Before
    the inner loop's gate, the IMU sample after an NMPC tick came before that tick's horizon
    on 62 ticks of one 8 s run and on none of the other, and the runs parted at 1.03 s."""
    from domains import domain
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    from tdcqp_core.config import share_file
    from tdcqp_core.vehicle import load_vehicle
    os.environ["ROS_DOMAIN_ID"] = domain(8)
    s4 = share_file("tdcqp_bringup", "config/scenarios/S4.yaml").read_text()
    assert "mismatch.mass_scale: 1.01" in s4
    scenario = tmp_path / "S4_heavy.yaml"
    scenario.write_text(s4.replace("mismatch.mass_scale: 1.01", "mismatch.mass_scale: 1.45"))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        ms = [run(RunConfig(str(scenario), inner="tdcqp", seed=3, duration=4.0), tmp_path / f"r{i}", in_process=False,
                  log=lambda *a: None) for i in range(2)]
    finally:
        for b in busy:
            b.kill()
            b.wait()
    series = []
    for i, m in enumerate(ms):
        assert m["end_state"] == "finished" and not m["failed_nodes"], m
        z = np.load(tmp_path / f"r{i}" / "timeseries.npz")
        t, first = np.unique(z["cmd_t"], return_index=True)     # a re-sent tick is answered twice
        tt, ft = np.unique(z["truth_t"], return_index=True)
        missing = sorted(set(range(4000)) - set(np.rint(t * 1000).astype(int).tolist()))
        assert not missing, (len(missing), missing[:5], missing[-5:], m["messages"], m["published"])
        series.append((t, z["cmd_speeds"][first], tt, z["truth_p"][ft]))
    (ta, ca, tta, pa), (tb, cb, ttb, pb) = series
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(tta, ttb)
    np.testing.assert_array_equal(pa, pb)
    assert ms[0]["rms_attitude_deg"] == ms[1]["rms_attitude_deg"]
    top = load_vehicle().speed_max
    assert np.sum(np.any(ca >= top - 1e-6, axis=1)) > 50        # it did saturate
