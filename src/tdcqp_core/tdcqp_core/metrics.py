"""Tracking metrics of the paper's Table II: RMS position error e_p [m] and
RMS attitude error e_q as roll, pitch, yaw [deg], over the tracking phase only
(take-off and landing excluded, Sec. V-C)."""
from __future__ import annotations

import math

import numpy as np

from tdcqp_core import quaternion as quat


def input_bounds_sq(vehicle) -> tuple[float, float]:
    """[u_min, u_max] of (17) in (rad/s)^2, widened by 1e-6 u_max^2: a law's input u = u0 + du
    outside it is an input-bound violation (the count of Table II's runs)."""
    slack = 1e-6 * vehicle.speed_max ** 2
    return vehicle.speed_min ** 2 - slack, vehicle.speed_max ** 2 + slack


def command_bounds(vehicle) -> tuple[float, float]:
    """[speed_min, speed_max] in rad/s, widened by 1e-9 speed_max: a rotor speed command outside
    it is a command-bound violation (a tick whose command has one counts once)."""
    tol = 1e-9 * vehicle.speed_max
    return vehicle.speed_min - tol, vehicle.speed_max + tol


def percentiles(values, scale: float = 1.0) -> dict:
    """{p50, p99, max} of a sample (empty -> None entries)."""
    a = np.asarray(values, dtype=float) * scale
    if a.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def attitude_error_rpy(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """Attitude error q (x) q_d^-1 as [roll, pitch, yaw] in rad."""
    return quat.to_euler_rpy(quat.multiply(q, quat.conjugate(q_d)))


def tracking_errors(times, positions, quaternions, trajectory) -> dict:
    """RMS errors against `trajectory` (tdcqp_core.trajectories) over its tracking phase.

    times (n,), positions (n, 3), quaternions (n, 4) [w, x, y, z] of the true vehicle.
    Desired attitude is the identity (paper Sec. V-C).  Returns rms_position_m,
    rms_attitude_deg (None if no sample falls in the tracking phase) and the count.
    """
    t = np.asarray(times, float)
    t0, t1 = trajectory.tracking_interval
    m = (t >= t0) & (t < t1)
    if not np.any(m):
        return {"rms_position_m": None, "rms_attitude_deg": None, "samples": 0}
    P, _, _ = trajectory.sample_array(t[m])
    e_p = np.asarray(positions, float)[m] - P
    e_q = np.array([attitude_error_rpy(q, quat.IDENTITY) for q in np.asarray(quaternions, float)[m]])
    rms = lambda e: [float(math.sqrt(np.mean(e[:, i] ** 2))) for i in range(3)]  # noqa: E731
    return {"rms_position_m": rms(e_p), "rms_attitude_deg": [math.degrees(x) for x in rms(e_q)],
            "samples": int(m.sum())}
