"""Reference trajectories (tdcqp_core.trajectories): chirp (19), hover, step, figure-eight,
take-off / landing phases, smoothness at the joins, config parsing."""
import math

import numpy as np
import pytest

from tdcqp_core.trajectories import (ChirpMotion, DesiredState, chirp_trajectory, defaults, hover_trajectory,
                                     trajectory_from_dict)

CHIRP1 = {"trajectory.type": "chirp", "trajectory.amplitude": 1.0, "trajectory.peak_frequency": 0.4,
          "trajectory.duration": 20.0, "trajectory.height": 1.0}


def test_chirp_frequency_peaks_at_f_m_and_makes_f_m_tbar_over_2_cycles():
    m = ChirpMotion([0, 0, 1], 1.0, 0.4, 20.0)
    t = np.linspace(0, 20, 200001)
    phi, phid, _ = m.phase_terms(t)
    f_inst = phid / (2 * math.pi)
    assert f_inst.max() == pytest.approx(0.4, rel=1e-6)
    assert t[np.argmax(f_inst)] == pytest.approx(10.0, abs=1e-3)
    assert np.allclose(f_inst, m.frequency(t), atol=1e-9)
    assert phi[-1] / (2 * math.pi) == pytest.approx(0.4 * 20 / 2)  # 4 cycles
    P, V, A = m.evaluate(t)
    y = P[:, 1]
    crossings = np.count_nonzero(np.diff(np.sign(y[1:-1])) != 0)
    assert crossings == 7  # 4 cycles: 8 zero crossings minus the end point at 0
    assert np.abs(y).max() == pytest.approx(1.0, abs=1e-3)
    assert V[0, 1] == 0.0 and abs(V[-1, 1]) < 1e-9
    # scenario 2: 0.52 Hz over 26.9 s is ~7 cycles, ends near the axis
    m2 = ChirpMotion([0, 0, 1], 1.0, 0.52, 26.9)
    assert m2.phase_terms(np.array([26.9]))[0][0] / (2 * math.pi) == pytest.approx(7.0, abs=0.01)


def test_chirp_derivatives_match_finite_differences():
    m = ChirpMotion([0, 0, 1], 1.0, 0.52, 26.9)
    t = np.linspace(0.0, 26.9, 26901)
    P, V, A = m.evaluate(t)
    h = t[1] - t[0]
    assert np.abs(np.gradient(P[:, 1], h) - V[:, 1])[1:-1].max() < 1e-3
    away = np.abs(t - 26.9 / 2) > 2 * h  # the slope of xi flips at t_bar/2: a jumps there
    assert np.abs(np.gradient(V[:, 1], h) - A[:, 1])[2:-2][away[2:-2]].max() < 5e-3
    jump = 4 * math.pi * 1.0 * (2 * 0.52 / 26.9)  # |delta a| <= 4 pi A xi
    i = np.argmin(np.abs(t - 26.9 / 2))
    assert abs(A[i + 1, 1] - A[i - 1, 1]) <= jump + 0.1  # + jerk (~35 m/s^3) x 2 ms
    a_peak = (2 * math.pi * 0.52) ** 2  # A (2 pi f_m)^2 = 10.7 m/s^2
    assert 0.9 * a_peak < np.abs(A[:, 1]).max() < 1.05 * a_peak


@pytest.mark.parametrize("d", [
    CHIRP1,
    {"trajectory.type": "hover", "trajectory.duration": 5.0},
    {"trajectory.type": "figure_eight", "trajectory.radius_x": 1.0, "trajectory.radius_y": 0.8,
     "trajectory.period": 6.0, "trajectory.laps": 2, "trajectory.ramp_duration": 2.0},
])
def test_full_flight_phases_and_continuous_velocity(d):
    traj = trajectory_from_dict(d)
    t0, t1 = traj.tracking_interval
    assert traj.phase(0.0) == "takeoff" and traj.phase(t0) == "tracking"
    assert traj.phase(t1) == "landing" and traj.phase(traj.duration) == "done"
    assert traj.phase(t1 - 1e-6) == "tracking" and traj.phase(t0 - 1e-6) == "takeoff"
    ts = np.arange(0.0, traj.duration + 1.0, 1e-3)
    P, V, A = traj.sample_array(ts)
    ground = defaults()["ground_height"]                                    # config/nmpc.yaml's
    assert P[0, 2] == pytest.approx(ground) and P[-1, 2] == pytest.approx(ground)   # ground to ground
    assert traj.sample(t0).p[2] == pytest.approx(1.0)
    assert np.abs(V[0]).max() == 0.0 and np.abs(V[-1]).max() < 1e-12
    # continuous velocity: no jump between 1 ms samples anywhere (joins included)
    assert np.abs(np.diff(V, axis=0)).max() < 0.05
    # p is the integral of v
    assert np.abs(np.gradient(P, 1e-3, axis=0) - V)[1:-1].max() < 1e-2
    for t in (0.0, t0, 0.5 * (t0 + t1), t1, traj.duration + 1):
        s = traj.sample(t)
        assert isinstance(s, DesiredState)
        assert np.array_equal(s.q, [1, 0, 0, 0]) and np.array_equal(s.omega, [0, 0, 0])
        assert s.state().shape == (13,)


def test_figure_eight_returns_to_centre_at_rest():
    traj = trajectory_from_dict({"trajectory.type": "figure_eight", "trajectory.period": 5.0,
                                 "trajectory.laps": 1, "trajectory.ramp_duration": 1.0,
                                 "trajectory.takeoff_duration": 0.0, "trajectory.takeoff_hold": 0.0,
                                 "trajectory.origin": [0.5, -0.5]})
    t0, t1 = traj.tracking_interval
    assert t1 - t0 == pytest.approx(6.0)
    for t in (t0, t1 - 1e-9):
        s = traj.sample(t)
        assert np.allclose(s.p, [0.5, -0.5, 1.0], atol=1e-6) and np.allclose(s.v, 0, atol=1e-6)
    P, _, _ = traj.sample_array(np.linspace(t0, t1, 2001))
    assert P[:, 0].max() == pytest.approx(1.5, abs=1e-3) and P[:, 1].min() == pytest.approx(-1.0, abs=1e-3)


def test_step_jumps_by_the_offset():
    traj = trajectory_from_dict({"trajectory.type": "step", "trajectory.duration": 5.0,
                                 "trajectory.step_time": 1.0, "trajectory.step_offset": [0.0, 1.0, 0.0],
                                 "trajectory.takeoff_duration": 0.0, "trajectory.takeoff_hold": 0.0})
    assert np.allclose(traj.sample(0.999).p, [0, 0, 1]) and np.allclose(traj.sample(1.0).p, [0, 1, 1])
    assert np.allclose(traj.sample(2.0).v, 0)


def test_trajectory_functions_without_takeoff_hold_end_point():
    traj = chirp_trajectory(1.0, 0.4, 20.0)
    assert traj.phase(0.0) == "tracking" and traj.tracking_interval == (0.0, 20.0)
    assert np.allclose(traj.sample(25.0).p, traj.sample(20.0).p)
    h = hover_trajectory((1.0, 2.0, 3.0))
    assert np.allclose(h.sample(123.0).p, [1, 2, 3]) and h.phase(123.0) == "tracking"


@pytest.mark.parametrize("bad, name", [
    ({"trajectory.amplitude": -1.0}, "trajectory.amplitude"),
    ({"trajectory.peak_frequency": 0.0}, "trajectory.peak_frequency"),
    ({"trajectory.duration": "long"}, "trajectory.duration"),
    ({"trajectory.axis": "w"}, "trajectory.axis"),
    ({"trajectory.radius_x": 1.0}, "trajectory.radius_x"),     # not a chirp parameter
    ({"trajectory.type": "spiral"}, "trajectory.type"),
    ({"trajectory.origin": [0.0]}, "trajectory.origin"),
    ({"trajectory.takeoff_duration": -1.0}, "trajectory.takeoff_duration"),
])
def test_invalid_config_names_the_parameter(bad, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        trajectory_from_dict({**CHIRP1, **bad})


def test_from_dict_ignores_other_keys_and_requires_type():
    traj = trajectory_from_dict({**CHIRP1, "weights.position": [1, 2, 3], "use_sim_time": True})
    assert traj.motion.peak_frequency == 0.4
    with pytest.raises(ValueError, match="type"):
        trajectory_from_dict({"trajectory.amplitude": 1.0})


def test_the_defaults_are_the_nmpc_nodes_parameters():
    """One source of defaults: a name missing from the dict is config/nmpc.yaml's, the value
    nmpc_node declares (there is no second table in tdcqp_core)."""
    from tdcqp_nmpc.params import yaml_defaults
    node = {k[len("trajectory."):]: v for k, v in yaml_defaults().items() if k.startswith("trajectory.")}
    assert defaults() == node
    traj = trajectory_from_dict({"trajectory.type": "chirp"})
    assert traj.ground_height == node["ground_height"] == 0.2          # body origin standing on its gear
    assert traj.takeoff_duration == node["takeoff_duration"] and traj.motion.peak_frequency == node["peak_frequency"]
