"""NMPC parameters: one validated dataclass, read from config/nmpc.yaml (ROS params file).

Names are flat, as ROS 2 parameters (`weights.position: [250.0, 250.0, 250.0]`).
`nmpc_params_from_dict` validates every value and raises ValueError naming the
parameter and its allowed range.  Keys outside the NMPC's own groups (weights.,
horizon., solver., codegen., vehicle.) are ignored, so a node can pass its whole
parameter dict (trajectory.* is read by tdcqp_core.trajectories.trajectory_from_dict).
"""
from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

GROUPS = ("weights.", "horizon.", "solver.", "codegen.", "vehicle.")
MODES = ("rti", "converged")
QP_SOLVERS = ("hpipm", "qrqp", "osqp")
HPIPM_MODES = ("speed_abs", "speed", "balance", "robust")
CONVERGED_SOLVERS = ("ipopt", "fatrop")


@dataclasses.dataclass(frozen=True)
class NmpcParams:
    """Weights and horizon (Table I, no defaults here: they come from the config file)
    plus solver options (defaults given)."""

    q_position: tuple                        # Q_p diagonal
    q_attitude: tuple                        # Q_q diagonal (error vector of (4))
    q_velocity: tuple                        # Q_v diagonal
    q_angular_velocity: tuple                # Q_omega diagonal
    u_weight: tuple                          # U [1/Hz^4], length n_p (or 1: broadcast)
    N: int
    dt: float
    terminal_scale: float = 1.0              # Q_N = terminal_scale * Q (paper: Q_N = Q)
    mode: str = "rti"
    rate_hz: float = 100.0
    qp_solver: str = "hpipm"
    hpipm_mode: str = "speed"
    qp_max_iter: int = 50
    qp_tol: float = 1e-6
    initial_iterations: int = 5
    converged_solver: str = "ipopt"
    converged_max_iter: int = 200
    converged_tol: float = 1e-8
    max_failures: int = 5
    codegen: bool = True
    cache_dir: str = ""
    compiler: str = "gcc"
    compiler_flags: tuple = ("-O2",)
    vehicle_description: str = ""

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


# name -> (field, kind, spec)   kind: vec3 | vecpos | float | int | choice | bool | str | strlist
_SPEC = {
    "weights.position": ("q_position", "vec3", None),
    "weights.attitude": ("q_attitude", "vec3", None),
    "weights.velocity": ("q_velocity", "vec3", None),
    "weights.angular_velocity": ("q_angular_velocity", "vec3", None),
    "weights.input": ("u_weight", "vecpos", None),
    "weights.terminal_scale": ("terminal_scale", "float", (0.0, 1e6)),
    "horizon.nodes": ("N", "int", (2, 200)),
    "horizon.dt": ("dt", "float", (1e-3, 1.0)),
    "solver.mode": ("mode", "choice", MODES),
    "solver.rate_hz": ("rate_hz", "float", (0.1, 1000.0)),
    "solver.qp_solver": ("qp_solver", "choice", QP_SOLVERS),
    "solver.hpipm_mode": ("hpipm_mode", "choice", HPIPM_MODES),
    "solver.qp_max_iter": ("qp_max_iter", "int", (1, 1000)),
    "solver.qp_tol": ("qp_tol", "float", (1e-12, 1e-1)),
    "solver.initial_iterations": ("initial_iterations", "int", (1, 100)),
    "solver.converged_solver": ("converged_solver", "choice", CONVERGED_SOLVERS),
    "solver.converged_max_iter": ("converged_max_iter", "int", (1, 10000)),
    "solver.converged_tol": ("converged_tol", "float", (1e-12, 1e-2)),
    "solver.max_failures": ("max_failures", "int", (1, 1000)),
    "codegen.enabled": ("codegen", "bool", None),
    "codegen.cache_dir": ("cache_dir", "str", None),
    "codegen.compiler": ("compiler", "str", None),
    "codegen.flags": ("compiler_flags", "strlist", None),
    "vehicle.description": ("vehicle_description", "str", None),
}
PARAMETER_NAMES = tuple(_SPEC)
REQUIRED = ("weights.position", "weights.attitude", "weights.velocity", "weights.angular_velocity",
            "weights.input", "horizon.nodes", "horizon.dt")


def _fail(name, value, allowed):
    raise ValueError(f"NMPC parameter {name} = {value!r} invalid; allowed: {allowed}")


def _convert(name, value, kind, spec):
    if kind in ("vec3", "vecpos"):
        allowed = "3 finite numbers >= 0" if kind == "vec3" else "1 or n_rotors finite numbers > 0"
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            _fail(name, value, allowed)
        try:
            a = np.asarray(value, float).reshape(-1)
        except (TypeError, ValueError):
            _fail(name, value, allowed)
        if kind == "vec3" and (a.size != 3 or not np.all(np.isfinite(a)) or np.any(a < 0)):
            _fail(name, value, allowed)
        if kind == "vecpos" and (a.size < 1 or not np.all(np.isfinite(a)) or np.any(a <= 0)):
            _fail(name, value, allowed)
        return tuple(float(x) for x in a)
    if kind == "float":
        lo, hi = spec
        if isinstance(value, bool):
            _fail(name, value, f"a number in [{lo}, {hi}]")
        try:
            x = float(value)
        except (TypeError, ValueError):
            _fail(name, value, f"a number in [{lo}, {hi}]")
        if not (math.isfinite(x) and lo <= x <= hi):
            _fail(name, value, f"a number in [{lo}, {hi}]")
        return x
    if kind == "int":
        lo, hi = spec
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
        if isinstance(value, float) and value.is_integer():
            ok, value = True, int(value)
        if not ok or not lo <= int(value) <= hi:
            _fail(name, value, f"an integer in [{lo}, {hi}]")
        return int(value)
    if kind == "choice":
        v = str(value).strip().lower()
        if v not in spec:
            _fail(name, value, " | ".join(spec))
        return v
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            _fail(name, value, "true | false")
        return bool(value)
    if kind == "str":
        if not isinstance(value, str):
            _fail(name, value, "a string")
        return value
    if kind == "strlist":
        if isinstance(value, str) or not all(isinstance(s, str) for s in value):
            _fail(name, value, "a list of strings")
        return tuple(value)
    raise AssertionError(kind)


def nmpc_params_from_dict(d: dict) -> NmpcParams:
    """Validated NmpcParams from a flat dict.

    weights.{position,attitude,velocity,angular_velocity,input} and horizon.{nodes,dt}
    are required (Table I lives in config/nmpc.yaml, not in code); the rest have defaults.
    """
    kw = {}
    for key, value in d.items():
        if not key.startswith(GROUPS):
            continue
        if key not in _SPEC:
            raise ValueError(f"unknown NMPC parameter {key!r}; allowed: {', '.join(PARAMETER_NAMES)}")
        field, kind, spec = _SPEC[key]
        kw[field] = _convert(key, value, kind, spec)
    missing = [name for name in REQUIRED if _SPEC[name][0] not in kw]
    if missing:
        raise ValueError(f"NMPC parameters missing: {', '.join(missing)} (see config/nmpc.yaml)")
    p = NmpcParams(**kw)
    if p.compiler and not p.compiler.strip():
        _fail("codegen.compiler", p.compiler, "a compiler command, e.g. gcc")
    return p


def to_dict(p: NmpcParams) -> dict:
    """The flat parameter dict of `p` (inverse of nmpc_params_from_dict)."""
    out = {}
    for name, (field, kind, _) in _SPEC.items():
        v = getattr(p, field)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def default_nmpc_params(path: str | Path | None = None) -> NmpcParams:
    """NmpcParams of the package's config/nmpc.yaml (block `nmpc_node`), or of `path`."""
    from tdcqp_core.config import ros_parameters, share_file
    p = Path(path) if path else share_file("tdcqp_nmpc", "config/nmpc.yaml")
    return nmpc_params_from_dict(ros_parameters(p, "nmpc_node"))


__all__ = ["NmpcParams", "nmpc_params_from_dict", "default_nmpc_params", "to_dict", "PARAMETER_NAMES"]
