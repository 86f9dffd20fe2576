"""Wind, turbulence and air drag acting on the vehicle's CoM (world frame).

    F = k_d (v_wind - v),   v_wind = v_mean + n_v,   tau = n_tau
    n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi_k,   a = exp(-dt / T),   xi ~ N(0, I)

n_v, n_tau are first-order Gauss-Markov (Ornstein-Uhlenbeck) processes with stationary
std sigma (turbulence_std, torque_std) and correlation time T; they start from their
stationary distribution.  With k_d > 0 and no wind this is plain linear air drag.
"""
from __future__ import annotations

import math

import numpy as np

from hexa_sim.sensors import NoiseSource


class Wind:
    def __init__(self, p, dt: float, rng: np.random.Generator):
        self.p = p
        self.mean = np.array(p.velocity, float)
        self.k_d = p.drag_coefficient
        a = math.exp(-dt / p.turbulence_time_constant)
        self.a = a
        self.gain = np.array([p.turbulence_std] * 3 + [p.torque_std] * 3) * math.sqrt(1.0 - a * a)
        self.std = np.array([p.turbulence_std] * 3 + [p.torque_std] * 3)
        self.turbulent = bool(np.any(self.std > 0.0))
        self.active = self.turbulent or self.k_d > 0.0
        self.rng = rng
        self.noise = NoiseSource(rng, 6, enabled=self.turbulent)
        self.state = np.zeros(6)          # [n_v (3), n_tau (3)]
        self._tmp = np.zeros(6)
        self.reset()

    def reset(self) -> None:
        self.state[:] = self.std * self.rng.standard_normal(6) if self.turbulent else 0.0

    def wind_velocity(self) -> np.ndarray:
        return self.mean + self.state[:3]

    def apply(self, v_world: np.ndarray, xfrc: np.ndarray) -> None:
        """Advance the turbulence one tick and write [F; tau] (world) into xfrc (6,)."""
        if self.turbulent:
            s = self.state
            s *= self.a
            np.multiply(self.gain, self.noise.next(), out=self._tmp)
            s += self._tmp
        f = xfrc[:3]
        np.add(self.mean, self.state[:3], out=f)
        f -= v_world
        f *= self.k_d
        xfrc[3:] = self.state[3:]


__all__ = ["Wind"]
