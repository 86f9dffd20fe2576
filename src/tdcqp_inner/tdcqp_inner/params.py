"""Inner-loop parameters: the spec of every parameter of inner_node, and the validated
parameter set of the loop.

The values are in src/tdcqp_inner/config/inner.yaml (node `inner_node`; those it shares with
other nodes in tdcqp_core's config/graph.yaml), the only places that hold defaults; `SPEC`
(tdcqp_core.param_spec) says for each one its type, unit, range, size, whether it may be set
while the loop runs (`live`) and who takes it: the loop (part core: InnerParams, one attribute
per Field) or inner_node itself (part node: node_values).

    inner_params_from_dict(d) -> InnerParams   # inner.yaml < d, every value checked
    default_inner_params()    -> InnerParams   # the package's inner.yaml
    node_values(d)            -> dict          # the node's own (non-loop) parameters, checked

Units: gains of Table I as the paper gives them, inputs u in Hz^2 (tdcqp_core.units).
"""
from __future__ import annotations

import functools

from tdcqp_core.param_spec import GRAPH, Field, Spec, yaml_defaults as _spec_defaults

MODES = ("none", "tdc", "tdcqp", "indi")
QP_INITIAL_GUESSES = ("cold", "warm")
U0_MODELS = ("lag", "actuator")

#: `profile`: a named set of defaults for the options beyond the paper.  `paper` is Table I and
#: the law of Sec. IV exactly (u0 from A(z) with tau_1, the 5 Hz low-pass, the box (17));
#: `robust` keeps the time-delay estimate in step with the vehicle and puts altitude first when
#: the QP meets a bound (docs/profiles.md: what each part does and the flights that select it).  A value given explicitly
#: (params file, -p) wins over the profile's.
PROFILES = {
    "paper": {},
    "robust": {"lpf_cutoff": 15.0, "gbar_adapt": True, "q2": (1.0, 1.0, 10.0, 1.0, 1.0, 1.0), "rotor_adapt": True},
}
assert tuple(PROFILES) == GRAPH["profile"].choices

#: keys a ROS node always has that are not inner-loop parameters (accepted, ignored)
_ROS_KEYS = {"use_sim_time", "start_type_description_service"}

_INF = None   # unbounded above
SPEC = Spec([
    # --- loop -------------------------------------------------------------
    GRAPH.take("profile", "core"),
    Field("inner_mode", "str", "the law: none (NMPC input), tdc (11), tdcqp (14)-(18), indi (13); "
          "switched bumplessly in flight", choices=MODES, live=True),
    Field("rate", "float", "tick rate; the filters are designed for it", "Hz", 0.0, 1e5, lo_open=True),
    GRAPH.take("vehicle_file", "core"),
    Field("odometry_rate", "float", "estimate published for the NMPC", "Hz", 0.0, 1e5, lo_open=True),
    Field("horizon_timeout", "float", "no new horizon by node 1's time + this: follow the last one", "s",
          0.0, 10.0, live=True),
    Field("mocap_timeout", "float", "without a mocap sample fused: IMU-only estimate", "s", 0.0, 10.0, live=True),
    GRAPH.take("horizon_latency", "core"),
    Field("idle_before_first_horizon", "bool", "rotors at u_min until the first horizon"),
    # --- failsafe: the NMPC lost (tdcqp_inner.failsafe: brake, then hold) ----------
    Field("failsafe_follow_time", "float", "a late horizon is followed this long past node 1 + horizon_timeout "
          "(at most to its last node), then the braking starts", "s", 0.0, 10.0),
    Field("failsafe_tilt_max", "float", "tilt limit of the braking reference", "deg", 0.0, 60.0, lo_open=True),
    Field("failsafe_accel_z", "float", "vertical deceleration limit of the braking", "m/s^2", 0.0, 5.0,
          lo_open=True),
    Field("failsafe_jerk", "float", "peak jerk per axis of the braking", "m/s^3", 0.0, 1000.0, lo_open=True),
    Field("failsafe_yaw_accel", "float", "the yaw rate is brought to zero with this, then the yaw held", "rad/s^2",
          0.0, 100.0, lo_open=True),
    Field("failsafe_attitude_blend", "float", "from the estimated attitude to the braking one", "s", 0.0, 5.0),
    Field("failsafe_handback_time", "float", "blend from the braking reference to a returning horizon (0: at once)",
          "s", 0.0, 5.0),
    Field("failsafe_handback_tilt", "float", "a returning horizon planning more tilt is not taken yet", "deg",
          0.0, 90.0, lo_open=True),
    Field("failsafe_handback_wait", "float", "the returning horizons stay within failsafe_handback_tilt this "
          "long, then the hand-back", "s", 0.0, 100.0),
    Field("failsafe_probation_time", "float", "after a hand-back, a horizon beyond failsafe_handback_tilt "
          "brakes again", "s", 0.0, 100.0),
    Field("failsafe_max_error", "float", "position error from the braking reference that fails it "
          "(re-planned from the current state)", "m", 0.0, 100.0, lo_open=True),
    Field("failsafe_saturation_time", "float", "a rotor at a bound that long while braking is a failure", "s",
          0.0, 10.0, lo_open=True),
    # --- Table I gains (TDC-QP) ---------------------------------------------
    Field("gbar_fxy", "float[]", "Gbar of (7), force x, y", "1/(kg Hz^2)", 0.0, _INF, lo_open=True, size=2, live=True),
    Field("gbar_fz", "float", "Gbar of (7), force z", "1/(kg Hz^2)", 0.0, _INF, lo_open=True, live=True),
    Field("gbar_tau", "float[]", "Gbar of (7), torques", "1/(kg m^2 Hz^2)", 0.0, _INF, lo_open=True, size=3,
          live=True),
    Field("tdc_gbar_tau", "float[]", "Gbar of (7), torques, mode tdc (Sec. V-C)", "1/(kg m^2 Hz^2)", 0.0, _INF,
          lo_open=True, size=3, live=True),
    Field("k_p", "float[]", "K_p of (12)", "1/s^2", 0.0, 1e4, size=3, live=True),
    Field("k_q", "float[]", "K_q of (12)", "1/s^2", 0.0, 1e4, size=3, live=True),
    Field("k_v", "float[]", "K_v of (12)", "1/s", 0.0, 1e4, size=3, live=True),
    Field("k_omega", "float[]", "K_omega of (12)", "1/s", 0.0, 1e4, size=3, live=True),
    Field("q2", "float[]", "diag Q_2 of (14a)", "", 0.0, _INF, lo_open=True, size=6, live=True),
    Field("u2", "float[]", "diag U_2 of (14a), one per rotor", "1/Hz^4", 0.0, _INF, min_size=6, live=True),
    Field("lpf_cutoff", "float", "f of Table I: 2nd-order Butterworth on every feedback signal", "Hz",
          0.0, _INF, lo_open=True),
    Field("actuator_time_constant", "float", "tau_1 of Table I: A(z)", "s", 0.0, 10.0, lo_open=True),
    # --- beyond the paper (profile robust) ------------------------------------------
    Field("u0_model", "str", "the estimate u0 of (9)-(11), (14) before the low-pass: lag = A(z), a first-order "
          "lag tau_1 on the computed input (Sec. IV-D); actuator = the nominal vehicle's rotors on the sent "
          "command: its command_delay, speed limits, spin-up / spin-down time constants and max_acceleration "
          "(tdcqp_core.actuator)", choices=U0_MODELS),
    Field("qp_slew_box", "bool", "tdcqp: the box (17) narrowed to the commands that still act on the next tick "
          "under the nominal vehicle's ESC slew limit (rotor speed -+ max_acceleration x time constant; needs "
          "a vehicle that states max_acceleration)"),
    Field("gbar_adapt", "bool", "Gbar of (7) scaled per axis by an online estimate of the plant's control "
          "effectiveness over the nominal one (tdcqp_inner.effectiveness: least squares of the filtered "
          "acceleration's change on the filtered input's, frozen while a rotor is at a limit or the loop holds)"),
    Field("gbar_adapt_time", "float", "gbar_adapt: forgetting time of the estimate", "s", 0.0, 1000.0,
          lo_open=True),
    Field("gbar_adapt_window", "float", "gbar_adapt: the changes are taken over this window", "s", 0.0, 1.0,
          lo_open=True),
    Field("gbar_adapt_bounds", "float[]", "gbar_adapt: [lo, hi] of the estimate over the nominal effectiveness",
          "", 0.0, 100.0, lo_open=True, size=2),
    Field("gbar_adapt_excitation", "float", "gbar_adapt: rms change of the acceleration over the window the input "
          "must have caused (at the nominal gain) before an axis's estimate is used", "m/s^2 | rad/s^2",
          0.0, 1000.0, lo_open=True),
    Field("rotor_adapt", "bool", "each rotor's column of G scaled by an online estimate of its effectiveness "
          "relative to the others (a weakened rotor; tdcqp_inner.effectiveness.RotorEffectiveness), published "
          "on inner/rotor_effectiveness for nmpc_node reach.rotor_effectiveness; needs gbar_adapt"),
    Field("rotor_adapt_time", "float", "rotor_adapt: forgetting time of the estimate", "s", 0.0, 1000.0, lo_open=True),
    Field("rotor_adapt_bounds", "float[]", "rotor_adapt: [lo, hi] of a rotor's effectiveness over the median rotor's",
          "", 0.0, _INF, lo_open=True, size=2),
    Field("rotor_adapt_ridge", "float", "rotor_adapt: ridge toward 1, over the mean diagonal of the estimate's "
          "information", "", 0.0, 1.0),
    # --- input bounds (17) ----------------------------------------------------
    Field("use_vehicle_u_bounds", "bool", "u_min/u_max from the nominal vehicle's speed limits", live=True),
    Field("u_min", "float", "lower input bound (17) if use_vehicle_u_bounds is false, inside the vehicle's",
          "Hz^2", 0.0, 1e9, live=True),
    Field("u_max", "float", "upper input bound (17) if use_vehicle_u_bounds is false, inside the vehicle's",
          "Hz^2", 0.0, 1e9, live=True),
    # --- QP (ProxQP dense, box constraints) ------------------------------------
    Field("qp_eps_abs", "float", "ProxQP absolute tolerance on the scaled problem", "", 1e-14, 1.0),
    Field("qp_eps_rel", "float", "ProxQP relative tolerance", "", 0.0, 1.0),
    Field("qp_max_iter", "int", "ProxQP iterations", "", 1, 100000),
    Field("qp_initial_guess", "str", "cold: no initial guess; warm: the previous result", choices=QP_INITIAL_GUESSES),
    Field("qp_reset_proximal", "bool", "rho, mu_in back to their defaults every tick"),
    Field("qp_check_duality_gap", "bool", "ProxQP duality-gap check"),
    Field("qp_polish", "bool", "exact active-set KKT check / refinement of the answer"),
    Field("qp_polish_max_iter", "int", "polish iterations", "", 0, 1000),
    Field("qp_skip_unconstrained", "bool", "no bound active at the unconstrained minimiser: it is the answer"),
    Field("qp_warm_active_set", "bool", "a bound active on the last tick: try its active set first"),
    # --- estimator ---------------------------------------------------------------
    Field("estimator_accel_noise", "float", "IMU accelerometer white noise per sample", "m/s^2", 0.0, 100.0),
    Field("estimator_gyro_noise", "float", "gyro white noise per sample", "rad/s", 0.0, 10.0),
    Field("estimator_gyro_bias_walk", "float", "gyro bias random walk", "rad/s/sqrt(s)", 0.0, 10.0),
    Field("estimator_accel_walk", "float", "unmodelled acceleration (tuning)", "m/s^2/sqrt(s)", 0.0, 1000.0),
    Field("estimator_position_noise", "float", "mocap position noise per axis", "m", 0.0, 10.0, lo_open=True),
    Field("estimator_attitude_noise", "float", "mocap attitude noise per axis", "rad", 0.0, 3.0, lo_open=True),
    Field("estimator_history", "float", "late mocap samples up to this age are fused", "s", 0.0, 10.0),
    # --- node (inner_node itself, not the loop) ----------------------------------
    Field("mocap_fusion_delay", "float", "a mocap sample stamped t is first used by the command of the first "
          "tick >= t + this, fused once the command of the tick before is out (lockstep runs repeatable; "
          "must exceed the mocap latency)", "s", 0.0, 10.0, part="node"),
    Field("lockstep", "bool", "true when sim_node's clock_mode is lockstep: the tick after an NMPC tick waits "
          "until the horizon the simulator waited for has arrived here too (repeatable separate-process runs)",
          part="node"),
    GRAPH.take("lockstep.horizon_gaps"),
    GRAPH.take("nmpc_period"),
    Field("lockstep.horizon_timeout", "float", "wall time a tick waits for that horizon at most (logged, counted)",
          "s", 0.0, 1e3, lo_open=True, part="node"),
    Field("horizon_max_lead", "float", "a horizon stamped more than this ahead of the last IMU tick is "
          "rejected (a stamp from the future would lock out the NMPC)", "s", 0.0, 1e3, live=True, part="node"),
    Field("horizon_max_age", "float", "a horizon stamped more than this before the last IMU tick is "
          "rejected (too old to follow)", "s", 0.0, 1e3, lo_open=True, live=True, part="node"),
    Field("horizon_max_offset", "float", "a horizon whose node 0 is further than this from the estimated "
          "position is rejected (the NMPC starts from the estimate)", "m", 0.0, 1e3, lo_open=True, live=True,
          part="node"),
    Field("mocap_max_lead", "float", "a mocap sample stamped more than this ahead of the last IMU tick is "
          "rejected (it would block the fusion buffer)", "s", 0.0, 1e3, live=True, part="node"),
    Field("imu_max_jump", "float", "an IMU sample more than this after the last tick is rejected until "
          "10 consistent samples confirm the jump (one far-future stamp would lock the loop out)", "s",
          0.0, 1e3, lo_open=True, part="node"),
    GRAPH.take("cpu_affinity"),
    GRAPH.take("realtime.cpu_dma_latency"),
    GRAPH.take("realtime.sched_fifo_priority"),
    Field("publish_status", "bool", "inner/status at status_rate", live=True, part="node"),
    Field("status_rate", "float", "rate of inner/status (the tick rate divided by a whole number; the run's "
          "per-tick metrics come from the loop's own counters, docs/time-and-lockstep.md \"Rates\")", "Hz",
          0.0, 1e5, lo_open=True, part="node"),
    Field("diagnostics.period", "float", "/diagnostics is published every this (wall time; the report at the end "
          "of the run holds the whole run's figures)", "s", 0.0, 60.0, lo_open=True, part="node"),
    Field("metrics.window", "float[]", "[start, end] s of sim time in which the loop counts its saturated "
          "ticks for the run's saturated_fraction (tdcqp run: the trajectory's tracking interval; [] = none)",
          "s", part="node", windows=True),
    GRAPH.take("bound.mpc_horizon"),
    GRAPH.take("frame_id.world"),
    GRAPH.take("frame_id.body"),
    Field("fault.cmd_nan", "float[]", "fault injection: [start, end, ...] s of sim time in which rotor_speed_cmd "
          "carries NaN instead of the command ([] = off)", "s", part="node", windows=True),
    Field("fault.qp_fail", "float[]", "fault injection: [start, end, ...] s of sim time in which the QP reports "
          "failure and the fallback (TDC (11) clipped to the bounds) runs ([] = off)", "s", part="node",
          windows=True),
])
#: parameters of the node itself (not of InnerParams)
NODE_NAMES = tuple(SPEC.names("node"))
#: the loop's parameters: the attributes of InnerParams
PARAMETER_NAMES = tuple(SPEC.names("core"))


class InnerParams(SPEC.params_class("InnerParamsFields")):
    """All parameters of the inner loop (part core of SPEC: one attribute each; values:
    config/inner.yaml)."""

    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    def effective_gbar(self) -> tuple:
        """diag(Gbar) (6) for this mode: tdc uses tdc_gbar_tau (Sec. V-C)."""
        tau = self.tdc_gbar_tau if self.inner_mode == "tdc" else self.gbar_tau
        return tuple(self.gbar_fxy) + (self.gbar_fz,) + tuple(tau)


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    return tuple(_spec_defaults(SPEC, "tdcqp_inner", "config/inner.yaml", "inner_node").items())


def yaml_defaults() -> dict:
    """Every parameter of inner_node with its default (config/inner.yaml, graph.yaml)."""
    return dict(_yaml_defaults())


def profile_defaults(profile: str | None = None) -> dict:
    """inner.yaml < the profile's values (PROFILES): the defaults a node of that profile
    declares (None: inner.yaml's own profile).  ValueError for an unknown profile."""
    base = yaml_defaults()
    name = SPEC["profile"].check(base["profile"] if profile is None else profile)
    return {**base, **PROFILES[name], "profile": name}


def checked_values(d: dict) -> dict:
    """inner.yaml < the profile's values < d, every parameter of SPEC checked (unknown names are
    an error)."""
    if not isinstance(d, dict):
        raise ValueError(f"inner parameters must be a mapping, got {type(d).__name__}")
    return SPEC.complete(profile_defaults(d.get("profile")), d, ignore=_ROS_KEYS)


def inner_params_from_dict(d: dict) -> InnerParams:
    """Validate a flat parameter dict (the `ros__parameters` of inner.yaml) into InnerParams.

    Missing keys take the values of config/inner.yaml; unknown keys, wrong types, list
    sizes or out-of-range values raise ValueError naming the parameter and what is allowed.
    """
    p = SPEC.build(InnerParams, checked_values(d))
    if not 0.0 < p.gbar_adapt_bounds[0] <= 1.0 <= p.gbar_adapt_bounds[1]:
        raise ValueError(f"parameter 'gbar_adapt_bounds' = {list(p.gbar_adapt_bounds)}: need 0 < lo <= 1 <= hi "
                         f"(the nominal effectiveness inside)")
    if p.rotor_adapt and not p.gbar_adapt:
        raise ValueError("parameter 'rotor_adapt' = true needs 'gbar_adapt' = true (the rotors' modelled input)")
    if not 0.0 < p.rotor_adapt_bounds[0] <= 1.0 <= p.rotor_adapt_bounds[1]:
        raise ValueError(f"parameter 'rotor_adapt_bounds' = {list(p.rotor_adapt_bounds)}: need 0 < lo <= 1 <= hi")
    if not p.gbar_adapt_window * p.rate >= 1.0:
        raise ValueError(f"parameter 'gbar_adapt_window' = {p.gbar_adapt_window} s: at least one tick (1 / rate)")
    if not p.u_min < p.u_max:
        raise ValueError(f"parameters 'u_min' = {p.u_min} and 'u_max' = {p.u_max}: need 0 <= u_min < u_max [Hz^2]")
    nyquist = 0.5 * p.rate
    if not p.lpf_cutoff < nyquist:
        raise ValueError(f"parameter 'lpf_cutoff' = {p.lpf_cutoff} Hz out of range; allowed: (0, {nyquist}) Hz "
                         f"(below Nyquist of rate = {p.rate} Hz)")
    return p


def node_values(d: dict) -> dict:
    """The node's own parameters (NODE_NAMES) of inner.yaml < d, checked; time windows as
    ((start, end), ...)."""
    return SPEC.node_values(checked_values(d))


def inner_params_to_dict(p: InnerParams) -> dict:
    """The flat (ROS) form of `p`: lists for vectors."""
    out = {}
    for name in PARAMETER_NAMES:
        v = getattr(p, name)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def default_inner_params() -> InnerParams:
    """InnerParams of the package's config/inner.yaml (node `inner_node`)."""
    return inner_params_from_dict({})


__all__ = ["InnerParams", "MODES", "PROFILES", "U0_MODELS", "profile_defaults", "SPEC", "NODE_NAMES", "PARAMETER_NAMES", "inner_params_from_dict",
           "inner_params_to_dict", "default_inner_params", "node_values", "yaml_defaults", "checked_values"]
