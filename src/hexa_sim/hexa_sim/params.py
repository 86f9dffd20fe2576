"""Simulator parameters: one flat, validated parameter set (ROS 2 params-file shaped).

ROS 2 parameters are flat dotted names with scalar or homogeneous-list values, so
the simulator's parameters are too (config/sim.yaml, node `sim_node`).  This module
turns such a flat dict into a typed, validated `SimParams` and back:

    sim_params_from_dict(d) -> SimParams     # every value checked, clear ValueError
    sim_params_to_dict(p)   -> dict          # flat, ROS-parameter-shaped (round trip)
    default_sim_params()    -> SimParams     # config/sim.yaml, block `sim_node`

Keys missing from `d` take the defaults of the dataclasses below (the same numbers
as config/sim.yaml), so a scenario file only states what it changes.  Unknown keys
are an error (they are almost always typos), unless `allow_unknown=True`.

Units: SI throughout; angles in degrees only where the name says `_deg`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

#: keys a ROS node always has that are not simulator parameters
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


# --------------------------------------------------------------------------- groups
@dataclasses.dataclass(frozen=True)
class PhysicsParams:
    dt: float = 0.001                 # s, one tick = one mj_step
    integrator: str = "rk4"           # rk4 | implicitfast | euler
    gravity: float = 0.0              # m/s^2; 0 = take the vehicle's gravity


@dataclasses.dataclass(frozen=True)
class ImuParams:
    rate: float = 1000.0              # Hz
    latency: float = 0.0              # s, extra delivery delay (the sample is stamped at the tick's start)
    accel_noise_std: float = 0.05     # m/s^2, white, per sample
    gyro_noise_std: float = 0.003     # rad/s, white, per sample
    accel_bias: tuple = (0.0, 0.0, 0.0)            # m/s^2, initial bias
    gyro_bias: tuple = (0.0, 0.0, 0.0)             # rad/s, initial bias
    accel_bias_random_walk: float = 1e-4           # m/s^2/sqrt(s)
    gyro_bias_random_walk: float = 1e-5            # rad/s/sqrt(s)
    vibration_accel_amplitude: float = 0.0         # m/s^2 at max rotor speed (rotor imbalance)
    vibration_gyro_amplitude: float = 0.0          # rad/s at max rotor speed


@dataclasses.dataclass(frozen=True)
class MocapParams:
    rate: float = 200.0               # Hz
    latency: float = 0.005            # s
    position_noise_std: float = 0.0005      # m, white, per axis
    attitude_noise_std: float = 0.002       # rad, white rotation vector, per axis


@dataclasses.dataclass(frozen=True)
class RotorSensorParams:
    rate: float = 100.0               # Hz (ESC telemetry is slower than the loop)
    latency: float = 0.0              # s
    noise_std: float = 1.0            # rad/s, white


@dataclasses.dataclass(frozen=True)
class GroundTruthParams:
    rate: float = 200.0               # Hz; for metrics only, never for control


@dataclasses.dataclass(frozen=True)
class CrashParams:
    max_tilt_deg: float = 75.0        # angle between body z and world z
    max_touchdown_speed: float = 1.5  # m/s, vertical speed at a ground contact after take-off
    takeoff_clearance: float = 0.05   # m, feet above the ground that counts as airborne
    max_distance: float = 100.0       # m from the world origin (divergence)
    max_speed: float = 30.0           # m/s (divergence)
    max_angular_rate: float = 40.0    # rad/s (divergence)


@dataclasses.dataclass(frozen=True)
class StartParams:
    x: float = 0.0                    # m
    y: float = 0.0                    # m
    height: float = 0.0               # m of the feet above the ground (0: standing on it)
    yaw_deg: float = 0.0
    rotors_at_hover: bool = False     # start with rotors at the true hover speeds (else idle)


@dataclasses.dataclass(frozen=True)
class FrameParams:
    """Simulator-only geometry (collision / visuals); the dynamics is the Vehicle's."""
    gear_height: float = 0.20         # m, body origin above the feet's contact points
    gear_radius: float = 0.22         # m, horizontal distance of the 4 feet from the centre
    propeller_radius: float = 0.165   # m (13 in propellers), visual only


@dataclasses.dataclass(frozen=True)
class WindParams:
    """Wind and turbulence: F = k_d (v_wind - v) on the CoM, plus a random torque.

    v_wind = mean + n(t), n a first-order Gauss-Markov (Ornstein-Uhlenbeck) process
    per axis: n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi,  a = exp(-dt / T).
    """
    velocity: tuple = (0.0, 0.0, 0.0)      # m/s, mean wind (world)
    turbulence_std: float = 0.0            # m/s, stationary std of n per axis
    turbulence_time_constant: float = 0.5  # s, T
    drag_coefficient: float = 0.3          # N s/m, k_d (linear in the air-relative velocity)
    torque_std: float = 0.0                # N m, stationary std of the random torque per axis


@dataclasses.dataclass(frozen=True)
class Payload:
    """A point mass hanging on a rope (a length-limited tendon) from an anchor on the frame."""
    mass: float                 # kg
    rope_length: float          # m, anchor to the mass's centre
    anchor: tuple               # m, anchor point in the body (geometric) frame
    radius: float = 0.03        # m, of the sphere (collision with the ground)


@dataclasses.dataclass(frozen=True)
class SimParams:
    seed: int = 0
    physics: PhysicsParams = PhysicsParams()
    imu: ImuParams = ImuParams()
    mocap: MocapParams = MocapParams()
    rotor_sensor: RotorSensorParams = RotorSensorParams()
    ground_truth: GroundTruthParams = GroundTruthParams()
    crash: CrashParams = CrashParams()
    start: StartParams = StartParams()
    frame: FrameParams = FrameParams()
    wind: WindParams = WindParams()
    payloads: tuple = ()                    # tuple[Payload, ...]
    mismatch: dict = dataclasses.field(default_factory=dict)  # for Vehicle.perturbed
    noise_enabled: bool = True              # master switch: False = every sensor exact

    def without_noise(self) -> "SimParams":
        return dataclasses.replace(self, noise_enabled=False)


# --------------------------------------------------------------------------- flat schema
# flat name -> (group attribute, field, kind, lower bound, upper bound, length)
# kind: float | int | bool | str | vec (list of floats)
_INF = math.inf
_SCHEMA: dict[str, tuple] = {
    "seed": (None, "seed", "int", 0, 2**31 - 1, None),
    "noise_enabled": (None, "noise_enabled", "bool", None, None, None),
    "physics.dt": ("physics", "dt", "float", 1e-5, 0.01, None),
    "physics.integrator": ("physics", "integrator", "str", ("rk4", "implicitfast", "euler"), None, None),
    "physics.gravity": ("physics", "gravity", "float", 0.0, 30.0, None),
    "imu.rate": ("imu", "rate", "float", 1e-3, 1e5, None),
    "imu.latency": ("imu", "latency", "float", 0.0, 1.0, None),
    "imu.accel_noise_std": ("imu", "accel_noise_std", "float", 0.0, 100.0, None),
    "imu.gyro_noise_std": ("imu", "gyro_noise_std", "float", 0.0, 10.0, None),
    "imu.accel_bias": ("imu", "accel_bias", "vec", -100.0, 100.0, 3),
    "imu.gyro_bias": ("imu", "gyro_bias", "vec", -10.0, 10.0, 3),
    "imu.accel_bias_random_walk": ("imu", "accel_bias_random_walk", "float", 0.0, 10.0, None),
    "imu.gyro_bias_random_walk": ("imu", "gyro_bias_random_walk", "float", 0.0, 1.0, None),
    "imu.vibration_accel_amplitude": ("imu", "vibration_accel_amplitude", "float", 0.0, 100.0, None),
    "imu.vibration_gyro_amplitude": ("imu", "vibration_gyro_amplitude", "float", 0.0, 10.0, None),
    "mocap.rate": ("mocap", "rate", "float", 1e-3, 1e4, None),
    "mocap.latency": ("mocap", "latency", "float", 0.0, 1.0, None),
    "mocap.position_noise_std": ("mocap", "position_noise_std", "float", 0.0, 1.0, None),
    "mocap.attitude_noise_std": ("mocap", "attitude_noise_std", "float", 0.0, 1.0, None),
    "rotor_sensor.rate": ("rotor_sensor", "rate", "float", 1e-3, 1e5, None),
    "rotor_sensor.latency": ("rotor_sensor", "latency", "float", 0.0, 1.0, None),
    "rotor_sensor.noise_std": ("rotor_sensor", "noise_std", "float", 0.0, 1000.0, None),
    "ground_truth.rate": ("ground_truth", "rate", "float", 1e-3, 1e5, None),
    "crash.max_tilt_deg": ("crash", "max_tilt_deg", "float", 1.0, 180.0, None),
    "crash.max_touchdown_speed": ("crash", "max_touchdown_speed", "float", 0.0, 100.0, None),
    "crash.takeoff_clearance": ("crash", "takeoff_clearance", "float", 0.0, 10.0, None),
    "crash.max_distance": ("crash", "max_distance", "float", 0.1, 1e6, None),
    "crash.max_speed": ("crash", "max_speed", "float", 0.1, 1e4, None),
    "crash.max_angular_rate": ("crash", "max_angular_rate", "float", 0.1, 1e4, None),
    "start.x": ("start", "x", "float", -1e4, 1e4, None),
    "start.y": ("start", "y", "float", -1e4, 1e4, None),
    "start.height": ("start", "height", "float", 0.0, 1e3, None),
    "start.yaw_deg": ("start", "yaw_deg", "float", -360.0, 360.0, None),
    "start.rotors_at_hover": ("start", "rotors_at_hover", "bool", None, None, None),
    "frame.gear_height": ("frame", "gear_height", "float", 0.01, 2.0, None),
    "frame.gear_radius": ("frame", "gear_radius", "float", 0.01, 2.0, None),
    "frame.propeller_radius": ("frame", "propeller_radius", "float", 0.01, 1.0, None),
    "wind.velocity": ("wind", "velocity", "vec", -50.0, 50.0, 3),
    "wind.turbulence_std": ("wind", "turbulence_std", "float", 0.0, 20.0, None),
    "wind.turbulence_time_constant": ("wind", "turbulence_time_constant", "float", 1e-3, 100.0, None),
    "wind.drag_coefficient": ("wind", "drag_coefficient", "float", 0.0, 100.0, None),
    "wind.torque_std": ("wind", "torque_std", "float", 0.0, 10.0, None),
}

# mismatch keys (flattened as mismatch.<key>) -> (kind, lo, hi, length or None=any)
_MISMATCH: dict[str, tuple] = {
    "mass_scale": ("float", 0.2, 5.0, None),
    "inertia_scale": ("vec", 0.2, 5.0, 3),
    "com_offset": ("vec", -0.2, 0.2, 3),
    "thrust_coefficient_scale": ("float", 0.2, 5.0, None),
    "drag_coefficient_scale": ("float", 0.2, 5.0, None),
    "tilt_deg": ("vec", -30.0, 30.0, None),     # 1 entry (all rotors) or one per rotor
    "time_constant_scale": ("float", 0.1, 10.0, None),
}
_MISMATCH_IDENTITY = {"mass_scale": 1.0, "inertia_scale": [1.0, 1.0, 1.0], "com_offset": [0.0, 0.0, 0.0],
                      "thrust_coefficient_scale": 1.0, "drag_coefficient_scale": 1.0, "tilt_deg": [0.0],
                      "time_constant_scale": 1.0}

# payload lists (parallel): payload.count selects how many entries are used
_PAYLOAD_LISTS = {
    "payload.mass": (1e-4, 10.0),
    "payload.rope_length": (0.01, 5.0),
    "payload.anchor_x": (-2.0, 2.0),
    "payload.anchor_y": (-2.0, 2.0),
    "payload.anchor_z": (-2.0, 2.0),
    "payload.radius": (0.001, 0.5),
}
_MAX_PAYLOADS = 8


def parameter_names() -> list[str]:
    """Every flat parameter name the simulator understands."""
    return (list(_SCHEMA) + [f"mismatch.{k}" for k in _MISMATCH] + ["payload.count"] + list(_PAYLOAD_LISTS))


# --------------------------------------------------------------------------- validation helpers
def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"sim parameter '{name}' = {value!r}: {allowed}")


def _as_float(name: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(name, value, f"must be a number in [{lo}, {hi}]")
    x = float(value)
    if not (math.isfinite(x) and lo <= x <= hi):
        _fail(name, value, f"must be a finite number in [{lo}, {hi}]")
    return x


def _as_vec(name: str, value: Any, lo: float, hi: float, length: int | None) -> tuple:
    if not isinstance(value, (list, tuple)):
        _fail(name, value, f"must be a list of {length or 'n'} numbers in [{lo}, {hi}]")
    if length is not None and len(value) != length:
        _fail(name, value, f"must have exactly {length} entries")
    return tuple(_as_float(f"{name}[{i}]", v, lo, hi) for i, v in enumerate(value))


def _convert(name: str, value: Any, kind: str, lo, hi, length):
    if kind == "float":
        return _as_float(name, value, lo, hi)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            _fail(name, value, f"must be an integer in [{lo}, {hi}]")
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            _fail(name, value, "must be true or false")
        return value
    if kind == "str":
        if value not in lo:
            _fail(name, value, f"must be one of {list(lo)}")
        return value
    if kind == "vec":
        return _as_vec(name, value, lo, hi, length)
    raise AssertionError(kind)


def _check_rate(name: str, rate: float, dt: float) -> None:
    """A sensor's period must be a whole number of physics ticks."""
    ticks = 1.0 / (rate * dt)
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
        _fail(name, rate, f"1/(rate*physics.dt) must be a positive integer (rate <= {1.0 / dt:g} Hz dividing it)")


# --------------------------------------------------------------------------- public
def sim_params_from_dict(d: dict, allow_unknown: bool = False) -> SimParams:
    """Validate a flat ROS-parameter dict and build SimParams (missing keys: defaults)."""
    if not isinstance(d, dict):
        raise ValueError(f"sim parameters must be a mapping, got {type(d).__name__}")
    known = set(parameter_names())
    unknown = sorted(k for k in d if k not in known and k not in _ROS_KEYS)
    if unknown and not allow_unknown:
        raise ValueError(f"unknown sim parameter(s) {unknown}; known: {sorted(known)}")

    defaults = SimParams()
    groups: dict[str, dict] = {}
    top: dict[str, Any] = {}
    for name, (group, field, kind, lo, hi, length) in _SCHEMA.items():
        if name not in d:
            continue
        value = _convert(name, d[name], kind, lo, hi, length)
        if group is None:
            top[field] = value
        else:
            groups.setdefault(group, {})[field] = value
    built = {g: dataclasses.replace(getattr(defaults, g), **kw) for g, kw in groups.items()}

    mismatch: dict[str, Any] = {}
    for key, (kind, lo, hi, length) in _MISMATCH.items():
        name = f"mismatch.{key}"
        if name in d:
            v = _convert(name, d[name], kind, lo, hi, length)
            if kind == "vec":
                if key == "tilt_deg" and len(v) < 1:
                    _fail(name, d[name], "needs 1 entry (all rotors) or one per rotor")
                v = list(v)
            if v != _MISMATCH_IDENTITY[key]:
                mismatch[key] = v
    if "tilt_deg" in mismatch and len(mismatch["tilt_deg"]) == 1:
        mismatch["tilt_deg"] = mismatch["tilt_deg"][0]

    payloads = []
    count = d.get("payload.count", 0)
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= _MAX_PAYLOADS:
        _fail("payload.count", count, f"must be an integer in [0, {_MAX_PAYLOADS}]")
    lists = {}
    for name, (lo, hi) in _PAYLOAD_LISTS.items():
        raw = d.get(name, [Payload.radius] * count if name == "payload.radius" else [])
        vals = _as_vec(name, raw, lo, hi, None)
        if len(vals) < count:
            _fail(name, raw, f"needs at least payload.count = {count} entries")
        lists[name] = vals
    for i in range(count):
        payloads.append(Payload(mass=lists["payload.mass"][i], rope_length=lists["payload.rope_length"][i],
                                anchor=(lists["payload.anchor_x"][i], lists["payload.anchor_y"][i],
                                        lists["payload.anchor_z"][i]),
                                radius=lists["payload.radius"][i]))

    p = dataclasses.replace(defaults, **top, **built, payloads=tuple(payloads), mismatch=mismatch)
    dt = p.physics.dt
    ticks_per_second = 1.0 / dt
    if abs(ticks_per_second - round(ticks_per_second)) > 1e-6:
        _fail("physics.dt", dt, "1/dt must be an integer (ticks per second)")
    for name, rate in (("imu.rate", p.imu.rate), ("mocap.rate", p.mocap.rate),
                       ("rotor_sensor.rate", p.rotor_sensor.rate), ("ground_truth.rate", p.ground_truth.rate)):
        _check_rate(name, rate, dt)
    for pl in p.payloads:
        if pl.radius >= pl.rope_length:
            _fail("payload.radius", pl.radius, f"must be smaller than its rope_length {pl.rope_length}")
    return p


def sim_params_to_dict(p: SimParams) -> dict:
    """The flat ROS-parameter dict of `p` (inverse of sim_params_from_dict)."""
    out: dict[str, Any] = {}
    for name, (group, field, kind, *_rest) in _SCHEMA.items():
        v = getattr(p if group is None else getattr(p, group), field)
        out[name] = [float(x) for x in v] if kind == "vec" else v
    for key in _MISMATCH:
        v = p.mismatch.get(key, _MISMATCH_IDENTITY[key])
        if key == "tilt_deg" and not isinstance(v, (list, tuple)):
            v = [v]
        out[f"mismatch.{key}"] = [float(x) for x in v] if isinstance(v, (list, tuple)) else float(v)
    out["payload.count"] = len(p.payloads)
    out["payload.mass"] = [pl.mass for pl in p.payloads]
    out["payload.rope_length"] = [pl.rope_length for pl in p.payloads]
    out["payload.anchor_x"] = [pl.anchor[0] for pl in p.payloads]
    out["payload.anchor_y"] = [pl.anchor[1] for pl in p.payloads]
    out["payload.anchor_z"] = [pl.anchor[2] for pl in p.payloads]
    out["payload.radius"] = [pl.radius for pl in p.payloads]
    return out


def default_params_file():
    """Path of the package's config/sim.yaml (share dir or source tree)."""
    from tdcqp_core.config import share_file
    return share_file("hexa_sim", "config/sim.yaml")


def default_sim_params() -> SimParams:
    """SimParams of config/sim.yaml (block `sim_node`)."""
    from tdcqp_core.config import ros_parameters
    return sim_params_from_dict(ros_parameters(default_params_file(), "sim_node"))


__all__ = ["SimParams", "PhysicsParams", "ImuParams", "MocapParams", "RotorSensorParams",
           "GroundTruthParams", "CrashParams", "StartParams", "FrameParams", "WindParams", "Payload",
           "sim_params_from_dict", "sim_params_to_dict", "default_sim_params", "default_params_file",
           "parameter_names"]
