"""Wind, turbulence and air drag acting on the vehicle's CoM (world frame).

    F = k_d (v_wind - v),   v_wind = v_mean + n_v,   tau = n_tau
    n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi_k,   a = exp(-dt / T),   xi ~ N(0, I)

n_v, n_tau are first-order Gauss-Markov (Ornstein-Uhlenbeck) processes with stationary
std sigma (turbulence_std, torque_std) and correlation time T; they start from their
stationary distribution.  With k_d > 0 and no wind this is plain linear air drag.
Per tick on Python floats (sensors.py: the same roundings as numpy's, without its per-call cost).
"""
from __future__ import annotations

import math

import numpy as np

from hexa_sim.sensors import NoiseSource


class Wind:
    def __init__(self, p, dt: float, rng: np.random.Generator):
        self.p = p
        self.mean = [float(x) for x in p.velocity]
        self.k_d = p.drag_coefficient
        a = math.exp(-dt / p.turbulence_time_constant)
        self.a = a
        self.gain = (np.array([p.turbulence_std] * 3 + [p.torque_std] * 3) * math.sqrt(1.0 - a * a)).tolist()
        self.std = np.array([p.turbulence_std] * 3 + [p.torque_std] * 3)
        self.turbulent = bool(np.any(self.std > 0.0))
        self.active = self.turbulent or self.k_d > 0.0
        self.rng = rng
        self.noise = NoiseSource(rng, 6, enabled=self.turbulent)
        self.state = [0.0] * 6          # [n_v (3), n_tau (3)]
        self.reset()

    def reset(self) -> None:
        self.state = (self.std * self.rng.standard_normal(6)).tolist() if self.turbulent else [0.0] * 6

    def velocity(self) -> list:
        """The wind's velocity v_mean + n_v (world, 3 floats)."""
        m, s = self.mean, self.state
        return [m[0] + s[0], m[1] + s[1], m[2] + s[2]]

    def wind_velocity(self) -> np.ndarray:
        return np.array(self.velocity())

    def advance(self, v_world) -> list:
        """Advance the turbulence one tick; the wrench [F; tau] (world, 6 floats) on the body
        moving at v_world (3 floats)."""
        s = self.state
        if self.turbulent:
            a = self.a
            s = self.state = [x * a + g * n for x, g, n in zip(s, self.gain, self.noise.next())]
        m, k = self.mean, self.k_d
        return [(m[0] + s[0] - v_world[0]) * k, (m[1] + s[1] - v_world[1]) * k, (m[2] + s[2] - v_world[2]) * k,
                s[3], s[4], s[5]]

    def apply(self, v_world, xfrc: np.ndarray) -> None:
        """Advance the turbulence one tick and write [F; tau] (world) into xfrc (6,)."""
        xfrc[:] = self.advance(v_world)


__all__ = ["Wind"]
