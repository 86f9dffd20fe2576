"""tdcqp_core against the paper's equations: quaternions (1a)/(4), allocation (1b),
nominal model (2) numpy vs casadi, units, the ROS boundary conversions."""
import math

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core import units
from tdcqp_core.horizon import Horizon
from tdcqp_core.model import NominalModel, hover_state
from tdcqp_core.vehicle import load_vehicle

RNG = np.random.default_rng(3)


def random_quaternion():
    return quat.normalize(RNG.normal(size=4))


def test_quaternion_product_matches_rotation_matrices():
    for _ in range(50):
        a, b = random_quaternion(), random_quaternion()
        np.testing.assert_allclose(quat.to_rotation_matrix(quat.multiply(a, b)),
                                   quat.to_rotation_matrix(a) @ quat.to_rotation_matrix(b), atol=1e-12)
        R = quat.to_rotation_matrix(a)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        q = quat.from_rotation_matrix(R)
        assert min(np.linalg.norm(q - a), np.linalg.norm(q + a)) < 1e-9


def test_euler_round_trip_and_error_vector():
    rpy = np.array([0.3, -0.2, 1.1])
    q = quat.from_euler_rpy(*rpy)
    np.testing.assert_allclose(quat.to_euler_rpy(q), rpy, atol=1e-12)
    # (4): error of q against itself is zero; a small roll shows as x component sin(roll/2)
    np.testing.assert_allclose(quat.error_vector(q, q), 0.0, atol=1e-12)
    e = quat.error_vector(quat.from_euler_rpy(0.1, 0, 0), quat.IDENTITY)
    np.testing.assert_allclose(e, [math.sin(0.05), 0, 0], atol=1e-12)
    # sign is unique: -q is the same attitude
    np.testing.assert_allclose(quat.error_vector(-q, quat.IDENTITY), quat.error_vector(q, quat.IDENTITY))


def test_ros_quaternion_order_round_trip():
    q = random_quaternion()
    x, y, z, w = quat.to_ros_xyzw(q)
    np.testing.assert_array_equal(quat.from_ros_xyzw(x, y, z, w), q)
    assert w == q[0]


def test_slerp_endpoints_and_midpoint():
    a, b = quat.IDENTITY, quat.from_euler_rpy(0, 0, 1.0)
    np.testing.assert_allclose(quat.slerp(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(quat.slerp(a, b, 1.0), b, atol=1e-12)
    np.testing.assert_allclose(quat.to_euler_rpy(quat.slerp(a, b, 0.5))[2], 0.5, atol=1e-12)


def test_allocation_matrix_is_full_rank_and_hover_balances_gravity():
    v = load_vehicle()
    G = v.allocation_matrix()
    assert G.shape == (6, 6) and np.linalg.matrix_rank(G) == 6
    # each force column is a unit thrust axis, tilted by the configured angle
    np.testing.assert_allclose(np.linalg.norm(G[:3], axis=0), 1.0)
    np.testing.assert_allclose(G[2], np.cos(v.tilt))
    u = v.hover_input()
    w = v.thrust_coefficient_u * G @ u
    np.testing.assert_allclose(w, [0, 0, v.mass * v.gravity, 0, 0, 0], atol=1e-9)
    # hover needs roughly half the maximum thrust, inside the bounds
    assert np.all((u > v.u_min) & (u < v.u_max))
    assert 0.35 < u.mean() / v.u_max < 0.65
    # fully actuated, with a small lateral force: lateral authority well below the weight
    assert abs(G[0]).sum() < 0.5 * G[2].sum()


def test_units_are_hz_squared():
    w = np.array([0.0, 2 * math.pi * 50.0])
    np.testing.assert_allclose(units.rad_s_to_u(w), [0.0, 2500.0])
    np.testing.assert_allclose(units.u_to_rad_s(units.rad_s_to_u(w)), w)
    v = load_vehicle()
    # the same thrust in either unit
    assert math.isclose(v.thrust_coefficient * v.speed_max ** 2, v.thrust_coefficient_u * v.u_max, rel_tol=1e-12)


def test_nominal_model_numpy_equals_casadi():
    """(2) in numpy and casadi, with every rotor's effectiveness 1 and with some rotors weakened
    (rotor i's thrust and drag times k_i: the same as its input times k_i)."""
    m = NominalModel(load_vehicle())
    f = m.casadi_dynamics()
    ones = np.ones(6)
    for _ in range(20):
        x = np.concatenate((RNG.normal(size=3), random_quaternion(), RNG.normal(size=3), RNG.normal(size=3)))
        u = RNG.uniform(1000, 9000, size=6)
        np.testing.assert_allclose(np.array(f(x, u, ones)).ravel(), m.f(x, u), rtol=1e-10, atol=1e-10)
        k = RNG.uniform(0.5, 1.2, size=6)
        np.testing.assert_allclose(np.array(f(x, u, k)).ravel(), m.f(x, u, k), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(m.f(x, u, k), m.f(x, k * u), rtol=1e-12, atol=1e-12)


def test_hover_is_an_equilibrium_and_free_fall_falls():
    v = load_vehicle()
    m = NominalModel(v)
    x = hover_state((0, 0, 1))
    np.testing.assert_allclose(m.rk4_step(x, v.hover_input(), 0.05), x, atol=1e-12)
    x1 = m.rk4_step(x, np.zeros(6), 0.1)
    assert math.isclose(x1[2], 1.0 - 0.5 * v.gravity * 0.01, rel_tol=1e-9)


def test_mismatch_is_explicit():
    v = load_vehicle()
    t = v.perturbed({"mass_scale": 1.1, "tilt_deg": [1.0] * 6, "com_offset": [0.01, 0, 0]})
    assert math.isclose(t.mass, 1.1 * v.mass)
    assert not np.allclose(t.allocation_matrix(), v.allocation_matrix())
    assert v.perturbed(None) is v
    with pytest.raises(ValueError, match="unknown mismatch"):
        v.perturbed({"mass_scael": 1.1})


def test_old_vehicle_file_without_spin_down_time_constant_loads_symmetric():
    import yaml
    from tdcqp_core.config import share_file
    from tdcqp_core.vehicle import vehicle_from_dict
    with open(share_file("tdcqp_core", "config/tilthex.yaml")) as f:
        d = yaml.safe_load(f)
    v_new = vehicle_from_dict(d)
    assert v_new.time_constant_down == 0.042 and v_new.time_constant == 0.025
    del d["rotors"]["time_constant_down"]                      # an old-style description
    v = vehicle_from_dict(d, "old-style")
    assert v.time_constant_down == v.time_constant == 0.025
    t = v_new.perturbed({"time_constant_scale": 1.2})         # both branches are scaled
    assert math.isclose(t.time_constant, 1.2 * 0.025) and math.isclose(t.time_constant_down, 1.2 * 0.042)
    t_old = v.perturbed({"time_constant_scale": 1.2})
    assert math.isclose(t_old.time_constant_down, t_old.time_constant)
    d["rotors"]["time_constant_down"] = 0.0
    with pytest.raises(ValueError, match="time_constant_down"):
        vehicle_from_dict(d)


def test_horizon_validation_rejects_bad_data():
    h = Horizon(0.0, 0.05, np.tile(hover_state(), (21, 1)), np.full((20, 6), 5000.0))
    h.validate(6)
    bad = Horizon(0.0, 0.05, h.states.copy(), h.inputs.copy())
    bad.inputs[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        bad.validate(6)
    with pytest.raises(ValueError, match="inputs shape"):
        Horizon(0.0, 0.05, h.states, h.inputs[:, :5]).validate(6)


def test_horizon_message_round_trip_converts_units():
    rosio = pytest.importorskip("tdcqp_core.ros.rosio")
    msgs = pytest.importorskip("tdcqp_msgs.msg")
    h = Horizon(1.25, 0.05, np.tile(hover_state((1, 2, 3)), (21, 1)), RNG.uniform(1000, 9000, (20, 6)),
                status=2, status_message="failed", cost=3.0, solve_time=1e-3, iterations=1)
    msg = rosio.horizon_to_msg(h, msgs.MpcHorizon())
    assert msg.inputs[0] == pytest.approx(h.inputs[0, 0] * units.RAD2_PER_HZ2)  # (rad/s)^2 on the wire
    back = rosio.horizon_from_msg(msg, 6)
    np.testing.assert_allclose(back.inputs, h.inputs, rtol=1e-12)
    np.testing.assert_array_equal(back.states, h.states)
    assert back.t0 == pytest.approx(1.25) and back.status == 2
    msg.nu = 5
    with pytest.raises(ValueError):
        rosio.horizon_from_msg(msg, 6)


def test_samples_keep_the_last_capacity_in_order_and_their_percentiles_equal_numpys():
    import random
    from tdcqp_core.metrics import percentiles
    from tdcqp_core.samples import Samples
    xs = [random.random() for _ in range(250)]
    s = Samples(capacity=100)
    for x in xs[:80]:
        s.append(x)
    assert len(s) == 80 and s.percentiles(2.0) == percentiles(xs[:80], 2.0)   # under capacity: all of them
    for x in xs[80:]:
        s.append(x)
    assert s.count == 250 and len(s) == 100                                   # bounded
    assert np.array_equal(s.values(), np.array(xs[-100:]))                     # the newest, oldest first
    assert np.array_equal(s.values(recent=7), np.array(xs[-7:]))
    assert s.percentiles(recent=30) == percentiles(xs[-30:])
    assert Samples(10).percentiles() == {"p50": None, "p99": None, "max": None}
