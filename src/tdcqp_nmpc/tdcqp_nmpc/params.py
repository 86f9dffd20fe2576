"""NMPC parameters: the spec of every parameter of nmpc_node (SPEC, tdcqp_core.param_spec)
and one validated dataclass of the OCP's (NmpcParams: part core of SPEC, one attribute per
Field), read from config/nmpc.yaml (ROS params file; the parameters nmpc_node shares with
other nodes: tdcqp_core's config/graph.yaml), the only places that hold defaults.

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

from tdcqp_core.param_spec import GRAPH, Field, Spec, yaml_defaults as _spec_defaults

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
PROFILES = {"paper": {}, "robust": {"reach.input_share": 0.8, "reach.rotor_effectiveness": True}}
assert tuple(PROFILES) == GRAPH["profile"].choices
QP_SOLVERS = ("hpipm", "qrqp", "osqp")
HPIPM_MODES = ("speed_abs", "speed", "balance", "robust")
CONVERGED_SOLVERS = ("ipopt", "fatrop")


def _w(name, attr, what, unit, size=3, lo_open=False, min_size=0):
    return Field(f"weights.{name}", "float[]", what, unit, 0.0, None, lo_open=lo_open, size=size,
                 min_size=min_size, live=True, attr=attr)


#: every parameter of nmpc_node (values: config/nmpc.yaml, the only defaults)
SPEC = Spec([
    GRAPH.take("profile"),
    # --- the OCP (part core: NmpcParams, attribute `attr`) ----------------------------
    _w("position", "q_position", "Q_p of (3a)", "1/m^2"),
    _w("attitude", "q_attitude", "Q_q of (3a), on the error vector of (4)", ""),
    _w("velocity", "q_velocity", "Q_v of (3a)", "s^2/m^2"),
    _w("angular_velocity", "q_angular_velocity", "Q_omega of (3a)", "s^2/rad^2"),
    _w("input", "u_weight", "U of (3a) on u - u_hover, 1 or one per rotor", "1/Hz^4", size=None, lo_open=True,
       min_size=1),
    Field("weights.terminal_scale", "float", "Q_N = terminal_scale * Q", "", 0.0, 1e6, live=True,
          attr="terminal_scale"),
    Field("horizon.nodes", "int", "N", "", 2, 200, attr="N"),
    Field("horizon.dt", "float", "RK4 step and node spacing", "s", 1e-3, 1.0, attr="dt"),
    Field("solver.mode", "str", "rti: one Gauss-Newton SQP step; converged", choices=MODES, attr="mode"),
    Field("solver.qp_solver", "str", "RTI QP solver", choices=QP_SOLVERS, attr="qp_solver"),
    Field("solver.hpipm_mode", "str", "HPIPM mode", choices=HPIPM_MODES, attr="hpipm_mode"),
    Field("solver.qp_max_iter", "int", "QP interior-point iterations", "", 1, 1000, attr="qp_max_iter"),
    Field("solver.qp_tol", "float", "QP residual tolerance", "", 1e-12, 1e-1, attr="qp_tol"),
    Field("solver.initial_iterations", "int", "SQP steps on the first call / after a reset", "", 1, 100,
          attr="initial_iterations"),
    Field("solver.converged_solver", "str", "converged mode NLP solver", choices=CONVERGED_SOLVERS,
          attr="converged_solver"),
    Field("solver.converged_max_iter", "int", "converged mode iterations", "", 1, 10000, attr="converged_max_iter"),
    Field("solver.converged_tol", "float", "converged mode tolerance", "", 1e-12, 1e-2, attr="converged_tol"),
    Field("solver.max_failures", "int", "consecutive failures before the warm start is reset to hover", "", 1, 1000,
          attr="max_failures"),
    Field("rejoin.gap", "float", "a rejoin may start only after no solve for longer than this", "s", 0.0, 1e3,
          attr="rejoin_gap"),
    Field("rejoin.window", "float", "... and within this time of the first solve after such a gap", "s", 0.0, 1e3,
          attr="rejoin_window"),
    Field("rejoin.distance", "float", "after such a gap, an estimate further than this from the reference starts a "
          "rejoin (rejoin.py: a reference from the state back onto the trajectory); 0 = no rejoin at all", "m", 0.0,
          1e3, attr="rejoin_distance"),
    Field("rejoin.speed", "float", "so does an estimated velocity further than this from the reference's", "m/s",
          0.0, 1e3, lo_open=True, attr="rejoin_speed"),
    Field("rejoin.accel", "float", "bound of the acceleration a rejoin adds to the trajectory's", "m/s^2", 0.0, 100.0,
          lo_open=True, attr="rejoin_accel"),
    Field("rejoin.time_min", "float", "shortest rejoin", "s", 0.0, 100.0, lo_open=True, attr="rejoin_time_min"),
    Field("rejoin.time_max", "float", "longest rejoin (beyond it the bound rejoin.accel is given up)", "s", 0.0,
          1000.0, lo_open=True, attr="rejoin_time_max"),
    Field("rejoin.tilt", "float", "after such a gap no longer than the horizon, a plan tilting more than this "
          "starts a rejoin that follows the trajectory; 0 = off", "deg", 0.0, 90.0, attr="rejoin_tilt"),
    Field("codegen.enabled", "bool", "compile the QP-data function to C (else casadi's VM)", attr="codegen"),
    Field("codegen.cache_dir", "str", "'' = $TDCQP_CACHE_DIR or ~/.cache/tdcqp/nmpc", attr="cache_dir"),
    Field("codegen.compiler", "str", "C compiler command", attr="compiler"),
    Field("codegen.flags", "str[]", "compiler flags", attr="compiler_flags"),
    GRAPH.take("vehicle_file", "core"),
    Field("reach.input_share", "float", "the plan's input bounds (3d) are the range about hover shrunk by this "
          "share, u_hover + share (u_min|max - u_hover): the rest of each rotor's range is left to the inner loop "
          "(to make up a plant less effective than the nominal model, and for its feedback); 1 = the vehicle's "
          "bounds (the paper)", "", 0.0, 1.0, lo_open=True, attr="input_share"),
    Field("reach.rotor_effectiveness", "bool", "plan with each rotor's thrust and drag scaled by the inner loop's "
          "estimate of its effectiveness (inner/rotor_effectiveness, from the bound.odometry node; inner_node "
          "rotor_adapt): a weakened rotor in the model (ocp.py)", attr="rotor_effectiveness"),
    # --- the node ------------------------------------------------------------------
    GRAPH.take("nmpc_period"),
    GRAPH.take("cpu_affinity"),
    GRAPH.take("realtime.sched_fifo_priority"),
    Field("trigger", "str", "odometry: solve on each estimate on the NMPC grid (lockstep); timer: every "
          "nmpc_period on sim time (realtime)", choices=("odometry", "timer"), part="node"),
    Field("max_odometry_age", "float", "an older estimate is not solved from (timer trigger)", "s", 0.0, 10.0,
          live=True, part="node"),
    Field("odometry_max_lead", "float", "an estimate stamped more than this ahead of /clock is rejected (use_sim_time)",
          "s", 0.0, 1e3, live=True, part="node"),
    Field("bound.odometry", "str", "the node whose odometry this node takes (its name; relative = in this node's "
          "namespace): messages from any other publisher are rejected before they are used, counted per sender "
          "(foreign_senders) and logged once with the sender's node name; '' = from any publisher", part="node"),
    GRAPH.take("frame_id.world"),
    Field("horizon.nodes_sent", "int", "nodes 0..K-1 of the horizon published (a thin link: the inner loop uses "
          "nodes 0-1, its failsafe follows the rest while they cover t); 0 = all N + 1, else at least 2", "", 0, 1000,
          part="node"),
    Field("horizon.writer_depth", "int", "KEEP_LAST depth of the mpc/horizon writer (a thin link: a small depth "
          "drops stale horizons instead of queueing them); 0 = node_util.WRITER_DEPTH", "", 0, 100000, part="node"),
    Field("fault.stall", "float[]", "fault injection: [start, end, ...] s of sim time without solve or horizon "
          "([] = off)", "s", part="node", windows=True),
    Field("fault.kill_at", "float", "fault injection: s of sim time at which the process kills itself with "
          "SIGKILL (< 0 = off)", "s", None, None, part="node"),
    Field("fault.horizon_nan", "float[]", "fault injection: [start, end, ...] s of sim time whose horizons carry "
          "NaN ([] = off)", "s", part="node", windows=True),
    Field("fault.horizon_bad_size", "float[]", "fault injection: [start, end, ...] s of sim time whose horizons "
          "lack the last state ([] = off)", "s", part="node", windows=True),
] + [Field(f"trajectory.{k}", kind, f"reference trajectory (tdcqp_core.trajectories.trajectory_from_dict "
           f"checks it): {k}", part="trajectory") for k, kind in TRAJECTORY_FIELDS])
PARAMETER_NAMES = tuple(SPEC.names("core"))
NODE_NAMES = tuple(SPEC.names("node"))
FAULT_WINDOWS = tuple(f.name for f in SPEC if f.windows)


class NmpcParams(SPEC.params_class("NmpcParamsFields")):
    """Weights and horizon (Table I) plus solver options (part core of SPEC: one attribute per
    Field, its `attr`); values from config/nmpc.yaml (no defaults here), meaning in SPEC."""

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


_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    return tuple(_spec_defaults(SPEC, "tdcqp_nmpc", "config/nmpc.yaml", "nmpc_node").items())


def yaml_defaults() -> dict:
    """Every parameter of nmpc_node with its default (config/nmpc.yaml, graph.yaml)."""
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
    p = SPEC.build(NmpcParams, v)
    if p.compiler and not p.compiler.strip():
        raise ValueError(f"parameter 'codegen.compiler' = {p.compiler!r}; allowed: a compiler command, e.g. gcc")
    return p


def node_values(d: dict) -> dict:
    """The node's own parameters (NODE_NAMES) of nmpc.yaml < d, checked; fault windows as
    ((start, end), ...); trajectory.* as given (trajectory_from_dict checks them)."""
    v = SPEC.complete(profile_defaults(d.get("profile")), d, ignore=_ROS_KEYS)
    out = SPEC.node_values(v)
    out["trajectory"] = {k: v[k] for k in SPEC.names("trajectory")}
    return out


def to_dict(p: NmpcParams) -> dict:
    """The flat parameter dict of `p` (inverse of nmpc_params_from_dict)."""
    out = {}
    for f in SPEC:
        if f.part == "core":
            v = getattr(p, f.attribute)
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def default_nmpc_params(path: str | Path | None = None) -> NmpcParams:
    """NmpcParams of the package's config/nmpc.yaml (block `nmpc_node`), or of `path`."""
    if not path:
        return nmpc_params_from_dict({})
    from tdcqp_core.config import ros_parameters
    return nmpc_params_from_dict(ros_parameters(Path(path), "nmpc_node"))


__all__ = ["NmpcParams", "SPEC", "nmpc_params_from_dict", "default_nmpc_params", "to_dict", "PARAMETER_NAMES",
           "NODE_NAMES", "node_values", "yaml_defaults", "PROFILES", "profile_defaults"]
