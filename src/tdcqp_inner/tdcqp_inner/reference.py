"""The inner loop's reference (paper Sec. IV-D) and the PD action (12).

* interpolation: between shooting nodes 0 and 1 of the latest horizon at the current
  time, linear for p, v, omega and u, spherical (slerp) for q; if no newer horizon has
  come by node 1's time (a stalled NMPC), along the later nodes k, k+1 of the same
  horizon while it covers t (up to node N); before t0 node 0 is held;
* reference acceleration x2dot_ref: the nominal model (2) solved for [v_dot; omega_dot]
  at the interpolated state and input (M^-1 of (2), "inverting the model");
* nu (12) = x2dot_ref + [K_p (p_ref - p) + K_v (v_ref - v); K_q q_err + K_w (w_ref - w)],
  q_err = vec(q^-1 (x) q_ref) with a non-negative scalar part: the attitude error (4)
  taken in the body frame, where the angular acceleration lives.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.horizon import Horizon
from tdcqp_core.vehicle import Vehicle


@dataclasses.dataclass
class Reference:
    p: np.ndarray
    q: tuple | np.ndarray  # [w, x, y, z]
    v: np.ndarray
    omega: np.ndarray
    u: np.ndarray          # Hz^2
    acceleration: np.ndarray = None   # x2dot_ref (6)


class ModelInverse:
    """x2dot = [R c_f G_f u / m - g e_z; J^-1 (c_f G_t u - w x J w)] of (2), precomputed."""

    def __init__(self, vehicle: Vehicle):
        G = vehicle.allocation_matrix()
        cf = vehicle.thrust_coefficient_u
        self.cfG_f_m = cf * G[:3] / vehicle.mass
        self.cfJinvG_t = np.linalg.solve(vehicle.inertia, cf * G[3:])
        self.J = np.array(vehicle.inertia)
        self.J_inv = np.linalg.inv(vehicle.inertia)
        self.g = vehicle.gravity
        # per-tick form (`acceleration_q`): the 6 x n input gain stacked, J and J^-1 as floats
        self._A = np.ascontiguousarray(np.vstack((self.cfG_f_m, self.cfJinvG_t)))
        self._Jl = tuple(tuple(r) for r in self.J.tolist())
        self._Jil = tuple(tuple(r) for r in self.J_inv.tolist())

    def acceleration(self, R: np.ndarray, omega: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.empty(6)
        out[:3] = R @ (self.cfG_f_m @ u)
        out[2] -= self.g
        wx, wy, wz = omega
        hx, hy, hz = self.J @ omega
        gyro = np.array([wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx])   # w x J w
        out[3:] = self.cfJinvG_t @ u - self.J_inv @ gyro
        return out


    def acceleration_q(self, q, omega, u: np.ndarray) -> list:
        """`acceleration(R(q), omega, u)` as a list of 6 floats (q [w,x,y,z] unit, omega 3 floats).

        The per-tick form: one numpy product for the input gain, the rest in Python floats.
        Equal to `acceleration` to round-off (checked in a test).
        """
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


def interpolation_fraction(h: Horizon, t: float) -> float:
    """s in [0, 1] of t between node 0 (t0) and node 1 (t0 + dt)."""
    s = (t - h.t0) / h.dt
    return 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)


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
        #: the largest tilt of the planned attitudes, rad: cos(tilt) = 1 - 2 (q_x^2 + q_y^2)
        qxy = self._X[:, 4] ** 2 + self._X[:, 5] ** 2
        self.max_tilt = float(np.arccos(np.clip(1.0 - 2.0 * np.max(qxy / np.sum(self._X[:, 3:7] ** 2, axis=1)), -1.0, 1.0)))
        self.segment = -1
        self._set_segment(0)
        # the public node-0/1 view (segment 0), as before
        self.x0 = self._X[0].copy()
        self.dx = self._X[1] - self._X[0]
        self.q0 = np.array(self._q0t)
        self.q1 = np.array(self._q1t)
        self.u0 = self._U[0].copy()
        self.du = (self._U[1] - self._U[0]) if self._U.shape[0] > 1 else np.zeros_like(self._U[0])

    def _set_segment(self, k: int) -> None:
        """Constants of the segment between nodes k and k+1 (once per segment, not per tick)."""
        X, U = self._X, self._U
        x0, x1 = X[k], X[k + 1]
        q0 = x0[3:7] / np.linalg.norm(x0[3:7])
        q1 = x1[3:7] / np.linalg.norm(x1[3:7])
        if float(np.dot(q0, q1)) < 0.0:
            q1 = -q1
        d = min(1.0, float(np.dot(q0, q1)))
        self._theta = math.acos(d)
        self._sin = math.sin(self._theta)
        self._q0t = tuple(float(c) for c in q0)
        self._q1t = tuple(float(c) for c in q1)
        xl, dxl = x0.tolist(), (x1 - x0).tolist()
        self._p0, self._dp = tuple(xl[0:3]), tuple(dxl[0:3])
        self._v0, self._dv = tuple(xl[7:10]), tuple(dxl[7:10])
        self._w0, self._dw = tuple(xl[10:13]), tuple(dxl[10:13])
        self._u0 = U[k].copy()
        self._du = (U[k + 1] - U[k]) if k + 1 < U.shape[0] else np.zeros_like(U[k])
        self._ts = self.t0 + k * self.dt
        self.segment = k

    def t1(self) -> float:
        return self.t0 + self.dt

    def covers(self, t: float) -> bool:
        """Does the horizon reach t (t <= t0 + N dt)?"""
        return t <= self.t_end

    def __call__(self, t: float) -> Reference:
        """The interpolated reference at t as a Reference of arrays (see `sample`)."""
        p, q, v, omega, u = self.sample(t)
        return Reference(p=np.array(p), q=np.array(q), v=np.array(v), omega=np.array(omega), u=u)

    def sample(self, t: float):
        """`self(t)` as floats: (p, q, v, omega) tuples and u (array); the same arithmetic."""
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


def interpolate_horizon(h: Horizon, t: float) -> Reference:
    """Reference at t from h (one-shot form of HorizonInterpolator)."""
    return HorizonInterpolator(h)(t)


def hover_reference(position, q_current, u_hover: np.ndarray) -> Reference:
    """Hover at `position` with the yaw of q_current, level, at rest, with the hover input."""
    yaw = quat.to_euler_rpy(np.asarray(q_current, float))[2]
    return Reference(p=np.array(position, float), q=quat.from_euler_rpy(0.0, 0.0, yaw),
                     v=np.zeros(3), omega=np.zeros(3), u=np.array(u_hover, float))


def attitude_error_body(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """vec(q^-1 (x) q_ref), sign fixed by a non-negative scalar part (cf. (4))."""
    w, x, y, z = q
    rw, rx, ry, rz = q_ref
    ew = w * rw + x * rx + y * ry + z * rz
    ex = w * rx - x * rw - y * rz + z * ry
    ey = w * ry + x * rz - y * rw - z * rx
    ez = w * rz - x * ry + y * rx - z * rw
    if ew < 0.0:
        return np.array([-ex, -ey, -ez])
    return np.array([ex, ey, ez])


def pd_acceleration(ref: Reference, p, q, v, omega, k_p, k_v, k_q, k_omega) -> np.ndarray:
    """nu of (12) (6): [world linear; body angular] acceleration."""
    nu = np.empty(6)
    nu[:3] = ref.acceleration[:3] + k_p * (ref.p - p) + k_v * (ref.v - v)
    nu[3:] = ref.acceleration[3:] + k_q * attitude_error_body(q, ref.q) + k_omega * (ref.omega - omega)
    return nu


__all__ = ["Reference", "ModelInverse", "HorizonInterpolator", "interpolate_horizon",
           "interpolation_fraction", "hover_reference", "attitude_error_body", "pd_acceleration"]
