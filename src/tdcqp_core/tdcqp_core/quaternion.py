"""Quaternion and SO(3) functions: the one place for the convention.

Inside the core a unit quaternion is a numpy array [w, x, y, z] (Hamilton
product, as in the paper's (1a)); it rotates body (FLU) vectors into the world
(ENU) frame: v_W = R(q) v_R.  ROS messages carry (x, y, z, w): convert only at
the node boundary with `from_ros_xyzw` / `to_ros_xyzw`.
"""
from __future__ import annotations

import math

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def normalize(q: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"cannot normalise quaternion {q!r}")
    return np.asarray(q, dtype=float) / n


def to_rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R(q) in SO(3), body -> world."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_matrix_floats(w: float, x: float, y: float, z: float) -> tuple:
    """The nine entries of R(q), row-major, as Python floats (for per-tick code that
    avoids small numpy calls); the same formula as `to_rotation_matrix`."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def from_rotation_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] with w >= 0 for a rotation matrix."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = normalize(np.array(q))
    return q if q[0] >= 0.0 else -q


def from_axis_angle(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    h = 0.5 * angle
    return np.concatenate(([math.cos(h)], math.sin(h) * axis))


def from_euler_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """q = Rz(yaw) Ry(pitch) Rx(roll) (ZYX, as REP 103)."""
    qz = from_axis_angle([0, 0, 1], yaw)
    qy = from_axis_angle([0, 1, 0], pitch)
    qx = from_axis_angle([1, 0, 0], roll)
    return multiply(multiply(qz, qy), qx)


def to_euler_rpy(q: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] in rad of q (ZYX convention)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def error_vector(q: np.ndarray, q_d: np.ndarray) -> np.ndarray:
    """Attitude error of (4): q_err = (q (x) q_d^-1)_{x,y,z}.

    The sign is made unique by taking the product with a non-negative scalar
    part (q and -q are the same attitude).
    """
    e = multiply(q, conjugate(q_d))
    return e[1:] if e[0] >= 0.0 else -e[1:]


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1), short arc."""
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        return normalize(q0 + s * (q1 - q0))
    theta = math.acos(d)
    sin_theta = math.sin(theta)
    return (math.sin((1.0 - s) * theta) * q0 + math.sin(s * theta) * q1) / sin_theta


def kinematics(q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Quaternion derivative of (1a): q_dot = 1/2 q (x) [0, omega], omega in body frame."""
    return 0.5 * multiply(q, np.concatenate(([0.0], omega)))


def from_ros_xyzw(x: float, y: float, z: float, w: float) -> np.ndarray:
    """ROS (x, y, z, w) -> core [w, x, y, z]."""
    return np.array([w, x, y, z], dtype=float)


def to_ros_xyzw(q: np.ndarray) -> tuple[float, float, float, float]:
    """Core [w, x, y, z] -> ROS (x, y, z, w)."""
    return float(q[1]), float(q[2]), float(q[3]), float(q[0])


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
