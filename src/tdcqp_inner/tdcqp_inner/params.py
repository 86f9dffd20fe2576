"""Inner-loop parameters: one flat, validated parameter set (ROS 2 params-file shaped).

The file is src/tdcqp_inner/config/inner.yaml (node `inner_node`).  ROS 2 parameters
are flat names with scalar or homogeneous-list values, so these are too.

    inner_params_from_dict(d) -> InnerParams   # every value checked, clear ValueError
    default_inner_params()    -> InnerParams   # the package's inner.yaml

Units: gains of Table I as the paper gives them, inputs u in Hz^2 (tdcqp_core.units).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

MODES = ("none", "tdc", "tdcqp", "indi")
QP_INITIAL_GUESSES = ("cold", "warm")

#: keys a ROS node always has that are not inner-loop parameters (accepted, ignored)
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}


@dataclasses.dataclass(frozen=True)
class InnerParams:
    """All parameters of the inner loop (defaults = Table I, TDC-QP column)."""

    # --- loop -------------------------------------------------------------
    inner_mode: str = "tdcqp"              # none | tdc | tdcqp | indi
    rate: float = 1000.0                   # Hz, tick rate (filters are designed for it)
    nominal_vehicle_file: str = ""         # '' = tdcqp_core config/tilthex.yaml (node use)
    odometry_rate: float = 1000.0          # Hz, estimator odometry publication (node use)
    horizon_timeout: float = 0.05          # s, a horizon not replaced by its node-1 time + this is late
    mocap_timeout: float = 0.05            # s without a mocap sample fused: IMU-only estimate, said
    idle_before_first_horizon: bool = True  # on the ground before take-off: rotors at u_min
    # --- Table I gains (TDC-QP) ---------------------------------------------
    gbar_fxy: tuple = (0.003, 0.003)
    gbar_fz: float = 0.0006
    gbar_tau: tuple = (0.03, 0.03, 0.03)
    tdc_gbar_tau: tuple = (0.015, 0.015, 0.015)   # mode tdc (paper Sec. V-C)
    k_p: tuple = (9.0, 9.0, 9.0)
    k_q: tuple = (9.0, 9.0, 9.0)
    k_v: tuple = (4.242, 4.242, 4.242)
    k_omega: tuple = (4.242, 4.242, 4.242)
    q2: tuple = (1.0,) * 6                 # diag Q_2 of (14a)
    u2: tuple = (1e-8,) * 6                # diag U_2 of (14a), one per rotor
    lpf_cutoff: float = 5.0                # Hz, f of Table I (2nd-order Butterworth)
    actuator_time_constant: float = 0.02   # s, tau_1 of Table I (A(z))
    # --- input bounds (17) ----------------------------------------------------
    use_vehicle_u_bounds: bool = True      # u_min/u_max from the nominal vehicle's speed limits
    u_min: float = 400.0                   # Hz^2, used if use_vehicle_u_bounds is false
    u_max: float = 11025.0                 # Hz^2, used if use_vehicle_u_bounds is false
    # --- QP (ProxQP dense, box constraints) ------------------------------------
    qp_eps_abs: float = 1e-4               # on the scaled problem (see README); polish -> exact
    qp_eps_rel: float = 0.0
    qp_max_iter: int = 50
    qp_initial_guess: str = "cold"         # cold: NO_INITIAL_GUESS; warm: previous result
    qp_reset_proximal: bool = True         # re-set rho/mu_in to their defaults every tick
    qp_check_duality_gap: bool = False
    qp_polish: bool = True                 # exact active-set check/refinement of the answer
    qp_polish_max_iter: int = 12
    qp_skip_unconstrained: bool = True     # exact shortcut when no bound is active (see README)
    qp_warm_active_set: bool = True        # exact shortcut in saturation: last tick's active set, KKT-checked
    # --- estimator (match the simulator's / the hardware's sensors) ------------
    estimator_accel_noise: float = 0.05        # m/s^2, IMU accelerometer white noise, per sample
    estimator_gyro_noise: float = 0.003        # rad/s, gyro white noise, per sample
    estimator_gyro_bias_walk: float = 1e-4     # rad/s/sqrt(s), gyro bias random walk (tuning)
    estimator_accel_walk: float = 0.5          # m/s^2/sqrt(s), unmodelled acceleration (tuning)
    estimator_position_noise: float = 0.0005   # m, mocap position noise per axis
    estimator_attitude_noise: float = 0.002    # rad, mocap attitude noise per axis
    estimator_history: float = 0.1             # s, buffer for late (latent) mocap samples

    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    def effective_gbar(self) -> tuple:
        """diag(Gbar) (6) for this mode: tdc uses tdc_gbar_tau (Sec. V-C)."""
        tau = self.tdc_gbar_tau if self.inner_mode == "tdc" else self.gbar_tau
        return tuple(self.gbar_fxy) + (self.gbar_fz,) + tuple(tau)


# --------------------------------------------------------------------------- flat schema
# name: (kind, lo, hi, size) -- kind in float | int | bool | str | vec; for str, lo is the
# tuple of allowed values; ranges are closed [lo, hi] unless noted in _OPEN_LO.
_INF = math.inf
_SCHEMA: dict[str, tuple] = {
    "inner_mode": ("str", MODES, None, None),
    "rate": ("float", 1.0, 1e5, None),
    "nominal_vehicle_file": ("path", None, None, None),
    "odometry_rate": ("float", 1.0, 1e5, None),
    "horizon_timeout": ("float", 0.0, 10.0, None),
    "mocap_timeout": ("float", 0.0, 10.0, None),
    "idle_before_first_horizon": ("bool", None, None, None),
    "gbar_fxy": ("vec", 0.0, _INF, 2),
    "gbar_fz": ("float", 0.0, _INF, None),
    "gbar_tau": ("vec", 0.0, _INF, 3),
    "tdc_gbar_tau": ("vec", 0.0, _INF, 3),
    "k_p": ("vec", 0.0, 1e4, 3),
    "k_q": ("vec", 0.0, 1e4, 3),
    "k_v": ("vec", 0.0, 1e4, 3),
    "k_omega": ("vec", 0.0, 1e4, 3),
    "q2": ("vec", 0.0, _INF, 6),
    "u2": ("vec", 0.0, _INF, -6),     # negative size: at least |size| (one per rotor)
    "lpf_cutoff": ("float", 0.0, _INF, None),
    "actuator_time_constant": ("float", 0.0, 10.0, None),
    "use_vehicle_u_bounds": ("bool", None, None, None),
    "u_min": ("float", 0.0, 1e9, None),
    "u_max": ("float", 0.0, 1e9, None),
    "qp_eps_abs": ("float", 1e-14, 1.0, None),
    "qp_eps_rel": ("float", 0.0, 1.0, None),
    "qp_max_iter": ("int", 1, 100000, None),
    "qp_initial_guess": ("str", QP_INITIAL_GUESSES, None, None),
    "qp_reset_proximal": ("bool", None, None, None),
    "qp_check_duality_gap": ("bool", None, None, None),
    "qp_polish": ("bool", None, None, None),
    "qp_polish_max_iter": ("int", 0, 1000, None),
    "qp_skip_unconstrained": ("bool", None, None, None),
    "qp_warm_active_set": ("bool", None, None, None),
    "estimator_accel_noise": ("float", 0.0, 100.0, None),
    "estimator_gyro_noise": ("float", 0.0, 10.0, None),
    "estimator_gyro_bias_walk": ("float", 0.0, 10.0, None),
    "estimator_accel_walk": ("float", 0.0, 1000.0, None),
    "estimator_position_noise": ("float", 0.0, 10.0, None),
    "estimator_attitude_noise": ("float", 0.0, 3.0, None),
    "estimator_history": ("float", 0.0, 10.0, None),
}
#: parameters that must be strictly positive (lower bound excluded)
_OPEN_LO = {"rate", "odometry_rate", "gbar_fxy", "gbar_fz", "gbar_tau", "tdc_gbar_tau", "q2",
            "lpf_cutoff", "actuator_time_constant", "estimator_position_noise",
            "estimator_attitude_noise"}

PARAMETER_NAMES = tuple(_SCHEMA)


def _range_text(name: str, lo, hi) -> str:
    left = "(" if name in _OPEN_LO else "["
    return f"{left}{lo}, {hi}]"


def _check_float(name: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"parameter '{name}' must be a number in {_range_text(name, lo, hi)}, got {value!r}")
    x = float(value)
    ok = math.isfinite(x) or (x == _INF and hi == _INF)
    if name in _OPEN_LO:
        ok = ok and lo < x <= hi
    else:
        ok = ok and lo <= x <= hi
    if not ok:
        raise ValueError(f"parameter '{name}' = {value!r} out of range; allowed: {_range_text(name, lo, hi)}")
    return x


def _convert(name: str, value: Any):
    kind, lo, hi, size = _SCHEMA[name]
    if kind == "float":
        return _check_float(name, value, lo, hi)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"parameter '{name}' must be an integer in [{lo}, {hi}], got {value!r}")
        if not lo <= value <= hi:
            raise ValueError(f"parameter '{name}' = {value} out of range; allowed: [{lo}, {hi}]")
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"parameter '{name}' must be true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str) or value not in lo:
            raise ValueError(f"parameter '{name}' = {value!r}; allowed: {', '.join(lo)}")
        return value
    if kind == "path":
        if not isinstance(value, str):
            raise ValueError(f"parameter '{name}' must be a string (a file path, or '' for the default)")
        return value
    # vec
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"parameter '{name}' must be a list of numbers, got {value!r}")
    if size > 0 and len(value) != size:
        raise ValueError(f"parameter '{name}' needs exactly {size} entries, got {len(value)}")
    if size < 0 and len(value) < -size:
        raise ValueError(f"parameter '{name}' needs at least {-size} entries (one per rotor), got {len(value)}")
    return tuple(_check_float(name, v, lo, hi) for v in value)


def inner_params_from_dict(d: dict) -> InnerParams:
    """Validate a flat parameter dict (the `ros__parameters` of inner.yaml) into InnerParams.

    Missing keys take the defaults (Table I); unknown keys, wrong types, list sizes or
    out-of-range values raise ValueError naming the parameter and the allowed range.
    """
    if not isinstance(d, dict):
        raise ValueError(f"inner parameters must be a mapping, got {type(d).__name__}")
    unknown = sorted(set(d) - set(_SCHEMA) - _ROS_KEYS)
    if unknown:
        raise ValueError(f"unknown inner-loop parameter(s) {unknown}; allowed: {sorted(_SCHEMA)}")
    kw = {name: _convert(name, value) for name, value in d.items() if name in _SCHEMA}
    p = InnerParams(**kw)
    if not p.u_min < p.u_max:
        raise ValueError(f"parameters 'u_min' = {p.u_min} and 'u_max' = {p.u_max}: need 0 <= u_min < u_max [Hz^2]")
    nyquist = 0.5 * p.rate
    if not p.lpf_cutoff < nyquist:
        raise ValueError(f"parameter 'lpf_cutoff' = {p.lpf_cutoff} Hz out of range; allowed: (0, {nyquist}) Hz "
                         f"(below Nyquist of rate = {p.rate} Hz)")
    return p


def inner_params_to_dict(p: InnerParams) -> dict:
    """The flat (ROS) form of `p`: lists for vectors."""
    out = {}
    for name in _SCHEMA:
        v = getattr(p, name)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def default_inner_params() -> InnerParams:
    """InnerParams of the package's config/inner.yaml (node `inner_node`)."""
    from tdcqp_core.config import ros_parameters, share_file
    path = share_file("tdcqp_inner", "config/inner.yaml")
    return inner_params_from_dict(ros_parameters(path, "inner_node"))


__all__ = ["InnerParams", "MODES", "PARAMETER_NAMES", "inner_params_from_dict",
           "inner_params_to_dict", "default_inner_params"]
