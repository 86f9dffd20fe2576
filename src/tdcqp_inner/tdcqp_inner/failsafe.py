"""The inner loop's failsafe when the NMPC goes silent: brake, then hold (ROS-free).

Like PX4's offboard-loss failsafe (brake, then hold), as DESIGN.md "Safety" asks: a braking
reference the vehicle can actually follow from its current estimated state (tilt and jerk
limited, from the vehicle's force limits), then hover at the stop point.

Sizing (`brake_limits`, from the nominal vehicle's allocation G and input bounds (17)):

* level lateral acceleration a_lat0: the largest horizontal acceleration the vehicle can
  produce *without tilting*, holding its weight with zero torque, u in [u_min, u_max],
  minimised over the horizontal directions (a small LP per direction).  For the tilted
  hexarotor it is small (1.63 m/s^2 with every rotor at a bound): braking from 2.5 m/s on it
  alone takes 1.9 m with no authority left.  So the braking reference tilts the thrust like a
  multirotor (thrust axis along a + g e_z, no lateral body force in the reference) and keeps
  a_lat0 whole for the feedback (12) of the inner loop;
* tilt limit theta_max = min(failsafe_tilt_max, the tilt at which the collective thrust
  m (g + A_z) / cos(theta) reaches `thrust_margin` of the thrust limit c_f sum_i G_fz,i u_max);
* horizontal deceleration A_h = (g - A_z) tan(theta_max): the tilt stays below theta_max even
  while the vertical channel decelerates downwards at A_z;
* vertical deceleration A_z and the peak jerk J are parameters (failsafe_accel_z, failsafe_jerk).

Braking reference (`BrakePlan`, built once from the estimate when the failsafe starts):

* translation, per axis of the frame (e1 along the horizontal velocity the vehicle would have
  after ramping its acceleration to zero, e2 = e_z x e1, e_z) a time-optimal stop from the
  estimated (v0, a0) to (0, 0) with |a| <= A, peak jerk J and peak snap S = 6 J / s
  (`StopProfile`): the acceleration goes a0 -> a_peak -> (hold) -> 0 in quintic ramps
      a(tau) = a_s + (a_e - a_s) s(tau / T),  s(x) = 10 x^3 - 15 x^4 + 6 x^5,
  so jerk and snap are continuous (0 at each ramp's ends); v and p are the ramp's exact
  integrals (`_Segment.at`);
* attitude: the thrust-vector attitude q_f(t) of a(t) (body z along a + g e_z; the body x axis
  in the vertical plane orthogonal to [-sin psi, cos psi, 0], so the ZYX yaw is exactly psi)
  composed with a decaying offset that starts the reference at the estimated attitude:
      q_ref = q_f (x) exp(sigma(t) r0),  r0 = log(q_f(0)^-1 (x) q_est),
      sigma = 1 - s(t / T_b) on [0, T_b] (s the quintic ramp above), 0 after,
  so q_ref(0) = q_est and q_ref goes smoothly to level as a(t) -> 0 (no step in the attitude
  error of (12), nor, sigma's first two derivatives being 0 at t = 0, in omega_dot);
* yaw psi(t): from the estimated yaw and yaw rate, the rate brought to zero by quintic ramps
  with peak yaw acceleration failsafe_yaw_accel, then held;
* omega, omega_dot: central differences of q_ref on the tick grid (omega = log(q_{k-1}^-1
  q_{k+1}) / 2h, body frame; omega_dot likewise of omega): O(h^2) at h = 1 ms;
* u by inverting the nominal model (2): [f; tau] = [m R^T (a + g e_z); J omega_dot +
  omega x J omega], u = (c_f G)^-1 [f; tau] (G is 6 x 6, invertible).  Hence the nominal
  model at (q_ref, omega_ref, u_ref) gives exactly x2dot_ref = [a; omega_dot] of Sec. IV-D;
* after the stop: hover at the stop point, level, yaw held, u the hover input.

The plan is tabulated on the tick grid at its start (one vectorised evaluation, ~ms) and
read by interpolation per tick (`sample`), so the 1 kHz tick stays cheap.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import Vehicle


# --------------------------------------------------------------------------- sizing
@dataclasses.dataclass(frozen=True)
class BrakeLimits:
    accel_h: float        # m/s^2, horizontal deceleration A_h
    accel_z: float        # m/s^2, vertical deceleration A_z
    jerk: float           # m/s^3, peak jerk J (each axis)
    tilt: float           # rad, theta_max
    yaw_accel: float      # rad/s^2, peak yaw acceleration bringing the yaw rate to zero
    attitude_blend: float  # s, T_b: from the estimated attitude to the thrust-vector one
    level_lateral: float  # m/s^2, a_lat0: level lateral capability (kept for the feedback)


_LEVEL_LATERAL: dict = {}      # (G, m, g, u_min, u_max) -> a_lat0: InnerLoop.apply_params builds a loop per set


def level_lateral_acceleration(vehicle: Vehicle, u_min: float, u_max: float, directions: int = 24) -> float:
    """a_lat0: min over horizontal directions d of max d . f / m at level attitude, with
    c_f G u = [f_h; m g; 0, 0, 0], f_h parallel to d, u in [u_min, u_max] (LP per direction)."""
    G = vehicle.allocation_matrix() * vehicle.thrust_coefficient_u
    m, g = vehicle.mass, vehicle.gravity
    key = (G.tobytes(), m, g, float(u_min), float(u_max), directions)
    if key not in _LEVEL_LATERAL:
        _LEVEL_LATERAL[key] = _level_lateral(G, m, g, u_min, u_max, directions)
    return _LEVEL_LATERAL[key]


def _level_lateral(G, m, g, u_min, u_max, directions) -> float:
    from scipy.optimize import linprog
    best = math.inf
    for az in np.linspace(0.0, 2.0 * math.pi, directions, endpoint=False):
        d = np.array([math.cos(az), math.sin(az), 0.0])
        perp = np.array([-d[1], d[0], 0.0])
        A_eq = np.vstack((G[2], G[3:], perp @ G[:3]))
        r = linprog(-(d @ G[:3]), A_eq=A_eq, b_eq=np.array([m * g, 0.0, 0.0, 0.0, 0.0]),
                    bounds=[(u_min, u_max)] * G.shape[1], method="highs")
        best = min(best, -r.fun / m if r.success else 0.0)
    return float(best)


def brake_limits(vehicle: Vehicle, u_min: float, u_max: float, tilt_max: float, accel_z: float,
                 jerk: float, yaw_accel: float, attitude_blend: float, thrust_margin: float = 0.8) -> BrakeLimits:
    """The braking limits of the module docstring (tilt_max in rad)."""
    g = vehicle.gravity
    G = vehicle.allocation_matrix()
    thrust_max = vehicle.thrust_coefficient_u * float(np.sum(G[2])) * u_max      # N, every rotor at u_max
    c = vehicle.mass * (g + accel_z) / (thrust_margin * thrust_max)
    tilt_thrust = math.acos(min(1.0, c)) if c < 1.0 else 0.0
    tilt = min(tilt_max, tilt_thrust)
    return BrakeLimits(accel_h=max(0.0, (g - accel_z) * math.tan(tilt)), accel_z=accel_z, jerk=jerk, tilt=tilt,
                       yaw_accel=yaw_accel, attitude_blend=attitude_blend,
                       level_lateral=level_lateral_acceleration(vehicle, u_min, u_max))


# --------------------------------------------------------------------------- 1D stop
@dataclasses.dataclass(frozen=True)
class _Segment:
    """a(tau) from a_s to a_e over T: a quintic ramp (ramp=True) or constant a_s."""
    t0: float
    T: float
    p: float
    v: float
    a_s: float
    a_e: float
    ramp: bool

    def at(self, tau):
        """p, v, a, jerk, snap at tau in [0, T] (arrays allowed): the ramp's exact integrals."""
        a_s, T = self.a_s, self.T
        if not self.ramp or T <= 0.0:
            z = 0.0 * tau
            return self.p + self.v * tau + 0.5 * a_s * tau * tau, self.v + a_s * tau, a_s + z, z, z
        d = self.a_e - a_s
        x = tau / T
        x2 = x * x
        a = a_s + d * x2 * x * (10.0 - 15.0 * x + 6.0 * x2)
        v = self.v + a_s * tau + d * T * x2 * x2 * (2.5 - 3.0 * x + x2)
        p = self.p + self.v * tau + 0.5 * a_s * tau * tau + d * T * T * x2 * x2 * x * (0.5 - 0.5 * x + x2 / 7.0)
        j = d / T * 30.0 * x2 * (1.0 - x) ** 2
        sn = d / (T * T) * 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
        return p, v, a, j, sn


def _smoothstep(x):
    """s(x) = 10 x^3 - 15 x^4 + 6 x^5 on [0, 1] (1 beyond) and its first two derivatives."""
    x = np.clip(x, 0.0, 1.0)
    return (x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x), 30.0 * x * x * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


#: s, the shortest ramp: a stop from a small (noisy) velocity is slow and small, not a short twitch
#: at the snap limit (from 0.04 m/s: 0.13 m/s^2 over 0.25 s, not 0.37 m/s^2 over 0.1 s at 18 rad/s^2)
RAMP_MIN = 0.25

#: peak jerk and snap of the quintic ramp s(x) = 10 x^3 - 15 x^4 + 6 x^5 per (Delta / T), (Delta / T^2)
_RAMP_JERK = 30.0 / 16.0
_RAMP_SNAP = 10.0 / math.sqrt(3.0)     # 60 max x (1 - x) (1 - 2x), at x = (3 - sqrt 3) / 6


class StopProfile:
    """Stop of one axis from (p0, v0, a0) to v = a = 0: |a| <= A, peak jerk J, peak snap S.

    The acceleration moves by Delta in quintic ramps a = a_s + Delta s(tau / T), s(x) = 10 x^3
    - 15 x^4 + 6 x^5: jerk and snap are continuous (both 0 at each ramp's ends, so the attitude
    reference's angular acceleration has no step), peak jerk 15 Delta / 8T, peak snap
    (10 / sqrt 3) Delta / T^2, hence T(Delta) = max(15 |Delta| / 8J, sqrt(10 |Delta| / (sqrt 3 S)),
    RAMP_MIN),
    and the ramp changes v by T (a_s + a_e) / 2.  The profile a0 -> a_peak -> (hold T2) -> 0
    removes the velocity D: F(a_peak) = T1 (a0 + a_peak) / 2 + T3 a_peak / 2 = D with T2 = 0
    (bisection), or a_peak = A and T2 = (D - F(A)) / A.  If the acceleration already stops the
    axis (the ramp a0 -> 0 alone removes at least D), that ramp comes first and the small
    velocity left is stopped the same way from a = 0.
    """

    def __init__(self, p0: float, v0: float, a0: float, A: float, J: float, S: float | None = None):
        S = 6.0 * J if S is None else S           # snap limit: full-jerk ramps last >= ~0.5 s

        def T(delta: float) -> float:
            d = abs(delta)
            return max(_RAMP_JERK * d / J, math.sqrt(_RAMP_SNAP * d / S), RAMP_MIN if d > 0.0 else 0.0)

        segs: list[tuple[float, float, float, bool]] = []     # (T, a_s, a_e, ramp)
        v, a = float(v0), float(a0)
        for _ in range(2):
            T0 = T(a)
            v_if = v + T0 * a / 2.0                      # the velocity left if a is ramped to 0 now
            if abs(v_if) < 1e-9 or A <= 0.0:
                segs.append((T0, a, 0.0, True))
                break
            s = -1.0 if v_if > 0.0 else 1.0              # sign of the acceleration that stops the axis
            al0, D = s * a, -s * v                       # raise the velocity by D > 0 with a_peak > 0
            if al0 > 0.0 and T0 * al0 / 2.0 >= D:
                segs.append((T0, a, 0.0, True))          # already stopping: ramp to 0, then the rest
                v, a = v + T0 * a / 2.0, 0.0
                continue

            def F(pk: float) -> float:
                return T(pk - al0) * (al0 + pk) / 2.0 + T(pk) * pk / 2.0

            if F(A) <= D:
                peak, T2 = A, (D - F(A)) / A
            else:
                lo, hi = 0.0, A
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if F(mid) < D else (lo, mid)
                peak, T2 = 0.5 * (lo + hi), 0.0
            segs += [(T(peak - al0), s * al0, s * peak, True), (T2, s * peak, s * peak, False),
                     (T(peak), s * peak, 0.0, True)]
            break
        self.segments: list[_Segment] = []
        t, p, v = 0.0, float(p0), float(v0)
        for dur, a_s, a_e, ramp in segs:
            if dur <= 0.0:
                continue
            seg = _Segment(t, dur, p, v, a_s, a_e, ramp)
            self.segments.append(seg)
            p, v, _, _, _ = seg.at(dur)
            p, v = float(p), float(v)
            t += dur
        self.duration = t
        self.p_end = p
        self.v_end = v        # ~0 (the bisection's tolerance)

    def at(self, t):
        """p, v, a, jerk, snap at times t >= 0 (array): the stop, then rest at p_end."""
        t = np.asarray(t, float)
        p = np.full(t.shape, self.p_end)
        v, a, j, sn = (np.zeros(t.shape) for _ in range(4))
        for seg in self.segments:
            k = (t >= seg.t0) & (t < seg.t0 + seg.T)
            if np.any(k):
                p[k], v[k], a[k], j[k], sn[k] = seg.at(t[k] - seg.t0)
        return p, v, a, j, sn


def _yaw_profile(psi0: float, r0: float, yaw_accel: float):
    """psi(t): the yaw rate r0 brought to 0 with |psi_ddot| <= yaw_accel (its ramps take
    pi / 20 s at most: yaw jerk 10 yaw_accel), then the yaw held."""
    return StopProfile(psi0, r0, 0.0, yaw_accel, 10.0 * yaw_accel)


# --------------------------------------------------------------------------- attitude functions
# quaternions as (4, K) arrays: tdcqp_core.quaternion's multiply / to_rotation_matrix work on them
def _thrust_attitude(a: np.ndarray, psi: np.ndarray, g: float) -> np.ndarray:
    """(4, K): body z along a + g e_z, ZYX yaw psi.  With z' = Rz(-psi) z_b =
    Ry(theta) Rx(phi) e_z = [cos phi sin theta, -sin phi, cos phi cos theta]:
    phi = -asin(z'_y), theta = atan2(z'_x, z'_z); q = q_z(psi) (x) q_y(theta) (x) q_x(phi)."""
    n = a + np.array([0.0, 0.0, g])
    z = n / np.linalg.norm(n, axis=1, keepdims=True)
    c, s = np.cos(psi), np.sin(psi)
    zx, zy = c * z[:, 0] + s * z[:, 1], -s * z[:, 0] + c * z[:, 1]
    phi = -np.arcsin(np.clip(zy, -1.0, 1.0))
    theta = np.arctan2(zx, z[:, 2])
    o = np.zeros_like(psi)
    qz = np.stack((np.cos(0.5 * psi), o, o, np.sin(0.5 * psi)))
    qy = np.stack((np.cos(0.5 * theta), o, np.sin(0.5 * theta), o))
    qx = np.stack((np.cos(0.5 * phi), np.sin(0.5 * phi), o, o))
    return quat.multiply(quat.multiply(qz, qy), qx)


def _qconj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])[:, None]


def _qexp(r: np.ndarray) -> np.ndarray:
    """exp of rotation vectors (3, K) -> (4, K)."""
    ang = np.linalg.norm(r, axis=0)
    safe = np.where(ang > 1e-12, ang, 1.0)
    s = np.where(ang > 1e-12, np.sin(0.5 * ang) / safe, 0.5)
    return np.vstack((np.cos(0.5 * ang), s * r))


def _qlog(q: np.ndarray) -> np.ndarray:
    """rotation vectors (3, K) of unit quaternions (4, K), shortest arc."""
    q = np.where(q[0] < 0.0, -q, q)
    sv = np.linalg.norm(q[1:], axis=0)
    safe = np.where(sv > 1e-12, sv, 1.0)
    return np.where(sv > 1e-12, 2.0 * np.arctan2(sv, q[0]) / safe, 2.0) * q[1:]


def _yaw_of(q) -> float:
    return float(quat.to_euler_rpy(np.asarray(q, float))[2])


# --------------------------------------------------------------------------- the plan
class BrakePlan:
    """The braking reference from one estimated state (module docstring), tabulated at h.

    `sample(t)` -> (p, q, v, omega, u, acc) like HorizonInterpolator.sample plus x2dot_ref.
    """

    def __init__(self, t0: float, p0, v0, a0, q0, omega0, limits: BrakeLimits, vehicle: Vehicle,
                 h: float = 1e-3):
        self.t0 = float(t0)
        self.h = h
        self.limits = L = limits
        g = vehicle.gravity
        p0, v0, a0 = (np.asarray(x, float).reshape(3) for x in (p0, v0, a0))
        q0 = np.asarray(q0, float) / np.linalg.norm(q0)
        self.v_start = float(np.linalg.norm(v0))
        # --- translation: the stop in the frame (e1, e2, e_z)
        Je = 2.0 * L.jerk / math.pi
        v_if = v0[:2] + a0[:2] * np.abs(a0[:2]) / (2.0 * Je)
        nv = float(np.linalg.norm(v_if))
        e1 = v_if / nv if nv > 1e-9 else np.array([1.0, 0.0])
        e2 = np.array([-e1[1], e1[0]])
        axes = [(e1, L.accel_h), (e2, L.accel_h)]
        self._frame = np.array([[e1[0], e2[0]], [e1[1], e2[1]]])          # columns e1, e2
        self._profiles = [StopProfile(float(e @ p0[:2]), float(e @ v0[:2]), float(e @ a0[:2]), A, L.jerk)
                          for e, A in axes]
        self._profiles.append(StopProfile(p0[2], v0[2], a0[2], L.accel_z, L.jerk))
        R0 = quat.to_rotation_matrix(q0)
        omega0 = np.asarray(omega0, float)
        yaw_rate0 = float((R0 @ omega0)[2])
        self._yaw = _yaw_profile(_yaw_of(q0), yaw_rate0, L.yaw_accel)
        self.stop_duration = max(p.duration for p in self._profiles)
        self.duration = max(self.stop_duration, L.attitude_blend, self._yaw.duration)
        # --- tabulate on the tick grid t0 + k h
        K = int(math.ceil(self.duration / h)) + 2
        tc = np.arange(K) * h
        P, V, A = self._translation(tc)
        psi = self._yaw.at(tc)[0]
        qf = _thrust_attitude(A, psi, g)                                # (4, K)
        r0 = _qlog(quat.multiply(_qconj(qf[:, :1]), q0[:, None]))        # q_f(0)^-1 (x) q_est
        Tb = L.attitude_blend
        sig = 1.0 - _smoothstep(tc / Tb)[0] if Tb > 0 else np.zeros_like(tc)
        q = quat.multiply(qf, _qexp(sig[None, :] * r0))
        q /= np.linalg.norm(q, axis=0)
        sign = np.cumprod(np.where(np.sum(q[:, 1:] * q[:, :-1], axis=0) < 0.0, -1.0, 1.0))
        q[:, 1:] *= sign                                                   # one hemisphere
        # omega, omega_dot: central differences (one-sided at the start); the last point is the
        # end state: rest at the stop point, level, yaw held
        W = np.zeros((3, K))
        W[:, 1:-1] = _qlog(quat.multiply(_qconj(q[:, :-2]), q[:, 2:])) / (2.0 * h)
        W[:, 0] = _qlog(quat.multiply(_qconj(q[:, :1]), q[:, 1:2]))[:, 0] / h
        W[:, -1] = 0.0
        Wd = np.zeros((3, K))
        Wd[:, 1:-1] = (W[:, 2:] - W[:, :-2]) / (2.0 * h)
        Wd[:, 0] = (W[:, 1] - W[:, 0]) / h
        Wd[:, -2:] = 0.0
        self._P, self._V, self._A = P, V, A
        self._Q, self._W, self._Wd = q.T.copy(), W.T.copy(), Wd.T.copy()
        self.p_stop = self._P[-1].copy()
        # --- u by inverting the nominal model (2): u = (c_f G)^-1 [m R^T (a + g e_z); J wd + w x J w]
        G = vehicle.allocation_matrix() * vehicle.thrust_coefficient_u
        J = np.asarray(vehicle.inertia, float)
        R = quat.to_rotation_matrix(self._Q.T)                               # (3, 3, K)
        f = vehicle.mass * np.einsum("ijk,ki->kj", R, self._A + np.array([0.0, 0.0, g]))   # R^T (a + g)
        Jw = self._W @ J.T
        tq = self._Wd @ J.T + np.cross(self._W, Jw)
        self._U = np.linalg.solve(G, np.hstack((f, tq)).T).T
        self.max_tilt = float(np.max(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))
        self._n = self._P.shape[0]
        self._acc = np.hstack((self._A, self._Wd))
        self._last = (tuple(self._P[-1].tolist()), tuple(self._Q[-1].tolist()), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                      self._U[-1].copy(), [0.0] * 6)

    def _translation(self, tc):
        (px, vx, ax, _, _), (py, vy, ay, _, _), (pz, vz, az, _, _) = (p.at(tc) for p in self._profiles)
        F = self._frame
        P = np.stack((F[0, 0] * px + F[0, 1] * py, F[1, 0] * px + F[1, 1] * py, pz), axis=1)
        V = np.stack((F[0, 0] * vx + F[0, 1] * vy, F[1, 0] * vx + F[1, 1] * vy, vz), axis=1)
        A = np.stack((F[0, 0] * ax + F[0, 1] * ay, F[1, 0] * ax + F[1, 1] * ay, az), axis=1)
        return P, V, A

    def stopped(self, t: float) -> bool:
        return t - self.t0 >= self.stop_duration

    def sample(self, t: float):
        """(p, q, v, omega) tuples, u (array), x2dot_ref (list of 6) at t (linear interpolation
        between the tick-grid entries; after the plan's end: hover at the stop point)."""
        s = (t - self.t0) / self.h
        if s >= self._n - 1:
            return self._last
        if s < 0.0:
            s = 0.0
        k = int(s)
        f = s - k
        if f < 1e-9:
            q = self._Q[k]
            return (tuple(self._P[k].tolist()), tuple(q.tolist()), tuple(self._V[k].tolist()),
                    tuple(self._W[k].tolist()), self._U[k], self._acc[k].tolist())
        g = 1.0 - f
        q = g * self._Q[k] + f * self._Q[k + 1]
        q = q / math.sqrt(float(q @ q))
        return (tuple((g * self._P[k] + f * self._P[k + 1]).tolist()), tuple(q.tolist()),
                tuple((g * self._V[k] + f * self._V[k + 1]).tolist()),
                tuple((g * self._W[k] + f * self._W[k + 1]).tolist()), g * self._U[k] + f * self._U[k + 1],
                (g * self._acc[k] + f * self._acc[k + 1]).tolist())

    def arrays(self):
        """The tabulated plan: t, p, v, a, q, omega, omega_dot, u (for tests and figures)."""
        t = self.t0 + self.h * np.arange(self._n)
        return t, self._P, self._V, self._A, self._Q, self._W, self._Wd, self._U


# --------------------------------------------------------------------------- hand-back
#: rad: after a gap shorter than failsafe_follow_time, a fresh horizon up to this much steeper than
#: failsafe_handback_tilt and than the horizon followed through the gap is taken at once (S4 after
#: a 0.5 s stall at 15.9 s returns planning 36 deg and flies it, 0.14 m off; braking for it cost
#: 1.26 m); the 60-80 deg plans of an NMPC catching up from far are refused
#: (docs/faults-and-failsafes.md "The NMPC lost at speed")
GAP_TILT_MARGIN = math.radians(15.0)


def blend(ref_a, ref_b, tau: float, T: float):
    """The reference from ref_a (the failsafe's at the NMPC's return) to ref_b (the horizon's
    now) by beta(tau) = s(tau / T) (the quintic ramp), with its derivatives, so that the result
    stays consistent (x2dot_ref the derivative of the blended v and omega, to first order in
    the attitude difference):
        p = p_a + beta dp,  v = v_a + beta dv + beta' dp,  a = a_a + beta da + 2 beta' dv + beta'' dp,
        q = q_a (x) exp(beta r),  r = log(q_a^-1 (x) q_b),  omega = omega_a + beta dw + beta' r,
        omega_dot = omega_dot_a + beta d(omega_dot) + 2 beta' dw + beta'' r,   u = u_a + beta du,
    d = b - a.  Each ref is (p, q, v, omega, u, x2dot_ref) as InnerLoop keeps it."""
    pa, qa, va, wa, ua, xa = ref_a
    pb, qb, vb, wb, ub, xb = ref_b
    be, bd, bdd = (float(x) for x in _smoothstep(tau / T))
    bd, bdd = bd / T, bdd / (T * T)
    qa_, qb_ = np.asarray(qa, float), np.asarray(qb, float)
    r = _qlog(quat.multiply(_qconj(qa_[:, None]), qb_[:, None]))[:, 0]
    q = quat.multiply(qa_, _qexp((be * r)[:, None])[:, 0])
    p = [pa[i] + be * (pb[i] - pa[i]) for i in range(3)]
    v = [va[i] + be * (vb[i] - va[i]) + bd * (pb[i] - pa[i]) for i in range(3)]
    om = [wa[i] + be * (wb[i] - wa[i]) + bd * r[i] for i in range(3)]
    acc = ([xa[i] + be * (xb[i] - xa[i]) + 2.0 * bd * (vb[i] - va[i]) + bdd * (pb[i] - pa[i]) for i in range(3)]
           + [xa[3 + i] + be * (xb[3 + i] - xa[3 + i]) + 2.0 * bd * (wb[i] - wa[i]) + bdd * r[i] for i in range(3)])
    u = np.asarray(ua, float) + be * (np.asarray(ub, float) - np.asarray(ua, float))
    return tuple(p), tuple((q / np.linalg.norm(q)).tolist()), tuple(v), tuple(float(x) for x in om), u, acc


__all__ = ["BrakeLimits", "BrakePlan", "GAP_TILT_MARGIN", "blend", "StopProfile", "brake_limits", "level_lateral_acceleration"]
