"""Sensor models: IMU, motion capture, rotor-speed telemetry, and their plumbing.

Every sensor samples the true state every ``period_ticks`` physics ticks, adds its
noise and bias, stamps the sample with the time it represents (t_meas) and hands it
out ``latency`` later (the first tick with t >= t_meas + latency; `DelayLine`).

Noise comes from one numpy Generator per sensor (spawned from the run's seed, so
turning one sensor's noise off never changes another's); standard-normal draws are
made in blocks of `NoiseSource.BLOCK` rows so the per-tick cost is one row.

Per-tick arithmetic on 3- and 6-vectors runs on Python floats, element by element in the
order of the equations below (each + and * one IEEE rounding, as numpy's would be: the
same bits); numpy only where a sum over an axis is (the vibration's product), whose
rounding is the BLAS kernel's.  A numpy call on six numbers costs ~1 us, several times
that in the running graph; the samples are float sequences.

IMU (1 kHz), for body specific force f = R^T (a + g e_z) and rate omega:
    f_meas     = f + b_a + sigma_a n_a + vib_a          b_a += sigma_ba sqrt(T) n
    omega_meas = omega + b_g + sigma_g n_g + vib_g      b_g += sigma_bg sqrt(T) n
(T the IMU period, n ~ N(0, I) white).  Optional vibration from rotor imbalance:
    vib_axis = A / n_p * sum_i (w_i / w_max)^2 sin(theta_i + psi_axis,i),  theta_i' = w_i,
with fixed random phases psi.  Mocap (200 Hz): p + sigma_p n, q (x) exp(sigma_q n / 2)
(rotation-vector noise in the body frame).  Rotor speeds: w + sigma_w n.
"""
from __future__ import annotations

import collections
import math

import numpy as np


class NoiseSource:
    """Standard-normal vectors of fixed width, drawn in blocks, handed out as lists of floats."""

    BLOCK = 1024

    def __init__(self, rng: np.random.Generator, width: int, enabled: bool = True):
        self.rng = rng
        self.width = width
        self.enabled = enabled
        self._buf = np.zeros((self.BLOCK, width))
        self._zeros = [0.0] * width
        self._i = self.BLOCK

    def next(self) -> list:
        """A row of N(0, 1) draws as `width` floats (the zeros row when disabled: do not modify it)."""
        if not self.enabled:
            return self._zeros
        if self._i >= self.BLOCK:
            self.rng.standard_normal(out=self._buf)
            self._i = 0
        row = self._buf[self._i].tolist()
        self._i += 1
        return row


class DelayLine:
    """Holds samples until their delivery tick: k_deliver = k_meas + ceil(latency / dt)."""

    def __init__(self, latency: float, dt: float):
        self.delay_ticks = int(math.ceil(latency / dt - 1e-9)) if latency > 0.0 else 0
        self._queue: collections.deque = collections.deque()

    def clear(self) -> None:
        self._queue.clear()

    def push(self, tick: int, sample):
        """Store a sample measured at `tick`; returns it at once if the delay is zero."""
        if self.delay_ticks == 0:
            return sample
        self._queue.append((tick + self.delay_ticks, sample))
        return None

    def pop(self, tick: int):
        """The oldest sample due at `tick` (or None)."""
        q = self._queue
        if q and q[0][0] <= tick:
            return q.popleft()[1]
        return None


class Imu:
    """Accelerometer + gyro at the `imu` site (MuJoCo sensors give the exact values)."""

    def __init__(self, p, dt: float, rng: np.random.Generator, noise_enabled: bool, n_rotors: int,
                 speed_max: float):
        self.p = p
        self.period_ticks = int(round(1.0 / (p.rate * dt)))
        T = self.period_ticks * dt
        self.dt = dt
        on = noise_enabled
        self.white_std = (np.array([p.accel_noise_std] * 3 + [p.gyro_noise_std] * 3) * on).tolist()
        self.bias_step_std = (np.array([p.accel_bias_random_walk] * 3 + [p.gyro_bias_random_walk] * 3) *
                              math.sqrt(T) * on).tolist()
        self.bias0 = (np.array(list(p.accel_bias) + list(p.gyro_bias)) * on).tolist()
        self.bias = list(self.bias0)
        self.noise = NoiseSource(rng, 12, enabled=on and bool(any(self.white_std) or any(self.bias_step_std)))
        self.vibration = on and (p.vibration_accel_amplitude > 0.0 or p.vibration_gyro_amplitude > 0.0)
        self.vib_amp = (np.array([p.vibration_accel_amplitude] * 3 + [p.vibration_gyro_amplitude] * 3) /
                        n_rotors).tolist()
        self.vib_phase_offset = rng.uniform(0.0, 2.0 * math.pi, size=(6, n_rotors))
        self.rotor_angle = np.zeros(n_rotors)
        self.inv_wmax2 = 1.0 / (speed_max * speed_max)
        self.delay = DelayLine(p.latency, dt)
        self._n2 = np.zeros(n_rotors)
        self._sin = np.zeros((6, n_rotors))
        self._vib = np.zeros(6)

    def reset(self) -> None:
        self.bias = list(self.bias0)
        self.rotor_angle[:] = 0.0

    def advance_rotors(self, w: np.ndarray) -> None:
        """Rotor angles for the vibration model: theta += w dt (every tick)."""
        if self.vibration:
            self.rotor_angle += w * self.dt

    def measure(self, true6, w: np.ndarray) -> list:
        """[f(3), omega(3)] measured (a fresh list of floats) from the exact [f, omega] (6 floats)
        at rotor speeds w (array, for the vibration)."""
        n = self.noise.next()
        out = [s * x + t + b for s, x, t, b in zip(self.white_std, n, true6, self.bias)]
        if self.vibration:
            np.multiply(w, w, out=self._n2)
            self._n2 *= self.inv_wmax2
            np.add(self.rotor_angle, self.vib_phase_offset, out=self._sin)
            np.sin(self._sin, out=self._sin)
            vib = np.matmul(self._sin, self._n2, out=self._vib).tolist()
            out = [o + a * v for o, a, v in zip(out, self.vib_amp, vib)]
        self.bias = [b + s * x for b, s, x in zip(self.bias, self.bias_step_std, n[6:])]
        return out


class Mocap:
    """Motion-capture pose of the body (geometric) frame: position and quaternion [w,x,y,z]."""

    def __init__(self, p, dt: float, rng: np.random.Generator, noise_enabled: bool):
        self.period_ticks = int(round(1.0 / (p.rate * dt)))
        self.pos_std = p.position_noise_std * noise_enabled
        self.att_std = p.attitude_noise_std * noise_enabled
        self.noise = NoiseSource(rng, 6, enabled=bool(noise_enabled and (self.pos_std > 0 or self.att_std > 0)))
        self.delay = DelayLine(p.latency, dt)

    def measure(self, pos, q) -> tuple[tuple, tuple]:
        """(position, quaternion wxyz) measured, float tuples, from the true ones (floats)."""
        n = self.noise.next()
        s = self.pos_std
        p_meas = (pos[0] + s * n[0], pos[1] + s * n[1], pos[2] + s * n[2])
        if self.att_std > 0.0:
            # q (x) dq, dq = [1, delta/2] normalised, delta ~ N(0, sigma^2 I) (body-frame rotation vector)
            h = 0.5 * self.att_std
            dx, dy, dz = h * n[3], h * n[4], h * n[5]
            dw = 1.0
            w, x, y, z = q
            qm = np.array([w * dw - x * dx - y * dy - z * dz,
                           w * dx + x * dw + y * dz - z * dy,
                           w * dy - x * dz + y * dw + z * dx,
                           w * dz + x * dy - y * dx + z * dw])
            qm /= math.sqrt(qm @ qm)
            return p_meas, tuple(qm.tolist())
        return p_meas, tuple(q)


class RotorSpeedSensor:
    """ESC rotor-speed telemetry: w + sigma n at a lower rate."""

    def __init__(self, p, dt: float, rng: np.random.Generator, noise_enabled: bool, n_rotors: int):
        self.period_ticks = int(round(1.0 / (p.rate * dt)))
        self.std = p.noise_std * noise_enabled
        self.noise = NoiseSource(rng, n_rotors, enabled=bool(noise_enabled and self.std > 0))
        self.delay = DelayLine(p.latency, dt)

    def measure(self, w) -> tuple:
        """w + sigma n, floats in and out."""
        s = self.std
        return tuple([wi + s * x for wi, x in zip(w, self.noise.next())])


__all__ = ["NoiseSource", "DelayLine", "Imu", "Mocap", "RotorSpeedSensor"]
