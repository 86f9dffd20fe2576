"""The ROS boundary: message <-> core conversions, in one place.

Only nodes import this module (it imports message packages and, for the
parameter functions, rclpy); the algorithms never do.  Quaternions: messages
x, y, z, w <-> core [w, x, y, z] via tdcqp_core.quaternion; inputs: messages
carry squared rotor speeds in (rad/s)^2, the core Hz^2 (tdcqp_core.units).
"""
from __future__ import annotations

import math

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core import units
from tdcqp_core.horizon import Horizon
from tdcqp_core.model import NX


# --- time -------------------------------------------------------------------
def stamp_to_sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def sec_nanosec(t: float) -> tuple[int, int]:
    """s -> (sec, nanosec) of a builtin_interfaces/Time, rounded to the nanosecond."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def sec_to_stamp(t: float, stamp=None):
    from builtin_interfaces.msg import Time
    stamp = stamp if stamp is not None else Time()
    stamp.sec, stamp.nanosec = sec_nanosec(t)
    return stamp


def tick_of(t: float, dt: float) -> int:
    """Index of the tick at time t on a grid of step dt (robust to float error)."""
    return int(math.floor(t / dt + 0.5))


# --- vectors and quaternions ------------------------------------------------------
def vector3(msg) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.z], dtype=float)


def set_vector3(msg, v) -> None:
    msg.x, msg.y, msg.z = float(v[0]), float(v[1]), float(v[2])


def set_quaternion(msg, q) -> None:
    msg.x, msg.y, msg.z, msg.w = quat.to_ros_xyzw(q)


def finite(*arrays) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


# --- odometry ----------------------------------------------------------------
def fill_odometry(msg, t, p, q, v_world, omega_body, frame_id="world", child_frame_id="base_link"):
    """nav_msgs/Odometry with REP 105 semantics: pose in `frame_id`, twist in the child (body) frame.

    The world-frame linear velocity is rotated into the body frame for the message.
    """
    sec_to_stamp(t, msg.header.stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    p, q_xyzw, v_body, omega = odometry_fields(p, q, v_world, omega_body)
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = p
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = q_xyzw
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z = v_body
    msg.twist.twist.angular.x, msg.twist.twist.angular.y, msg.twist.twist.angular.z = omega
    return msg


def odometry_fields(p, q, v_world, omega_body) -> tuple[tuple, tuple, tuple, tuple]:
    """The values of a nav_msgs/Odometry (REP 105) as float tuples: position, orientation
    (x, y, z, w), linear velocity in the body frame (the world-frame one rotated), angular
    velocity (body).  For fill_odometry and cdr.OdometryEncoder alike."""
    R = quat.to_rotation_matrix(q)
    v_body = R.T @ np.asarray(v_world)
    return ((float(p[0]), float(p[1]), float(p[2])), quat.to_ros_xyzw(q),
            (float(v_body[0]), float(v_body[1]), float(v_body[2])),
            (float(omega_body[0]), float(omega_body[1]), float(omega_body[2])))


def pose_fields(p, q) -> tuple[tuple, tuple]:
    """position, orientation (x, y, z, w) of a geometry_msgs/Pose as float tuples."""
    return (float(p[0]), float(p[1]), float(p[2])), quat.to_ros_xyzw(q)


def odometry_to_state(msg) -> tuple[float, np.ndarray]:
    """nav_msgs/Odometry -> (t, x = [p, q, v_world, omega_body]); ValueError if not finite or not unit."""
    pos, o = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    return odometry_fields_to_state(msg.header.stamp.sec, msg.header.stamp.nanosec, (pos.x, pos.y, pos.z),
                                    (o.x, o.y, o.z, o.w), (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z))


def odometry_fields_to_state(sec: int, nanosec: int, position, orientation_xyzw, linear_body,
                             angular_body) -> tuple[float, np.ndarray]:
    """The fields of a nav_msgs/Odometry (REP 105: the twist in the body frame; as
    cdr.decode_odometry reads them) -> (t, x = [p, q, v_world, omega_body]); ValueError if not
    finite or not unit."""
    p = np.array(position, dtype=float)
    q = quat.from_ros_xyzw(*orientation_xyzw)
    v_body = np.array(linear_body, dtype=float)
    omega = np.array(angular_body, dtype=float)
    if not finite(p, q, v_body, omega):
        raise ValueError("odometry contains NaN or Inf")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 1e-3:
        raise ValueError(f"odometry quaternion norm {n:.6f} is not 1")
    q = q / n
    x = np.concatenate((p, q, quat.to_rotation_matrix(q) @ v_body, omega))
    return sec + nanosec * 1e-9, x


# --- horizon -----------------------------------------------------------------
def horizon_fields(h: Horizon, frame_id="world") -> dict:
    """Core Horizon (inputs Hz^2) -> the fields of a tdcqp_msgs/MpcHorizon by name (inputs
    (rad/s)^2; states and inputs flat float64 arrays; the stamp as sec, nanosec): for
    horizon_to_msg and cdr.encode_mpc_horizon alike."""
    sec, nanosec = sec_nanosec(h.t0)
    return {"sec": sec, "nanosec": nanosec, "frame_id": frame_id, "dt": float(h.dt),
            "nx": int(h.states.shape[1]), "nu": int(h.inputs.shape[1]),
            "states": np.ascontiguousarray(h.states, dtype=float).ravel(),
            "inputs": np.ascontiguousarray(h.inputs, dtype=float).ravel() * units.RAD2_PER_HZ2,
            "status": int(h.status), "status_message": h.status_message, "cost": float(h.cost),
            "solve_time": float(h.solve_time), "iterations": int(h.iterations)}


def horizon_to_msg(h: Horizon, msg, frame_id="world"):
    """Core Horizon (inputs Hz^2) -> tdcqp_msgs/MpcHorizon (inputs (rad/s)^2)."""
    f = horizon_fields(h, frame_id)
    msg.header.stamp.sec, msg.header.stamp.nanosec = f["sec"], f["nanosec"]
    msg.header.frame_id = frame_id
    msg.dt, msg.nx, msg.nu = f["dt"], f["nx"], f["nu"]
    msg.states, msg.inputs = f["states"].tolist(), f["inputs"].tolist()
    msg.status, msg.status_message = f["status"], f["status_message"]
    msg.cost, msg.solve_time, msg.iterations = f["cost"], f["solve_time"], f["iterations"]
    return msg


def horizon_from_msg(msg, n_rotors: int) -> Horizon:
    """tdcqp_msgs/MpcHorizon -> validated core Horizon; ValueError says what is wrong."""
    return horizon_from_fields(stamp_to_sec(msg.header.stamp), msg.dt, msg.nx, msg.nu, msg.states, msg.inputs,
                               msg.status, msg.status_message, msg.cost, msg.solve_time, msg.iterations, n_rotors)


def horizon_from_cdr(fields: dict, n_rotors: int) -> Horizon:
    """A tdcqp_msgs/MpcHorizon as tdcqp_core.ros.cdr.decode_mpc_horizon reads it (serialized, raw=True)
    -> validated core Horizon; ValueError says what is wrong."""
    d = fields
    return horizon_from_fields(d["sec"] + d["nanosec"] * 1e-9, d["dt"], d["nx"], d["nu"], d["states"], d["inputs"],
                               d["status"], d["status_message"], d["cost"], d["solve_time"], d["iterations"], n_rotors)


def horizon_from_fields(t0: float, dt, nx: int, nu: int, states, inputs, status, status_message: str, cost,
                        solve_time, iterations, n_rotors: int) -> Horizon:
    """The fields of a tdcqp_msgs/MpcHorizon (t0 its stamp in s; states, inputs flat, inputs in
    (rad/s)^2) -> validated core Horizon; ValueError says what is wrong."""
    if nx != NX or nu != n_rotors:
        raise ValueError(f"horizon nx={nx}, nu={nu}; expected nx={NX}, nu={n_rotors}")
    states = np.asarray(states, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    if states.size % NX or inputs.size % n_rotors or states.size // NX != inputs.size // n_rotors + 1:
        raise ValueError(f"horizon sizes inconsistent: {states.size} state values, {inputs.size} input values")
    h = Horizon(t0=t0, dt=float(dt),
                states=states.reshape(-1, NX), inputs=inputs.reshape(-1, n_rotors) / units.RAD2_PER_HZ2,
                status=int(status), status_message=status_message, cost=float(cost),
                solve_time=float(solve_time), iterations=int(iterations))
    h.validate(n_rotors)
    return h


def gaps_from_cdr(raw: bytes) -> list:
    """mpc/gaps (std_msgs/Float64MultiArray [start, end, ...] s of sim time) -> [(start, end), ...];
    ValueError if it is malformed or a window is empty."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    try:
        data = list(deserialize_message(raw, Float64MultiArray).data)
    except Exception as e:   # noqa: BLE001 (a malformed message of any kind)
        raise ValueError(f"malformed message: {e}") from None
    if len(data) % 2 or not all(a < b for a, b in zip(data[::2], data[1::2])):
        raise ValueError(f"need [start, end, ...] with start < end, got {data}")
    return list(zip(data[::2], data[1::2]))

