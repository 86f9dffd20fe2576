"""Gbar kept near the plant: a slow, bounded online estimate of the control effectiveness.

Gbar of (7) stands for the plant's input gain (Sec. IV-A: it "approximate[s] the thrust
coefficient and inverse of generalized inertia matrix"): with the true effectiveness b_j of axis
j (c_f / m for a force, c_f / J_jj for a torque, per Hz^2 of the wrench direction Rbar Ghat u),
the TDC increment du moves the acceleration by r_j = b_j / gbar_j of what (10) expects, and the
share 1 - r_j of each command comes late, through the time-delay estimate.  Table I chooses
gbar_j against the NOMINAL b_j (gbar_tau = 0.03 for c_f / J = 0.0286); an unknown payload,
inertia or worn propellers move b_j (in the sweep's heavy mismatch to 0.57-0.76 of nominal) and
r_j with it.  This estimator measures b_j in flight and scales Gbar by b_hat_j / b_nom_j, keeping
Table I's ratio of Gbar to the plant.

Per tick, from the signals the law already has, all through the one feedback low-pass:
  y_k = x2dot_0 (filtered [a_W; omega_dot]),  v_k = Rbar Ghat u_f (u_f: the actuator model's
  input through the same low-pass, tdcqp_core.actuator), and the differences over a window of
  N ticks, dy = y_k - y_{k-N}, dv = v_k - v_{k-N} (slow disturbances, gravity and offsets cancel);
  per axis the exponentially weighted least squares b_hat_j = S_yv / S_vv with
      S_yv <- lam S_yv + dy_j dv_j,  S_vv <- lam S_vv + dv_j^2,  lam = exp(-dt / T)
  (T: the forgetting time, seconds: slow against the loop), updated only while no rotor is at a
  speed limit and the loop tracks a horizon (not on the ground, not holding, not saturated: the
  freeze), and used once S_vv shows excitation; b_hat_j / b_nom_j is kept in [lo, hi].
"""
from __future__ import annotations

import collections
import math

import numpy as np


class EffectivenessEstimator:
    """Online estimate of the six axes' control effectiveness (module docstring).

    b_nom: the nominal b_j (6); window_ticks: N; forgetting_time: T [s]; dt [s]; bounds (lo, hi)
    on b_hat / b_nom; excitation: the rms change of the acceleration over the window (m/s^2 or
    rad/s^2, at the nominal gain) the input must have caused, weighted over the forgetting time,
    before an axis's estimate is used: S_vv > (excitation / b_nom)^2 / (1 - lam).
    """

    def __init__(self, b_nom, window_ticks: int, forgetting_time: float, dt: float, bounds, excitation: float):
        self.b_nom = np.asarray(b_nom, float)
        self.N = int(window_ticks)
        self.lam = math.exp(-dt / forgetting_time)
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        self.min_excitation = (excitation / self.b_nom) ** 2 / (1.0 - self.lam)
        self._y: collections.deque = collections.deque(maxlen=self.N + 1)
        self._v: collections.deque = collections.deque(maxlen=self.N + 1)
        self.S_yv = np.zeros(6)
        self.S_vv = np.zeros(6)
        self.ratio = np.ones(6)            # b_hat / b_nom in use, per axis
        self.updates = 0

    def step(self, y, v, update: bool) -> np.ndarray:
        """One tick: y (6), v (6); update False freezes the sums (saturated, holding, idle).
        Returns b_hat / b_nom (6) in [lo, hi] (1 where not yet excited)."""
        self._y.append(np.asarray(y, float))
        self._v.append(np.asarray(v, float))
        if not update or len(self._y) <= self.N:
            return self.ratio
        dy = self._y[-1] - self._y[0]
        dv = self._v[-1] - self._v[0]
        lam = self.lam
        self.S_yv = lam * self.S_yv + dy * dv
        self.S_vv = lam * self.S_vv + dv * dv
        self.updates += 1
        ok = self.S_vv > self.min_excitation
        b = np.where(ok, self.S_yv / np.where(ok, self.S_vv, 1.0), self.b_nom)
        self.ratio = np.clip(b / self.b_nom, self.lo, self.hi)
        return self.ratio

    def reset_window(self) -> None:
        """Forget the window (after a jump of the signals: the filters re-seeded)."""
        self._y.clear()
        self._v.clear()


__all__ = ["EffectivenessEstimator"]
