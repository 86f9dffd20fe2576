"""Unit tests of tdcqp_inner: laws (11), (13), (14)-(18), filters, reference, estimator, loop.

The kernels of src/ are checked against the numpy forms of tests/support/oracles.py, and those
against the paper's model (2), the expansion of (14a), scipy and exact solvers."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from tdcqp_core import quaternion as quat
from tdcqp_core.filters import FeedbackFilter, butterworth2_coefficients, lag_coefficient
from tdcqp_core.horizon import Horizon
from tdcqp_core.model import NominalModel
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import boxqp, laws
from tdcqp_inner.estimator import EstimatorParams, StateEstimator
from tdcqp_inner.inner_loop import InnerLoop, InnerOutput
from tdcqp_inner.params import default_inner_params, inner_params_from_dict, inner_params_to_dict
from tdcqp_inner import reference
from tdcqp_inner.reference import HorizonInterpolator, ModelInverse
from tdcqp_inner.synthetic import Chirp, Sensors, TruthPlant, feedforward_horizon, fly

import oracles

VEH = load_vehicle()
P = default_inner_params()
GBAR = np.array(P.effective_gbar())
# a vehicle with no symmetry left (J_xx != J_yy: every gyroscopic term nonzero; CoM off the
# rotors' plane centre), for the kernels that must hold for any vehicle
VEH_ASYM = VEH.perturbed({"inertia_scale": [0.8, 1.3, 1.1], "com_offset": [0.01, -0.02, 0.005]})


def random_rotation(rng):
    q = rng.standard_normal(4)
    return quat.to_rotation_matrix(q / np.linalg.norm(q))


def make_qp(settings=None):
    h_scale = laws.qp_scale(GBAR, VEH.allocation_matrix(), np.ones(6), np.full(6, 1e-8))
    return laws.BoxQp(6, VEH.u_max - VEH.u_min, h_scale, settings or laws.QpSettings())


def floats9(R):
    return tuple(R.ravel().tolist())


# --------------------------------------------------------------------------- params
def test_yaml_is_table_one():
    p = default_inner_params()
    assert p.inner_mode == "tdcqp" and p.rate == 1000.0
    assert p.q2 == (1.0,) * 6 and p.u2 == (1e-8,) * 6
    assert p.gbar_fxy == (0.003, 0.003) and p.gbar_fz == 0.0006 and p.gbar_tau == (0.03,) * 3
    assert p.tdc_gbar_tau == (0.015,) * 3
    assert p.k_p == (9.0,) * 3 and p.k_q == (9.0,) * 3 and p.k_v == (4.242,) * 3 and p.k_omega == (4.242,) * 3
    assert p.lpf_cutoff == 5.0 and p.actuator_time_constant == 0.02
    assert dataclasses.replace(p, inner_mode="tdc").effective_gbar()[3:] == (0.015,) * 3
    assert inner_params_from_dict(inner_params_to_dict(p)) == p


@pytest.mark.parametrize("d, words", [
    ({"k_pp": [1.0, 1.0, 1.0]}, ["unknown", "k_pp"]),
    ({"k_p": [-1.0, 1.0, 1.0]}, ["k_p", "range"]),
    ({"gbar_fz": 0.0}, ["gbar_fz", "(0.0"]),
    ({"k_v": [1.0, 1.0]}, ["k_v", "3 entries"]),
    ({"q2": [1.0] * 5}, ["q2", "6 entries"]),
    ({"u_min": 500.0, "u_max": 400.0}, ["u_min", "u_max"]),
    ({"u_min": -1.0}, ["u_min", "range"]),
    ({"inner_mode": "pid"}, ["inner_mode", "tdcqp"]),
    ({"qp_max_iter": 0}, ["qp_max_iter"]),
    ({"lpf_cutoff": 600.0}, ["lpf_cutoff", "Nyquist"]),
    ({"idle_before_first_horizon": 1}, ["idle_before_first_horizon"]),
])
def test_params_rejected_with_clear_message(d, words):
    with pytest.raises(ValueError) as e:
        inner_params_from_dict(d)
    for w in words:
        assert w in str(e.value)


def test_u_bounds_outside_vehicle_rejected():
    p = dataclasses.replace(P, use_vehicle_u_bounds=False, u_min=0.5 * VEH.u_min, u_max=1.1 * VEH.u_max)
    with pytest.raises(ValueError, match="u_min"):
        InnerLoop(VEH, p)
    InnerLoop(VEH, dataclasses.replace(p, u_min=2.0 * VEH.u_min, u_max=0.9 * VEH.u_max))
    with pytest.raises(ValueError, match="u2"):
        InnerLoop(VEH, dataclasses.replace(P, u2=(1e-8,) * 7))


def test_gbar_same_order_as_cf_over_m():
    """Hz^2 units: gbar_fz = 6e-4 is the order of c_f/m, gbar_tau that of c_f/J (the ideal
    TDC gains, Sec. IV-A), and above half of them, the TDE stability bound r = c_f/(m gbar) < 2."""
    cf = VEH.thrust_coefficient_u
    assert 0.5 < P.gbar_fz / (cf / VEH.mass) < 3.0
    assert 0.5 < P.gbar_tau[0] / (cf / VEH.inertia[0, 0]) < 3.0
    assert 0.5 < P.gbar_tau[2] / (cf / VEH.inertia[2, 2]) < 3.0


# --------------------------------------------------------------------------- laws
def test_tdc_and_indi_kernels_equal_11_and_13():
    """laws.tdc / laws.indi (Ghat^+ Rbar^T W applied to the 6-vector) == u0 + pinv(G~) (nu - x2dot_0)
    with G~ of (7), G~(x0) of (13) formed and pseudo-inverted (oracles)."""
    rng = np.random.default_rng(1)
    G = VEH_ASYM.allocation_matrix()
    Gp = np.linalg.pinv(G)
    M, cf = VEH_ASYM.generalized_inertia(), VEH_ASYM.thrust_coefficient_u
    for _ in range(20):
        R = random_rotation(rng)
        gbar = GBAR * rng.uniform(0.5, 2.0, 6)            # six different gains
        u0 = rng.uniform(VEH.u_min, VEH.u_max, 6)
        x0, nu = rng.standard_normal(6) * 3.0, rng.standard_normal(6) * 3.0
        u = laws.tdc(floats9(R), x0.tolist(), nu.tolist(), u0, Gp, tuple(1.0 / gbar))
        ref = oracles.law_incremental(u0, x0, nu, oracles.tdc_gain_matrix(gbar, R, G))
        assert np.allclose(u, ref, rtol=1e-12, atol=1e-6)
        u = laws.indi(floats9(R), x0.tolist(), nu.tolist(), u0, Gp / cf, M)
        ref = oracles.law_incremental(u0, x0, nu, oracles.indi_gain_matrix(M, cf, R, G))
        assert np.allclose(u, ref, rtol=1e-12, atol=1e-6)
        assert np.array_equal(laws.none(u0), u0)


def test_qp_scale_is_the_mean_diagonal_of_16_at_level():
    q2, u2 = np.linspace(0.5, 2.0, 6), np.full(6, 1e-8)
    H, _ = oracles.qp_matrices(oracles.tdc_gain_matrix(GBAR, np.eye(3), VEH.allocation_matrix()), q2, u2,
                               np.zeros(6), np.zeros(6))
    assert math.isclose(laws.qp_scale(GBAR, VEH.allocation_matrix(), q2, u2), np.mean(np.diag(H)), rel_tol=1e-13)


def test_indi_gain_is_the_nominal_model_input_gain():
    """(13): G~(x0) du is exactly the nominal model's acceleration increment."""
    m = NominalModel(VEH)
    M = VEH.generalized_inertia()
    q = quat.from_euler_rpy(0.2, -0.1, 0.7)
    om = np.array([0.3, -0.2, 0.5])
    u = VEH.hover_input()
    du = np.linspace(-300.0, 300.0, 6)
    Gi = oracles.indi_gain_matrix(M, VEH.thrust_coefficient_u, quat.to_rotation_matrix(q), VEH.allocation_matrix())
    assert np.allclose(m.acceleration(q, om, u + du) - m.acceleration(q, om, u), Gi @ du, atol=1e-12)


def test_qp_matrices_equal_direct_expansion_of_14a():
    rng = np.random.default_rng(2)
    for _ in range(20):
        Gt = oracles.tdc_gain_matrix(GBAR, random_rotation(rng), VEH.allocation_matrix())
        q2 = rng.uniform(0.5, 2.0, 6)
        u2 = rng.uniform(1e-9, 1e-7, 6)
        x0, nu = rng.standard_normal(6), rng.standard_normal(6)
        H, g = oracles.qp_matrices(Gt, q2, u2, x0, nu)

        def cost(du):
            e = x0 + Gt @ du - nu
            return e @ (q2 * e) + du @ (u2 * du)
        for _ in range(3):
            du = rng.uniform(-3000.0, 3000.0, 6)
            assert math.isclose(cost(du), du @ H @ du + g @ du + cost(np.zeros(6)), rel_tol=1e-9)


@pytest.mark.parametrize("skip", [False, True])
def test_qp_equals_law_11_when_unconstrained(skip):
    """No bound active and U_2 -> 0: the TDC-QP tick (14)-(18) gives TDC (11), to 1e-6 (Hz^2)."""
    rng = np.random.default_rng(3)
    G = VEH.allocation_matrix()
    Gp = np.linalg.pinv(G)
    tick = laws.TdcQp(GBAR, G, np.ones(6), np.full(6, 1e-16), VEH.u_min, VEH.u_max,
                      laws.QpSettings(skip_unconstrained=skip))
    for _ in range(50):
        R = random_rotation(rng)
        Gt = oracles.tdc_gain_matrix(GBAR, R, G)
        u0 = rng.uniform(0.3, 0.7, 6) * VEH.u_max
        x0 = rng.standard_normal(6)
        nu = x0 + Gt @ rng.uniform(-0.1, 0.1, 6) * VEH.u_max  # reachable increment inside the box
        u_qp, status, it, _, _, method, _ = tick(floats9(R), x0.tolist(), nu.tolist(), u0.tolist())
        u_tdc = laws.tdc(floats9(R), x0.tolist(), nu.tolist(), u0, Gp, tuple(1.0 / GBAR))
        assert status == laws.QP_SOLVED
        assert np.max(np.abs(np.array(u_qp) - u_tdc)) < 1e-6
        if not skip:
            assert it > 0 and method.startswith("proxqp")


def bvls(H, g, lo, hi):
    """Reference: (15)-(17) as a bounded least-squares problem (scipy BVLS)."""
    L = np.linalg.cholesky(H)          # du^T H du + g^T du = ||L^T du + L^-1 g / 2||^2 + c
    b = -np.linalg.solve(L, 0.5 * g)
    return scipy.optimize.lsq_linear(L.T, b, bounds=(lo, hi), method="bvls", tol=1e-14).x


def test_qp_property_command_inside_bounds_and_optimal():
    """Many random and saturated problems: u* in [u_min, u_max] always, and u* is the minimiser."""
    rng = np.random.default_rng(4)
    G = VEH.allocation_matrix()
    qp = make_qp()
    qp_raw = make_qp(laws.QpSettings(polish=False, skip_unconstrained=False))
    n_active = 0
    for k in range(300):
        R = random_rotation(rng)
        Gt = oracles.tdc_gain_matrix(GBAR, R, G)
        u0 = rng.uniform(VEH.u_min - 500.0, VEH.u_max + 500.0, 6)     # even outside (windup)
        x0 = rng.standard_normal(6) * 5.0
        nu = rng.standard_normal(6) * (50.0 if k % 2 else 2.0)          # often far out of reach
        for solver in (qp, qp_raw):
            u, r = oracles.law_tdcqp(solver, Gt, np.ones(6), np.full(6, 1e-8), u0, x0, nu, VEH.u_min, VEH.u_max)
            assert np.all(np.isfinite(u))
            assert np.all(u >= VEH.u_min - 1e-9) and np.all(u <= VEH.u_max + 1e-9)
            cmd = np.sqrt(np.clip(u, VEH.u_min, VEH.u_max)) * 2 * np.pi
            assert np.all(cmd >= VEH.speed_min - 1e-6) and np.all(cmd <= VEH.speed_max + 1e-6)
        H, g = oracles.qp_matrices(Gt, np.ones(6), np.full(6, 1e-8), x0, nu)
        lo, hi = oracles.qp_bounds(u0, VEH.u_min, VEH.u_max)
        ref = bvls(H, g, lo, hi)
        _, r = oracles.law_tdcqp(qp, Gt, np.ones(6), np.full(6, 1e-8), u0, x0, nu, VEH.u_min, VEH.u_max)
        f = lambda d: d @ H @ d + g @ d  # noqa: E731
        assert f(r.du) <= f(ref) + 1e-9 * (1.0 + abs(f(ref)))
        assert np.max(np.abs(r.du - ref)) < 1e-3          # Hz^2, on inputs of ~1e4
        assert r.polished
        n_active += np.any(np.isclose(r.du, lo) | np.isclose(r.du, hi))
    assert n_active > 100          # the property test does exercise saturation


def test_polish_finds_exact_box_qp_minimiser():
    rng = np.random.default_rng(5)
    for _ in range(100):
        A = rng.standard_normal((6, 6))
        Pm = A.T @ A + 0.1 * np.eye(6)
        q = rng.standard_normal(6) * 5
        lo, hi = -np.ones(6), np.ones(6)
        r = boxqp.polish_box_qp(Pm.tolist(), q.tolist(), lo.tolist(), hi.tolist(), [0.0] * 6, max_iter=50)
        ref = bvls(Pm / 2, q, lo, hi)
        if r is not None:
            assert np.max(np.abs(np.array(r[0]) - ref)) < 1e-8


# --------------------------------------------------------------------------- filters
def test_butterworth_matches_scipy():
    dt = 1e-3
    b, a = scipy.signal.butter(2, 5.0, fs=1.0 / dt)
    bb, aa = butterworth2_coefficients(5.0, dt)
    assert np.allclose(bb, b, rtol=1e-13, atol=0) and np.allclose(aa, a, rtol=1e-13, atol=0)
    w, h = scipy.signal.freqz(b, a, worN=[5.0], fs=1.0 / dt)
    assert abs(abs(h[0]) - 1 / math.sqrt(2)) < 1e-9          # -3 dB at f


def test_actuator_model_first_order():
    al = lag_coefficient(0.02, 1e-3)
    y = 0.0
    for _ in range(20):
        y += al * (1.0 - y)
    assert math.isclose(y, 1 - math.exp(-1.0), rel_tol=1e-12)   # 63 % after tau_1


@pytest.mark.parametrize("n", [6, 8])
def test_feedback_filter_equals_lag_then_butterworth(n):
    """FeedbackFilter (one matrix a tick) == A(z) then scipy's Butterworth lfilter (Sec. IV-D) from
    the first sample's steady state, omega differenced after the filter; and it restarts (ready
    False) from the steady state of its sample."""
    rng = np.random.default_rng(13)
    T = 400
    a_w, om = rng.standard_normal((T, 3)) * 3.0, rng.standard_normal((T, 3))
    u = 5000.0 + 2000.0 * rng.standard_normal((T, n))
    f = FeedbackFilter(5.0, 0.02, 1000.0, n)
    x2, u0 = zip(*[f.step(a_w[k].tolist(), tuple(om[k]), u[k])[:2] for k in range(T)])
    x2_ref, u0_ref = oracles.feedback_filter(a_w, om, u, 5.0, 0.02, 1000.0)
    assert np.allclose(np.array(x2), x2_ref, rtol=1e-9, atol=1e-9)
    assert np.allclose(np.array(u0), u0_ref, rtol=1e-12, atol=1e-8)
    f.ready = False
    x2, u0a, u0l = f.step(a_w[0].tolist(), tuple(om[0]), u[0])
    assert np.allclose(x2, np.r_[a_w[0], 0.0, 0.0, 0.0], rtol=1e-12, atol=1e-12) and u0a.tolist() == u0l
    assert np.allclose(u0a, u[0], rtol=1e-12)


# --------------------------------------------------------------------------- reference
def _horizon(t0=1.0, dt=0.05):
    s0 = np.zeros(13)
    s1 = np.zeros(13)
    s0[0:3], s1[0:3] = [0.0, 0.1, 1.0], [0.05, 0.3, 1.1]
    s0[3:7] = quat.from_euler_rpy(0.0, 0.0, 0.1)
    s1[3:7] = quat.from_euler_rpy(0.1, -0.05, 0.4)
    s0[7:10], s1[7:10] = [0.1, 0.2, 0.0], [0.2, 0.1, 0.3]
    s0[10:13], s1[10:13] = [0.0, 0.1, 0.2], [0.3, 0.0, -0.1]
    states = np.vstack([s0, s1, s1])
    inputs = np.vstack([np.full(6, 5000.0), np.linspace(4000, 6000, 6)])
    return Horizon(t0=t0, dt=dt, states=states, inputs=inputs)


def test_interpolation_exact_at_nodes_and_on_the_sphere():
    h = _horizon()
    it = HorizonInterpolator(h)
    for t, k in ((h.t0, 0), (h.t0 + h.dt, 1)):
        p, q, v, w, u = it.sample(t)
        x = h.states[k]
        assert np.allclose(p, x[0:3], atol=1e-15) and np.allclose(v, x[7:10], atol=1e-15)
        assert np.allclose(w, x[10:13], atol=1e-15) and np.allclose(u, h.inputs[k], atol=1e-9)
        assert np.allclose(q, x[3:7], atol=1e-12)
    p, q, v, w, u = it.sample(h.t0 + 0.5 * h.dt)
    assert np.allclose(p, 0.5 * (h.states[0, 0:3] + h.states[1, 0:3]))
    assert np.allclose(q, quat.slerp(h.states[0, 3:7], h.states[1, 3:7], 0.5), atol=1e-12)
    assert math.isclose(np.linalg.norm(q), 1.0, rel_tol=1e-12)
    assert np.allclose(it.sample(h.t0 - 1.0)[0], h.states[0, 0:3])
    assert np.allclose(it.sample(h.t0 + 1.0)[0], h.states[1, 0:3])


def test_reference_acceleration_inverts_model_2():
    m = NominalModel(VEH_ASYM)
    inv = ModelInverse(VEH_ASYM)
    q = quat.from_euler_rpy(0.3, 0.1, -0.5)
    om = np.array([0.4, -0.3, 1.0])
    u = np.linspace(3000, 8000, 6)
    assert np.allclose(inv.acceleration(tuple(q), tuple(om), u), m.acceleration(q, om, u), atol=1e-12)
    assert np.allclose(oracles.model_acceleration(VEH_ASYM, quat.to_rotation_matrix(q), om, u), m.acceleration(q, om, u),
                       atol=1e-12)


def test_pd_action_12_and_attitude_error_frame():
    q = quat.from_euler_rpy(0.0, 0.0, math.pi / 2)
    q_ref = quat.multiply(q, quat.from_axis_angle([1, 0, 0], 0.1))     # roll about the body x axis
    z3, one = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    e = reference.nu(z3, tuple(q_ref), z3, z3, (0.0,) * 6, z3, tuple(q), z3, z3, z3, z3, one, z3)[3:]   # K_q q_err
    assert np.allclose(e, [math.sin(0.05), 0.0, 0.0], atol=1e-12)    # body x, vector part as (4)
    assert np.allclose(e, -quat.error_vector(quat.conjugate(q), quat.conjugate(q_ref)), atol=1e-12) or \
        np.allclose(e, quat.error_vector(quat.conjugate(q), quat.conjugate(q_ref)), atol=1e-12)
    assert np.allclose(e, oracles.attitude_error_body(q, q_ref), atol=1e-15)
    kp, kv = (9.0,) * 3, (4.242,) * 3
    nu = reference.nu((1.0, 2.0, 3.0), tuple(q), z3, z3, tuple(np.arange(6.0)), (1.0, 2.0, 2.0), tuple(q),
                      (0.0, 0.0, 0.5), z3, kp, kv, kp, kv)
    assert np.allclose(nu, np.arange(6.0) + np.array([0, 0, 9.0 - 0.5 * 4.242, 0, 0, 0]))
    rng = np.random.default_rng(8)
    for _ in range(20):
        args = [rng.standard_normal(3), quat.normalize(rng.standard_normal(4)), rng.standard_normal(3),
                rng.standard_normal(3), rng.standard_normal(6), rng.standard_normal(3),
                quat.normalize(rng.standard_normal(4)), rng.standard_normal(3), rng.standard_normal(3)]
        gains = [rng.uniform(0.0, 10.0, 3) for _ in range(4)]
        assert np.allclose(reference.nu(*[tuple(a.tolist()) for a in args + gains]),
                           oracles.pd_acceleration(*args, *gains), rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- estimator
def _estimator_run(seconds=4.0, latency=0.005, seed=7):
    veh = VEH
    plant = TruthPlant(veh)
    rng = np.random.default_rng(seed)
    sens = Sensors(plant, rng, mocap_latency=latency)
    est = StateEstimator(EstimatorParams(gravity=veh.gravity))
    # an input that makes the vehicle move and rotate (no controller: open loop, short)
    hover = veh.hover_input()
    G = veh.allocation_matrix()
    errs = []
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        wrench = np.array([0.3 * math.sin(2 * t), 0.2 * math.cos(3 * t), 0.0, 0.02 * math.sin(5 * t),
                           -0.02 * math.cos(4 * t), 0.01])
        u = hover + np.linalg.pinv(G) @ wrench / veh.thrust_coefficient_u
        plant.step(2 * np.pi * np.sqrt(np.clip(u, veh.u_min, veh.u_max)))
        f, g = sens.imu()
        est.on_imu(t + 1e-3, f, g)
        for m in sens.mocap(t + 1e-3):
            est.on_mocap(*m)
        if k > 500:
            x = plant.x
            e = est.estimate()
            q_err = quat.error_vector(e.q, x[3:7])
            errs.append(np.concatenate((e.p - x[0:3], e.v - x[7:10], 2 * q_err, e.omega - x[10:13])))
    return np.array(errs), est


def test_estimator_converges_under_configured_noise():
    errs, est = _estimator_run()
    rms = np.sqrt(np.mean(errs ** 2, axis=0))
    assert est.valid and est.counters["mocap_late"] > 0            # latency handled at the sample time
    assert np.all(rms[0:3] < 1.5e-3), rms                           # m   (mocap noise 0.5 mm)
    assert np.all(rms[3:6] < 0.05), rms                             # m/s
    assert np.all(rms[6:9] < 3e-3), rms                             # rad (mocap noise 2 mrad)
    assert np.all(rms[9:12] < 5e-3), rms                            # rad/s (gyro noise 3 mrad/s)
    assert np.all(np.abs(np.mean(errs[:, 0:3], axis=0)) < 1e-3)      # no bias in position


def test_estimator_rejects_non_finite_and_initialises_on_mocap():
    est = StateEstimator()
    assert not est.estimate().valid
    assert not est.on_mocap(0.0, [np.nan, 0, 0], [1, 0, 0, 0])
    assert est.on_imu(0.001, [0, 0, 9.81], [0, 0, 0])
    assert not est.on_imu(0.002, [np.inf, 0, 0], [0, 0, 0])
    assert est.on_mocap(0.001, [1.0, 2.0, 3.0], [1, 0, 0, 0])
    e = est.estimate()
    assert e.valid and np.allclose(e.p, [1, 2, 3]) and np.all(np.isfinite(e.q))


# --------------------------------------------------------------------------- the loop
def _closed_loop(mode, seconds, amp=0.0, f_m=0.6, dur=10.0, mismatch=None, horizon=True, seed=0, **over):
    params = dataclasses.replace(P, inner_mode=mode, **over)
    loop = InnerLoop(VEH, params)
    plant = TruthPlant(VEH.perturbed(mismatch))
    sens = Sensors(plant, np.random.default_rng(seed))
    des = Chirp(amp, f_m, dur)
    outs, errs = [], []
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        f, g = sens.imu()
        loop.on_imu(t, f, g)
        for m in sens.mocap(t):
            loop.on_mocap(*m)
        if horizon and k % 10 == 0:
            loop.on_horizon(feedforward_horizon(VEH, t, des))
        out = loop.step(t)
        assert np.all(np.isfinite(out.command_rad_s))
        assert np.all(out.command_rad_s >= VEH.speed_min - 1e-6) and np.all(out.command_rad_s <= VEH.speed_max + 1e-6)
        plant.step(out.command_rad_s)
        outs.append(out)
        errs.append(plant.x[0:3] - des(t)[0])
    return loop, outs, np.array(errs), plant


@pytest.mark.parametrize("mode", ["none", "tdc", "tdcqp", "indi"])
def test_closed_loop_hover_all_modes(mode):
    loop, outs, errs, plant = _closed_loop(mode, 2.0, mismatch={"mass_scale": 1.05} if mode != "none" else None)
    assert isinstance(outs[-1], InnerOutput)
    # 'none' has no feedback at all here (the stand-in horizon is pure feed-forward, no NMPC):
    # the drop of the first idle milliseconds is never corrected, only bounded
    assert np.max(np.abs(errs[-500:])) < (0.5 if mode == "none" else 0.05)
    assert not outs[-1].holding_hover and outs[-1].horizon_age <= 0.01 + 1e-9
    if mode == "tdcqp":
        assert all(o.qp_status == laws.QP_SOLVED for o in outs[200:])
    est = loop.estimate()
    assert np.allclose(est.p, plant.x[0:3], atol=0.01)


def test_tdcqp_compensates_mass_mismatch_better_than_none():
    _, _, e_none, _ = _closed_loop("none", 2.5, mismatch={"mass_scale": 1.1})
    _, _, e_qp, _ = _closed_loop("tdcqp", 2.5, mismatch={"mass_scale": 1.1})
    assert abs(np.mean(e_qp[-500:, 2])) < 0.3 * abs(np.mean(e_none[-500:, 2]))


def test_saturated_flight_tdcqp_inside_bounds_tdc_leaves_them():
    _, outs, _, _ = _closed_loop("tdcqp", 2.0, amp=1.0, f_m=2.4, dur=4.0, mismatch={"mass_scale": 1.15})
    assert sum(o.at_limit.any() for o in outs) > 300
    for o in outs:
        assert np.all(o.u >= VEH.u_min - 1e-9) and np.all(o.u <= VEH.u_max + 1e-9)
    _, outs_tdc, _, _ = _closed_loop("tdc", 2.0, amp=1.0, f_m=2.4, dur=4.0, mismatch={"mass_scale": 1.15})
    assert any(np.any(o.u > VEH.u_max + 1.0) or np.any(o.u < VEH.u_min - 1.0) for o in outs_tdc)


def test_idle_before_first_horizon_then_hover_hold_when_stale():
    loop = InnerLoop(VEH, P)
    plant = TruthPlant(VEH)
    sens = Sensors(plant, np.random.default_rng(1))
    for k in range(30):
        t = k * 1e-3
        f, g = sens.imu()
        loop.on_imu(t, f, g)
        for m in sens.mocap(t):
            loop.on_mocap(*m)
        out = loop.step(t)
        assert out.holding_hover and np.allclose(out.command_rad_s, VEH.speed_min, rtol=1e-6)
        assert out.status_message
    des = Chirp(0.0, 0.6, 10.0)
    loop.on_horizon(feedforward_horizon(VEH, 0.03, des))
    t = 0.031
    loop.on_imu(t, *sens.imu())
    out = loop.step(t)
    assert not out.holding_hover and abs(out.horizon_age - 0.001) < 1e-9
    t = 0.03 + 0.05 + P.horizon_timeout + 0.002          # node-1 time + timeout passed: late,
    loop.on_imu(t, *sens.imu())                           # the later nodes of the horizon followed
    out = loop.step(t)
    assert not out.holding_hover and "following the last one" in out.status_message
    t = 0.03 + 20 * 0.05 + 0.002                          # past the horizon's last node: the failsafe
    loop.on_imu(t, *sens.imu())
    out = loop.step(t)
    assert out.holding_hover and "braking from" in out.status_message     # tdcqp_inner.failsafe
    assert np.all(out.u >= VEH.u_min) and np.all(out.u <= VEH.u_max)


def test_invalid_horizon_rejected_and_nan_never_reaches_command():
    loop, outs, _, _ = _closed_loop("tdcqp", 0.2)
    bad = feedforward_horizon(VEH, 0.2, Chirp(0.0, 0.6, 10.0))
    bad.states[0, 0] = np.nan
    assert not loop.on_horizon(bad)
    # poison the filter state: the loop must fall back to a bounded command and recover
    N = 6 + loop.n
    loop.filter.state[N:2 * N] = np.nan            # the Butterworth's z1
    loop.on_imu(0.2005, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
    out = loop.step(0.2005)
    assert np.all(np.isfinite(out.command_rad_s)) and "non-finite" in out.status_message
    assert "horizon rejected" in out.status_message
    loop.on_imu(0.2015, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
    out = loop.step(0.2015)
    assert np.all(np.isfinite(out.u)) and "non-finite" not in out.status_message


# --------------------------------------------------------------------------- the per-tick (fast) path
@pytest.mark.parametrize("weights", ["table1", "distinct"])
def test_tick_qp_equals_law_tdcqp(weights):
    """laws.TdcQp (P from R by one product, scaled q and box) == (15)-(18) posed in Hz^2, to round-off:
    with Table I's Q2, U2, Gbar and with six different weights and gains."""
    rng = np.random.default_rng(11)
    G = VEH.allocation_matrix()
    q2, u2, gbar = np.array(P.q2), np.array(P.u2), GBAR
    if weights == "distinct":
        q2, u2, gbar = rng.uniform(0.5, 2.0, 6), rng.uniform(0.5e-8, 2e-8, 6), GBAR * rng.uniform(0.5, 2.0, 6)
    qp_ref = laws.BoxQp(6, VEH.u_max - VEH.u_min, laws.qp_scale(gbar, G, q2, u2), laws.QpSettings())
    tick = laws.TdcQp(gbar, G, q2, u2, VEH.u_min, VEH.u_max)
    methods = set()
    for k in range(200):
        R = random_rotation(rng)
        u0 = rng.uniform(VEH.u_min, VEH.u_max, 6)
        x0 = rng.standard_normal(6) * 2.0
        nu = rng.standard_normal(6) * (20.0 if k % 2 else 0.5)
        u_ref, r = oracles.law_tdcqp(qp_ref, oracles.tdc_gain_matrix(gbar, R, G), q2, u2, u0, x0, nu,
                                     VEH.u_min, VEH.u_max)
        u, status, it, dual, polished, method, msg = tick(tuple(R.ravel().tolist()), x0.tolist(),
                                                          nu.tolist(), u0.tolist())
        assert np.max(np.abs(np.array(u) - u_ref)) < 1e-6
        assert status == r.status == laws.QP_SOLVED
        assert (polished and r.polished) or weights == "distinct"    # there the polish fails now and then
        assert np.all(np.array(u) >= VEH.u_min - 1e-9) and np.all(np.array(u) <= VEH.u_max + 1e-9)
        methods.add(method)
    assert methods == {"unconstrained", "proxqp+polish"} or (weights == "distinct"
                                                            and methods >= {"unconstrained", "proxqp+polish"})


def test_unrolled_spd_solvers_equal_loops_and_numpy():
    rng = np.random.default_rng(12)
    for k in range(1, 11):                 # 9 and 10: generated on first use
        for _ in range(10):
            A = rng.standard_normal((11, 11))
            Pm = A @ A.T + 0.1 * np.eye(11)
            F = sorted(rng.choice(11, k, replace=False).tolist())
            b = rng.standard_normal(k).tolist()
            x = boxqp._spd_solve(Pm.tolist(), F, b)
            assert x == oracles.spd_solve_loops(Pm.tolist(), F, b)          # same operations, same order
            assert np.allclose(x, np.linalg.solve(Pm[np.ix_(F, F)], b), rtol=1e-10, atol=1e-12)
    assert boxqp._spd_solve([[1.0, 2.0], [2.0, 1.0]], [0, 1], [1.0, 1.0]) is None   # not PD


def test_fast_reference_and_model_inverse_equal_array_forms():
    h = _horizon()
    it = HorizonInterpolator(h)
    inv = ModelInverse(VEH_ASYM)
    for t in (h.t0 - 0.1, h.t0, h.t0 + 0.013, h.t0 + 0.5 * h.dt, h.t0 + h.dt, h.t0 + 0.07, h.t0 + 1.0):
        p, q, v, w, u = it.sample(t)
        for got, want in zip((p, q, v, w, u), oracles.interpolate(h, t)):
            assert np.allclose(got, want, rtol=1e-12, atol=1e-12), t
        a = oracles.model_acceleration(VEH_ASYM, quat.to_rotation_matrix(np.array(q)), w, u)
        assert np.allclose(inv.acceleration(q, w, u), a, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("mode", ["tdc", "tdcqp", "indi"])
def test_loop_tick_equals_pure_functions(mode):
    """Every tick of a saturated flight: nu = (12) and u = (11) / (13) / (14)-(18) recomputed by the
    numpy forms (oracles) from the tick's estimate, u0 and x2dot_0."""
    params = dataclasses.replace(P, inner_mode=mode)
    loop = InnerLoop(VEH, params)
    plant = TruthPlant(VEH.perturbed({"mass_scale": 1.15}))
    sens = Sensors(plant, np.random.default_rng(5))
    des = Chirp(1.0, 2.4, 4.0)
    G = VEH.allocation_matrix()
    gbar = np.array(params.effective_gbar())
    qp = make_qp()
    n_sat = 0
    for k, t, out in fly(loop, VEH, plant, sens, des, 1500):
        if out.holding_hover:
            continue
        e = loop.estimate()
        R = quat.to_rotation_matrix(e.q)
        p_r, q_r, v_r, w_r, u_r = oracles.interpolate(loop._interp.h, t)
        acc = oracles.model_acceleration(VEH, quat.to_rotation_matrix(q_r), w_r, u_r)
        nu = oracles.pd_acceleration(p_r, q_r, v_r, w_r, acc, e.p, e.q, e.v, e.omega,
                                     loop.k_p, loop.k_v, loop.k_q, loop.k_omega)
        assert np.allclose(out.nu, nu, rtol=1e-9, atol=1e-9)
        if mode == "tdc":
            u = oracles.law_incremental(out.u0, out.acceleration, out.nu, oracles.tdc_gain_matrix(gbar, R, G))
        elif mode == "indi":
            u = oracles.law_incremental(out.u0, out.acceleration, out.nu,
                                        oracles.indi_gain_matrix(loop.M_hat, loop.cf_hat, R, G))
        else:
            u, _ = oracles.law_tdcqp(qp, oracles.tdc_gain_matrix(gbar, R, G), loop.q2, loop.u2, out.u0,
                                     out.acceleration, out.nu, VEH.u_min, VEH.u_max)
        assert np.max(np.abs(out.u - u)) < 1e-6 * VEH.u_max
        assert np.array_equal(out.du, out.u - out.u0)
        assert np.allclose(out.command_rad_s, 2 * np.pi * np.sqrt(np.clip(out.u, VEH.u_min, VEH.u_max)),
                           rtol=1e-15, atol=0)
        n_sat += bool(out.at_limit.any())
    assert n_sat > 300
