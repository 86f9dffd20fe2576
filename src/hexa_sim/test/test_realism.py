"""The simulator's realism against physics: IMU vibration at the rotor frequencies (a hovering
vehicle still averages +g), rotor drag (opposes the air velocity, linear in it), the ESC's slew
limit, command transport delay and battery sag, and the NMPC latency d of the inner loop."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import load_vehicle
from hexa_sim.params import default_sim_params
from hexa_sim.sim import HexaSim
from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import default_inner_params
from tdcqp_inner.synthetic import feedforward_horizon

VEH = load_vehicle()


def _params(**groups):
    """Default sim params, no drag, the white noise and bias walks off, the given groups replaced."""
    p = default_sim_params()
    p = dataclasses.replace(p, wind=dataclasses.replace(p.wind, drag_coefficient=0.0),
                            imu=dataclasses.replace(p.imu, accel_noise_std=0.0, gyro_noise_std=0.0,
                                                    accel_bias_random_walk=0.0, gyro_bias_random_walk=0.0),
                            mocap=dataclasses.replace(p.mocap, position_noise_std=0.0, attitude_noise_std=0.0),
                            rotor_sensor=dataclasses.replace(p.rotor_sensor, noise_std=0.0))
    for name, kw in groups.items():
        p = dataclasses.replace(p, **{name: dataclasses.replace(getattr(p, name), **kw)})
    return p


def _hovering(p, seed=0):
    sim = HexaSim(VEH, p, seed=seed)
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=sim.hover_rotor_speeds())
    return sim


# ------------------------------------------------------------------ IMU vibration
def test_vibration_at_the_rotor_frequency_averages_to_g():
    sim = _hovering(_params(imu={"vibration_accel_amplitude": 3.0, "vibration_gyro_amplitude": 0.3}))
    w = sim.hover_rotor_speeds()
    f = np.array([sim.step(w).imu[1] for _ in range(2000)])
    g = sim.gravity
    assert np.std(f[:, 0]) > 0.05 and np.std(f[:, 2]) > 0.05        # the vibration is there (white noise off)
    assert np.mean(f, axis=0) == pytest.approx([0.0, 0.0, g], abs=0.01)   # and averages to +g (hover)
    spec = np.abs(np.fft.rfft(f[:, 0] - f[:, 0].mean()))
    freqs = np.fft.rfftfreq(f.shape[0], sim.dt)
    assert freqs[np.argmax(spec)] == pytest.approx(w[0] / (2 * math.pi), abs=1.0)   # at the rotor rate (1/rev)


# ------------------------------------------------------------------ rotor drag
@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.6, -0.8, 0.0)])
def test_rotor_drag_opposes_the_air_velocity_and_is_linear_in_it(direction):
    k = 3e-4
    sim = _hovering(_params(aero={"rotor_drag_coefficient": k}))
    d = np.asarray(direction)
    forces = []
    for speed in (0.5, 1.0, 2.0):
        sim._qvel[:3] = speed * d
        F, tau = sim.rotor_drag_body()
        forces.append(F)
    f1 = forces[1]
    assert f1 @ d < 0.0                                              # opposes the motion
    h = f1 - (f1 @ d) * d
    assert np.linalg.norm(h[:2]) < 0.1 * abs(f1 @ d)                 # mostly straight against it
    assert forces[0] == pytest.approx(0.5 * f1, rel=1e-9)            # linear in the speed
    assert forces[2] == pytest.approx(2.0 * f1, rel=1e-9)
    # the size: sum_i k w_i |v_perp,i| ~ n k w_hover v (tilt 20 deg: cos^2 for the in-plane part)
    assert abs(f1 @ d) == pytest.approx(6 * k * sim.w[0] * 1.0, rel=0.1)


def test_rotor_drag_on_the_air_velocity_and_from_rotation():
    k = 3e-4
    sim = _hovering(_params(aero={"rotor_drag_coefficient": k}, wind={"velocity": (1.0, 0.0, 0.0)}))
    F, _ = sim.rotor_drag_body()
    assert F[0] > 0.0                    # still vehicle in a wind: pushed downwind
    sim = _hovering(_params(aero={"rotor_drag_coefficient": k}))
    sim._qvel[5] = 2.0                               # yaw rate: every hub moves sideways
    F, tau = sim.rotor_drag_body()
    assert np.linalg.norm(F) < 1e-9      # symmetric: no net force
    assert tau[2] < 0.0                              # but a torque against the rotation



def test_rotor_drag_wrench_equals_the_sum_over_rotors():
    """The one-product form in HexaSim against the per-rotor sum it stands for:
    F_i = -k w_i P_i v_i, v_i = R^T (v - v_wind) + omega x h_i, tau = sum_i c_i x F_i."""
    k = 3e-4
    sim = _hovering(_params(aero={"rotor_drag_coefficient": k}, wind={"velocity": (0.4, -0.2, 0.1)}))
    rng = np.random.default_rng(3)
    vt = sim.vehicle_true
    hubs_com, axes = vt.rotor_positions(), vt.thrust_axes()
    hubs = hubs_com + vt.com_offset
    for _ in range(5):
        sim._qvel[:] = rng.normal(size=6)
        q = rng.normal(size=4)
        sim._qpos[3:] = q / np.linalg.norm(q)
        sim.w[:] = rng.uniform(300.0, 900.0, size=sim.n_rotors)
        R = quat.to_rotation_matrix(sim._qpos[3:])
        v_i = (R.T @ (sim._qvel[:3] - sim.wind.wind_velocity()))[None, :] + np.cross(sim._qvel[3:], hubs)
        v_i -= np.sum(v_i * axes, axis=1)[:, None] * axes
        F_i = -k * sim.w[:, None] * v_i
        F, tau = sim.rotor_drag_body()
        assert F == pytest.approx(F_i.sum(axis=0), rel=1e-12, abs=1e-15)
        assert tau == pytest.approx(np.cross(hubs_com, F_i).sum(axis=0), rel=1e-12, abs=1e-15)

def test_rotor_drag_slows_a_drifting_vehicle():
    p = _params(aero={"rotor_drag_coefficient": 3e-4})
    for k_on in (False, True):
        sim = _hovering(p if k_on else _params())
        sim._qvel[:3] = (1.0, 0.0, 0.0)
        w = sim.hover_rotor_speeds()
        for _ in range(500):
            sim.step(w)
        v = sim.state()[2][0]
        if k_on:
            assert v < v_free - 0.05                 # decelerated: ~ n k w / m = 0.19 1/s
        else:
            v_free = v


# ------------------------------------------------------------------ ESC
def test_esc_slew_limit():
    a = 2000.0
    sim = _hovering(_params(esc={"max_acceleration": a}))
    w0 = sim.rotor_speeds
    sim.step(np.full(6, sim.speed_max))
    dw = sim.rotor_speeds - w0
    assert dw == pytest.approx(np.full(6, a * sim.dt))               # the limit, not the lag's 1/tau step
    free = _hovering(_params())
    free.step(np.full(6, free.speed_max))
    assert np.all(free.rotor_speeds - w0 > 2 * a * sim.dt)           # the lag alone would be faster


def test_esc_command_delay():
    sim = _hovering(_params(esc={"command_delay": 0.003}))
    w0 = sim.rotor_speeds
    target = np.full(6, sim.speed_max)
    seen = []
    for _ in range(5):
        sim.step(target)
        seen.append(np.all(sim.rotor_speeds > w0 + 1.0))
    assert seen == [False, False, False, True, True]                 # 3 ticks of transport delay


def test_battery_sag_lowers_the_top_speed():
    sag = 0.3                                                         # per minute (exaggerated, for the test)
    sim = HexaSim(VEH, _params(esc={"battery_sag_per_minute": sag}), seed=0)
    sim.reset()                                                       # on the ground: full command, it lifts
    for _ in range(1000):
        sim.step(np.full(6, sim.speed_max))
    w_top = sim.speed_max * (1 - sag * 1.0 / 60.0)
    assert sim.rotor_speeds == pytest.approx(np.full(6, w_top), rel=1e-3)
    assert np.all(sim.rotor_speeds < sim.speed_max * 0.996)


def test_realism_off_is_the_old_simulator_bit_for_bit():
    p0 = _params()
    p1 = _params(esc={"max_acceleration": 0.0, "command_delay": 0.0, "battery_sag_per_minute": 0.0},
                 aero={"rotor_drag_coefficient": 0.0})
    a, b = _hovering(p0), _hovering(p1)
    cmd = np.linspace(300.0, 400.0, 6)
    for _ in range(200):
        a.step(cmd)
        b.step(cmd)
    assert np.array_equal(a.state()[0], b.state()[0])


# ------------------------------------------------------------------ NMPC latency
def _loop(latency):
    return InnerLoop(VEH, dataclasses.replace(default_inner_params(), inner_mode="tdc", horizon_latency=latency))


def test_nmpc_latency_delays_the_horizon_by_d_ticks():
    """Three open-loop inner loops fed the same IMU / mocap: one never gets the second horizon,
    one gets it without latency, one with d = 3 ticks.  The delayed loop's command equals the
    first one's for exactly d ticks after the horizon's stamp, then the second's pattern."""
    d = 3
    here = lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))          # noqa: E731
    there = lambda t: (np.array([0.0, 0.3, 1.0]), np.zeros(3), np.zeros(3))         # noqa: E731
    loops = {"none": _loop(0.0), "now": _loop(0.0), "late": _loop(d * 1e-3)}
    q = np.array([1.0, 0.0, 0.0, 0.0])
    f = np.array([0.0, 0.0, VEH.gravity])
    cmds = {k: [] for k in loops}
    ages = {k: [] for k in loops}
    for k in range(40):
        t = k * 1e-3
        for name, lp in loops.items():
            lp.on_imu(t, f, np.zeros(3))
            if k % 5 == 0:
                lp.on_mocap(t, np.array([0.0, 0.0, 1.0]), q)
            if k == 0:
                lp.on_horizon(feedforward_horizon(VEH, t, here))
            if k == 20 and name != "none":
                lp.on_horizon(feedforward_horizon(VEH, t, there))
            out = lp.step(t)
            cmds[name].append(out.command_rad_s.copy())
            ages[name].append(float(out.horizon_age))
    c = {k: np.array(v) for k, v in cmds.items()}
    # the first horizon too is in use from t0 + d on only (before it: no horizon, no age)
    assert not np.isfinite(ages["late"][:d]).any() and ages["late"][d] == pytest.approx(d * 1e-3)
    assert ages["now"][0] == 0.0
    assert np.array_equal(c["late"][20:20 + d], c["none"][20:20 + d])      # the new horizon not yet in use
    assert not np.allclose(c["now"][20], c["none"][20])                    # no latency: used at once
    assert not np.allclose(c["late"][20 + d], c["none"][20 + d])           # d ticks later: in use
    assert loops["late"].counters["horizons"] == loops["now"].counters["horizons"] == 2


def test_nmpc_latency_rejects_an_invalid_horizon_when_it_is_due():
    """With the latency a horizon is checked and its interpolator made when it comes; one that is
    not valid (a NaN node) is still rejected at its due tick t0 + d, counted and said there, and
    the loop keeps the horizon it had."""
    d = 3
    here = lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))          # noqa: E731
    lp = _loop(d * 1e-3)
    q, f = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, VEH.gravity])
    msgs = []
    for k in range(20):
        t = k * 1e-3
        lp.on_imu(t, f, np.zeros(3))
        if k % 5 == 0:
            lp.on_mocap(t, np.array([0.0, 0.0, 1.0]), q)
        if k in (0, 10):
            h = feedforward_horizon(VEH, t, here)
            if k == 10:
                h.states[4, 2] = np.nan
            assert lp.on_horizon(h)                                 # queued either way
        out = lp.step(t)
        msgs.append(out.status_message)
        if k == 10 + d - 1:
            assert lp.counters["horizons_rejected"] == 0            # not yet due
    assert lp.counters["horizons"] == 1 and lp.counters["horizons_rejected"] == 1
    assert "horizon rejected" in msgs[10 + d] and not any("horizon rejected" in m for m in msgs[:10 + d])
    assert out.horizon_age == pytest.approx(19e-3)                  # still the horizon stamped 0
