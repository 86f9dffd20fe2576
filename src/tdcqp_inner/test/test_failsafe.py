"""The inner loop's failsafe when the NMPC is lost (tdcqp_inner.failsafe): the
braking reference is consistent (v = dp/dt, a = dv/dt, q_dot = q (x) omega / 2, x2dot_ref =
model (2) at u), respects its jerk and tilt limits, comes to rest at its stop point, and a
closed loop that loses the NMPC at speed brakes, holds, and hands back.  ROS-free."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.horizon import Horizon
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import failsafe
from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import default_inner_params, inner_params_from_dict
from tdcqp_inner.reference import ModelInverse
from tdcqp_inner.synthetic import Sensors, TruthPlant, fly

VEH = load_vehicle()
P = default_inner_params()
H = 1e-3


def limits(**kw):
    d = dict(tilt_max=math.radians(P.failsafe_tilt_max), accel_z=P.failsafe_accel_z, jerk=P.failsafe_jerk,
             yaw_accel=P.failsafe_yaw_accel, attitude_blend=P.failsafe_attitude_blend)
    d.update(kw)
    return failsafe.brake_limits(VEH, VEH.u_min, VEH.u_max, **d)


LIM = limits()


# --------------------------------------------------------------------------- sizing
def test_the_lateral_force_without_tilting_is_small_so_braking_tilts_within_the_limit():
    """a_lat0 (level, weight held, zero torque, u in the bounds of (17)) is the least over the
    horizontal directions of the largest lateral acceleration; it is small against g tan(tilt)."""
    import scipy.optimize
    a0 = LIM.level_lateral
    assert 1.0 < a0 < 2.5                        # 1.63 m/s^2 for tilthex.yaml: every rotor at a bound
    G = VEH.allocation_matrix() * VEH.thrust_coefficient_u
    # the LP in finer directions never finds less: a_lat0 is the worst direction's optimum
    for az in np.linspace(0, 2 * math.pi, 12, endpoint=False):
        d = np.array([math.cos(az), math.sin(az), 0.0])
        r = scipy.optimize.linprog(-(d @ G[:3]), A_eq=np.vstack((G[2], G[3:], np.array([-d[1], d[0], 0]) @ G[:3])),
                                   b_eq=[VEH.mass * VEH.gravity, 0, 0, 0, 0], bounds=[(VEH.u_min, VEH.u_max)] * 6)
        assert -r.fun / VEH.mass >= a0 - 1e-9
    # and it is achievable: at the worst direction (30 deg) the LP's u holds the weight with zero torque
    d = np.array([math.cos(math.pi / 6), math.sin(math.pi / 6), 0.0])
    r = scipy.optimize.linprog(-(d @ G[:3]), A_eq=np.vstack((G[2], G[3:], np.array([-d[1], d[0], 0]) @ G[:3])),
                               b_eq=[VEH.mass * VEH.gravity, 0, 0, 0, 0], bounds=[(VEH.u_min, VEH.u_max)] * 6)
    w = G @ r.x
    assert np.allclose(w[3:], 0.0, atol=1e-9) and w[2] == pytest.approx(VEH.mass * VEH.gravity)
    assert np.linalg.norm(w[:2]) / VEH.mass == pytest.approx(a0, rel=1e-6)
    g = VEH.gravity
    assert LIM.tilt == pytest.approx(math.radians(P.failsafe_tilt_max))      # the thrust does not bind
    assert LIM.accel_h == pytest.approx((g - LIM.accel_z) * math.tan(LIM.tilt))
    assert LIM.accel_h > 1.5 * a0
    # a tilt the thrust cannot hold (80 % of c_f sum G_fz u_max) is cut to the one it can
    lim = limits(tilt_max=math.radians(60.0), accel_z=5.0)
    thrust = VEH.thrust_coefficient_u * np.sum(VEH.allocation_matrix()[2]) * VEH.u_max
    assert VEH.mass * (g + 5.0) / math.cos(lim.tilt) == pytest.approx(0.8 * thrust)


# --------------------------------------------------------------------------- the 1D stop
@pytest.mark.parametrize("v0, a0", [(3.0, 0.0), (-2.5, 0.0), (2.0, 4.7), (2.0, -4.7), (-0.55, 4.7), (0.01, 0.0),
                                    (0.0, 1.0), (1.0, -3.0), (0.3, -0.9)])
def test_stop_profile_is_consistent_and_limited_and_ends_at_rest(v0, a0):
    A, J = 3.0, 20.0
    s = failsafe.StopProfile(0.5, v0, a0, A, J)
    t = np.arange(0.0, s.duration + 0.5, H)
    p, v, a, j, sn = s.at(t)
    assert p[0] == pytest.approx(0.5) and v[0] == pytest.approx(v0) and a[0] == pytest.approx(a0)
    assert np.allclose(np.gradient(p, H)[1:-1], v[1:-1], atol=1e-5)         # v = dp/dt
    assert np.allclose(np.gradient(v, H)[1:-1], a[1:-1], atol=1e-4)         # a = dv/dt
    assert np.allclose(np.gradient(a, H)[1:-1], j[1:-1], atol=J * 0.02)     # jerk = da/dt
    assert np.max(np.abs(j)) <= J * (1 + 1e-9)
    assert np.max(np.abs(a)) <= max(A, abs(a0)) + 1e-9
    assert np.allclose(np.gradient(j, H)[1:-1], sn[1:-1], atol=6.0 * J * 0.05)   # snap = djerk/dt
    assert np.max(np.abs(sn)) <= 6.0 * J * (1 + 1e-9)                         # the snap bound S = 6 J
    assert abs(j[0]) < 1e-9 and abs(sn[0]) < 1e-9                              # no step at the start
    assert abs(s.v_end) < 1e-6 and abs(v[-1]) < 1e-6 and a[-1] == 0.0 and p[-1] == pytest.approx(s.p_end)
    # the stop is monotone in velocity once the acceleration points the right way: no overshoot
    assert np.all(np.sign(v[-50:]) * np.sign(v0 or 1.0) >= 0.0) or abs(v0) < 0.05


# --------------------------------------------------------------------------- the braking reference
def plan_from(v0=(0.0, 3.0, 0.0), a0=(0.0, 0.0, 0.0), q0=(1.0, 0.0, 0.0, 0.0), omega0=(0.0, 0.0, 0.0), lim=LIM):
    return failsafe.BrakePlan(10.0, (1.0, 2.0, 1.5), v0, a0, np.array(q0, float), omega0, lim, VEH, H)


@pytest.mark.parametrize("case", ["3 m/s lateral", "decelerating, rolled", "diagonal, yawing"])
def test_braking_reference_is_consistent_limited_and_comes_to_rest(case):
    v0, a0, q0, w0 = {
        "3 m/s lateral": ((0.0, 3.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        "decelerating, rolled": ((0.0, -1.6, -0.4), (0.0, 3.0, 0.3), quat.from_euler_rpy(math.radians(-13.7), 0, 0.1),
                                 (0.1, 0.0, 0.0)),
        "diagonal, yawing": ((1.5, 2.0, 0.3), (1.0, -0.5, 0.0), quat.from_euler_rpy(0.05, -0.05, 2.0), (0, 0, 0.3)),
    }[case]
    plan = plan_from(v0, a0, q0, w0)
    t, p, v, a, q, w, wd, u = plan.arrays()
    # starts at the estimate (bumpless): p, v, a, attitude
    assert np.allclose(p[0], [1.0, 2.0, 1.5]) and np.allclose(v[0], v0) and np.allclose(a[0], a0)
    assert np.allclose(q[0], q0, atol=1e-12) or np.allclose(q[0], -np.asarray(q0), atol=1e-12)
    # consistent: v = dp/dt, a = dv/dt; the body rates are q's: q_dot = 1/2 q (x) [0, omega]
    assert np.max(np.abs(np.gradient(p, H, axis=0)[1:-2] - v[1:-2])) < 1e-5
    assert np.max(np.abs(np.gradient(v, H, axis=0)[1:-2] - a[1:-2])) < 1e-3
    qdot = np.gradient(q, H, axis=0)
    for k in range(1, len(t) - 2, 7):
        assert np.allclose(qdot[k], quat.kinematics(q[k], w[k]), atol=2e-3), k
    assert np.max(np.abs(np.gradient(w, H, axis=0)[2:-3] - wd[2:-3])) < 0.05
    # x2dot_ref of Sec. IV-D: the nominal model (2) at (q, omega, u) gives [a; omega_dot] exactly
    mi = ModelInverse(VEH)
    for k in range(0, len(t), 11):
        assert np.allclose(mi.acceleration(q[k], w[k], u[k]), np.r_[a[k], wd[k]], atol=1e-9)
    # limited: jerk per axis of the plan's frame (horizontal: <= J on each of e1, e2), tilt
    jerk = np.diff(a, axis=0) / H
    assert np.max(np.abs(jerk[:, 2])) <= LIM.jerk * 1.001
    assert np.max(np.linalg.norm(jerk[:, :2], axis=1)) <= math.sqrt(2) * LIM.jerk * 1.001
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1)))
    start_tilt = tilt[0]
    assert np.max(tilt[int(LIM.attitude_blend / H):]) <= P.failsafe_tilt_max + 1.0 + (case == "decelerating, rolled") * 1.0
    assert np.max(tilt) <= max(start_tilt, P.failsafe_tilt_max) + 1.5
    assert np.all(u >= VEH.u_min) and np.all(u <= VEH.u_max)                 # followable by the rotors
    # rest at the stop point: v = a = 0, level, yaw held, omega = 0, the hover input
    assert np.allclose(v[-1], 0.0, atol=1e-6) and np.allclose(a[-1], 0.0) and np.allclose(p[-1], plan.p_stop)
    assert tilt[-1] < 1e-6 and np.allclose(w[-1], 0.0) and np.allclose(u[-1], VEH.hover_input(), rtol=1e-6)
    yaw0, yaw1 = quat.to_euler_rpy(np.asarray(q0, float))[2], quat.to_euler_rpy(q[-1])[2]
    r0 = float((quat.to_rotation_matrix(np.asarray(q0, float)) @ np.asarray(w0, float))[2])
    # the yaw rate brought to zero (|psi_ddot| <= yaw_accel) within 0.5 s (two ramps of RAMP_MIN), then held
    assert plan._yaw.duration <= 0.5 + 1e-9 and yaw1 == pytest.approx(plan._yaw.p_end, abs=1e-9)
    assert abs(yaw1 - yaw0) <= abs(r0) * plan._yaw.duration
    assert np.max(np.abs(plan._yaw.at(t - plan.t0)[2])) <= LIM.yaw_accel + 1e-9
    # after the plan's end the reference stays at the stop point
    ps, qs, vs, ws, us, acc = plan.sample(plan.t0 + plan.duration + 5.0)
    assert np.allclose(ps, plan.p_stop) and np.allclose(vs, 0) and np.allclose(ws, 0) and np.allclose(acc, 0)


def test_braking_from_3_m_s_stops_as_fast_as_its_limits_allow():
    plan = plan_from()
    # the deceleration phase uses A_h: distance ~ v^2 / 2 A_h plus the jerk ramps
    d = plan.p_stop[1] - 2.0
    assert 9.0 / (2 * LIM.accel_h) < d < 9.0 / (2 * LIM.accel_h) + 3.0 * 0.5 and plan.stop_duration < 2.0
    # the horizontal deceleration A_h = (g - A_z) tan(tilt_max) at level flight: atan(A_h / g)
    assert plan.max_tilt == pytest.approx(math.atan(LIM.accel_h / VEH.gravity), abs=math.radians(0.3))


# --------------------------------------------------------------------------- closed loop (synthetic plant)
class LoseNmpc:
    """An InnerLoop whose horizons stop arriving in [t_lost, t_back)."""

    def __init__(self, loop, t_lost, t_back=math.inf, horizon=None):
        self.loop, self.t_lost, self.t_back, self.horizon = loop, t_lost, t_back, horizon

    def on_horizon(self, h):
        if self.t_lost <= h.t0 < self.t_back:
            return False
        return self.loop.on_horizon(self.horizon(h) if self.horizon else h)

    def __getattr__(self, name):
        return getattr(self.loop, name)


def dash(t: float, a: float = 1.0, v: float = 2.5, t0: float = 0.5):
    """p, v, a of a dash along y at 1 m height: rest, then a = 1 m/s^2 (level: within what the
    tilted rotors give without tilting, so the synthetic level horizons are followable) up to
    2.5 m/s at 3 s, then cruise."""
    t1 = t0 + v / a
    if t < t0:
        return np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)
    if t < t1:
        s = t - t0
        return np.array([0.0, 0.5 * a * s * s, 1.0]), np.array([0.0, a * s, 0.0]), np.array([0.0, a, 0.0])
    return (np.array([0.0, 0.5 * a * (t1 - t0) ** 2 + v * (t - t1), 1.0]), np.array([0.0, v, 0.0]), np.zeros(3))


def fly_lost(seconds, t_lost, t_back=math.inf, mismatch=None, horizon=None, **over):
    loop = InnerLoop(VEH, dataclasses.replace(P, **over))
    plant = TruthPlant(VEH.perturbed(mismatch or {"mass_scale": 1.03, "inertia_scale": 1.15}))
    sens = Sensors(plant, np.random.default_rng(1))
    des = dash
    rows = []
    for k, t, out in fly(LoseNmpc(loop, t_lost, t_back, horizon), VEH, plant, sens, des, int(seconds * 1000)):
        x = plant.x
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x[4] ** 2 + x[5] ** 2)))))
        rows.append((t, *x[0:3], *x[7:10], tilt, quat.to_euler_rpy(x[3:7])[2], out.holding_hover,
                     any(out.at_limit), out.status_message))
        assert np.all(np.isfinite(out.command_rad_s))
    return loop, rows


def test_nmpc_lost_at_speed_brakes_to_a_stop_and_holds():
    """Cruising at 2.5 m/s: the horizons stop at 3 s; the loop follows the last one to its end
    (failsafe_follow_time = 1 s), then brakes (tilt-limited) to rest and holds there."""
    loop, rows = fly_lost(6.5, 3.0)
    t = np.array([r[0] for r in rows])
    p = np.array([r[1:4] for r in rows])
    v = np.array([r[4:7] for r in rows])
    tilt = np.array([r[7] for r in rows])
    yaw = np.array([r[8] for r in rows])
    k = t >= 3.0
    brake_at = next(r[0] for r in rows if "braking from" in r[11])
    assert np.linalg.norm(v[np.searchsorted(t, brake_at)]) > 2.3              # lost at speed
    # the last horizon: t0 = 2.99 s, its last node 1 s later; the braking after it
    assert brake_at == pytest.approx(2.99 + 1.0 + 0.001, abs=1e-6)
    assert loop.counters["late_horizon_ticks"] == 3990 - 3091 + 1          # from node 1 + horizon_timeout
    assert loop.counters["brakes"] == 1 and loop.counters["brake_failures"] == 0
    assert loop.counters["hover_ticks"] == int(round((6.499 - brake_at) * 1000)) + 1   # to the last tick, 6.499 s
    speed = np.linalg.norm(v, axis=1)
    stopped = t[(speed < 0.1) & k]
    assert stopped.size and stopped[0] - brake_at < 1.2                        # stopped within 1.2 s (plan: 1.07 s)
    assert np.max(speed[t > stopped[0]]) < 0.3 and np.max(speed[t > 6.4]) < 0.1   # settles at rest
    assert np.max(tilt[k]) < P.failsafe_tilt_max + 10.0
    assert np.max(np.abs(yaw[k])) < math.radians(3.0)                          # yaw held
    stop = loop.supervisor.plan.p_stop
    assert np.max(np.linalg.norm(p[t > stopped[0]] - stop, axis=1)) < 0.1      # hover at the stop point
    assert np.linalg.norm(p[-1] - stop) < 0.05
    assert "holding hover at the stop point" in rows[-1][11]


def test_nmpc_back_after_the_stop_is_handed_back_and_tracked():
    loop, rows = fly_lost(7.0, 3.0, t_back=5.5)
    assert loop.counters["brakes"] == 1 and loop.counters["handbacks"] == 1
    hold = [r[0] for r in rows if r[9]]
    # the returning horizons are level: the hand-back after failsafe_handback_wait of them
    assert hold[-1] == pytest.approx(5.5 + P.failsafe_handback_wait - 0.001, abs=1e-6)
    assert not any(r[9] for r in rows if r[0] >= 5.5 + P.failsafe_handback_wait)
    tilt = np.array([r[7] for r in rows])
    assert np.max(tilt) < 45.0


def tilted(h):
    """The horizon h planning 50 deg of roll from node 5 on."""
    X = h.states.copy()
    X[5:, 3:7] = quat.from_euler_rpy(math.radians(50.0), 0.0, 0.0)
    return Horizon(h.t0, h.dt, X, h.inputs)


def test_a_returning_horizon_that_tilts_too_far_is_not_taken_and_counted():
    """A returning NMPC whose plan tilts beyond failsafe_handback_tilt: the loop keeps holding."""
    loop, rows = fly_lost(6.0, 3.0, t_back=5.5, horizon=lambda h: tilted(h) if h.t0 >= 5.5 else h)
    assert loop.counters["handbacks"] == 0 and loop.counters["handbacks_refused"] == 50
    assert all(r[9] for r in rows if r[0] >= 5.5)
    assert "failsafe_handback_tilt" in rows[-1][11]


def test_horizons_back_after_a_short_gap_pass_the_hand_back_gate():
    """A gap of 0.5 s (shorter than failsafe_follow_time: no braking): fresh horizons that tilt
    50 deg (more than failsafe_handback_tilt and than the horizon followed through the gap, by
    failsafe.GAP_TILT_MARGIN) are
    not taken: the loop brakes and holds (counted in gap_handbacks_refused); level ones are
    taken at once (without the gate any fresh horizon would be taken on its first tick)."""
    loop, rows = fly_lost(4.5, 3.0, t_back=3.5, horizon=lambda h: tilted(h) if h.t0 >= 3.5 else h)
    assert loop.counters["gap_handbacks_refused"] == 1 and loop.counters["brakes"] == 1
    assert loop.counters["handbacks"] == 0
    assert not any(r[9] for r in rows if 1.0 <= r[0] < 3.5) and all(r[9] for r in rows if r[0] >= 3.501)
    assert any("horizons back after a gap, but tilting 50 deg > 45 deg" in r[11] for r in rows)
    loop, rows = fly_lost(4.5, 3.0, t_back=3.5)
    assert loop.counters["gap_handbacks_refused"] == 0 and loop.counters["brakes"] == 0
    assert not any(r[9] for r in rows if r[0] >= 1.0)


def test_a_braking_the_vehicle_cannot_follow_is_logged_counted_and_replanned():
    """20 % more mass than the nominal model and a failure threshold of 2 cm: the position
    error from the braking reference passes it, so the braking fails (counted, said) and is
    re-planned from the current state; the QP at a bound for longer than the limit is one too."""
    loop, rows = fly_lost(5.0, 3.0, mismatch={"mass_scale": 1.2}, failsafe_max_error=0.02,
                          failsafe_saturation_time=0.001)
    assert loop.counters["brake_failures"] >= 1 and loop.counters["brakes"] >= 2
    said = [r[11] for r in rows if "braking failed" in r[11]]
    assert said and "re-planned from the current state" in said[0]
    assert loop.counters["brakes"] == 1 + len(said)
    loop, rows = fly_lost(5.0, 3.0, failsafe_max_error=100.0)
    assert loop.counters["brake_failures"] == 0 and loop.counters["brakes"] == 1


def test_failsafe_parameters_are_in_inner_yaml_and_checked():
    names = [n for n in dataclasses.asdict(P) if n.startswith("failsafe_")]
    assert len(names) == 12
    for bad, words in (({"failsafe_tilt_max": 0.0}, ["failsafe_tilt_max", "(0.0"]),
                       ({"failsafe_jerk": -1.0}, ["failsafe_jerk"]),
                       ({"failsafe_follow_time": 11.0}, ["failsafe_follow_time", "10.0"])):
        with pytest.raises(ValueError) as e:
            inner_params_from_dict(bad)
        for w in words:
            assert w in str(e.value)


def test_hover_kill_brakes_from_rest_without_a_bump():
    """Lost in hover: the plan from (almost) rest is a hold at the current point: no step in nu."""
    des = lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))  # noqa: E731
    loop = InnerLoop(VEH, P)
    plant = TruthPlant(VEH)
    sens = Sensors(plant, np.random.default_rng(2))
    nus = []
    for k, t, out in fly(LoseNmpc(loop, 1.5), VEH, plant, sens, des, 3000):
        nus.append(out.nu)
    nus = np.array(nus)
    assert loop.counters["brakes"] == 1
    # the largest change of nu from one tick to the next: no larger with the failsafe than in
    # the hover before it (mocap corrections every 5 ms make those)
    before = np.max(np.abs(np.diff(nus[500:1500], axis=0)), axis=0)
    after = np.max(np.abs(np.diff(nus[1500:], axis=0)), axis=0)
    assert np.all(after <= 1.5 * before + 0.05), (before, after)
    assert np.linalg.norm(plant.x[0:3] - [0, 0, 1]) < 0.02


def test_the_hand_back_blend_is_consistent():
    """failsafe.blend (failsafe_handback_time > 0): from a hold to a reference moving at 1 m/s,
    the blended v is dp/dt and the blended x2dot_ref's linear part dv/dt; it starts at the hold
    and ends at the moving reference."""
    T = 0.3
    q_a = tuple(quat.from_euler_rpy(0.0, 0.0, 0.2).tolist())
    q_b = tuple(quat.from_euler_rpy(0.1, 0.0, 0.2).tolist())
    hold = ((0.0, 0.0, 1.0), q_a, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), VEH.hover_input(), [0.0] * 6)

    def moving(tau):
        return ((0.0, 0.5 + tau, 1.0), q_b, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0), VEH.hover_input(), [0.0] * 6)
    h = 1e-4
    taus = np.arange(0.0, T + 1e-9, h)
    out = [failsafe.blend(hold, moving(tau), tau, T) for tau in taus]
    p = np.array([o[0] for o in out]); v = np.array([o[2] for o in out]); acc = np.array([o[5] for o in out])
    assert np.allclose(p[0], hold[0]) and np.allclose(v[0], 0.0) and np.allclose(out[0][1], q_a)
    assert np.allclose(p[-1], moving(T)[0]) and np.allclose(v[-1], (0.0, 1.0, 0.0)) and np.allclose(out[-1][1], q_b)
    assert np.allclose(np.gradient(p, h, axis=0)[1:-1], v[1:-1], atol=1e-5)
    assert np.allclose(np.gradient(v, h, axis=0)[1:-1], acc[1:-1, :3], atol=1e-3)
    w = np.array([o[3] for o in out])
    assert np.allclose(np.gradient(w, h, axis=0)[1:-1], acc[1:-1, 3:], atol=1e-3)     # omega_dot = d omega / dt
