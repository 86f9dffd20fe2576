"""NMPC of Sec. III (tdcqp_nmpc): parameters, generated-code cache, closed loops with the
nominal model as plant (RK4 at 5 ms, zero-order hold of inputs[0] over 10 ms, NMPC at
100 Hz), RTI vs converged, dynamics feasibility, bounds, infeasible references."""
import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.horizon import STATUS_FAILED, STATUS_INVALID_INPUT, STATUS_MAX_ITERATIONS, STATUS_OK, Horizon
from tdcqp_core.model import NominalModel, hover_state
from tdcqp_core.trajectories import (DesiredState, chirp_trajectory, hover_trajectory,
                                     trajectory_from_dict)
from tdcqp_core.vehicle import load_vehicle
from tdcqp_nmpc.params import default_nmpc_params, nmpc_params_from_dict, to_dict
from tdcqp_nmpc.solver import Nmpc

VEHICLE = load_vehicle()
MODEL = NominalModel(VEHICLE)


@pytest.fixture(scope="module")
def params(tmp_path_factory):
    return default_nmpc_params().replace(cache_dir=str(tmp_path_factory.mktemp("nmpc_cache")))


@pytest.fixture(scope="module")
def rti(params):
    return Nmpc(VEHICLE, params)


@pytest.fixture(scope="module")
def converged(params):
    return Nmpc(VEHICLE, params.replace(mode="converged"))


def closed_loop(nmpc, traj, T, x0=None, every=None):
    """Run NMPC + nominal plant for T s; returns times, states, horizons."""
    nmpc.reset()
    nmpc.set_trajectory(traj)
    x = hover_state((0.0, 0.0, 1.0)) if x0 is None else np.array(x0, float)
    ts, xs, hs = [], [], []
    for i in range(int(round(T / 0.01))):
        t = 0.01 * i
        h = nmpc.solve(t, x)
        assert isinstance(h, Horizon)
        h.validate(VEHICLE.n_rotors)
        check_bounds(h)
        if every is not None:
            every(t, x, h)
        hs.append(h)
        for _ in range(2):
            x = MODEL.rk4_step(x, h.inputs[0], 0.005)
        ts.append(t + 0.01)
        xs.append(x.copy())
    return np.array(ts), np.array(xs), hs


def check_bounds(h):
    assert np.all(h.inputs >= VEHICLE.u_min) and np.all(h.inputs <= VEHICLE.u_max)


# --- parameters -----------------------------------------------------------------------
def test_default_params_are_table_I():
    p = default_nmpc_params()
    assert p.q_position == (250.0,) * 3 and p.q_attitude == (10.0,) * 3
    assert p.q_velocity == (5.0,) * 3 and p.q_angular_velocity == (0.1,) * 3
    assert p.u_weight == (1e-8,) * 6 and p.N == 20 and p.dt == 0.05
    assert p.mode == "rti" and p.terminal_scale == 1.0
    from tdcqp_nmpc.params import node_values
    assert node_values({})["nmpc_period"] == 0.01                         # 100 Hz (Sec. III)
    assert nmpc_params_from_dict(to_dict(p)) == p


@pytest.mark.parametrize("key, value", [
    ("weights.position", [1.0, 2.0]), ("weights.velocity", [-1.0, 0.0, 0.0]),
    ("weights.input", [0.0] * 6), ("horizon.nodes", 1), ("horizon.nodes", 2.5),
    ("horizon.dt", 0.0), ("solver.mode", "sqp"), ("solver.qp_solver", "gurobi"),
    ("codegen.enabled", "yes"), ("nmpc_period", -1.0), ("weights.postion", [1, 1, 1]),
])
def test_invalid_params_name_the_parameter(key, value):
    d = to_dict(default_nmpc_params())
    d[key] = value
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        nmpc_params_from_dict(d)


def test_missing_weights_come_from_the_config_file_not_from_code():
    d = to_dict(default_nmpc_params())
    del d["weights.position"]
    assert nmpc_params_from_dict(d).q_position == (250.0,) * 3     # config/nmpc.yaml, Table I
    with pytest.raises(ValueError, match="weights.position"):
        nmpc_params_from_dict({}, defaults={})


def test_input_weight_length_must_match_rotors(params):
    with pytest.raises(ValueError, match="weights.input"):
        Nmpc(VEHICLE, params.replace(u_weight=(1e-8,) * 4))


# --- generated code cache ---------------------------------------------------------------
def test_second_construction_loads_from_cache(rti, params):
    again = Nmpc(VEHICLE, params)
    assert again.compiled is False and again.cache_path == rti.cache_path and rti.cache_path.exists()
    other = Nmpc(VEHICLE.perturbed({"mass_scale": 1.1}), params)   # another model: another key
    assert other.cache_path != rti.cache_path


# --- closed loops ---------------------------------------------------------------------------
def test_hover_converges_from_a_displaced_tilted_state(rti):
    x0 = hover_state((0.3, -0.2, 0.7))
    x0[3:7] = quat.from_euler_rpy(0.2, -0.15, 0.3)
    x0[7:10] = [0.5, 0.0, -0.3]
    ts, xs, hs = closed_loop(rti, hover_trajectory((0.0, 0.0, 1.0)), 4.0, x0)
    assert np.linalg.norm(xs[-1, 0:3] - [0, 0, 1]) < 5e-3
    assert np.linalg.norm(xs[-1, 7:10]) < 5e-3 and np.linalg.norm(xs[-1, 10:13]) < 5e-3
    assert np.linalg.norm(quat.error_vector(xs[-1, 3:7], quat.IDENTITY)) < 5e-3
    assert np.allclose(hs[-1].inputs[0], VEHICLE.hover_input(), rtol=1e-3)
    assert all(h.status == STATUS_OK for h in hs)


def test_one_metre_step_settles(rti):
    traj = trajectory_from_dict({"trajectory.type": "step", "trajectory.duration": 10.0,
                                 "trajectory.step_time": 0.5, "trajectory.step_offset": [0.0, 1.0, 0.0],
                                 "trajectory.takeoff_duration": 0.0, "trajectory.takeoff_hold": 0.0})
    ts, xs, hs = closed_loop(rti, traj, 4.5)
    y = xs[:, 1]
    assert y.max() < 1.15                                   # bounded overshoot
    settled = ts >= 3.0
    assert np.abs(y[settled] - 1.0).max() < 0.02            # within 2 cm 2.5 s after the step
    assert np.abs(xs[-1, 0:3] - [0, 1, 1]).max() < 5e-3
    assert all(h.status == STATUS_OK for h in hs)


def test_rti_and_converged_give_the_same_closed_loop_on_a_chirp(rti, converged):
    """Tolerance: 1 mm in position, 0.5 % of u_max in inputs (measured: ~3e-5 m, ~4 Hz^2)."""
    traj = chirp_trajectory(amplitude=1.0, peak_frequency=0.5, duration=8.0)
    _, xr, hr = closed_loop(rti, traj, 4.0)
    _, xc, hc = closed_loop(converged, traj, 4.0)
    assert np.abs(xr[:, 0:3] - xc[:, 0:3]).max() < 1e-3
    ur = np.array([h.inputs[0] for h in hr])
    uc = np.array([h.inputs[0] for h in hc])
    assert np.abs(ur - uc).max() < 5e-3 * VEHICLE.u_max
    # and it tracks: the chirp is feasible, the error is small
    P, _, _ = traj.sample_array(np.arange(1, len(xr) + 1) * 0.01)
    assert np.abs(xr[:, 0:3] - P).max() < 0.03


def test_converged_solution_satisfies_the_dynamics(converged):
    converged.reset()
    converged.set_trajectory(chirp_trajectory(1.0, 0.5, 8.0))
    x0 = hover_state((0.1, -0.3, 0.9))
    x0[3:7] = quat.from_euler_rpy(0.1, 0.05, -0.2)
    h = converged.solve(1.3, x0)
    assert h.status == STATUS_OK
    assert np.allclose(h.states[0], x0)
    X, S = converged.raw_solution
    ocp = converged.ocp
    gaps = [np.abs(np.asarray(ocp.F(X[k], S[k], np.ones(ocp.nu))).ravel() - X[k + 1]).max() for k in range(ocp.N)]
    assert max(gaps) < 1e-6
    # the same with the numpy model (2) in Hz^2 (RK4 without the renormalisation of rk4_step)
    for k in range(ocp.N):
        u = h.inputs[k]
        f = lambda x: MODEL.f(x, u)  # noqa: E731
        x = X[k]
        k1 = f(x); k2 = f(x + 0.025 * k1); k3 = f(x + 0.025 * k2); k4 = f(x + 0.05 * k3)
        assert np.abs(x + 0.05 / 6 * (k1 + 2 * k2 + 2 * k3 + k4) - X[k + 1]).max() < 1e-6


def test_fatrop_matches_ipopt(params, converged):
    fat = Nmpc(VEHICLE, params.replace(mode="converged", converged_solver="fatrop"))
    traj = chirp_trajectory(1.0, 0.5, 8.0)
    x0 = hover_state((0.0, 0.2, 1.0))
    for n in (fat, converged):
        n.reset()
        n.set_trajectory(traj)
    hf, hi = fat.solve(2.0, x0), converged.solve(2.0, x0)
    assert hf.status == STATUS_OK and hi.status == STATUS_OK
    assert np.abs(hf.inputs - hi.inputs).max() < 1e-3 * VEHICLE.u_max
    assert np.abs(hf.states - hi.states).max() < 1e-5


class ConstantAcceleration:
    """p_d = 1/2 a t^2 along y: 3 g lateral, dynamically infeasible for the tilted hexarotor."""

    def __init__(self, a=3 * 9.81):
        self.a = a

    def sample_array(self, ts):
        ts = np.atleast_1d(ts)
        P = np.zeros((ts.size, 3)); V = np.zeros((ts.size, 3)); A = np.zeros((ts.size, 3))
        P[:, 1] = 0.5 * self.a * ts ** 2; P[:, 2] = 1.0
        V[:, 1] = self.a * ts; A[:, 1] = self.a
        return P, V, A

    def sample(self, t):
        P, V, A = self.sample_array(np.array([t]))
        return DesiredState(P[0], V[0], A[0])


def test_infeasible_reference_gives_bounded_inputs_and_no_exception(rti):
    saturated, violation = [], []

    def watch(t, x, h):
        saturated.append(np.any(np.isclose(h.inputs, VEHICLE.u_min)) or np.any(np.isclose(h.inputs, VEHICLE.u_max)))
        violation.append(rti.stats.get("bound_violation", 0.0))

    ts, xs, hs = closed_loop(rti, ConstantAcceleration(), 2.0, every=watch)
    assert any(saturated)                      # it does push against the bounds
    assert np.all(np.isfinite(xs))
    assert max(violation) < 1e-3               # Hz^2: the QP itself keeps the bounds
    assert all(h.status in (STATUS_OK, STATUS_MAX_ITERATIONS, STATUS_FAILED) for h in hs)


def test_qp_itself_respects_bounds_on_a_saturating_chirp(rti):
    """The clip is a safety net only: the QP's own inputs stay within bounds (hpipm)."""
    worst = []
    closed_loop(rti, chirp_trajectory(amplitude=1.0, peak_frequency=0.8, duration=8.0), 3.0,
                every=lambda t, x, h: worst.append(rti.stats["bound_violation"]))
    assert max(worst) < 1e-3  # Hz^2, i.e. ~1e-7 of u_max


def test_invalid_state_gives_bounded_fallback(rti):
    rti.reset()
    rti.set_trajectory(hover_trajectory((0, 0, 1)))
    good = rti.solve(0.0, hover_state((0, 0, 1)))
    assert good.status == STATUS_OK
    for bad in (np.full(13, np.nan), np.zeros(13), np.zeros(12)):
        h = rti.solve(0.01, bad)
        assert h.status == STATUS_INVALID_INPUT and h.status_message
        check_bounds(h)
        h.validate(VEHICLE.n_rotors)
    assert rti.solve(0.02, hover_state((0, 0, 1))).status == STATUS_OK


def test_reference_at_and_solve_time(rti):
    traj = chirp_trajectory(1.0, 0.4, 20.0)
    rti.reset()
    rti.set_trajectory(traj)
    assert np.allclose(rti.reference_at(3.0).p, traj.sample(3.0).p)
    h = rti.solve(0.0, hover_state((0, 0, 1)))
    assert 0.0 < h.solve_time < 1.0 and h.t0 == 0.0 and h.dt == 0.05 and h.n_nodes == 20


def test_quaternion_sign_flip_of_the_measurement_is_harmless(rti):
    rti.reset()
    rti.set_trajectory(hover_trajectory((0, 0, 1)))
    x = hover_state((0, 0, 1))
    h1 = rti.solve(0.0, x)
    x2 = x.copy()
    x2[3:7] *= -1
    h2 = rti.solve(0.01, x2)
    assert h2.status == STATUS_OK
    assert np.abs(h2.inputs - h1.inputs).max() < 1.0


# --------------------------------------------------------------------------- rejoin (rejoin.py)
S1_CHIRP = dict(amplitude=1.0, peak_frequency=0.4, duration=20.0)   # S1's chirp, tracking from 0 s


def _tilt_deg(X):
    """The largest tilt of a horizon's planned attitudes: cos(tilt) = 1 - 2 (q_x^2 + q_y^2)."""
    return float(np.degrees(np.arccos(np.clip(1.0 - 2.0 * np.max(X[:, 4] ** 2 + X[:, 5] ** 2), -1.0, 1.0))))


@pytest.mark.parametrize("v0", [(0.0, 0.0, 0.0), (0.0, -1.5, 0.3)])
def test_rejoin_reference_starts_at_the_state_is_consistent_bounded_and_ends_on_the_trajectory(v0):
    """r(t_s) = p_0, r'(t_s) = v_0; V = dP/dt and A = dV/dt (central differences); the added
    acceleration r'' - beta a_d stays within rejoin.accel; r = p_d from t_s + T on, and
    |r - p_d| = (1 - beta) |h - p_d| <= (1 - beta) (|p_0 - p_d| + the stop distance of h)."""
    from tdcqp_nmpc.rejoin import Rejoin, RejoinLimits
    traj = chirp_trajectory(**S1_CHIRP)
    t_s, p0 = 10.4, np.array([0.1, 1.2, 0.9])
    lim = RejoinLimits(gap=0.1, window=3.0, distance=0.5, speed=1.0, accel=2.5, t_min=2.0, t_max=10.0)
    r = Rejoin(traj, t_s, p0, v0, lim)
    assert 2.0 <= r.T < 10.0 and r.max_added_accel <= 2.5 + 1e-9
    h = 1e-4
    ts = t_s + np.linspace(0.0, r.T + 1.0, 2001)
    P, V, A = r.sample_array(ts)
    assert np.allclose(P[0], p0) and np.allclose(V[0], v0)
    Pp, Vp, _ = r.sample_array(ts + h)
    Pm, Vm, _ = r.sample_array(ts - h)
    inner = slice(1, None)
    assert np.abs((Pp - Pm)[inner] / (2 * h) - V[inner]).max() < 1e-5
    assert np.abs((Vp - Vm)[inner] / (2 * h) - A[inner]).max() < 1e-3
    Pd, Vd, Ad = traj.sample_array(ts)
    after = ts >= t_s + r.T
    assert np.abs(P[after] - Pd[after]).max() < 1e-12 and np.abs(V[after] - Vd[after]).max() < 1e-12
    x = np.clip((ts - t_s) / r.T, 0.0, 1.0)[:, None]
    beta = x ** 3 * (10 - 15 * x + 6 * x * x)
    assert np.linalg.norm(A - beta * Ad, axis=1).max() <= 2.5 * 1.001      # T chosen on 200 samples
    stop = np.linalg.norm(v0) * 2 * np.linalg.norm(v0) / 2.5 / 3      # |h - p_0| <= |v_0| T_h / 3, T_h = 2 |v_0| / accel
    bound = (1.0 - beta[:, 0]) * (np.linalg.norm(p0 - Pd, axis=1) + stop)
    assert np.all(np.linalg.norm(P - Pd, axis=1) <= bound + 1e-9)


@pytest.mark.parametrize("t_s, p0, v0", [(10.4, (0.1, 1.2, 0.9), (0.0, -1.5, 0.3)),
                                         (12.0, (0.0, 1.24, 1.02), (-0.02, 1.13, -0.02))])
def test_the_rejoin_time_does_not_hang_on_rounding(t_s, p0, v0):
    """h's braking alone adds exactly rejoin.accel at the start, so for every long T the added
    acceleration is the bound itself: compared exactly, states 1e-13 apart chose T = 4.4 or
    10 s (t_max) by rounding (S1 after a 1.5 s stall: a 10 s rejoin, e_p RMS y 0.84 m instead
    of 0.63 m with the 5.3 s one)."""
    from tdcqp_nmpc.rejoin import Rejoin, RejoinLimits
    traj = chirp_trajectory(**S1_CHIRP)
    lim = RejoinLimits(gap=0.1, window=3.0, distance=0.5, speed=1.0, accel=1.5, t_min=2.0, t_max=10.0)
    rejoins = [Rejoin(traj, t_s, p0, np.array(v0) * (1.0 + k * 1e-13), lim) for k in range(40)]
    Ts = {round(r.T, 6) for r in rejoins}
    assert len(Ts) == 1 and 2.0 < Ts.pop() < 9.0
    assert max(r.max_added_accel for r in rejoins) <= 1.5 * (1.0 + 1e-9)


def _from_rest_behind_the_chirp(params, seconds):
    """An NMPC (re)started at 10.4 s with the vehicle at rest where S1's chirp was 0.4 s before
    (where the failsafe stops it), the chirp at its fastest (2.5 m/s): NMPC + nominal plant
    from there; (nmpc, plan tilts, |p - p_d|)."""
    nmpc = Nmpc(VEHICLE, params)
    traj = chirp_trajectory(**S1_CHIRP)
    nmpc.set_trajectory(traj)
    t0 = 10.4
    x = hover_state(tuple(traj.sample(t0 - 0.4).p))
    tilts, errs = [], []
    for i in range(int(round(seconds / 0.01))):
        t = t0 + 0.01 * i
        h = nmpc.solve(t, x)
        check_bounds(h)
        tilts.append(_tilt_deg(h.states))
        for _ in range(2):
            x = MODEL.rk4_step(x, h.inputs[0], 0.005)
        errs.append(float(np.linalg.norm(x[0:3] - traj.sample(t + 0.01).p)))
    return nmpc, np.array(tilts), np.array(errs)


def test_from_rest_behind_a_fast_chirp_the_rejoin_plans_gently_and_ends_on_it(params):
    """Without a rejoin the NMPC plans the steepest catch-up (measured 57 deg: the hand-back gate
    of 30 deg never opens); with it the plans stay within 20 deg and the vehicle is on the
    chirp (< 2 cm) once the rejoin has ended."""
    _, tilt_off, _ = _from_rest_behind_the_chirp(params.replace(rejoin_distance=0.0), 0.5)
    assert tilt_off.max() > 45.0
    nmpc, tilt, err = _from_rest_behind_the_chirp(params, 6.0)
    assert nmpc.rejoins == 1 and nmpc.rejoin is None           # merged into the chirp within 6 s
    assert tilt.max() < 20.0
    assert err[-100:].max() < 0.02


def test_on_the_trajectory_no_rejoin_starts_and_the_horizons_are_unchanged(params):
    """Tracking a chirp from on it: no rejoin, and every horizon equal bit for bit to the
    solver's with the rejoin off (the reference is the trajectory's own samples)."""
    traj = chirp_trajectory(amplitude=1.0, peak_frequency=0.5, duration=8.0)
    a, b = Nmpc(VEHICLE, params), Nmpc(VEHICLE, params.replace(rejoin_distance=0.0))
    _, xa, ha = closed_loop(a, traj, 3.0)
    _, xb, hb = closed_loop(b, traj, 3.0)
    assert a.rejoins == 0
    assert all(np.array_equal(p.states, q.states) and np.array_equal(p.inputs, q.inputs) for p, q in zip(ha, hb))


def test_a_rejoin_starts_only_after_a_gap_in_the_solves(params):
    """1 m off the chirp without a gap in the solves: no rejoin (the NMPC corrects its own
    error); after 0.5 s without a solve (more than rejoin.gap), within rejoin.window: a rejoin."""
    traj = chirp_trajectory(**S1_CHIRP)
    nmpc = Nmpc(VEHICLE, params)
    nmpc.set_trajectory(traj)
    def on(t):
        d = traj.sample(t)
        return np.r_[d.p, 1.0, 0.0, 0.0, 0.0, d.v, 0.0, 0.0, 0.0]
    for k in range(320):                                   # the start is a gap: past its window
        nmpc.solve(10.0 + 0.01 * k, on(10.0 + 0.01 * k))
    x = on(13.2)
    x_off = x.copy()
    x_off[1] += 1.0
    nmpc.solve(13.2, x_off)
    assert nmpc.rejoins == 0 and nmpc.rejoin is None
    for k in range(150):                                   # back after a gap, on the reference: none
        nmpc.solve(13.7 + 0.01 * k, on(13.7 + 0.01 * k))
    assert nmpc.rejoins == 0
    x_off = on(15.2)
    x_off[1] += 1.0
    nmpc.solve(15.2, x_off)                                # 1 m off, 1.5 s after the gap: one
    assert nmpc.rejoins == 1 and nmpc.rejoin.offset == pytest.approx(1.0)


def test_after_a_gap_a_vehicle_closing_in_starts_no_rejoin(params):
    """After a gap, 0.1 m behind the chirp but 1.2 m/s faster along it (closing in: the NMPC's to
    correct) no rejoin starts; as far behind and 1.2 m/s slower (falling back) one does (the
    distance and speed criteria: rejoin.tilt off)."""
    params = params.replace(rejoin_tilt=0.0)
    traj = chirp_trajectory(**S1_CHIRP)
    def state(t, behind, faster):
        d = traj.sample(t)
        u = d.v / np.linalg.norm(d.v)
        return np.r_[d.p - behind * u, 1.0, 0.0, 0.0, 0.0, d.v + faster * u, 0.0, 0.0, 0.0]
    for faster, rejoins in ((1.2, 0), (-1.2, 1)):
        nmpc = Nmpc(VEHICLE, params)
        nmpc.set_trajectory(traj)
        for k in range(320):                               # the start is a gap: past its window
            nmpc.solve(10.0 + 0.01 * k, state(10.0 + 0.01 * k, 0.0, 0.0))
        nmpc.solve(13.7, state(13.7, 0.1, faster))          # back after a 0.5 s gap
        assert nmpc.rejoins == rejoins, faster


def _back_after_following_the_last_horizon(params, behind, slower, t_back=9.41, gap=0.5):
    """NMPC + nominal plant on S1's chirp until t_back - gap; then the vehicle follows the last
    horizon through the gap (as the inner loop does) and is back at t_back `behind` and `slower`
    along the reference's acceleration, at the chirp's sharpest turn (|a_d| 5.6 m/s^2 at 9.41 s).
    Returns (nmpc, the state at t_back, the horizon solved there)."""
    nmpc = Nmpc(VEHICLE, params)
    traj = chirp_trajectory(**S1_CHIRP)
    _, _, hs = closed_loop(nmpc, traj, t_back - gap, x0=np.r_[traj.sample(0.0).p, 1.0, np.zeros(9)])
    last = hs[-1]
    x = last.states[int(round((t_back - last.t0) / last.dt))].copy()
    a = traj.sample(t_back).a
    u = a / np.linalg.norm(a)
    x[0:3] -= behind * u
    x[7:10] -= slower * u
    return nmpc, x, nmpc.solve(t_back, x)


def test_after_a_gap_a_steep_plan_starts_a_rejoin_that_follows_the_mission(params):
    """S4 after a 0.5 s outage (docs/two-machines.md "Measured"): 8 cm behind and 0.26 m/s slower at the
    chirp's turn, the NMPC plans > 30 deg of tilt to catch up (38 deg; the vehicle tilted 22);
    with rejoin.tilt 30 a rejoin starts that follows the mission and the plan stays below it.
    The rejoin's reference starts at the state, its V and A are P's derivatives, it adds at most
    rejoin.accel to a_d, stays within |e_0| + 4 |e_0'|^2 / (3 accel) of p_d (the offset's rate
    brought to rest at accel / 2) and is p_d from t_s + T on.  On track, no rejoin starts."""
    t_b = 9.41
    _, _, steep = _back_after_following_the_last_horizon(params.replace(rejoin_tilt=0.0), 0.08, 0.26, t_b)
    assert _tilt_deg(steep.states[1:]) > 35.0
    nmpc, x, h = _back_after_following_the_last_horizon(params, 0.08, 0.26, t_b)
    assert nmpc.rejoins == 1 and nmpc.rejoin.follows and "rejoin.tilt" in nmpc.rejoin.why
    assert _tilt_deg(h.states[1:]) < 30.0
    r, traj, lim = nmpc.rejoin, nmpc.trajectory, nmpc.rejoin_limits
    ts = t_b + np.linspace(0.0, r.T + 1.0, 2001)
    P, V, A = r.sample_array(ts)
    assert np.allclose(P[0], x[0:3]) and np.allclose(V[0], x[7:10])
    dt = 1e-4
    Pp, Vp, _ = r.sample_array(ts + dt)
    Pm, Vm, _ = r.sample_array(ts - dt)
    assert np.abs((Pp - Pm)[1:] / (2 * dt) - V[1:]).max() < 1e-5
    assert np.abs((Vp - Vm)[1:] / (2 * dt) - A[1:]).max() < 1e-3
    Pd, Vd, Ad = traj.sample_array(ts)
    assert np.linalg.norm(A - Ad, axis=1).max() <= lim.accel * 1.001          # T chosen on 200 samples
    e0, de0 = np.linalg.norm(P[0] - Pd[0]), np.linalg.norm(V[0] - Vd[0])
    assert np.linalg.norm(P - Pd, axis=1).max() <= e0 + 4.0 * de0 ** 2 / (3.0 * lim.accel) + 1e-9
    after = ts >= t_b + r.T
    assert np.abs(P[after] - Pd[after]).max() < 1e-12 and np.abs(V[after] - Vd[after]).max() < 1e-12
    on_track, _, h = _back_after_following_the_last_horizon(params, 0.0, 0.0, t_b)
    assert on_track.rejoins == 0 and _tilt_deg(h.states[1:]) < 30.0


def test_rejoin_parameters_are_in_nmpc_yaml_and_checked():
    p = default_nmpc_params()
    assert (p.rejoin_gap, p.rejoin_window, p.rejoin_distance, p.rejoin_speed, p.rejoin_accel, p.rejoin_time_min,
            p.rejoin_time_max, p.rejoin_tilt) == (0.1, 3.0, 0.5, 1.0, 1.5, 2.0, 10.0, 30.0)
    for key, value in (("rejoin.accel", 0.0), ("rejoin.distance", -1.0), ("rejoin.time_min", 0.0),
                       ("rejoin.tilt", 91.0)):
        with pytest.raises(ValueError, match=key.replace(".", r"\.")):
            nmpc_params_from_dict({key: value})


def test_a_horizon_cut_to_its_first_nodes_crosses_the_wire_and_is_followed_while_it_covers_t(rti):
    """horizon.nodes_sent = 6 (a thin link): nodes 0..5 of the solve, the message 3.4x smaller,
    read back as a valid horizon that the inner loop interpolates over its 0.25 s."""
    from tdcqp_core.ros import rosio
    from tdcqp_inner.reference import HorizonInterpolator
    from tdcqp_msgs.msg import MpcHorizon
    from tdcqp_nmpc.solver import first_nodes
    rti.reset()
    rti.set_trajectory(hover_trajectory(np.array([0.0, 0.0, 1.0])))
    h = rti.solve(0.0, hover_state((0.0, 0.0, 1.0)))
    assert first_nodes(h, 0) is h and first_nodes(h, 21) is h and first_nodes(h, 1).states.shape[0] == 2
    cut = first_nodes(h, 6)
    assert cut.states.shape == (6, 13) and cut.inputs.shape == (5, VEHICLE.n_rotors)
    assert np.array_equal(cut.states, h.states[:6]) and np.array_equal(cut.inputs, h.inputs[:5])
    full = rosio.horizon_to_msg(h, MpcHorizon())
    msg = rosio.horizon_to_msg(cut, MpcHorizon())
    assert (len(full.states) + len(full.inputs)) / (len(msg.states) + len(msg.inputs)) > 3.4
    back = rosio.horizon_from_msg(msg, VEHICLE.n_rotors)
    interp = HorizonInterpolator(back)
    assert interp.t_end == pytest.approx(0.25)


def test_a_plan_for_a_weak_rotor_holds_the_vehicle_that_has_it(params):
    """reach.rotor_effectiveness: with rotor 1 at 0.7 of its thrust and drag in the model (ocp.py), the
    NMPC holds a plant whose rotor 1 is that weak at hover from a displaced state, with an input that
    holds that plant still (and would not hold the nominal one), rotor 1's above the others'; with
    k = ones the horizons are those of the model with k = 1 folded in (the paper's) to round-off."""
    k = np.array([0.7, 1.0, 1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="without reach.rotor_effectiveness"):
        Nmpc(VEHICLE, params).set_rotor_effectiveness(k)
    nmpc = Nmpc(VEHICLE, params.replace(rotor_effectiveness=True))
    x0 = hover_state((0.2, -0.1, 0.9))
    nmpc.set_trajectory(hover_trajectory((0.0, 0.0, 1.0)))
    plain = Nmpc(VEHICLE, params)
    plain.set_trajectory(hover_trajectory((0.0, 0.0, 1.0)))
    nmpc.set_rotor_effectiveness(np.ones(6))
    a, b = nmpc.solve(0.0, x0), plain.solve(0.0, x0)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.inputs, b.inputs, rtol=1e-9, atol=0)
    nmpc.reset()
    nmpc.set_rotor_effectiveness(k)
    x = x0.copy()
    for i in range(400):
        h = nmpc.solve(0.01 * i, x)
        check_bounds(h)
        for _ in range(2):
            x = MODEL.rk4_step(x, k * h.inputs[0], 0.005)        # the plant: rotor 1 gives 0.7
    assert np.linalg.norm(x[0:3] - [0, 0, 1]) < 5e-3 and np.linalg.norm(x[7:13]) < 5e-3
    u = h.inputs[0]
    np.testing.assert_allclose(MODEL.acceleration(x[3:7], x[10:13], u, k), 0.0, atol=0.02)   # it holds that plant still
    assert np.linalg.norm(MODEL.acceleration(x[3:7], x[10:13], u)) > 0.5      # which the nominal one would not be
    assert np.argmax(u) == 0 and u[0] > 1.1 * np.median(u)
