"""NMPC parameters: the spec of every parameter of nmpc_node (SPEC, tdcqp_core.param_spec)
and one validated dataclass of the OCP's, read from config/nmpc.yaml (ROS params file), the
only place that holds defaults.

Names are flat, as ROS 2 parameters (`weights.position: [250.0, 250.0, 250.0]`).
`nmpc_params_from_dict` validates every value and raises ValueError naming the
parameter and what is allowed.  The weights are live (`ros2 param set` in flight,
applied to the next solve); the rest is read-only while the node runs.  trajectory.* is
read by tdcqp_core.trajectories.trajectory_from_dict.
"""
from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

from tdcqp_core.param_spec import CPU_AFFINITY, Field, Spec, node_parameters

#: trajectory.* parameters the node declares (type only: trajectory_from_dict checks the values)
TRAJECTORY_FIELDS = (("type", "str"), ("height", "float"), ("origin", "float[]"), ("takeoff_duration", "float"),
                     ("takeoff_hold", "float"), ("landing_hold", "float"), ("landing_duration", "float"),
                     ("ground_height", "float"), ("duration", "float"), ("step_time", "float"),
                     ("step_offset", "float[]"), ("amplitude", "float"), ("peak_frequency", "float"),
                     ("axis", "str"), ("radius_x", "float"), ("radius_y", "float"), ("period", "float"),
                     ("laps", "float"), ("ramp_duration", "float"))
MODES = ("rti", "converged")
#: `profile`: named defaults of the options beyond the paper (the inner loop's `profile` is the
#: same name; `tdcqp run --profile P` sets both).  `paper`: Sec. III and Table I exactly.  `robust`:
#: the plan leaves the inner loop a fifth of each rotor's range about hover (docs/profiles.md); a
#: value set explicitly wins over the profile's.
PROFILES = {"paper": {}, "robust": {"reach.input_share": 0.8}}
QP_SOLVERS = ("hpipm", "qrqp", "osqp")
HPIPM_MODES = ("speed_abs", "speed", "balance", "robust")
CONVERGED_SOLVERS = ("ipopt", "fatrop")


@dataclasses.dataclass(frozen=True)
class NmpcParams:
    """Weights and horizon (Table I) plus solver options; values from config/nmpc.yaml
    (no defaults here), meaning in SPEC."""

    q_position: tuple                        # Q_p diagonal
    q_attitude: tuple                        # Q_q diagonal (error vector of (4))
    q_velocity: tuple                        # Q_v diagonal
    q_angular_velocity: tuple                # Q_omega diagonal
    u_weight: tuple                          # U [1/Hz^4], length n_p (or 1: broadcast)
    N: int
    dt: float
    terminal_scale: float              # Q_N = terminal_scale * Q (paper: Q_N = Q)
    mode: str
    rate_hz: float
    qp_solver: str
    hpipm_mode: str
    qp_max_iter: int
    qp_tol: float
    initial_iterations: int
    converged_solver: str
    converged_max_iter: int
    converged_tol: float
    max_failures: int
    rejoin_gap: float
    rejoin_window: float
    rejoin_distance: float
    rejoin_speed: float
    rejoin_accel: float
    rejoin_time_min: float
    rejoin_time_max: float
    rejoin_tilt: float
    codegen: bool
    cache_dir: str
    compiler: str
    compiler_flags: tuple
    vehicle_file: str
    input_share: float                 # rho: the plan's bounds (3d) about hover (reach.input_share)

    @property
    def Q_diag(self) -> np.ndarray:
        """diag(Q) = [Q_p, Q_q, Q_v, Q_omega] (12)."""
        return np.concatenate([self.q_position, self.q_attitude, self.q_velocity, self.q_angular_velocity])

    def U_diag(self, n_rotors: int) -> np.ndarray:
        u = np.asarray(self.u_weight, float)
        if u.size == 1:
            return np.full(n_rotors, float(u[0]))
        if u.size != n_rotors:
            raise ValueError(f"weights.input has {u.size} entries, the vehicle has {n_rotors} rotors")
        return u

    def resolved_cache_dir(self) -> Path:
        if self.cache_dir:
            return Path(self.cache_dir).expanduser()
        env = os.environ.get("TDCQP_CACHE_DIR")
        if env:
            return Path(env).expanduser() / "nmpc"
        return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "tdcqp" / "nmpc"

    def replace(self, **kw) -> "NmpcParams":
        """A copy with some fields changed (validated again)."""
        p = dataclasses.replace(self, **kw)
        return nmpc_params_from_dict(to_dict(p))


def _w(name, what, unit, size=3, lo_open=False, min_size=0):
    return Field(f"weights.{name}", "float[]", what, unit, 0.0, None, lo_open=lo_open, size=size,
                 min_size=min_size, live=True)


#: every parameter of nmpc_node (values: config/nmpc.yaml, the only defaults)
SPEC = Spec([
    Field("profile", "str", "defaults of the options beyond the paper: paper (Sec. III, Table I), robust "
          "(reach.input_share 0.8); an option set explicitly wins", choices=tuple(PROFILES)),
    _w("position", "Q_p of (3a)", "1/m^2"),
    _w("attitude", "Q_q of (3a), on the error vector of (4)", ""),
    _w("velocity", "Q_v of (3a)", "s^2/m^2"),
    _w("angular_velocity", "Q_omega of (3a)", "s^2/rad^2"),
    _w("input", "U of (3a) on u - u_hover, 1 or one per rotor", "1/Hz^4", size=None, lo_open=True, min_size=1),
    Field("weights.terminal_scale", "float", "Q_N = terminal_scale * Q", "", 0.0, 1e6, live=True),
    Field("horizon.nodes", "int", "N", "", 2, 200),
    Field("horizon.dt", "float", "RK4 step and node spacing", "s", 1e-3, 1.0),
    Field("solver.mode", "str", "rti: one Gauss-Newton SQP step; converged", choices=MODES),
    Field("solver.rate_hz", "float", "call rate of the node", "Hz", 0.1, 1000.0),
    Field("solver.qp_solver", "str", "RTI QP solver", choices=QP_SOLVERS),
    Field("solver.hpipm_mode", "str", "HPIPM mode", choices=HPIPM_MODES),
    Field("solver.qp_max_iter", "int", "QP interior-point iterations", "", 1, 1000),
    Field("solver.qp_tol", "float", "QP residual tolerance", "", 1e-12, 1e-1),
    Field("solver.initial_iterations", "int", "SQP steps on the first call / after a reset", "", 1, 100),
    Field("solver.converged_solver", "str", "converged mode NLP solver", choices=CONVERGED_SOLVERS),
    Field("solver.converged_max_iter", "int", "converged mode iterations", "", 1, 10000),
    Field("solver.converged_tol", "float", "converged mode tolerance", "", 1e-12, 1e-2),
    Field("solver.max_failures", "int", "consecutive failures before the warm start is reset to hover", "", 1, 1000),
    Field("rejoin.gap", "float", "a rejoin may start only after no solve for longer than this", "s", 0.0, 1e3),
    Field("rejoin.window", "float", "... and within this time of the first solve after such a gap", "s", 0.0, 1e3),
    Field("rejoin.distance", "float", "after such a gap, an estimate further than this from the reference starts a "
          "rejoin (rejoin.py: a reference from the state back onto the trajectory); 0 = no rejoin at all", "m", 0.0, 1e3),
    Field("rejoin.speed", "float", "so does an estimated velocity further than this from the reference's", "m/s",
          0.0, 1e3, lo_open=True),
    Field("rejoin.accel", "float", "bound of the acceleration a rejoin adds to the trajectory's", "m/s^2", 0.0, 100.0,
          lo_open=True),
    Field("rejoin.time_min", "float", "shortest rejoin", "s", 0.0, 100.0, lo_open=True),
    Field("rejoin.time_max", "float", "longest rejoin (beyond it the bound rejoin.accel is given up)", "s", 0.0,
          1000.0, lo_open=True),
    Field("rejoin.tilt", "float", "after such a gap no longer than the horizon, a plan tilting more than this "
          "starts a rejoin that follows the trajectory; 0 = off", "deg", 0.0, 90.0),
    Field("codegen.enabled", "bool", "compile the QP-data function to C (else casadi's VM)"),
    Field("codegen.cache_dir", "str", "'' = $TDCQP_CACHE_DIR or ~/.cache/tdcqp/nmpc"),
    Field("codegen.compiler", "str", "C compiler command"),
    Field("codegen.flags", "str[]", "compiler flags"),
    Field("vehicle_file", "str", "nominal vehicle description YAML ('' = tdcqp_core config/tilthex.yaml)"),
    Field("reach.input_share", "float", "the plan's input bounds (3d) are the range about hover shrunk by this "
          "share, u_hover + share (u_min|max - u_hover): the rest of each rotor's range is left to the inner loop "
          "(to make up a plant less effective than the nominal model, and for its feedback); 1 = the vehicle's "
          "bounds (the paper)", "", 0.0, 1.0, lo_open=True),
    # --- the node ------------------------------------------------------------------
    CPU_AFFINITY,
    Field("realtime.sched_fifo_priority", "int", "run the thread that solves (the executor's) and Fast DDS's "
          "shared-memory receive threads under SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE or root; "
          "tdcqp run --sched-fifo P sets P - 1, below the 1 kHz pair: normal-priority load on the machine then "
          "cannot starve the horizons; 0 = off, normal scheduling)", "", 0, 99),
    Field("trigger", "str", "odometry: solve on each estimate on the NMPC grid (lockstep); timer: 100 Hz on sim "
          "time (realtime)", choices=("odometry", "timer")),
    Field("max_odometry_age", "float", "an older estimate is not solved from (timer trigger)", "s", 0.0, 10.0,
          live=True),
    Field("odometry_max_lead", "float", "an estimate stamped more than this ahead of /clock is rejected (use_sim_time)",
          "s", 0.0, 1e3, live=True),
    Field("bound.odometry", "str", "the node whose odometry this node takes (its name; relative = in this node's namespace): messages from any other publisher are rejected before they are used, counted per sender (foreign_senders) and logged once with the sender's node name; '' = from any publisher"),
    Field("frame_id.world", "str", "frame of the horizon and the reference"),
    Field("horizon.nodes_sent", "int", "nodes 0..K-1 of the horizon published (a thin link: the inner loop uses "
          "nodes 0-1, its failsafe follows the rest while they cover t); 0 = all N + 1, else at least 2", "", 0, 1000),
    Field("horizon.writer_depth", "int", "KEEP_LAST depth of the mpc/horizon writer (a thin link: a small depth "
          "drops stale horizons instead of queueing them); 0 = node_util.WRITER_DEPTH", "", 0, 100000),
    Field("fault.stall", "float[]", "fault injection: [start, end, ...] s of sim time without solve or horizon "
          "([] = off)", "s"),
    Field("fault.kill_at", "float", "fault injection: s of sim time at which the process kills itself with "
          "SIGKILL (< 0 = off)", "s", None, None),
    Field("fault.horizon_nan", "float[]", "fault injection: [start, end, ...] s of sim time whose horizons carry "
          "NaN ([] = off)", "s"),
    Field("fault.horizon_bad_size", "float[]", "fault injection: [start, end, ...] s of sim time whose horizons "
          "lack the last state ([] = off)", "s"),
] + [Field(f"trajectory.{k}", kind, f"reference trajectory (tdcqp_core.trajectories.trajectory_from_dict "
           f"checks it): {k}") for k, kind in TRAJECTORY_FIELDS])
#: the OCP's parameters (NmpcParams), name -> field
_FIELDS = {
    "weights.position": "q_position", "weights.attitude": "q_attitude", "weights.velocity": "q_velocity",
    "weights.angular_velocity": "q_angular_velocity", "weights.input": "u_weight",
    "weights.terminal_scale": "terminal_scale", "horizon.nodes": "N", "horizon.dt": "dt",
    "solver.mode": "mode", "solver.rate_hz": "rate_hz", "solver.qp_solver": "qp_solver",
    "solver.hpipm_mode": "hpipm_mode", "solver.qp_max_iter": "qp_max_iter", "solver.qp_tol": "qp_tol",
    "solver.initial_iterations": "initial_iterations", "solver.converged_solver": "converged_solver",
    "solver.converged_max_iter": "converged_max_iter", "solver.converged_tol": "converged_tol",
    "solver.max_failures": "max_failures", "rejoin.gap": "rejoin_gap", "rejoin.window": "rejoin_window",
    "rejoin.distance": "rejoin_distance",
    "rejoin.speed": "rejoin_speed", "rejoin.accel": "rejoin_accel", "rejoin.time_min": "rejoin_time_min",
    "rejoin.time_max": "rejoin_time_max", "rejoin.tilt": "rejoin_tilt",
    "codegen.enabled": "codegen", "codegen.cache_dir": "cache_dir",
    "codegen.compiler": "compiler", "codegen.flags": "compiler_flags", "vehicle_file": "vehicle_file",
    "reach.input_share": "input_share",
}
PARAMETER_NAMES = tuple(_FIELDS)
NODE_NAMES = ("profile", "cpu_affinity", "realtime.sched_fifo_priority", "trigger", "max_odometry_age",
              "odometry_max_lead", "frame_id.world", "bound.odometry",
              "horizon.nodes_sent", "horizon.writer_depth", "fault.stall", "fault.kill_at",
              "fault.horizon_nan", "fault.horizon_bad_size")
FAULT_WINDOWS = ("fault.stall", "fault.horizon_nan", "fault.horizon_bad_size")
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    from tdcqp_core.config import ros_parameters, share_file
    return tuple(ros_parameters(share_file("tdcqp_nmpc", "config/nmpc.yaml"), "nmpc_node").items())


def yaml_defaults() -> dict:
    """Every parameter of nmpc_node with its value in the package's config/nmpc.yaml."""
    return dict(_yaml_defaults())


def profile_defaults(profile: str | None = None) -> dict:
    """nmpc.yaml < the profile's values (PROFILES) (None: nmpc.yaml's own profile); ValueError
    for an unknown profile."""
    base = yaml_defaults()
    name = SPEC["profile"].check(base["profile"] if profile is None else profile)
    return {**base, **PROFILES[name], "profile": name}


def nmpc_params_from_dict(d: dict, defaults: dict | None = None) -> NmpcParams:
    """Validated NmpcParams from a flat dict: config/nmpc.yaml < its profile's values (or
    `defaults`) < d.

    Names outside SPEC are an error (typos), except the ROS node's own; a value is
    checked by its Field (message naming the parameter and what is allowed)."""
    v = SPEC.complete(profile_defaults(d.get("profile")) if defaults is None else defaults, d, ignore=_ROS_KEYS)
    p = NmpcParams(**{field: v[name] for name, field in _FIELDS.items()})
    if p.compiler and not p.compiler.strip():
        raise ValueError(f"parameter 'codegen.compiler' = {p.compiler!r}; allowed: a compiler command, e.g. gcc")
    return p


def node_values(d: dict) -> dict:
    """The node's own parameters (NODE_NAMES) of nmpc.yaml < d, checked; fault windows as
    ((start, end), ...); trajectory.* as given (trajectory_from_dict checks them)."""
    v = SPEC.complete(profile_defaults(d.get("profile")), d, ignore=_ROS_KEYS)
    out = node_parameters(v, NODE_NAMES, FAULT_WINDOWS)
    out["trajectory"] = {k: v[k] for k in v if k.startswith("trajectory.")}
    return out


def to_dict(p: NmpcParams) -> dict:
    """The flat parameter dict of `p` (inverse of nmpc_params_from_dict)."""
    out = {}
    for name, field in _FIELDS.items():
        v = getattr(p, field)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def default_nmpc_params(path: str | Path | None = None) -> NmpcParams:
    """NmpcParams of the package's config/nmpc.yaml (block `nmpc_node`), or of `path`."""
    if not path:
        return nmpc_params_from_dict({})
    from tdcqp_core.config import ros_parameters
    return nmpc_params_from_dict(ros_parameters(Path(path), "nmpc_node"))


__all__ = ["NmpcParams", "SPEC", "nmpc_params_from_dict", "default_nmpc_params", "to_dict", "PARAMETER_NAMES",
           "NODE_NAMES", "node_values", "yaml_defaults", "PROFILES", "profile_defaults"]
