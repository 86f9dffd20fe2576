"""The inner loop's reference (paper Sec. IV-D) and the PD action (12), in per-tick form.

* interpolation: between shooting nodes 0 and 1 of the latest horizon at the current
  time, linear for p, v, omega and u, spherical (slerp) for q; if no newer horizon has
  come by node 1's time (a stalled NMPC), along the later nodes k, k+1 of the same
  horizon while it covers t (up to node N); before t0 node 0 is held;
* reference acceleration x2dot_ref: the nominal model (2) solved for [v_dot; omega_dot]
  at the interpolated state and input (M^-1 of (2), "inverting the model");
* nu (12) = x2dot_ref + [K_p (p_ref - p) + K_v (v_ref - v); K_q q_err + K_w (w_ref - w)],
  q_err = vec(q^-1 (x) q_ref) with a non-negative scalar part: the attitude error (4)
  taken in the body frame, where the angular acceleration lives.

The numpy forms these are tested against are tests/support/oracles.py.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.horizon import Horizon, max_tilt
from tdcqp_core.vehicle import Vehicle


class ModelInverse:
    """x2dot_ref = [R c_f G_f u / m - g e_z; J^-1 (c_f G_t u - w x J w)]: the nominal model (2)
    solved for [v_dot; omega_dot], with its constant matrices precomputed (G diag(k) with the
    rotors' effectiveness k, `set_rotor_effectiveness`)."""

    def __init__(self, vehicle: Vehicle):
        G = vehicle.allocation_matrix()
        cf = vehicle.thrust_coefficient_u
        self.g = vehicle.gravity
        # the 6 x n input gain [c_f G_f / m; J^-1 c_f G_t] stacked, J and J^-1 as floats
        self._A0 = np.ascontiguousarray(np.vstack((cf * G[:3] / vehicle.mass,
                                                   np.linalg.solve(vehicle.inertia, cf * G[3:]))))
        self._A = self._A0
        self._Jl = tuple(tuple(r) for r in np.array(vehicle.inertia).tolist())
        self._Jil = tuple(tuple(r) for r in np.linalg.inv(vehicle.inertia).tolist())

    def set_rotor_effectiveness(self, k) -> None:
        """The model with rotor i's thrust and drag times k_i (tdcqp_core.model; ones: (2)), the one
        the plan was made with under nmpc_node reach.rotor_effectiveness."""
        self._A = np.ascontiguousarray(self._A0 * np.asarray(k, float)[None, :])

    def acceleration(self, q, omega, u: np.ndarray) -> list:
        """x2dot_ref (6 floats) at attitude q ([w, x, y, z] unit, floats), body rates omega (3
        floats) and input u (n array, Hz^2): one numpy product for the input gain, the rest in floats."""
        f0, f1, f2, t0, t1, t2 = self._A.dot(u).tolist()
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat.rotation_matrix_floats(*q)
        wx, wy, wz = omega
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = self._Jl
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        cx, cy, cz = wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx     # w x J w
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self._Jil
        return [r00 * f0 + r01 * f1 + r02 * f2,
                r10 * f0 + r11 * f1 + r12 * f2,
                r20 * f0 + r21 * f1 + r22 * f2 - self.g,
                t0 - (i00 * cx + i01 * cy + i02 * cz),
                t1 - (i10 * cx + i11 * cy + i12 * cz),
                t2 - (i20 * cx + i21 * cy + i22 * cz)]


class HorizonInterpolator:
    """One horizon, prepared for per-tick interpolation along its nodes.

    At t in [t0 + k dt, t0 + (k+1) dt] the reference interpolates nodes k and k+1 (states:
    linear, slerp for q; inputs u_k, u_{k+1}, the last input held on the last segment).
    In normal operation a new horizon arrives every NMPC period (10 ms < dt), so t stays
    in segment 0: nodes 0 and 1, as Sec. IV-D says.  When horizons stop coming (a stalled
    NMPC) the loop keeps following the last one along its later nodes while it covers t
    (`covers`, up to t0 + N dt = 1 s); before t0 node 0 is held, after the end node N.
    """

    def __init__(self, h: Horizon):
        self.h = h
        self.t0 = float(h.t0)
        self.dt = float(h.dt)
        self._X = np.asarray(h.states, float)
        self._U = np.asarray(h.inputs, float)
        self.n_segments = int(self._X.shape[0] - 1)
        self.t_end = self.t0 + self.n_segments * self.dt
        self._t1 = self.t0 + self.dt
        self.segment = -1
        self._set_segment(0)

    @property
    def t_node1(self) -> float:
        """s, the time of node 1 (t0 + dt): the next horizon is due by then (Sec. IV-D); the
        failsafe supervisor's lateness test (tdcqp_inner.supervisor)."""
        return self._t1

    @functools.cached_property
    def max_tilt(self) -> float:
        """The largest tilt of the planned attitudes, rad (tdcqp_core.horizon.max_tilt). Computed
        when first asked (the failsafe's hand-back and gap checks), not per horizon."""
        return max_tilt(self._X)

    def _set_segment(self, k: int) -> None:
        """Constants of the segment between nodes k and k+1 (once per segment, not per tick)."""
        X, U = self._X, self._U
        x0, x1 = X[k], X[k + 1]
        q0, q1 = x0[3:7], x1[3:7]
        q0 = q0 / math.sqrt(q0.dot(q0))          # = np.linalg.norm (sqrt of the same dot), to the bit
        q1 = q1 / math.sqrt(q1.dot(q1))
        d = float(q0.dot(q1))
        if d < 0.0:
            q1, d = -q1, -d                      # exact: the same products and sums, negated
        self._theta = math.acos(min(1.0, d))
        self._sin = math.sin(self._theta)
        self._q0t = tuple(q0.tolist())
        self._q1t = tuple(q1.tolist())
        xl, dxl = x0.tolist(), (x1 - x0).tolist()
        self._p0, self._dp = tuple(xl[0:3]), tuple(dxl[0:3])
        self._v0, self._dv = tuple(xl[7:10]), tuple(dxl[7:10])
        self._w0, self._dw = tuple(xl[10:13]), tuple(dxl[10:13])
        self._u0 = U[k].copy()
        self._du = (U[k + 1] - U[k]) if k + 1 < U.shape[0] else np.zeros_like(U[k])
        self._ts = self.t0 + k * self.dt
        self.segment = k

    def covers(self, t: float) -> bool:
        """Does the horizon reach t (t <= t0 + N dt)?"""
        return t <= self.t_end

    def sample(self, t: float):
        """The reference at t: (p, q, v, omega) tuples of floats and u (n array, Hz^2)."""
        s = (t - self.t0) / self.dt
        if s > 1.0:                                   # past node 1: a later segment
            k = min(int(s), self.n_segments - 1)
            if k != self.segment:
                self._set_segment(k)
            s -= k
        elif self.segment != 0:
            self._set_segment(0)
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        if self._sin < 1e-6:
            a, b = 1.0 - s, s
        else:
            th = self._theta
            a, b = math.sin((1.0 - s) * th) / self._sin, math.sin(s * th) / self._sin
        q0, q1 = self._q0t, self._q1t
        qw, qx = a * q0[0] + b * q1[0], a * q0[1] + b * q1[1]
        qy, qz = a * q0[2] + b * q1[2], a * q0[3] + b * q1[3]
        nq = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        p0, dp, v0, dv, w0, dw = self._p0, self._dp, self._v0, self._dv, self._w0, self._dw
        return ((p0[0] + s * dp[0], p0[1] + s * dp[1], p0[2] + s * dp[2]),
                (qw * nq, qx * nq, qy * nq, qz * nq),
                (v0[0] + s * dv[0], v0[1] + s * dv[1], v0[2] + s * dv[2]),
                (w0[0] + s * dw[0], w0[1] + s * dw[1], w0[2] + s * dw[2]),
                self._u0 + s * self._du)


def nu(p_r, q_r, v_r, w_r, acc_r, p, q, v, omega, k_p, k_v, k_q, k_omega) -> list:
    """The PD action (12), 6 floats [world linear; body angular] acceleration:
        nu = x2dot_ref + [K_p (p_ref - p) + K_v (v_ref - v); K_q q_err + K_w (w_ref - w)],
    q_err = vec(q^-1 (x) q_ref) with a non-negative scalar part (the attitude error (4) in the
    body frame).  References (r) and estimate: sequences of floats, q [w, x, y, z]; the gains
    diag(K) as 3 floats each."""
    w, x, y, z = q
    rw, rx, ry, rz = q_r
    ew = w * rw + x * rx + y * ry + z * rz
    ex = w * rx - x * rw - y * rz + z * ry
    ey = w * ry + x * rz - y * rw - z * rx
    ez = w * rz - x * ry + y * rx - z * rw
    if ew < 0.0:
        ex, ey, ez = -ex, -ey, -ez
    kp, kv, kq, kw = k_p, k_v, k_q, k_omega
    return [acc_r[0] + kp[0] * (p_r[0] - p[0]) + kv[0] * (v_r[0] - v[0]),
            acc_r[1] + kp[1] * (p_r[1] - p[1]) + kv[1] * (v_r[1] - v[1]),
            acc_r[2] + kp[2] * (p_r[2] - p[2]) + kv[2] * (v_r[2] - v[2]),
            acc_r[3] + kq[0] * ex + kw[0] * (w_r[0] - omega[0]),
            acc_r[4] + kq[1] * ey + kw[1] * (w_r[1] - omega[1]),
            acc_r[5] + kq[2] * ez + kw[2] * (w_r[2] - omega[2])]


__all__ = ["ModelInverse", "HorizonInterpolator", "nu"]
