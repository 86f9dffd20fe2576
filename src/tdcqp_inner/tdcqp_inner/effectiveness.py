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


#: m above the lowest estimated height before RotorEffectiveness takes a sample (off the ground)
AIRBORNE_HEIGHT = 0.2


class RotorEffectiveness:
    """Each rotor's effectiveness k_i (its thrust and drag over the nominal c_f w_i^2, relative to the
    typical rotor): a chipped propeller is a column of G scaled, which no per-axis gain describes.

    The wrench the filtered acceleration says the vehicle got, in body axes,
        w = [m R^T (a_W + g e_z); J omega_dot]     (m, J nominal; x2dot_0 = [a_W; omega_dot])
    against the model w = c_f G diag(u_f) k + d (u_f: the modelled rotor inputs through the same
    low-pass; d a constant wrench: a CoM offset's torque, a twisted motor's yaw torque, a payload's
    weight, which would otherwise read as rotors differing), by exponentially weighted least squares
    over the forgetting time T, with a ridge toward k = 1 (an axis the inputs do not excite keeps 1):
        theta = [k; d] = (S + rho P)^-1 (b + rho [1; 0]),  S <- lam S + A^T A,  b <- lam b + A^T w,
        A = [c_f G diag(u_f), I],  P = diag(1 (n), 0 (6)),  rho = ridge * trace(S_kk) / n,
    then k divided by its median: what all rotors share (the mass, the thrust coefficient) is the
    per-axis estimate's (EffectivenessEstimator) and Gbar's; what differs between rotors is this
    one's. Kept in [lo, hi]. Updated while the loop tracks a horizon (not holding), once the vehicle
    has risen AIRBORNE_HEIGHT above the lowest height it was seen at (off the ground: no ground
    reaction in w), also at a speed limit: the relation is one of the applied input, not of
    increments. omega x J omega is left out (under 1 % of the torques of the chirps here).
    """

    def __init__(self, G, cf: float, mass: float, inertia, gravity: float, forgetting_time: float, dt: float,
                 bounds, ridge: float):
        self.G = np.asarray(G, float)
        self.n = n = self.G.shape[1]
        self.cf, self.m, self.g = float(cf), float(mass), float(gravity)
        self.J = np.asarray(inertia, float)
        self.lam = math.exp(-dt / forgetting_time)
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        self.ridge = float(ridge)
        self.S = np.zeros((n + 6, n + 6))
        self.b = np.zeros(n + 6)
        self._A = np.zeros((6, n + 6))
        self._A[:, n:] = np.eye(6)
        self._P = np.diag(np.r_[np.ones(n), np.zeros(6)])
        self._prior = np.r_[np.ones(n), np.zeros(6)]
        self.k = np.ones(n)                # relative effectiveness in use
        self.updates = 0
        self._z_low = math.inf             # the lowest height seen (the ground, at take-off)
        self.airborne = False

    def step(self, R, x2dot0, u_f, z: float, update: bool) -> None:
        """One tick: R 9 floats (row-major, body -> world), x2dot0 6 floats, u_f (n) Hz^2, z the
        estimated height (m)."""
        if not self.airborne:
            self._z_low = min(self._z_low, z)
            self.airborne = z >= self._z_low + AIRBORNE_HEIGHT
        if not update or not self.airborne:
            return
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        ax, ay, az = x2dot0[0], x2dot0[1], x2dot0[2] + self.g
        m = self.m
        w = np.empty(6)
        w[0] = m * (r00 * ax + r10 * ay + r20 * az)
        w[1] = m * (r01 * ax + r11 * ay + r21 * az)
        w[2] = m * (r02 * ax + r12 * ay + r22 * az)
        w[3:] = self.J.dot(x2dot0[3:6])
        A = self._A
        A[:, :self.n] = self.G * (self.cf * np.asarray(u_f, float))[None, :]
        lam = self.lam
        self.S *= lam
        self.S += A.T.dot(A)
        self.b *= lam
        self.b += A.T.dot(w)
        self.updates += 1

    def estimate(self) -> np.ndarray:
        """k (n): the least-squares estimate over its median, in [lo, hi]; ones before any update."""
        if self.updates == 0:
            return self.k
        n = self.n
        rho = self.ridge * np.trace(self.S[:n, :n]) / n
        theta = np.linalg.solve(self.S + rho * self._P + 1e-12 * np.eye(n + 6), self.b + rho * self._prior)
        k = theta[:n]
        med = float(np.median(k))
        if med > 0.0 and np.all(np.isfinite(k)):
            self.k = np.clip(k / med, self.lo, self.hi)
        return self.k


__all__ = ["EffectivenessEstimator", "RotorEffectiveness"]
