"""Simulator parameters: one flat, validated parameter set (ROS 2 params-file shaped).

ROS 2 parameters are flat dotted names with scalar or homogeneous-list values, so
the simulator's parameters are too (config/sim.yaml, node `sim_node`).  This module
turns such a flat dict into a typed, validated `SimParams` and back:

    sim_params_from_dict(d) -> SimParams     # every value checked, clear ValueError
    sim_params_to_dict(p)   -> dict          # flat, ROS-parameter-shaped (round trip)
    default_sim_params()    -> SimParams     # config/sim.yaml, block `sim_node`

Keys missing from `d` take the values of config/sim.yaml (and, for those sim_node shares
with other nodes, tdcqp_core's config/graph.yaml), the only places that hold defaults, so a
scenario file only states what it changes.  Unknown keys are an error (they are almost
always typos), unless `allow_unknown=True`.  `SPEC` (tdcqp_core.param_spec) is what the node
declares; every simulator parameter is read-only while it runs (the physics is set up once).

A name GROUP.FIELD of part core is `SimParams.GROUP.FIELD` (the group dataclasses are made
from SPEC: PhysicsParams = the physics.* Fields, ...), a name without a dot `SimParams.NAME`;
mismatch.* become `SimParams.mismatch` (the perturbation of Vehicle.perturbed), the parallel
payload.* lists `SimParams.payloads`.  Adding a parameter (e.g. a realism effect):
  1. one Field in SPEC (name, type, description, unit, range);
  2. its value and a short comment in config/sim.yaml (tests/integration/test_param_spec.py
     checks that every Field has one default);
  3. read it in HexaSim from `params.<group>.<field>`.
A parameter of the node itself (not the physics) is a Field with part="node".

Units: SI throughout; angles in degrees only where the name says `_deg`.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any

from tdcqp_core.param_spec import GRAPH, Field, Spec, yaml_defaults as _spec_defaults

#: keys a ROS node always has that are not simulator parameters
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


_MAX_PAYLOADS = 8

#: every parameter of sim_node; all read-only while running (the physics is set up once).  Part core:
#: SimParams (GROUP.FIELD -> SimParams.GROUP.FIELD); part node: the node itself (clock protocol,
#: start-up, frames, fault injection)
SPEC = Spec([
    Field("seed", "int", "seed of every noise generator (sensors, turbulence, vibration phases): the same seed, "
          "the same flight", "", 0, 2**31 - 1),
    Field("noise_enabled", "bool", "false: every sensor exact, no turbulence"),
    Field("physics.dt", "float", "one tick = one mj_step", "s", 1e-05, 0.01),
    Field("physics.integrator", "str", "MuJoCo integrator: euler (semi-implicit) | implicitfast | rk4 (~30 "
          "us/step)", "", choices=("rk4", "implicitfast", "euler")),
    Field("physics.gravity", "float", "0.0 = the vehicle's gravity (9.81)", "m/s^2", 0.0, 30.0),
    Field("imu.rate", "float", "IMU sample rate", "Hz", 0.001, 100000.0),
    Field("imu.latency", "float", "IMU delivery delay; effective latency is max(latency, dt)", "s", 0.0, 1.0),
    Field("imu.accel_noise_std", "float", "accelerometer white noise per sample", "m/s^2", 0.0, 100.0),
    Field("imu.gyro_noise_std", "float", "gyro white noise per sample", "rad/s", 0.0, 10.0),
    Field("imu.accel_bias", "float[]", "initial accelerometer bias", "m/s^2", -100.0, 100.0, size=3),
    Field("imu.gyro_bias", "float[]", "initial gyro bias", "rad/s", -10.0, 10.0, size=3),
    Field("imu.accel_bias_random_walk", "float", "accelerometer bias random walk", "m/s^2/sqrt(s)", 0.0, 10.0),
    Field("imu.gyro_bias_random_walk", "float", "gyro bias random walk", "rad/s/sqrt(s)", 0.0, 1.0),
    Field("imu.vibration_accel_amplitude", "float", "accelerometer vibration at max rotor speed (rotor imbalance, "
          "1/rev)", "m/s^2", 0.0, 100.0),
    Field("imu.vibration_gyro_amplitude", "float", "gyro vibration at max rotor speed", "rad/s", 0.0, 10.0),
    Field("mocap.rate", "float", "motion-capture sample rate", "Hz", 0.001, 10000.0),
    Field("mocap.latency", "float", "motion-capture delivery delay", "s", 0.0, 1.0),
    Field("mocap.position_noise_std", "float", "motion-capture position noise per axis", "m", 0.0, 1.0),
    Field("mocap.attitude_noise_std", "float", "motion-capture attitude noise per axis (rotation vector)",
          "rad", 0.0, 1.0),
    Field("rotor_sensor.rate", "float", "rotor-speed telemetry rate (ESC telemetry)", "Hz", 0.001, 100000.0),
    Field("rotor_sensor.latency", "float", "rotor-speed telemetry delay", "s", 0.0, 1.0),
    Field("rotor_sensor.noise_std", "float", "rotor-speed telemetry noise", "rad/s", 0.0, 1000.0),
    Field("ground_truth.rate", "float", "ground_truth rate (metrics only, never control)", "Hz", 0.001, 100000.0),
    Field("crash.max_tilt_deg", "float", "a tilt beyond this is a crash", "deg", 1.0, 180.0),
    Field("crash.max_touchdown_speed", "float", "a ground contact after take-off faster than this downward is a "
          "crash", "m/s", 0.0, 100.0),
    Field("crash.takeoff_clearance", "float", "feet this far above the ground = airborne", "m", 0.0, 10.0),
    Field("crash.max_distance", "float", "farther from the origin is a crash (divergence)", "m", 0.1, 1000000.0),
    Field("crash.max_speed", "float", "faster is a crash (divergence)", "m/s", 0.1, 10000.0),
    Field("crash.max_angular_rate", "float", "a faster rotation is a crash (divergence)", "rad/s", 0.1, 10000.0),
    Field("start.x", "float", "start position x (world)", "m", -10000.0, 10000.0),
    Field("start.y", "float", "start position y (world)", "m", -10000.0, 10000.0),
    Field("start.height", "float", "start height of the feet above the ground; 0.0 = standing on it",
          "m", 0.0, 1000.0),
    Field("start.yaw_deg", "float", "start yaw", "deg", -360.0, 360.0),
    Field("start.rotors_at_hover", "bool", "start with the rotors at hover speed, else at idle (speed_min)"),
    Field("frame.gear_height", "float", "body origin above the feet", "m", 0.01, 2.0),
    Field("frame.gear_radius", "float", "feet from the centre", "m", 0.01, 2.0),
    Field("frame.propeller_radius", "float", "propeller radius (visual only)", "m", 0.01, 1.0),
    Field("wind.velocity", "float[]", "mean wind (world)", "m/s", -50.0, 50.0, size=3),
    Field("wind.turbulence_std", "float", "turbulence per axis (Gauss-Markov)", "m/s", 0.0, 20.0),
    Field("wind.turbulence_time_constant", "float", "turbulence time constant", "s", 0.001, 100.0),
    Field("wind.drag_coefficient", "float", "linear air drag on the air-relative velocity", "N s/m", 0.0, 100.0),
    Field("wind.torque_std", "float", "random torque per axis", "N m", 0.0, 10.0),
    Field("esc.max_acceleration", "float", "|dw/dt| limit of the ESC; 0 = none", "rad/s^2", 0.0, 1000000.0),
    Field("esc.command_delay", "float", "rotor_speed_cmd -> motor transport delay", "s", 0.0, 0.1),
    Field("esc.battery_sag_per_minute", "float", "fraction of w_max lost per minute of flight", "1/min", 0.0, 0.5),
    Field("aero.rotor_drag_coefficient", "float", "per rotor, opposes the in-plane air velocity",
          "N s/(m rad/s)", 0.0, 0.1),
    # --- true vehicle = nominal.perturbed(mismatch): SimParams.mismatch --------------
    Field("mismatch.mass_scale", "float", "true mass = nominal x this", "", 0.2, 5.0),
    Field("mismatch.inertia_scale", "float[]", "true inertia = nominal x this, per axis", "", 0.2, 5.0, size=3),
    Field("mismatch.com_offset", "float[]", "added to the CoM", "m", -0.2, 0.2, size=3),
    Field("mismatch.thrust_coefficient_scale", "float[]", "true c_f = nominal x this; one value for every rotor or "
          "one per rotor", "", 0.2, 5.0, min_size=1, scalar_ok=True),
    Field("mismatch.drag_coefficient_scale", "float[]", "true c_tau = nominal x this; one value for every rotor or "
          "one per rotor", "", 0.2, 5.0, min_size=1, scalar_ok=True),
    Field("mismatch.tilt_deg", "float[]", "added to every rotor tilt: 1 entry or one per rotor",
          "deg", -30.0, 30.0, min_size=1),
    Field("mismatch.time_constant_scale", "float", "true motor time constants = nominal x this", "", 0.1, 10.0),
    # --- pendulum payloads: the first payload.count entries of the parallel lists: SimParams.payloads ---
    Field("payload.count", "int", "how many entries of the payload.* lists are used", "", 0, _MAX_PAYLOADS),
    Field("payload.mass", "float[]", "pendulum payload masses (the first payload.count used)", "kg", 0.0001, 10.0),
    Field("payload.rope_length", "float[]", "rope length, anchor to the mass's centre", "m", 0.01, 5.0),
    Field("payload.anchor_x", "float[]", "rope anchor x, body frame", "m", -2.0, 2.0),
    Field("payload.anchor_y", "float[]", "rope anchor y, body frame", "m", -2.0, 2.0),
    Field("payload.anchor_z", "float[]", "rope anchor z, body frame", "m", -2.0, 2.0),
    Field("payload.radius", "float[]", "payload sphere radius", "m", 0.001, 0.5),
    # --- sim_node itself ---------------------------------------------------------
    Field("clock_mode", "str", "lockstep | realtime (DESIGN.md Time)", choices=("lockstep", "realtime"), part="node"),
    Field("duration", "float", "sim time after which the simulation stops; 0 runs until shutdown", "s", 0.0, None,
          part="node"),
    GRAPH.take("vehicle_file"),
    Field("lockstep.wait_for_horizon", "bool", "on NMPC ticks also wait for the horizon of that tick", part="node"),
    GRAPH.take("nmpc_period"),
    GRAPH.take("horizon_latency"),
    Field("lockstep.resend_period", "float", "wall time without progress before the current tick is re-sent",
          "s", 0.0, 1e3, lo_open=True, part="node"),
    GRAPH.take("lockstep.horizon_gaps"),
    Field("startup.timeout", "float", "wall time to wait for the controllers before giving up", "s", 0.0, None,
          lo_open=True, part="node"),
    Field("startup.min_imu_subscribers", "int", "start once this many nodes listen to imu", "", 0, 1000, part="node"),
    Field("startup.settle", "float", "wall time the controllers must have been present before tick 1", "s",
          0.0, 1e3, part="node"),
    Field("startup.wait_for_start", "bool", "hold tick 0 until std_srvs/Trigger ~/start is called (e.g. once a "
          "recorder has matched every publisher)", part="node"),
    Field("stamp_max_lead", "float", "a rotor_speed_cmd or mpc/horizon stamped more than this ahead of the sim "
          "time is rejected (not applied, not a lockstep answer), counted and logged", "s", 0.0, 1e3, part="node"),
    Field("stamp_max_age", "float", "a rotor_speed_cmd or mpc/horizon stamped more than this behind the sim "
          "time is rejected, counted and logged", "s", 0.0, 1e3, part="node"),
    Field("clock_rate", "float", "rate of /clock (the physics rate divided by a whole number); every use_sim_time "
          "node takes each /clock message, the 1 kHz topics carry their own stamps", "Hz", 0.0, 1e5, lo_open=True,
          part="node"),
    GRAPH.take("cpu_affinity"),
    GRAPH.take("realtime.cpu_dma_latency"),
    GRAPH.take("realtime.sched_fifo_priority"),
    Field("esc.timeout", "float", "realtime: the ESCs' command timeout (hexa_sim.esc_link): no valid "
          "rotor_speed_cmd for this long and they take esc.timeout_action (lockstep waits for every command: "
          "no timeout there; 0 = off, the last command holds forever)", "s", 0.0, 10.0, part="node"),
    Field("esc.timeout_action", "str", "what the ESCs do after esc.timeout: stop (the motors stop until the next "
          "valid command, as most ESCs disarm) or hold (the last command stays)", choices=("stop", "hold"),
          part="node"),
    Field("bound.rotor_speed_cmd", "str", "the node whose rotor_speed_cmd (the motors) this node takes (its name; "
          "relative = in this node's namespace): messages from any other publisher are rejected before they are "
          "used, counted per sender (foreign_senders) and logged once with the sender's node name; '' = from any "
          "publisher", part="node"),
    GRAPH.take("bound.mpc_horizon"),
    Field("watchdog.command_timeout", "float", "wall time without any rotor_speed_cmd from the bound node (lockstep: "
          "while a tick waits for one) after which the run ends as lost (exit 4); also when that node's publisher "
          "has left the ROS graph", "s", 0.0, 1e4, lo_open=True, part="node"),
    GRAPH.take("frame_id.world"),
    GRAPH.take("frame_id.body"),
    Field("frame_id.imu", "str", "frame of the IMU", part="node"),
    Field("fault.imu_nan", "float[]", "fault injection: [start, end, ...] s of sim time whose IMU samples are NaN "
          "([] = off)", "s", part="node", windows=True),
    Field("fault.mocap_dropout", "float[]", "fault injection: [start, end, ...] s of sim time without mocap/pose "
          "([] = off)", "s", part="node", windows=True),
    Field("fault.rotor_loss", "float[]", "fault injection: [T, I, FRACTION, ...]: from T s of sim time on, rotor I "
          "(1..n, the paper's numbering) keeps 1 - FRACTION of its thrust and drag (a chipped propeller; [] = off)",
          part="node"),
])
#: sim_node's own parameters (part node)
NODE_NAMES = tuple(SPEC.names("node"))
#: the groups of SimParams that are made from SPEC one attribute per Field (mismatch and payload are built)
_BUILT = ("mismatch", "payload")


# --------------------------------------------------------------------------- groups
PhysicsParams = SPEC.params_class("PhysicsParams", prefix="physics")
ImuParams = SPEC.params_class("ImuParams", prefix="imu")
MocapParams = SPEC.params_class("MocapParams", prefix="mocap")
RotorSensorParams = SPEC.params_class("RotorSensorParams", prefix="rotor_sensor")
GroundTruthParams = SPEC.params_class("GroundTruthParams", prefix="ground_truth")
CrashParams = SPEC.params_class("CrashParams", prefix="crash")
StartParams = SPEC.params_class("StartParams", prefix="start")
#: simulator-only geometry (collision / visuals); the dynamics is the Vehicle's
FrameParams = SPEC.params_class("FrameParams", prefix="frame")
#: wind and turbulence: F = k_d (v_wind - v) on the CoM, plus a random torque;
#: v_wind = mean + n(t), n a first-order Gauss-Markov (Ornstein-Uhlenbeck) process per axis:
#: n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi,  a = exp(-dt / T)
WindParams = SPEC.params_class("WindParams", prefix="wind")
# realism: ESC and aerodynamic effects a real multirotor has and the first model lacked; off (0.0) in
# config/sim.yaml, on in the scenarios.  Values and sources: src/hexa_sim/README.md "Realism".
EscParams = SPEC.params_class("EscParams", prefix="esc")
AeroParams = SPEC.params_class("AeroParams", prefix="aero")
_GROUPS = {"physics": PhysicsParams, "imu": ImuParams, "mocap": MocapParams, "rotor_sensor": RotorSensorParams,
           "ground_truth": GroundTruthParams, "crash": CrashParams, "start": StartParams, "frame": FrameParams,
           "wind": WindParams, "esc": EscParams, "aero": AeroParams}
for _cls in _GROUPS.values():
    _cls.__module__ = __name__


def _group_fields(group: str) -> list:
    """The Fields of SimParams.`group` (part core, named GROUP.FIELD)."""
    return [f for f in SPEC if f.part == "core" and f.name.startswith(group + ".")]


#: the top-level parameters of SimParams (names without a dot)
_TOP = tuple(f.name for f in SPEC if f.part == "core" and "." not in f.name)
assert {f.name.split(".")[0] for f in SPEC if f.part == "core" and "." in f.name} == set(_GROUPS) | set(_BUILT)


@dataclasses.dataclass(frozen=True)
class Payload:
    """A point mass hanging on a rope (a length-limited tendon) from an anchor on the frame."""
    mass: float                 # kg
    rope_length: float          # m, anchor to the mass's centre
    anchor: tuple               # m, anchor point in the body (geometric) frame
    radius: float = 0.03        # m, of the sphere (collision with the ground)


@dataclasses.dataclass(frozen=True)
class SimParams:
    seed: int
    physics: PhysicsParams
    imu: ImuParams
    mocap: MocapParams
    rotor_sensor: RotorSensorParams
    ground_truth: GroundTruthParams
    crash: CrashParams
    start: StartParams
    frame: FrameParams
    wind: WindParams
    esc: EscParams
    aero: AeroParams
    payloads: tuple                         # tuple[Payload, ...]
    mismatch: dict                          # for Vehicle.perturbed
    noise_enabled: bool                     # master switch: False = every sensor exact

    def without_noise(self) -> "SimParams":
        return dataclasses.replace(self, noise_enabled=False)


# mismatch.KEY -> the identity of each perturbation (Vehicle.perturbed): a value equal to it is no mismatch
_MISMATCH_IDENTITY = {"mass_scale": 1.0, "inertia_scale": [1.0, 1.0, 1.0], "com_offset": [0.0, 0.0, 0.0],
                      "thrust_coefficient_scale": 1.0, "drag_coefficient_scale": 1.0, "tilt_deg": [0.0],
                      "time_constant_scale": 1.0}


def parameter_names() -> list[str]:
    """Every flat parameter name of sim_node (the simulator's and the node's, NODE_NAMES)."""
    return SPEC.names()


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    return tuple(_spec_defaults(SPEC, "hexa_sim", "config/sim.yaml", "sim_node").items())


def yaml_defaults() -> dict:
    """Every parameter of sim_node with its default (config/sim.yaml, graph.yaml)."""
    return dict(_yaml_defaults())


# --------------------------------------------------------------------------- validation functions
def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"sim parameter '{name}' = {value!r}: {allowed}")


def _check_rate(name: str, rate: float, dt: float) -> None:
    """A sensor's period must be a whole number of physics ticks."""
    ticks = 1.0 / (rate * dt)
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
        _fail(name, rate, f"1/(rate*physics.dt) must be a positive integer (rate <= {1.0 / dt:g} Hz dividing it)")


# --------------------------------------------------------------------------- public
def checked_values(d: dict, allow_unknown: bool = False) -> dict:
    """sim.yaml < d, every parameter of SPEC checked and converted."""
    if not isinstance(d, dict):
        raise ValueError(f"sim parameters must be a mapping, got {type(d).__name__}")
    if allow_unknown:
        d = {k: v for k, v in d.items() if k in SPEC}
    return SPEC.complete(yaml_defaults(), d, ignore=_ROS_KEYS)


def sim_params_from_dict(d: dict, allow_unknown: bool = False) -> SimParams:
    """Validate a flat ROS-parameter dict and build SimParams (missing keys: config/sim.yaml)."""
    v = checked_values(d, allow_unknown)
    top = {name: v[name] for name in _TOP}
    built = {g: cls(**{f.name[len(g) + 1:]: v[f.name] for f in _group_fields(g)}) for g, cls in _GROUPS.items()}

    mismatch: dict[str, Any] = {}
    for key in _MISMATCH_IDENTITY:
        f = SPEC[f"mismatch.{key}"]
        x = v[f.name]
        x = list(x) if f.type == "float[]" else x
        if f.scalar_ok and len(x) == 1:
            x = x[0]
        if x != _MISMATCH_IDENTITY[key]:
            mismatch[key] = x
    if "tilt_deg" in mismatch and len(mismatch["tilt_deg"]) == 1:
        mismatch["tilt_deg"] = mismatch["tilt_deg"][0]

    count = v["payload.count"]
    lists = {f.name: v[f.name] for f in SPEC if f.name.startswith("payload.") and f.type == "float[]"}
    for name, vals in lists.items():
        if len(vals) < count:
            _fail(name, list(vals), f"needs at least payload.count = {count} entries")
    payloads = tuple(Payload(mass=lists["payload.mass"][i], rope_length=lists["payload.rope_length"][i],
                             anchor=(lists["payload.anchor_x"][i], lists["payload.anchor_y"][i],
                                     lists["payload.anchor_z"][i]),
                             radius=lists["payload.radius"][i]) for i in range(count))

    p = SimParams(**top, **built, payloads=payloads, mismatch=mismatch)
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


def node_values(d: dict) -> dict:
    """sim_node's own parameters (NODE_NAMES) of sim.yaml < d, checked; time windows as
    ((start, end), ...)."""
    values = checked_values(d)
    out = SPEC.node_values(values)
    out["fault.rotor_loss"] = rotor_losses(values["fault.rotor_loss"])
    return out


def rotor_losses(flat) -> tuple:
    """fault.rotor_loss [T, I, FRACTION, ...] -> ((T, I, FRACTION), ...), each checked: T >= 0 s, I a whole
    number >= 1, FRACTION in [0, 1] (the rotor count is checked against the vehicle by HexaSim)."""
    flat = list(flat)
    if len(flat) % 3:
        _fail("fault.rotor_loss", flat, "needs triples [T, I, FRACTION, ...]")
    out = []
    for k in range(0, len(flat), 3):
        t, i, f = flat[k:k + 3]
        if not (t >= 0.0 and float(i).is_integer() and i >= 1 and 0.0 <= f <= 1.0):
            _fail("fault.rotor_loss", flat, f"triple {k // 3 + 1}: need T >= 0 s, I in 1..n, FRACTION in [0, 1]")
        out.append((float(t), int(i), float(f)))
    return tuple(out)


def sim_params_to_dict(p: SimParams) -> dict:
    """The flat ROS-parameter dict of `p` (inverse of sim_params_from_dict)."""
    out: dict[str, Any] = {}
    for name in _TOP:
        out[name] = getattr(p, name)
    for g in _GROUPS:
        for f in _group_fields(g):
            v = getattr(getattr(p, g), f.name[len(g) + 1:])
            out[f.name] = [float(x) for x in v] if f.type == "float[]" else v
    for key in _MISMATCH_IDENTITY:
        v = p.mismatch.get(key, _MISMATCH_IDENTITY[key])
        if SPEC[f"mismatch.{key}"].type == "float[]" and not isinstance(v, (list, tuple)):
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
    return sim_params_from_dict({})


__all__ = ["SimParams", "PhysicsParams", "ImuParams", "MocapParams", "RotorSensorParams",
           "GroundTruthParams", "CrashParams", "StartParams", "FrameParams", "WindParams", "EscParams",
           "AeroParams", "Payload",
           "sim_params_from_dict", "sim_params_to_dict", "default_sim_params", "default_params_file",
           "parameter_names", "SPEC", "NODE_NAMES", "node_values", "yaml_defaults"]
