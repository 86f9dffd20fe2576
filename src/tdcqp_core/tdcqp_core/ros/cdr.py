"""CDR (de)serialisation of the graph's 1 kHz messages, without rclpy's message objects.

rclpy turns every message it publishes or takes into Python objects field by field: for
sensor_msgs/Imu that was measured here at ~25 us per publish and ~60 us per typed
callback, against ~7 us and ~11 us with serialized bytes (`publisher.publish(bytes)`,
`create_subscription(..., raw=True)`).  At 1 kHz per topic, with four such topics in a
tick, that is the difference between a graph that keeps up with real time and one that
does not (docs/architecture.md "The 1 kHz codecs").  So the hot topics (imu, rotor_speed_cmd,
inner/status, /clock; mocap/pose, rotor_speeds, ground_truth, odometry; the NMPC's mpc/horizon
and reference, and its odometry in: their message objects cost ~3-5x the bytes, measured in
docs/architecture.md "The 1 kHz codecs") are written and read here with `struct`, in the wire format of
ROS 2's DDS middlewares: plain CDR, little endian (encapsulation 00 01 00 00), each
primitive aligned to its size counted from the end of the 4-byte encapsulation header.
src/tdcqp_core/test/test_cdr.py checks every codec byte for byte against rclpy's own serialisation.

Readers raise ValueError on anything malformed (short, wrong encapsulation, absurd
lengths), so that a node rejects it at its boundary and counts it.
"""
from __future__ import annotations

import struct

ENCAPSULATION = b"\x00\x01\x00\x00"     # CDR_LE
_HEAD = len(ENCAPSULATION)
_MAX_SEQUENCE = 1 << 16                 # far above any message of this graph


_STAMP_LE, _STAMP_BE = struct.Struct("<iI").unpack_from, struct.Struct(">iI").unpack_from


def stamp_ns(raw: bytes) -> int:
    """The stamp, in ns, of a serialized message whose first field is a builtin_interfaces/Time
    (a std_msgs/Header, or rosgraph_msgs/Clock): right after the 4-byte encapsulation header,
    in the byte order it names (byte 1: 1 little endian, 0 big endian)."""
    sec, nanosec = (_STAMP_LE if raw[1] == 1 else _STAMP_BE)(raw, _HEAD)
    return sec * 1_000_000_000 + nanosec


def _pad(offset: int, size: int) -> int:
    """Padding before a primitive of `size` bytes at `offset` (relative to the payload)."""
    return (-offset) % size


_I32, _U32, _F64 = (struct.Struct(f).unpack_from for f in ("<i", "<I", "<d"))


class CdrReader:
    """Reads primitives with CDR alignment from a serialized message."""

    __slots__ = ("raw", "pos")

    def __init__(self, raw: bytes):
        if len(raw) < _HEAD or raw[:2] != ENCAPSULATION[:2]:
            raise ValueError(f"not a little-endian CDR message ({bytes(raw[:4])!r}, {len(raw)} bytes)")
        self.raw = raw
        self.pos = _HEAD

    def _take(self, size: int, align: int) -> int:
        pos = self.pos
        start = pos + (_HEAD - pos) % align        # _pad(pos - _HEAD, align), inlined
        end = start + size
        if end > len(self.raw):
            raise ValueError(f"message truncated: need {end} bytes, have {len(self.raw)}")
        self.pos = end
        return start

    def u8(self) -> int:
        return self.raw[self._take(1, 1)]

    def boolean(self) -> bool:
        return self.raw[self._take(1, 1)] != 0

    def i32(self) -> int:
        return _I32(self.raw, self._take(4, 4))[0]

    def u32(self) -> int:
        return _U32(self.raw, self._take(4, 4))[0]

    def f64(self) -> float:
        return _F64(self.raw, self._take(8, 8))[0]

    def _length(self) -> int:
        n = self.u32()
        if n > _MAX_SEQUENCE:
            raise ValueError(f"sequence or string length {n} is absurd")
        return n

    def string(self) -> str:
        n = self._length()
        if n == 0:              # some writers send an empty string as length 0
            return ""
        start = self._take(n, 1)
        return bytes(self.raw[start:start + n - 1]).decode("utf-8", errors="replace")

    def f64_array(self, n: int) -> tuple:
        if n == 0:
            return ()
        return struct.unpack_from(f"<{n}d", self.raw, self._take(8 * n, 8))

    def f64_sequence(self) -> tuple:
        return self.f64_array(self._length())   # n = 0: no alignment padding follows the length

    def bool_sequence(self) -> tuple:
        n = self._length()
        start = self._take(n, 1)
        return tuple(b != 0 for b in self.raw[start:start + n])

    def header(self) -> tuple[int, int, str]:
        return self.i32(), self.u32(), self.string()


_STAMP_NAME = struct.Struct("<iII").unpack_from      # stamp sec, nanosec, frame_id length (its NUL counted)
_STAMP_NAME_PACK = struct.Struct("<iII").pack


def _header_fixed(raw: bytes) -> tuple[int, int, int]:
    """(sec, nanosec, offset of the first 8-aligned field after the frame_id) of a message that
    starts with a std_msgs/Header; ValueError as CdrReader raises it."""
    if len(raw) < _HEAD + 12 or raw[0] != 0 or raw[1] != 1:
        CdrReader(raw).header()          # raises what is wrong
        raise ValueError(f"message truncated: {len(raw)} bytes")
    sec, nanosec, n = _STAMP_NAME(raw, _HEAD)
    if n > _MAX_SEQUENCE:
        raise ValueError(f"sequence or string length {n} is absurd")
    return sec, nanosec, _HEAD + ((12 + n + 7) & ~7)


def header_stamp(raw: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a message that starts with a std_msgs/Header, its header checked
    (little-endian CDR, the frame_id inside the message); ValueError otherwise.  For a reader
    that needs the stamp only (the simulator's lockstep wait for a horizon)."""
    sec, nanosec, _ = _header_fixed(raw)
    end = _HEAD + 12 + _STAMP_NAME(raw, _HEAD)[2]
    if end > len(raw):
        raise ValueError(f"message truncated: need {end} bytes, have {len(raw)}")
    return sec, nanosec


def _frame_id(raw: bytes) -> str:
    """The frame_id of a message that starts with a std_msgs/Header (checked by _header_fixed)."""
    n = _STAMP_NAME(raw, _HEAD)[2]
    return raw[_HEAD + 12:_HEAD + 11 + n].decode("utf-8", errors="replace") if n else ""


# --- rosgraph_msgs/Clock ---------------------------------------------------------
_CLOCK = struct.Struct("<4siI")


def encode_clock(sec: int, nanosec: int) -> bytes:
    return _CLOCK.pack(ENCAPSULATION, sec, nanosec)


# --- sensor_msgs/Imu -------------------------------------------------------------
class ImuEncoder:
    """sensor_msgs/Imu with a fixed frame_id and fixed covariances: one struct.pack per sample."""

    def __init__(self, frame_id: str, orientation_covariance=(0.0,) * 9,
                 angular_velocity_covariance=(0.0,) * 9, linear_acceleration_covariance=(0.0,) * 9):
        name = frame_id.encode("utf-8") + b"\x00"
        pad = _pad(8 + 4 + len(name), 8)
        self._struct = struct.Struct(f"<4siII{len(name)}s{pad}x4d9d3d9d3d9d")
        self._name = name
        self._cov = tuple(float(x) for x in (*orientation_covariance, *angular_velocity_covariance,
                                              *linear_acceleration_covariance))
        assert len(self._cov) == 27

    def encode(self, sec: int, nanosec: int, orientation_xyzw, angular_velocity, linear_acceleration) -> bytes:
        c = self._cov
        return self._struct.pack(ENCAPSULATION, sec, nanosec, len(self._name), self._name,
                                 *orientation_xyzw, *c[0:9], *angular_velocity, *c[9:18],
                                 *linear_acceleration, *c[18:27])


_IMU_DOUBLES = 8 * (4 + 9 + 3 + 9 + 3 + 9)     # orientation, angular velocity, linear acceleration, covariances
_IMU_RATES = struct.Struct("<3d72x3d").unpack_from   # angular_velocity, (its covariance), linear_acceleration


def decode_imu(raw: bytes) -> tuple[int, int, tuple, tuple]:
    """(sec, nanosec, angular_velocity (3), linear_acceleration (3)) of a sensor_msgs/Imu.

    Fixed layout after the frame_id (the per-sample path: one unpack, not a CdrReader walk):
    the doubles start at the first 8-aligned offset after it."""
    sec, nanosec, data = _header_fixed(raw)
    if data + _IMU_DOUBLES > len(raw):
        raise ValueError(f"message truncated: need {data + _IMU_DOUBLES} bytes, have {len(raw)}")
    wx, wy, wz, fx, fy, fz = _IMU_RATES(raw, data + 8 * (4 + 9))
    return sec, nanosec, (wx, wy, wz), (fx, fy, fz)


# --- tdcqp_msgs/RotorSpeeds ------------------------------------------------------
class RotorSpeedsEncoder:
    """tdcqp_msgs/RotorSpeeds with a fixed frame_id and number of rotors."""

    def __init__(self, frame_id: str, n_rotors: int):
        name = frame_id.encode("utf-8") + b"\x00"
        end = 8 + 4 + len(name)
        pad_len = _pad(end, 4)
        pad_data = _pad(end + pad_len + 4, 8)
        self._struct = struct.Struct(f"<4siII{len(name)}s{pad_len}xI{pad_data}x{n_rotors}d")
        self._name, self.n = name, n_rotors

    def encode(self, sec: int, nanosec: int, speeds) -> bytes:
        return self._struct.pack(ENCAPSULATION, sec, nanosec, len(self._name), self._name, self.n, *speeds)


_DOUBLES: dict = {}                  # n -> the unpack_from of n little-endian doubles


def _doubles(n: int):
    f = _DOUBLES.get(n)
    if f is None:
        f = _DOUBLES[n] = struct.Struct(f"<{n}d").unpack_from
    return f


def decode_rotor_speeds(raw: bytes) -> tuple[int, int, tuple]:
    """(sec, nanosec, speeds) of a tdcqp_msgs/RotorSpeeds.

    Fixed layout (the simulator's per-tick path: one unpack, not a CdrReader walk): the
    sequence length at the first 4-aligned offset after the frame_id, the doubles at the
    first 8-aligned one after that (none after an empty sequence, as CdrReader reads it)."""
    sec, nanosec, _ = _header_fixed(raw)
    pos = 12 + _STAMP_NAME(raw, _HEAD)[2]
    pos = _HEAD + pos + (-pos) % 4
    if pos + 4 > len(raw):
        raise ValueError(f"message truncated: need {pos + 4} bytes, have {len(raw)}")
    n = _U32(raw, pos)[0]
    if n == 0:
        return sec, nanosec, ()
    if n > _MAX_SEQUENCE:
        raise ValueError(f"sequence or string length {n} is absurd")
    pos += 4
    pos += (_HEAD - pos) % 8
    if pos + 8 * n > len(raw):
        raise ValueError(f"message truncated: need {pos + 8 * n} bytes, have {len(raw)}")
    return sec, nanosec, _doubles(n)(raw, pos)


#: tdcqp_msgs/RotorEffectiveness has RotorSpeeds' layout (std_msgs/Header, float64[]): the same codec
RotorEffectivenessEncoder = RotorSpeedsEncoder
decode_rotor_effectiveness = decode_rotor_speeds


# --- geometry_msgs/PoseStamped ----------------------------------------------------
class PoseStampedEncoder:
    """geometry_msgs/PoseStamped with a fixed frame_id."""

    def __init__(self, frame_id: str):
        name = frame_id.encode("utf-8") + b"\x00"
        pad = _pad(8 + 4 + len(name), 8)
        self._struct = struct.Struct(f"<4siII{len(name)}s{pad}x3d4d")
        self._name = name

    def encode(self, sec: int, nanosec: int, position, orientation_xyzw) -> bytes:
        return self._struct.pack(ENCAPSULATION, sec, nanosec, len(self._name), self._name,
                                 *position, *orientation_xyzw)


_POSE = struct.Struct("<3d4d").unpack_from


def decode_pose_stamped(raw: bytes) -> tuple[int, int, str, tuple, tuple]:
    """(sec, nanosec, frame_id, position (3), orientation_xyzw (4)) of a geometry_msgs/PoseStamped."""
    sec, nanosec, data = _header_fixed(raw)
    if data + 56 > len(raw):
        raise ValueError(f"message truncated: need {data + 56} bytes, have {len(raw)}")
    px, py, pz, qx, qy, qz, qw = _POSE(raw, data)
    return sec, nanosec, _frame_id(raw), (px, py, pz), (qx, qy, qz, qw)


# --- nav_msgs/Odometry -------------------------------------------------------------
class OdometryEncoder:
    """nav_msgs/Odometry with fixed frame_id and child_frame_id and zero covariances
    (pose: position, orientation, 36 zeros; twist: linear, angular, 36 zeros)."""

    def __init__(self, frame_id: str, child_frame_id: str):
        name = frame_id.encode("utf-8") + b"\x00"
        child = child_frame_id.encode("utf-8") + b"\x00"
        end = 8 + 4 + len(name)
        pad_child = _pad(end, 4)
        pad_data = _pad(end + pad_child + 4 + len(child), 8)
        self._struct = struct.Struct(f"<4siII{len(name)}s{pad_child}xI{len(child)}s{pad_data}x3d4d288x3d3d288x")
        self._head = (len(name), name, len(child), child)

    def encode(self, sec: int, nanosec: int, position, orientation_xyzw, linear, angular) -> bytes:
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._head, *position, *orientation_xyzw,
                                 *linear, *angular)


_ODOMETRY = struct.Struct("<7d288x6d288x")      # pose, its covariance, twist, its covariance


def decode_odometry(raw: bytes) -> tuple[int, int, str, str, tuple, tuple, tuple, tuple]:
    """(sec, nanosec, frame_id, child_frame_id, position (3), orientation_xyzw (4), linear (3),
    angular (3): the twist as on the wire, in the child frame) of a nav_msgs/Odometry: the two
    strings walked, the doubles after them in one unpack (the whole message must be there)."""
    r = CdrReader(raw)
    sec, nanosec, frame_id = r.header()
    child = r.string()
    start = r._take(_ODOMETRY.size, 8)
    v = _ODOMETRY.unpack_from(raw, start)
    return sec, nanosec, frame_id, child, v[0:3], v[3:7], v[7:10], v[10:13]


def decode_odometry_pose(raw: bytes) -> tuple[int, int, tuple, tuple]:
    """(sec, nanosec, position (3), orientation_xyzw (4)) of a nav_msgs/Odometry (the run
    monitor's tracking errors read no more of ground_truth)."""
    sec, nanosec, _, _, p, q, _, _ = decode_odometry(raw)
    return sec, nanosec, p, q


# --- tdcqp_msgs/MpcHorizon ---------------------------------------------------------
_U32_PACK = struct.Struct("<I").pack
_HORIZON_HEAD = struct.Struct("<dII").pack       # dt, nx, nu
_HORIZON_TAIL = struct.Struct("<ddI").pack       # cost, solve_time, iterations


def encode_mpc_horizon(sec: int, nanosec: int, frame_id: str, dt: float, nx: int, nu: int, states, inputs,
                       status: int, status_message: str, cost: float, solve_time: float, iterations: int) -> bytes:
    """tdcqp_msgs/MpcHorizon, fields in the order of the .msg file; `states` and `inputs` flat
    float64 numpy arrays (their bytes are the sequences' doubles).  The padding is zeros; no
    padding after the length of an empty sequence (as rclpy writes it)."""
    out = bytearray(ENCAPSULATION)

    def align(size: int) -> None:
        pad = (_HEAD - len(out)) % size
        if pad:
            out.extend(bytes(pad))
    name = frame_id.encode("utf-8") + b"\x00"
    out += _STAMP_NAME_PACK(sec, nanosec, len(name))
    out += name
    align(8)
    out += _HORIZON_HEAD(dt, nx, nu)
    for a in (states, inputs):
        align(4)
        out += _U32_PACK(a.size)
        if a.size:
            align(8)
            out += a.astype("<f8", copy=False).tobytes()
    out.append(status & 0xFF)
    text = status_message.encode("utf-8") + b"\x00"
    align(4)
    out += _U32_PACK(len(text))
    out += text
    align(8)
    out += _HORIZON_TAIL(cost, solve_time, iterations)
    return bytes(out)


def decode_mpc_horizon(raw: bytes) -> dict:
    """Every field of a tdcqp_msgs/MpcHorizon, by name (stamp as sec, nanosec; states and
    inputs as float64 numpy arrays over the bytes, flat as on the wire)."""
    import numpy as np
    r = CdrReader(raw)
    sec, nanosec, frame_id = r.header()
    out = {"sec": sec, "nanosec": nanosec, "frame_id": frame_id, "dt": r.f64(), "nx": r.u32(), "nu": r.u32()}
    for name in ("states", "inputs"):
        n = r._length()          # (an empty sequence has no alignment padding in rclpy's bytes)
        out[name] = np.frombuffer(raw, "<f8", n, r._take(8 * n, 8)) if n else np.zeros(0)
    out.update(status=r.u8(), status_message=r.string(), cost=r.f64(), solve_time=r.f64(), iterations=r.u32())
    return out


# --- tdcqp_msgs/InnerLoopStatus ----------------------------------------------------
class InnerStatusEncoder:
    """tdcqp_msgs/InnerLoopStatus with a fixed frame_id: one struct.pack per message, the layout
    (CDR alignment of every field, as CdrReader reads it) made once per mode and sequence lengths."""

    def __init__(self, frame_id: str):
        self._name = frame_id.encode("utf-8") + b"\x00"
        self._layouts: dict = {}

    def _layout(self, mode: bytes, lengths: tuple) -> struct.Struct:
        fmt, off = ["<4siI"], 8                     # encapsulation; stamp (payload offset 8 after it)

        def field(code: str, size: int, align: int) -> None:
            nonlocal off
            pad = _pad(off, align)
            fmt.append(f"{pad}x{code}" if pad else code)
            off += pad + size
        field("I", 4, 4)
        field(f"{len(self._name)}s", len(self._name), 1)            # header.frame_id
        field("I", 4, 4)
        field(f"{len(mode)}s", len(mode), 1)                        # mode
        field("12d", 96, 8)                                         # nu, acceleration (float64[6] each)
        for n in lengths[:3]:                                       # u0, du, command
            field("I", 4, 4)
            if n:                                                   # no padding after an empty one (as rclpy)
                field(f"{n}d", 8 * n, 8)
        field("I", 4, 4)
        field(f"{lengths[3]}?", lengths[3], 1)                      # at_limit
        field("B", 1, 1)                                            # qp_status
        field("I", 4, 4)                                            # qp_iterations
        field("2d", 16, 8)                                          # compute_time, horizon_age
        field("?", 1, 1)                                            # holding_hover
        field("I", 4, 4)                                            # status_message's length; its bytes follow
        return struct.Struct("".join(fmt))

    def encode(self, sec: int, nanosec: int, mode: str, nu, acceleration, u0, du, command, at_limit,
               qp_status: int, qp_iterations: int, compute_time: float, horizon_age: float,
               holding_hover: bool, status_message: str) -> bytes:
        m = mode.encode("utf-8") + b"\x00"
        key = (m, len(u0), len(du), len(command), len(at_limit))
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = self._layout(m, key[1:])
        text = status_message.encode("utf-8") + b"\x00"
        return layout.pack(ENCAPSULATION, sec, nanosec, len(self._name), self._name, len(m), m, *nu, *acceleration,
                           len(u0), *u0, len(du), *du, len(command), *command, len(at_limit), *at_limit,
                           qp_status & 0xFF, qp_iterations, compute_time, horizon_age, holding_hover,
                           len(text)) + text


_STATUS_ENCODERS: dict = {}


def encode_inner_status(sec: int, nanosec: int, frame_id: str, mode: str, nu, acceleration, u0, du,
                        command, at_limit, qp_status: int, qp_iterations: int, compute_time: float,
                        horizon_age: float, holding_hover: bool, status_message: str) -> bytes:
    """tdcqp_msgs/InnerLoopStatus, fields in the order of the .msg file (InnerStatusEncoder of frame_id)."""
    enc = _STATUS_ENCODERS.get(frame_id)
    if enc is None:
        enc = _STATUS_ENCODERS[frame_id] = InnerStatusEncoder(frame_id)
    return enc.encode(sec, nanosec, mode, nu, acceleration, u0, du, command, at_limit, qp_status, qp_iterations,
                      compute_time, horizon_age, holding_hover, status_message)


def decode_inner_status(raw: bytes) -> dict:
    """Every field of a tdcqp_msgs/InnerLoopStatus, by name (stamp as sec, nanosec)."""
    r = CdrReader(raw)
    sec, nanosec, frame_id = r.header()
    return {"sec": sec, "nanosec": nanosec, "frame_id": frame_id, "mode": r.string(),
            "nu": r.f64_array(6), "acceleration": r.f64_array(6), "u0": r.f64_sequence(),
            "du": r.f64_sequence(), "command": r.f64_sequence(), "at_limit": r.bool_sequence(),
            "qp_status": r.u8(), "qp_iterations": r.u32(), "compute_time": r.f64(),
            "horizon_age": r.f64(), "holding_hover": r.boolean(), "status_message": r.string()}
