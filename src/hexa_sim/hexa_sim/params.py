"""Simulator parameters: one flat, validated parameter set (ROS 2 params-file shaped).

ROS 2 parameters are flat dotted names with scalar or homogeneous-list values, so
the simulator's parameters are too (config/sim.yaml, node `sim_node`).  This module
turns such a flat dict into a typed, validated `SimParams` and back:

    sim_params_from_dict(d) -> SimParams     # every value checked, clear ValueError
    sim_params_to_dict(p)   -> dict          # flat, ROS-parameter-shaped (round trip)
    default_sim_params()    -> SimParams     # config/sim.yaml, block `sim_node`

Keys missing from `d` take the values of config/sim.yaml, the only place that holds
defaults, so a scenario file only states what it changes.  Unknown keys are an error
(they are almost always typos), unless `allow_unknown=True`.  `SPEC`
(tdcqp_core.param_spec) is what the node declares; every simulator parameter is
read-only while it runs (the physics is set up once).

Adding a parameter (e.g. a realism effect of the simulator):
  1. a field in the group dataclass below (no default: sim.yaml holds it), with its unit;
  2. one `_SCHEMA` row: flat name -> (group, field, kind, lo, hi, length);
  3. its value, unit and a short comment in config/sim.yaml (every name must be there,
     src/hexa_sim/test/test_hexa_sim.py checks it);
  4. read it in HexaSim from `params.<group>.<field>`.
A parameter of the node itself (not the physics) goes in NODE_FIELDS instead.

Units: SI throughout; angles in degrees only where the name says `_deg`.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

from tdcqp_core.param_spec import CPU_AFFINITY, CPU_DMA_LATENCY, Field, Spec, node_parameters

#: keys a ROS node always has that are not simulator parameters
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


# --------------------------------------------------------------------------- groups
@dataclasses.dataclass(frozen=True)
class PhysicsParams:
    dt: float                 # s, one tick = one mj_step
    integrator: str           # rk4 | implicitfast | euler
    gravity: float              # m/s^2; 0 = take the vehicle's gravity


@dataclasses.dataclass(frozen=True)
class ImuParams:
    rate: float              # Hz
    latency: float              # s, extra delivery delay (the sample is stamped at the tick's start)
    accel_noise_std: float     # m/s^2, white, per sample
    gyro_noise_std: float     # rad/s, white, per sample
    accel_bias: tuple            # m/s^2, initial bias
    gyro_bias: tuple             # rad/s, initial bias
    accel_bias_random_walk: float           # m/s^2/sqrt(s)
    gyro_bias_random_walk: float            # rad/s/sqrt(s)
    vibration_accel_amplitude: float         # m/s^2 at max rotor speed (rotor imbalance)
    vibration_gyro_amplitude: float          # rad/s at max rotor speed


@dataclasses.dataclass(frozen=True)
class MocapParams:
    rate: float               # Hz
    latency: float            # s
    position_noise_std: float      # m, white, per axis
    attitude_noise_std: float       # rad, white rotation vector, per axis


@dataclasses.dataclass(frozen=True)
class RotorSensorParams:
    rate: float               # Hz (ESC telemetry is slower than the loop)
    latency: float              # s
    noise_std: float            # rad/s, white


@dataclasses.dataclass(frozen=True)
class GroundTruthParams:
    rate: float               # Hz; for metrics only, never for control


@dataclasses.dataclass(frozen=True)
class CrashParams:
    max_tilt_deg: float        # angle between body z and world z
    max_touchdown_speed: float  # m/s, vertical speed at a ground contact after take-off
    takeoff_clearance: float   # m, feet above the ground that counts as airborne
    max_distance: float       # m from the world origin (divergence)
    max_speed: float           # m/s (divergence)
    max_angular_rate: float    # rad/s (divergence)


@dataclasses.dataclass(frozen=True)
class StartParams:
    x: float                    # m
    y: float                    # m
    height: float               # m of the feet above the ground (0: standing on it)
    yaw_deg: float
    rotors_at_hover: bool     # start with rotors at the true hover speeds (else idle)


@dataclasses.dataclass(frozen=True)
class FrameParams:
    """Simulator-only geometry (collision / visuals); the dynamics is the Vehicle's."""
    gear_height: float         # m, body origin above the feet's contact points
    gear_radius: float         # m, horizontal distance of the 4 feet from the centre
    propeller_radius: float   # m (13 in propellers), visual only


@dataclasses.dataclass(frozen=True)
class WindParams:
    """Wind and turbulence: F = k_d (v_wind - v) on the CoM, plus a random torque.

    v_wind = mean + n(t), n a first-order Gauss-Markov (Ornstein-Uhlenbeck) process
    per axis: n_{k+1} = a n_k + sigma sqrt(1 - a^2) xi,  a = exp(-dt / T).
    """
    velocity: tuple      # m/s, mean wind (world)
    turbulence_std: float            # m/s, stationary std of n per axis
    turbulence_time_constant: float  # s, T
    drag_coefficient: float          # N s/m, k_d (linear in the air-relative velocity)
    torque_std: float                # N m, stationary std of the random torque per axis


@dataclasses.dataclass(frozen=True)
class Payload:
    """A point mass hanging on a rope (a length-limited tendon) from an anchor on the frame."""
    mass: float                 # kg
    rope_length: float          # m, anchor to the mass's centre
    anchor: tuple               # m, anchor point in the body (geometric) frame
    radius: float = 0.03        # m, of the sphere (collision with the ground)


# --------------------------------------------------------------------------- realism
# ESC and aerodynamic effects a real multirotor has and the first model lacked; off (0.0) in
# config/sim.yaml, on in the scenarios.  Values and sources: src/hexa_sim/README.md "Realism".
@dataclasses.dataclass(frozen=True)
class EscParams:
    max_acceleration: float           # rad/s^2, limit of |dw/dt| (motor torque / rotor inertia); 0: none
    command_delay: float              # s, transport delay of rotor_speed_cmd to the motors (bus + ESC)
    battery_sag_per_minute: float     # fraction of w_max lost per minute of flight (pack voltage drop)


@dataclasses.dataclass(frozen=True)
class AeroParams:
    rotor_drag_coefficient: float     # N s/(m rad/s): F_i = -k w_i (v_i - (v_i.z_i) z_i) per rotor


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


_GROUPS = {"physics": PhysicsParams, "imu": ImuParams, "mocap": MocapParams, "rotor_sensor": RotorSensorParams,
           "ground_truth": GroundTruthParams, "crash": CrashParams, "start": StartParams, "frame": FrameParams,
           "wind": WindParams, "esc": EscParams, "aero": AeroParams}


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

# realism: ESC and rotor drag
_SCHEMA.update({
    "esc.max_acceleration": ("esc", "max_acceleration", "float", 0.0, 1e6, None),
    "esc.command_delay": ("esc", "command_delay", "float", 0.0, 0.1, None),
    "esc.battery_sag_per_minute": ("esc", "battery_sag_per_minute", "float", 0.0, 0.5, None),
    "aero.rotor_drag_coefficient": ("aero", "rotor_drag_coefficient", "float", 0.0, 0.1, None),
})

# mismatch keys (flattened as mismatch.<key>) -> (kind, lo, hi, length or None=any)
_MISMATCH: dict[str, tuple] = {
    "mass_scale": ("float", 0.2, 5.0, None),
    "inertia_scale": ("vec", 0.2, 5.0, 3),
    "com_offset": ("vec", -0.2, 0.2, 3),
    "thrust_coefficient_scale": ("vecs", 0.2, 5.0, None),   # 1 value (all rotors) or one per rotor
    "drag_coefficient_scale": ("vecs", 0.2, 5.0, None),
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

#: parameters of sim_node itself (clock protocol, start-up, frames, fault injection)
NODE_FIELDS = (
    Field("clock_mode", "str", "lockstep | realtime (DESIGN.md Time)", choices=("lockstep", "realtime")),
    Field("duration", "float", "sim time after which the simulation stops; 0 runs until shutdown", "s", 0.0, None),
    Field("vehicle_file", "str", "nominal vehicle description YAML ('' = tdcqp_core config/tilthex.yaml); "
          "the scenario's mismatch.* perturbs it"),
    Field("lockstep.wait_for_horizon", "bool", "on NMPC ticks also wait for the horizon of that tick"),
    Field("lockstep.nmpc_period", "float", "NMPC period (ticks whose time is a multiple of it)", "s", 0.0, 10.0,
          lo_open=True),
    Field("lockstep.horizon_latency", "float", "the inner loop's NMPC latency d (its horizon_latency): the horizon "
          "of NMPC tick g is first used at g + d, so stepping on waits for it only there (tdcqp_core.lockstep"
          ".horizon_lead; 0 = at tick g); tdcqp run sets it from the inner loop's", "s", 0.0, 0.5),
    Field("lockstep.resend_period", "float", "wall time without progress before the current tick is re-sent",
          "s", 0.0, 1e3, lo_open=True),
    Field("lockstep.horizon_gaps", "float[]", "[start, end, ...] s of sim time in which lockstep does not wait "
          "for mpc/horizon (the NMPC is known to be silent: an injected stall or kill; [] = none)", "s"),
    Field("startup.timeout", "float", "wall time to wait for the controllers before giving up", "s", 0.0, None,
          lo_open=True),
    Field("startup.min_imu_subscribers", "int", "start once this many nodes listen to imu", "", 0, 1000),
    Field("startup.settle", "float", "wall time the controllers must have been present before tick 1", "s",
          0.0, 1e3),
    Field("startup.wait_for_start", "bool", "hold tick 0 until std_srvs/Trigger ~/start is called (e.g. once a "
          "recorder has matched every publisher)"),
    Field("stamp_max_lead", "float", "a rotor_speed_cmd or mpc/horizon stamped more than this ahead of the sim "
          "time is rejected (not applied, not a lockstep answer), counted and logged", "s", 0.0, 1e3),
    Field("stamp_max_age", "float", "a rotor_speed_cmd or mpc/horizon stamped more than this behind the sim "
          "time is rejected, counted and logged", "s", 0.0, 1e3),
    Field("clock_rate", "float", "rate of /clock (the physics rate divided by a whole number); every use_sim_time "
          "node takes each /clock message, the 1 kHz topics carry their own stamps", "Hz", 0.0, 1e5, lo_open=True),
    CPU_AFFINITY,
    CPU_DMA_LATENCY,
    Field("realtime.sched_fifo_priority", "int", "realtime: run the clock thread and Fast DDS's "
          "shared-memory receive threads under SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE or root; "
          "0 = off, normal scheduling)", "", 0, 99),
    Field("esc.timeout", "float", "realtime: the ESCs' command timeout (hexa_sim.esc_link): no valid "
          "rotor_speed_cmd for this long and they take esc.timeout_action (lockstep waits for every command: "
          "no timeout there; 0 = off, the last command holds forever)", "s", 0.0, 10.0),
    Field("esc.timeout_action", "str", "what the ESCs do after esc.timeout: stop (the motors stop until the next "
          "valid command, as most ESCs disarm) or hold (the last command stays)", choices=("stop", "hold")),
    Field("bound.rotor_speed_cmd", "str", "the node whose rotor_speed_cmd (the motors) this node takes (its name; relative = in this node's namespace): messages from any other publisher are rejected before they are used, counted per sender (foreign_senders) and logged once with the sender's node name; '' = from any publisher"),
    Field("bound.mpc_horizon", "str", "the node whose mpc/horizon and mpc/gaps (lockstep) this node takes (its name; relative = in this node's namespace): messages from any other publisher are rejected before they are used, counted per sender (foreign_senders) and logged once with the sender's node name; '' = from any publisher"),
    Field("watchdog.command_timeout", "float", "wall time without any rotor_speed_cmd from the bound node (lockstep: "
          "while a tick waits for one) after which the run ends as lost (exit 4); also when that node's publisher "
          "has left the ROS graph", "s", 0.0, 1e4, lo_open=True),
    Field("frame_id.world", "str", "frame of mocap/pose and ground_truth"),
    Field("frame_id.body", "str", "frame of the body"),
    Field("frame_id.imu", "str", "frame of the IMU"),
    Field("fault.imu_nan", "float[]", "fault injection: [start, end, ...] s of sim time whose IMU samples are NaN "
          "([] = off)", "s"),
    Field("fault.mocap_dropout", "float[]", "fault injection: [start, end, ...] s of sim time without mocap/pose "
          "([] = off)", "s"),
    Field("fault.rotor_loss", "float[]", "fault injection: [T, I, FRACTION, ...]: from T s of sim time on, rotor I "
          "(1..n, the paper's numbering) keeps 1 - FRACTION of its thrust and drag (a chipped propeller; [] = off)"),
)
NODE_NAMES = tuple(f.name for f in NODE_FIELDS)
#: unit and meaning of each simulator parameter (the descriptor's text; values: config/sim.yaml)
_MEANING: dict[str, tuple[str, str]] = {
    'seed': ('', 'seed of every noise generator (sensors, turbulence, vibration phases): the same seed, the same flight'),
    'noise_enabled': ('', 'false: every sensor exact, no turbulence'),
    'physics.dt': ('s', 'one tick = one mj_step'),
    'physics.integrator': ('', 'MuJoCo integrator: euler (semi-implicit) | implicitfast | rk4 (~30 us/step)'),
    'physics.gravity': ('m/s^2', "0.0 = the vehicle's gravity (9.81)"),
    'imu.rate': ('Hz', 'IMU sample rate'),
    'imu.latency': ('s', 'IMU delivery delay; effective latency is max(latency, dt)'),
    'imu.accel_noise_std': ('m/s^2', 'accelerometer white noise per sample'),
    'imu.gyro_noise_std': ('rad/s', 'gyro white noise per sample'),
    'imu.accel_bias': ('m/s^2', 'initial accelerometer bias'),
    'imu.gyro_bias': ('rad/s', 'initial gyro bias'),
    'imu.accel_bias_random_walk': ('m/s^2/sqrt(s)', 'accelerometer bias random walk'),
    'imu.gyro_bias_random_walk': ('rad/s/sqrt(s)', 'gyro bias random walk'),
    'imu.vibration_accel_amplitude': ('m/s^2', 'accelerometer vibration at max rotor speed (rotor imbalance, 1/rev)'),
    'imu.vibration_gyro_amplitude': ('rad/s', 'gyro vibration at max rotor speed'),
    'mocap.rate': ('Hz', 'motion-capture sample rate'),
    'mocap.latency': ('s', 'motion-capture delivery delay'),
    'mocap.position_noise_std': ('m', 'motion-capture position noise per axis'),
    'mocap.attitude_noise_std': ('rad', 'motion-capture attitude noise per axis (rotation vector)'),
    'rotor_sensor.rate': ('Hz', 'rotor-speed telemetry rate (ESC telemetry)'),
    'rotor_sensor.latency': ('s', 'rotor-speed telemetry delay'),
    'rotor_sensor.noise_std': ('rad/s', 'rotor-speed telemetry noise'),
    'ground_truth.rate': ('Hz', 'ground_truth rate (metrics only, never control)'),
    'crash.max_tilt_deg': ('deg', 'a tilt beyond this is a crash'),
    'crash.max_touchdown_speed': ('m/s', 'a ground contact after take-off faster than this downward is a crash'),
    'crash.takeoff_clearance': ('m', 'feet this far above the ground = airborne'),
    'crash.max_distance': ('m', 'farther from the origin is a crash (divergence)'),
    'crash.max_speed': ('m/s', 'faster is a crash (divergence)'),
    'crash.max_angular_rate': ('rad/s', 'a faster rotation is a crash (divergence)'),
    'start.x': ('m', 'start position x (world)'),
    'start.y': ('m', 'start position y (world)'),
    'start.height': ('m', 'start height of the feet above the ground; 0.0 = standing on it'),
    'start.yaw_deg': ('deg', 'start yaw'),
    'start.rotors_at_hover': ('', 'start with the rotors at hover speed, else at idle (speed_min)'),
    'frame.gear_height': ('m', 'body origin above the feet'),
    'frame.gear_radius': ('m', 'feet from the centre'),
    'frame.propeller_radius': ('m', 'propeller radius (visual only)'),
    'wind.velocity': ('m/s', 'mean wind (world)'),
    'wind.turbulence_std': ('m/s', 'turbulence per axis (Gauss-Markov)'),
    'wind.turbulence_time_constant': ('s', 'turbulence time constant'),
    'wind.drag_coefficient': ('N s/m', 'linear air drag on the air-relative velocity'),
    'wind.torque_std': ('N m', 'random torque per axis'),
    'esc.max_acceleration': ('rad/s^2', '|dw/dt| limit of the ESC; 0 = none'),
    'esc.command_delay': ('s', 'rotor_speed_cmd -> motor transport delay'),
    'esc.battery_sag_per_minute': ('1/min', 'fraction of w_max lost per minute of flight'),
    'aero.rotor_drag_coefficient': ('N s/(m rad/s)', 'per rotor, opposes the in-plane air velocity'),
    'mismatch.mass_scale': ('', 'true mass = nominal x this'),
    'mismatch.inertia_scale': ('', 'true inertia = nominal x this, per axis'),
    'mismatch.com_offset': ('m', 'added to the CoM'),
    'mismatch.thrust_coefficient_scale': ('', 'true c_f = nominal x this'),
    'mismatch.drag_coefficient_scale': ('', 'true c_tau = nominal x this'),
    'mismatch.tilt_deg': ('deg', 'added to every rotor tilt: 1 entry or one per rotor'),
    'mismatch.time_constant_scale': ('', 'true motor time constants = nominal x this'),
    'payload.mass': ('kg', 'pendulum payload masses (the first payload.count used)'),
    'payload.rope_length': ('m', "rope length, anchor to the mass's centre"),
    'payload.anchor_x': ('m', 'rope anchor x, body frame'),
    'payload.anchor_y': ('m', 'rope anchor y, body frame'),
    'payload.anchor_z': ('m', 'rope anchor z, body frame'),
    'payload.radius': ('m', 'payload sphere radius'),
}


def _field(name: str, kind: str, lo, hi, length) -> Field:
    unit, doc = _MEANING[name]
    if kind == "str":
        return Field(name, "str", doc, unit, choices=tuple(lo))
    if kind == "vec":
        return Field(name, "float[]", doc, unit, lo=lo, hi=hi, size=length, min_size=1 if length is None else 0)
    if kind == "vecs":      # a list, or one number for every entry (taken as a list of one)
        return Field(name, "float[]", doc + "; one value for every rotor or one per rotor", unit, lo=lo, hi=hi,
                     min_size=1, scalar_ok=True)
    return Field(name, kind, doc, unit, lo=lo, hi=hi)


#: every parameter of sim_node; all read-only while running (the physics is set up once)
SPEC = Spec([_field(name, kind, lo, hi, length) for name, (_g, _f, kind, lo, hi, length) in _SCHEMA.items()]
            + [_field(f"mismatch.{k}", kind, lo, hi, length) for k, (kind, lo, hi, length) in _MISMATCH.items()]
            + [Field("payload.count", "int", "how many entries of the payload.* lists are used", "", 0, _MAX_PAYLOADS)]
            + [Field(name, "float[]", _MEANING[name][1], _MEANING[name][0], lo=lo, hi=hi)
               for name, (lo, hi) in _PAYLOAD_LISTS.items()]
            + list(NODE_FIELDS))


def parameter_names() -> list[str]:
    """Every flat parameter name of sim_node (the simulator's and the node's, NODE_NAMES)."""
    return SPEC.names()


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    from tdcqp_core.config import ros_parameters
    return tuple(ros_parameters(default_params_file(), "sim_node").items())


def yaml_defaults() -> dict:
    """Every parameter of sim_node with its value in the package's config/sim.yaml."""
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
    groups: dict[str, dict] = {}
    top: dict[str, Any] = {}
    for name, (group, field, *_rest) in _SCHEMA.items():
        if group is None:
            top[field] = v[name]
        else:
            groups.setdefault(group, {})[field] = v[name]
    built = {g: _GROUPS[g](**kw) for g, kw in groups.items()}

    mismatch: dict[str, Any] = {}
    for key, (kind, _lo, _hi, _length) in _MISMATCH.items():
        x = v[f"mismatch.{key}"]
        x = list(x) if kind in ("vec", "vecs") else x
        if kind == "vecs" and len(x) == 1:
            x = x[0]
        if x != _MISMATCH_IDENTITY[key]:
            mismatch[key] = x
    if "tilt_deg" in mismatch and len(mismatch["tilt_deg"]) == 1:
        mismatch["tilt_deg"] = mismatch["tilt_deg"][0]

    count = v["payload.count"]
    lists = {name: v[name] for name in _PAYLOAD_LISTS}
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
    out = node_parameters(values, NODE_NAMES, ("lockstep.horizon_gaps", "fault.imu_nan", "fault.mocap_dropout"))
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
    for name, (group, field, kind, *_rest) in _SCHEMA.items():
        v = getattr(p if group is None else getattr(p, group), field)
        out[name] = [float(x) for x in v] if kind == "vec" else v
    for key in _MISMATCH:
        v = p.mismatch.get(key, _MISMATCH_IDENTITY[key])
        if _MISMATCH[key][0] in ("vec", "vecs") and not isinstance(v, (list, tuple)):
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
