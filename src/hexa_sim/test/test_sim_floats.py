"""The simulator's per-tick arithmetic on Python floats against the numpy forms of the
same equations it replaced, bit for bit: an element-wise + or * rounds once either way, so any
change of the order of operations (or a lost term) shows here as a differing bit, long before a
flight's metrics would move.  The numpy forms below are the oracle (slow: ~1 us per call)."""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import pytest

from tdcqp_core.vehicle import load_vehicle
from hexa_sim.disturbances import Wind
from hexa_sim.params import default_sim_params
from hexa_sim.sensors import Imu, NoiseSource, RotorSpeedSensor
from hexa_sim.sim import HexaSim

VEH = load_vehicle()


def _bits(x) -> bytes:
    return np.asarray(x, dtype=float).tobytes()


def test_motor_step_is_the_numpy_form_bit_for_bit():
    """Step 1 of HexaSim (module docstring): clip to [w_min, w_max(t)] (battery sag), the
    first-order lag with the spin-up / spin-down gain, the ESC slew limit, after the command
    delay; thrust c_f w^2 into MuJoCo's ctrl."""
    p = default_sim_params()
    p = dataclasses.replace(p, esc=dataclasses.replace(p.esc, max_acceleration=4000.0, command_delay=0.003,
                                                       battery_sag_per_minute=3.0))
    sim = HexaSim(VEH, p, seed=0)
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=sim.hover_rotor_speeds())
    pose = sim.data.qpos.copy()           # put back after every tick: random commands would tumble it
    rng = np.random.default_rng(7)
    lo, hi = sim.speed_min, sim.speed_max
    w = sim.w.copy()
    queue = collections.deque([w.copy() for _ in range(3)])
    slew = 4000.0 * sim.dt
    up, down = np.full(6, sim.motor_alpha_up), np.full(6, sim.motor_alpha_down)
    for k in range(3000):
        cmd = rng.uniform(0.5 * lo, 1.2 * hi, size=6)
        sim.step(cmd)
        sim.data.qpos[:], sim.data.qvel[:] = pose, 0.0
        queue.append(cmd.copy())
        c = queue.popleft()
        w_max = hi * max(0.0, 1.0 - 3.0 / 60.0 * k * sim.dt)
        c = np.minimum(np.maximum(c, lo), w_max) - w
        c *= np.where(c < 0.0, down, up)
        w += np.clip(c, -slew, slew)
        assert _bits(sim.w) == _bits(w), f"tick {k}"
        assert _bits(sim.data.ctrl) == _bits(w * w * sim.cf), f"tick {k}"
    assert not sim.crashed and w.max() < 0.96 * hi      # the sag did cut the top speed (the test covers it)


def test_imu_sample_is_the_numpy_form_bit_for_bit():
    """f_meas = f + b + sigma n + vib, b += sigma_b sqrt(T) n (sensors.py), over more than one
    block of noise draws, vibration and rotor angles included."""
    p = dataclasses.replace(default_sim_params().imu, vibration_accel_amplitude=2.0, vibration_gyro_amplitude=0.05,
                            accel_bias=(0.05, -0.04, 0.08), gyro_bias=(0.003, -0.002, 0.004))
    dt, n_rot, w_max = 0.001, 6, VEH.speed_max
    imu = Imu(p, dt, np.random.default_rng(3), True, n_rot, w_max)
    ref = np.random.default_rng(3)
    phase = ref.uniform(0.0, 2.0 * math.pi, size=(6, n_rot))
    white = np.array([p.accel_noise_std] * 3 + [p.gyro_noise_std] * 3)
    walk = np.array([p.accel_bias_random_walk] * 3 + [p.gyro_bias_random_walk] * 3) * math.sqrt(dt)
    amp = np.array([p.vibration_accel_amplitude] * 3 + [p.vibration_gyro_amplitude] * 3) / n_rot
    bias = np.array(list(p.accel_bias) + list(p.gyro_bias))
    angle = np.zeros(n_rot)
    draws = np.empty((0, 12))
    rng = np.random.default_rng(11)
    for k in range(2 * NoiseSource.BLOCK + 10):
        if k % NoiseSource.BLOCK == 0:
            draws = ref.standard_normal((NoiseSource.BLOCK, 12))
        n = draws[k % NoiseSource.BLOCK]
        w = rng.uniform(100.0, w_max, size=n_rot)
        true6 = rng.normal(size=6) + [0.0, 0.0, 9.81, 0.0, 0.0, 0.0]
        imu.advance_rotors(w)
        angle += w * dt
        got = imu.measure(true6.tolist(), w)
        want = white * n[:6] + true6 + bias + amp * (np.sin(angle + phase) @ ((w * w) * (1.0 / (w_max * w_max))))
        bias += walk * n[6:]
        assert _bits(got) == _bits(want), f"sample {k}"
    assert np.any(bias != np.array(list(p.accel_bias) + list(p.gyro_bias)))   # the walk moved


def test_rotor_speed_sensor_is_the_numpy_form_bit_for_bit():
    p = default_sim_params().rotor_sensor
    sensor = RotorSpeedSensor(p, 0.001, np.random.default_rng(5), True, 6)
    ref = np.random.default_rng(5).standard_normal((NoiseSource.BLOCK, 6))
    w = np.linspace(100.0, 450.0, 6)
    for k in range(50):
        assert _bits(sensor.measure(w.tolist())) == _bits(w + p.noise_std * ref[k])


def test_wind_is_the_numpy_form_bit_for_bit():
    """Ornstein-Uhlenbeck turbulence n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi_k from its
    stationary start, and the drag F = k_d (v_mean + n_v - v) (disturbances.py)."""
    p = dataclasses.replace(default_sim_params().wind, velocity=(1.0, -0.5, 0.2), turbulence_std=0.3, torque_std=0.02,
                            drag_coefficient=0.3)
    dt = 0.001
    wind = Wind(p, dt, np.random.default_rng(9))
    ref = np.random.default_rng(9)
    std = np.array([p.turbulence_std] * 3 + [p.torque_std] * 3)
    a = math.exp(-dt / p.turbulence_time_constant)
    gain = std * math.sqrt(1.0 - a * a)
    s = std * ref.standard_normal(6)
    rng = np.random.default_rng(1)
    for k in range(NoiseSource.BLOCK + 10):
        if k % NoiseSource.BLOCK == 0:
            draws = ref.standard_normal((NoiseSource.BLOCK, 6))
        v = rng.normal(size=3)
        got = wind.advance(v.tolist())
        s = s * a + gain * draws[k % NoiseSource.BLOCK]
        want = np.concatenate(((np.array(p.velocity) + s[:3] - v) * p.drag_coefficient, s[3:]))
        assert _bits(got) == _bits(want), f"tick {k}"
        assert _bits(wind.wind_velocity()) == _bits(np.array(p.velocity) + s[:3])


def _outputs(o) -> tuple:
    """Every value of a SimOutputs as bytes (None as b'-')."""
    fields = []
    for f in (o.imu, o.mocap, o.rotor_speeds, o.ground_truth):
        fields.append(b"-" if f is None else b"".join(_bits(x) for x in f))
    return (o.time, o.crashed, *fields)


def test_the_tick_in_two_parts_is_the_tick():
    """step_imu + finish_step (sim_node's realtime loop: the IMU sample out in between) gives
    what step gives, tick for tick, through a crash; a tick left unfinished is refused."""
    p = default_sim_params()
    p = dataclasses.replace(p, imu=dataclasses.replace(p.imu, vibration_accel_amplitude=2.0),
                            aero=dataclasses.replace(p.aero, rotor_drag_coefficient=3e-4))
    one, two = HexaSim(VEH, p, seed=4), HexaSim(VEH, p, seed=4)
    hover, flip = one.hover_rotor_speeds(), np.array([VEH.speed_max] * 3 + [VEH.speed_min] * 3)
    for sim in (one, two):
        sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=hover)
    for k in range(800):
        cmd = hover if k < 300 else flip          # hover, then a flip: a crash ("tilt beyond")
        a = one.step(cmd)
        b = two.step_imu(cmd)
        assert b.mocap is None and b.ground_truth is None or two.crashed
        b = two.finish_step(b)
        assert _outputs(a) == _outputs(b), f"tick {k}"
    assert one.crashed and two.crashed and one.crash_reason == two.crash_reason
    two.reset()
    two.step_imu(cmd)
    with pytest.raises(RuntimeError):
        two.step_imu(cmd)
