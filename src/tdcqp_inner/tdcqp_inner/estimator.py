"""State estimator: motion capture (200 Hz, late) fused with the IMU (1 kHz).

Sensor topics only, never ground truth.  Two small Kalman filters, as an IMU-driven
navigation filter with mocap corrections (paper Sec. V-A):

* translation, per world axis, state [p, v], input the measured linear acceleration
      a_W = R(q) f_imu - g e_z                           (f_imu: specific force, body)
  process noise from the accelerometer noise plus an unmodelled-acceleration walk,
  measurement: mocap position;
* rotation, error state [theta (body), gyro bias b] per axis, propagated with
      q <- q (x) exp((omega_imu - b) dt),
  measurement: the mocap attitude (rotation-vector innovation 2 vec(q^-1 (x) q_m)).

The per-axis covariances are identical (same noise on every axis), so one 2x2
covariance serves the three axes of each filter.

Late mocap samples (stamped t_measured < latest IMU time, e.g. the 5 ms mocap latency)
are fused at their own time: the innovation is taken against the stored estimate at
t_measured, and the correction is carried forward to the present (position by the
constant-velocity transition, attitude as a world-frame rotation, which commutes with
the body-frame gyro integration) and applied to the stored estimates after it as well.
Samples older than `history` are dropped and counted.

Without mocap (a dropout) the filter simply keeps propagating on the IMU: `t_mocap`
(time of the newest sample fused) tells the caller how long it has been dead reckoning.

Hot path in plain Python floats: one IMU propagation costs a few microseconds.
"""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np



@dataclasses.dataclass(frozen=True)
class EstimatorParams:
    gravity: float = 9.81
    accel_noise: float = 0.05          # m/s^2 per IMU sample
    gyro_noise: float = 0.003          # rad/s per IMU sample
    gyro_bias_walk: float = 1e-4       # rad/s/sqrt(s)
    accel_walk: float = 0.5            # m/s^2/sqrt(s)
    position_noise: float = 0.0005     # m
    attitude_noise: float = 0.002      # rad
    history: float = 0.1               # s
    reset_position_jump: float = 0.5   # m: larger innovations reinitialise
    reset_attitude_jump: float = 0.5   # rad


@dataclasses.dataclass
class EstimatedState:
    """The estimate at time t: p, v world; q [w,x,y,z] body->world; omega body (bias-corrected)."""

    t: float
    p: np.ndarray
    q: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    linear_acceleration_world: np.ndarray   # R f_imu - g e_z, unfiltered
    valid: bool = False                      # a mocap sample has initialised the estimate


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _qexp(rx, ry, rz):
    """Unit quaternion of the rotation vector r."""
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-9:
        return (1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz)
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * rx, s * ry, s * rz)


def _qnormalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _rotate(q, x, y, z):
    """R(q) [x, y, z]."""
    w, qx, qy, qz = q
    return ((1 - 2 * (qy * qy + qz * qz)) * x + 2 * (qx * qy - w * qz) * y + 2 * (qx * qz + w * qy) * z,
            2 * (qx * qy + w * qz) * x + (1 - 2 * (qx * qx + qz * qz)) * y + 2 * (qy * qz - w * qx) * z,
            2 * (qx * qz - w * qy) * x + 2 * (qy * qz + w * qx) * y + (1 - 2 * (qx * qx + qy * qy)) * z)


class StateEstimator:
    """IMU-propagated, mocap-corrected estimate of p, q, v, omega and the linear acceleration."""

    def __init__(self, params: EstimatorParams = EstimatorParams()):
        self.params = params
        self.t = None                  # time of the latest IMU sample
        self.t_mocap = -math.inf       # measurement time of the newest mocap sample fused
        self.valid = False
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.b = [0.0, 0.0, 0.0]       # gyro bias
        self.omega = (0.0, 0.0, 0.0)   # bias-corrected gyro
        self.f = (0.0, 0.0, params.gravity)
        self.a_world = (0.0, 0.0, 0.0)
        # covariances (one per filter, shared by the 3 axes)
        self.Pp = [[1.0, 0.0], [0.0, 1.0]]
        self.Pa = [[1.0, 0.0], [0.0, 1e-4]]
        self._hist = collections.deque()   # (t, p list, v list, q tuple)
        self.counters = {"imu": 0, "mocap": 0, "mocap_late": 0, "mocap_dropped": 0,
                         "mocap_rejected": 0, "imu_rejected": 0, "resets": 0}

    # ------------------------------------------------------------------ IMU
    def on_imu(self, t: float, specific_force_body, angular_velocity_body) -> bool:
        """Propagate to t with one IMU sample. Returns False (and ignores it) if not finite/monotonic."""
        # the arithmetic is that of _rotate / _qexp / _qmul / _qnormalize, inlined (same operations,
        # same order: bit-identical), with the parameters read once
        f, w = specific_force_body, angular_velocity_body
        if type(f) is np.ndarray:
            f = f.tolist()
        if type(w) is np.ndarray:
            w = w.tolist()
        fx, fy, fz = f
        wx, wy, wz = w
        fx, fy, fz, wx, wy, wz = float(fx), float(fy), float(fz), float(wx), float(wy), float(wz)
        # a finite sum means every term is finite; otherwise (or on overflow) check one by one
        if not (math.isfinite(t + fx + fy + fz + wx + wy + wz)
                or all(map(math.isfinite, (t, fx, fy, fz, wx, wy, wz)))):
            self.counters["imu_rejected"] += 1
            return False
        t_prev = self.t
        if t_prev is not None and t <= t_prev:
            self.counters["imu_rejected"] += 1
            return False
        self.counters["imu"] += 1
        b = self.b
        omx, omy, omz = wx - b[0], wy - b[1], wz - b[2]
        self.omega = (omx, omy, omz)
        self.f = (fx, fy, fz)
        pr = self.params
        q = self.q
        qw, qx, qy, qz = q
        ax = (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy - qw * qz) * fy + 2 * (qx * qz + qw * qy) * fz
        ay = 2 * (qx * qy + qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy + 2 * (qy * qz - qw * qx) * fz
        az = 2 * (qx * qz - qw * qy) * fx + 2 * (qy * qz + qw * qx) * fy + (1 - 2 * (qx * qx + qy * qy)) * fz
        az -= pr.gravity
        self.a_world = (ax, ay, az)           # a_W = R f_imu - g e_z
        self.t = t
        if t_prev is None:
            self._hist.append((t, list(self.p), list(self.v), q))
            return True
        dt = t - t_prev
        p, v = self.p, self.v
        h = 0.5 * dt * dt
        p[0] += v[0] * dt + ax * h
        p[1] += v[1] * dt + ay * h
        p[2] += v[2] * dt + az * h
        v[0] += ax * dt
        v[1] += ay * dt
        v[2] += az * dt
        # q <- normalize(q (x) exp(omega dt))
        rx, ry, rz = omx * dt, omy * dt, omz * dt
        a = math.sqrt(rx * rx + ry * ry + rz * rz)
        if a < 1e-9:
            bw, bx, by, bz = 1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz
        else:
            sa = math.sin(0.5 * a) / a
            bw, bx, by, bz = math.cos(0.5 * a), sa * rx, sa * ry, sa * rz
        nw = qw * bw - qx * bx - qy * by - qz * bz
        nx = qw * bx + qx * bw + qy * bz - qz * by
        ny = qw * by - qx * bz + qy * bw + qz * bx
        nz = qw * bz + qx * by - qy * bx + qz * bw
        nn = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        q = self.q = (nw / nn, nx / nn, ny / nn, nz / nn)
        # covariance propagation: [p, v] with F = [[1, dt], [0, 1]]; [theta, b] with F = [[1, -dt], [0, 1]]
        P = self.Pp
        P0, P1 = P
        s2 = (pr.accel_noise * dt) ** 2 + pr.accel_walk * pr.accel_walk * dt
        p00 = P0[0] + 2 * dt * P0[1] + dt * dt * P1[1] + 0.25 * dt * dt * s2
        p01 = P0[1] + dt * P1[1] + 0.5 * dt * s2
        p11 = P1[1] + s2
        self.Pp = [[p00, p01], [p01, p11]]
        A0, A1 = self.Pa
        a00 = A0[0] - 2 * dt * A0[1] + dt * dt * A1[1] + (pr.gyro_noise * dt) ** 2
        a01 = A0[1] - dt * A1[1]
        a11 = A1[1] + pr.gyro_bias_walk * pr.gyro_bias_walk * dt
        self.Pa = [[a00, a01], [a01, a11]]
        hist = self._hist
        hist.append((t, p[:], v[:], q))
        horizon = t - pr.history
        while len(hist) > 1 and hist[0][0] < horizon:
            hist.popleft()
        return True

    # ------------------------------------------------------------------ mocap
    def on_mocap(self, t_measured: float, position, quaternion_wxyz) -> bool:
        """Fuse one mocap sample taken at t_measured (may be older than the latest IMU sample)."""
        if type(position) is np.ndarray:
            position = position.tolist()
        if type(quaternion_wxyz) is np.ndarray:
            quaternion_wxyz = quaternion_wxyz.tolist()
        px, py, pz = position
        px, py, pz = float(px), float(py), float(pz)
        qm = tuple([float(c) for c in quaternion_wxyz])
        if not (all(map(math.isfinite, (t_measured, px, py, pz) + qm))
                and abs(math.sqrt(sum([c * c for c in qm])) - 1.0) < 0.1):
            self.counters["mocap_rejected"] += 1
            return False
        qm = _qnormalize(qm)
        pr = self.params
        if not self.valid:
            self.t_mocap = t_measured
            self._initialise(t_measured, (px, py, pz), qm)
            return True
        hist = self._hist
        if self.t is not None and t_measured < hist[0][0] - 0.5e-3:
            self.counters["mocap_dropped"] += 1
            return False
        if t_measured > self.t_mocap:
            self.t_mocap = t_measured
        # the stored estimate nearest to t_measured (walk back from the newest)
        idx = len(hist) - 1
        while idx > 0 and abs(hist[idx - 1][0] - t_measured) <= abs(hist[idx][0] - t_measured):
            idx -= 1
        th, ph, vh, qh = hist[idx]
        if idx < len(hist) - 1:
            self.counters["mocap_late"] += 1
        self.counters["mocap"] += 1
        # --- innovations
        ip0, ip1, ip2 = px - ph[0], py - ph[1], pz - ph[2]
        dq = _qmul((qh[0], -qh[1], -qh[2], -qh[3]), qm)
        sgn = 2.0 if dq[0] >= 0.0 else -2.0
        it0, it1, it2 = sgn * dq[1], sgn * dq[2], sgn * dq[3]          # body-frame rotation vector
        if (max(abs(ip0), abs(ip1), abs(ip2)) > pr.reset_position_jump
                or max(abs(it0), abs(it1), abs(it2)) > pr.reset_attitude_jump):
            self.counters["resets"] += 1
            self._initialise(t_measured, (px, py, pz), qm)
            return True
        # --- Kalman gains (the current covariance, see module docstring)
        P = self.Pp
        S = P[0][0] + pr.position_noise ** 2
        kp, kv = P[0][0] / S, P[0][1] / S
        self.Pp = [[(1 - kp) * P[0][0], (1 - kp) * P[0][1]],
                   [(1 - kp) * P[0][1], P[1][1] - kv * P[0][1]]]
        A = self.Pa
        Sa = A[0][0] + pr.attitude_noise ** 2
        kt, kb = A[0][0] / Sa, A[0][1] / Sa
        self.Pa = [[(1 - kt) * A[0][0], (1 - kt) * A[0][1]],
                   [(1 - kt) * A[0][1], A[1][1] - kb * A[0][1]]]
        dp0, dp1, dp2 = kp * ip0, kp * ip1, kp * ip2
        dv0, dv1, dv2 = kv * ip0, kv * ip1, kv * ip2
        # attitude correction as a world-frame rotation: q <- exp(R_h k theta) (x) q
        rw = _rotate(qh, kt * it0, kt * it1, kt * it2)
        dw, dx, dy, dz = _qexp(*rw)
        # gyro bias: b_true - b_est = kb * innovation (error-state sign convention)
        b = self.b
        self.b = [b[0] + kb * it0, b[1] + kb * it1, b[2] + kb * it2]
        # --- carry the correction forward over the stored estimates from idx on
        sqrt = math.sqrt
        for j in range(idx, len(hist)):
            tj, pj, vj, qj = hist[j]
            d = tj - th
            pj[0] += dp0 + d * dv0
            pj[1] += dp1 + d * dv1
            pj[2] += dp2 + d * dv2
            vj[0] += dv0
            vj[1] += dv1
            vj[2] += dv2
            bw, bx, by, bz = qj            # _qnormalize(_qmul(dqw, qj)), inlined
            nw = dw * bw - dx * bx - dy * by - dz * bz
            nx = dw * bx + dx * bw + dy * bz - dz * by
            ny = dw * by - dx * bz + dy * bw + dz * bx
            nz = dw * bz + dx * by - dy * bx + dz * bw
            nn = sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
            hist[j] = (tj, pj, vj, (nw / nn, nx / nn, ny / nn, nz / nn))
        last = hist[-1]
        self.p = list(last[1])
        self.v = list(last[2])
        self.q = last[3]
        return True

    def _initialise(self, t, p, q):
        pr = self.params
        self.p = list(p)
        self.v = [0.0, 0.0, 0.0]
        self.q = q
        self.valid = True
        self.Pp = [[pr.position_noise ** 2, 0.0], [0.0, 1.0]]
        self.Pa = [[pr.attitude_noise ** 2, 0.0], [0.0, max(pr.gyro_bias_walk, 1e-3) ** 2]]
        self._hist.clear()
        self._hist.append((self.t if self.t is not None else t, list(self.p), list(self.v), self.q))

    # ------------------------------------------------------------------ output
    def estimate(self) -> EstimatedState:
        return EstimatedState(
            t=float(self.t) if self.t is not None else float("nan"),
            p=np.array(self.p), q=np.array(self.q), v=np.array(self.v),
            omega=np.array(self.omega), linear_acceleration_world=np.array(self.a_world),
            valid=self.valid)


__all__ = ["EstimatorParams", "EstimatedState", "StateEstimator"]
