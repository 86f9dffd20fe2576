"""Each rotor's effectiveness (inner loop option rotor_adapt): the estimate against synthetic
plants with a weak rotor, a constant wrench, noise and a start on the ground; the law's and the
reference's G diag(k) against the model (2) with k; the QP's setters (set_gbar, set_allocation)
against QPs built with the same matrices."""
from __future__ import annotations

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.model import NominalModel
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import laws
from tdcqp_inner.effectiveness import AIRBORNE_HEIGHT, RotorEffectiveness
from tdcqp_inner.params import default_inner_params, inner_params_from_dict
from tdcqp_inner.reference import ModelInverse

import oracles

VEH = load_vehicle()
MODEL = NominalModel(VEH)
G = VEH.allocation_matrix()
CF = VEH.thrust_coefficient_u


def _estimator(**kw):
    p = inner_params_from_dict({"profile": "robust"})
    args = dict(forgetting_time=p.rotor_adapt_time, dt=p.dt, bounds=p.rotor_adapt_bounds, ridge=p.rotor_adapt_ridge)
    args.update(kw)
    return RotorEffectiveness(G, CF, VEH.mass, VEH.inertia, VEH.gravity, **args)


def _fly(est, k_true, d, seconds=3.0, noise=0.0, z=1.0, seed=0):
    """Feed `est` the filtered signals of a plant whose rotor i gives k_true[i] of its thrust, with a
    constant body wrench d, under inputs that vary about hover (a tracking loop's), at 1 kHz, at
    height z (after one sample on the ground at 0 m)."""
    rng = np.random.default_rng(seed)
    u_h = VEH.hover_input()
    est.step(quat.rotation_matrix_floats(1.0, 0.0, 0.0, 0.0), [0.0] * 6, u_h, 0.0, True)
    n = int(seconds * 1000)
    phase = rng.uniform(0, 2 * np.pi, 6)
    freq = rng.uniform(0.3, 3.0, 6)
    for i in range(n):
        t = i * 1e-3
        u = u_h * (1.0 + 0.25 * np.sin(2 * np.pi * freq * t + phase))
        rpy = 0.2 * np.sin(2 * np.pi * np.array([0.4, 0.5, 0.3]) * t)
        R = quat.rotation_matrix_floats(*quat.from_euler_rpy(*rpy))
        w = MODEL.wrench(u, k_true) + d
        Rm = np.array(R).reshape(3, 3)
        a_w = Rm @ w[:3] / VEH.mass - np.array([0.0, 0.0, VEH.gravity])
        wdot = np.linalg.solve(VEH.inertia, w[3:])
        x2 = np.concatenate((a_w, wdot)) + noise * rng.standard_normal(6)
        est.step(R, x2.tolist(), u, z, True)
    return est.estimate()


def test_a_weak_rotor_is_found_and_a_constant_wrench_and_a_shared_loss_are_not_taken_for_one():
    """Rotor 1 at 0.7, every rotor 5 % weaker (worn propellers), a constant wrench (a payload's
    weight, a CoM offset's torque, a twist's yaw torque): k over the median rotor reads rotor 1 at
    0.7 and the others at 1."""
    k_true = 0.95 * np.array([0.7, 1.0, 1.0, 1.0, 1.0, 1.0])
    d = np.array([0.2, -0.3, -3.0, 0.1, -0.12, 0.05])
    k = _fly(_estimator(ridge=1e-9), k_true, d)                      # the least squares alone: exact
    np.testing.assert_allclose(k, [0.7, 1, 1, 1, 1, 1], atol=0.01)
    k = _fly(_estimator(), k_true, d)                                # the profile's ridge: shrunk toward 1
    assert 0.7 < k[0] < 0.97 and np.argmin(k) == 0
    np.testing.assert_allclose(k[1:], 1.0, atol=0.03)


def test_equal_rotors_read_equal_under_noise_and_nothing_is_sampled_on_the_ground():
    est = _estimator()
    _fly(est, np.ones(6), np.zeros(6), seconds=0.5, z=0.0)             # spun up on the ground
    assert est.updates == 0 and np.array_equal(est.estimate(), np.ones(6))
    _fly(est, np.ones(6), np.zeros(6), seconds=0.2, z=AIRBORNE_HEIGHT * 0.9)
    assert est.updates == 0
    k = _fly(est, np.ones(6), np.array([0.0, 0.0, 0.0, 0.08, 0.0, 0.03]), noise=0.3)
    assert est.updates > 0
    np.testing.assert_allclose(k, np.ones(6), atol=0.03)


def test_without_excitation_the_ridge_keeps_one_and_the_bounds_hold():
    est = _estimator()
    u = VEH.hover_input()
    R = quat.rotation_matrix_floats(1.0, 0.0, 0.0, 0.0)
    for z in [0.0] + [1.0] * 2000:                                   # hover: inputs constant, k and d degenerate
        est.step(R, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], u, z, True)
    assert est.updates == 2000
    np.testing.assert_allclose(est.estimate(), np.ones(6), atol=1e-6)
    k = _fly(_estimator(ridge=1e-9), np.array([0.2, 1.0, 1.0, 1.6, 1.0, 1.0]), np.zeros(6))
    lo, hi = default_inner_params().rotor_adapt_bounds
    assert k[0] == lo and k[3] == hi


@pytest.mark.parametrize("setter", ["set_gbar", "set_allocation"])
def test_a_qp_set_to_new_matrices_is_the_qp_built_with_them(setter):
    """TdcQp.set_gbar (gbar_adapt) and TdcQp.set_allocation (rotor_adapt) give the law a QP built
    with that Gbar / that G diag(k) would give."""
    rng = np.random.default_rng(4 if setter == "set_gbar" else 3)
    P = default_inner_params()
    g1 = np.array(P.effective_gbar())
    if setter == "set_gbar":
        g2 = g1 * np.array([0.7, 0.8, 0.9, 0.6, 0.65, 0.55])
        a = laws.TdcQp(g1, G, P.q2, P.u2, VEH.u_min, VEH.u_max)
        b = laws.TdcQp(g2, G, P.q2, P.u2, VEH.u_min, VEH.u_max)
        a.set_gbar(g2)
    else:
        Gk = G * np.array([0.7, 1.0, 0.9, 1.0, 1.1, 1.0])[None, :]
        a = laws.TdcQp(g1, G, P.q2, P.u2, VEH.u_min, VEH.u_max)
        b = laws.TdcQp(g1, Gk, P.q2, P.u2, VEH.u_min, VEH.u_max)
        a.set_allocation(Gk)
    for _ in range(50):
        R = quat.rotation_matrix_floats(*quat.from_euler_rpy(*rng.uniform(-0.5, 0.5, 3)))
        x2, nu = rng.normal(0, 3, 6).tolist(), rng.normal(0, 3, 6).tolist()
        u0 = rng.uniform(VEH.u_min, VEH.u_max, 6).tolist()
        assert np.max(np.abs(np.array(a(R, x2, nu, u0)[0]) - b(R, x2, nu, u0)[0])) < 1e-6 * VEH.u_max


def test_the_reference_with_rotor_effectiveness_is_the_model_with_it():
    rng = np.random.default_rng(5)
    inv = ModelInverse(VEH)
    k = np.array([0.7, 1.0, 0.9, 1.0, 1.1, 1.0])
    for _ in range(20):
        q = quat.from_euler_rpy(*rng.uniform(-0.6, 0.6, 3))
        w, u = rng.normal(0, 2, 3), rng.uniform(VEH.u_min, VEH.u_max, 6)
        before = inv.acceleration(tuple(q), tuple(w), u)
        np.testing.assert_allclose(before, oracles.model_acceleration(VEH, quat.to_rotation_matrix(q), w, u),
                                   rtol=1e-10, atol=1e-9)
        inv.set_rotor_effectiveness(k)
        np.testing.assert_allclose(inv.acceleration(tuple(q), tuple(w), u), MODEL.acceleration(q, w, u, k),
                                   rtol=1e-10, atol=1e-9)
        inv.set_rotor_effectiveness(np.ones(6))
        assert inv.acceleration(tuple(q), tuple(w), u) == before             # ones: (2) to the bit
