"""The 1 kHz inner-loop pipeline (paper Sec. IV-D, Fig. 2), ROS-free.

Per tick (`step(t)`, after `on_imu` for that tick):

1. estimate (StateEstimator: IMU-propagated, mocap-corrected) p, q, v, omega, a_W;
2. x2dot_0 and u0 from the feedback signals through one low-pass (Sec. IV-D,
   tdcqp_core.filters.FeedbackFilter); u0 by A(z) (u0_model lag, the paper) or by the nominal
   rotors' model (u0_model actuator, tdcqp_core.actuator); with gbar_adapt, Gbar of (7) follows
   the effectiveness estimate (tdcqp_inner.effectiveness; docs/profiles.md);
3. reference: the failsafe supervisor's choice (tdcqp_inner.supervisor, a state machine):
   nodes 0/1 of the latest horizon interpolated at t, x2dot_ref by the nominal model (2)
   (reference.py); its later nodes while the NMPC is late; the braking reference
   (failsafe.py) while it is lost; the hand-back when it returns;
4. nu of (12) (reference.nu); the law of `inner_mode` from LAWS (laws.none, laws.tdc (11),
   laws.indi (13), laws.TdcQp (14)-(18)); the command sqrt(u) in rad/s (18).

Safety (each case says so in status_message and counts in `counters`):
* before the first mocap sample the rotors idle at u_min, and before the first horizon with
  idle_before_first_horizon;
* the NMPC late, lost or back: the supervisor's states and transitions (tdcqp_inner.supervisor:
  follow the last horizon, brake, hold, hand back, probation; counters `late_horizon_ticks`,
  `brakes`, `hover_ticks`, `handbacks`, ...);
* no mocap sample fused for mocap_timeout s: the estimate runs on the IMU alone
  (`mocap_dropouts` events, `mocap_lost_ticks`);
* tdcqp: the QP reports max iterations or failure (or `inject_qp_failure` is set, the
  qp_fail fault) and its answer did not pass the exact KKT check of the polish: the
  command is TDC (11) with the same G~ (7), clipped to [u_min, u_max] (17)
  (`qp_fallbacks`); a polished answer is the exact minimiser of (15)-(17) and is kept;
* a non-finite value anywhere falls back to a bounded command (the last good one, else
  the interpolated NMPC input, else hover) (`fallbacks`).
"""
from __future__ import annotations

import collections
import dataclasses
import math
import time
import typing

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core import units
from tdcqp_core.actuator import ActuatorModel
from tdcqp_core.filters import FeedbackFilter
from tdcqp_core.horizon import STATUS_OK, Horizon
from tdcqp_core.vehicle import Vehicle
from tdcqp_inner import failsafe, laws, reference, supervisor
from tdcqp_inner.effectiveness import EffectivenessEstimator, RotorEffectiveness
from tdcqp_inner.estimator import EstimatedState, EstimatorParams, StateEstimator
from tdcqp_inner.params import InnerParams
from tdcqp_inner.reference import HorizonInterpolator, ModelInverse


@dataclasses.dataclass(slots=True)
class InnerOutput:
    """What the loop did on one tick. u, u0, du in Hz^2; command in rad/s."""

    t: float
    mode: str
    command_rad_s: np.ndarray      # (n) sent to the motors, inside [speed_min, speed_max]
    u: np.ndarray                  # (n) the law's input (tdc/indi: before the motors cut it)
    u0: np.ndarray                 # (n) estimated applied input (A(z) then the low-pass)
    du: np.ndarray                 # (n) u - u0
    nu: np.ndarray                 # (6) desired acceleration (12)
    acceleration: np.ndarray       # (6) filtered measured x2dot_0
    at_limit: np.ndarray           # (n) bool, u at or beyond a bound
    qp_status: int                 # 0 not used, 1 solved, 2 max iter, 3 failed
    qp_iterations: int
    compute_time: float            # s, on_imu (estimation) + step
    horizon_age: float             # s, t - t0 of the horizon used (nan if none)
    holding_hover: bool
    status_message: str
    qp_dual_residual: float = 0.0  # KKT residual of the QP answer (scaled problem)
    qp_polished: bool = False      # answer passed the exact active-set KKT check
    qp_method: str = ""            # '' (no QP) | unconstrained | proxqp | proxqp+polish | fallback_tdc


class InnerLoop:
    """Estimator + reference + law of `params.inner_mode`; see module docstring."""

    def __init__(self, vehicle_nominal: Vehicle, params: InnerParams):
        if params.inner_mode not in LAWS:
            raise ValueError(f"parameter 'inner_mode' = {params.inner_mode!r}; allowed: {', '.join(LAWS)}")
        n = vehicle_nominal.n_rotors
        if len(params.u2) != n:
            raise ValueError(f"parameter 'u2' needs {n} entries (one per rotor of '{vehicle_nominal.name}'), "
                             f"got {len(params.u2)}")
        self.vehicle = vehicle_nominal
        self.n = n
        self.dt = params.dt
        self.rate = params.rate
        # model pieces
        self.G_hat = vehicle_nominal.allocation_matrix()
        self.G_hat_pinv = np.linalg.pinv(self.G_hat)
        self.M_hat = vehicle_nominal.generalized_inertia()
        self.cf_hat = vehicle_nominal.thrust_coefficient_u
        self.model_inv = ModelInverse(vehicle_nominal)
        self._configure(params)        # what the live parameters set (mode, bounds, gains, weights, QP)
        # estimator, filters
        self.estimator = StateEstimator(EstimatorParams(
            gravity=vehicle_nominal.gravity, accel_noise=params.estimator_accel_noise,
            gyro_noise=params.estimator_gyro_noise, gyro_bias_walk=params.estimator_gyro_bias_walk,
            accel_walk=params.estimator_accel_walk, position_noise=params.estimator_position_noise,
            attitude_noise=params.estimator_attitude_noise, history=params.estimator_history))
        # u0 (Sec. IV-D): A(z) inside the filter (u0_model lag, the paper), or the nominal rotors'
        # model on the sent command (u0_model actuator, tdcqp_core.actuator), then the same low-pass;
        # the model also runs for the slew box and the effectiveness estimate
        self.actuator = None
        self._u0_model = params.u0_model == "actuator"
        if self._u0_model or params.qp_slew_box or params.gbar_adapt:
            self.actuator = ActuatorModel(vehicle_nominal, params.dt)
        if self._u0_model:
            self.filter = FeedbackFilter(params.lpf_cutoff, None, params.rate, n)
        else:
            self.filter = FeedbackFilter(params.lpf_cutoff, params.actuator_time_constant, params.rate, n)
        if params.qp_slew_box and not vehicle_nominal.max_acceleration > 0.0:
            raise ValueError(f"parameter 'qp_slew_box' = true needs a slew limit: the nominal vehicle "
                             f"'{vehicle_nominal.name}' states no rotors.max_acceleration")
        # Gbar kept near the plant (gbar_adapt, tdcqp_inner.effectiveness)
        self._adapt = self._ufilter = None
        if params.gbar_adapt:
            cf, J = self.cf_hat, vehicle_nominal.inertia
            b_nom = [cf / vehicle_nominal.mass] * 3 + [cf / J[0, 0], cf / J[1, 1], cf / J[2, 2]]
            self._adapt = EffectivenessEstimator(b_nom, max(1, int(round(params.gbar_adapt_window * params.rate))),
                                                 params.gbar_adapt_time, params.dt, params.gbar_adapt_bounds,
                                                 params.gbar_adapt_excitation)
            if not self._u0_model:      # the model's input through the same low-pass, for the regression
                self._ufilter = FeedbackFilter(params.lpf_cutoff, None, params.rate, n)
            self._w_lim = (vehicle_nominal.speed_min * (1.0 + 1e-6), vehicle_nominal.speed_max * (1.0 - 1e-6))
        # each rotor's column of G kept near the plant's (rotor_adapt: a weakened rotor)
        self._G0 = self.G_hat
        self.rotor_effectiveness = np.ones(n)     # k in use: G_hat = G diag(k) here, published for the NMPC
        self._rotor = None
        if params.rotor_adapt:
            self._rotor = RotorEffectiveness(self._G0, self.cf_hat, vehicle_nominal.mass, vehicle_nominal.inertia,
                                             vehicle_nominal.gravity, params.rotor_adapt_time, params.dt,
                                             params.rotor_adapt_bounds, params.rotor_adapt_ridge)
        self._Gp = np.ascontiguousarray(self.G_hat_pinv)              # tdc: G~^+ = Ghat^+ Rbar^T Gbar^-1
        self._Gp_cf = np.ascontiguousarray(self.G_hat_pinv / self.cf_hat)   # indi: Ghat^+ Rbar^T M / c_f
        self._M = np.ascontiguousarray(self.M_hat, dtype=float)
        # loop state
        self._interp: HorizonInterpolator | None = None
        self._u_prev = self.u_min_vec.copy()       # most recently computed input (A(z) input)
        self._last_good_cmd = self.u_min_vec.copy()
        self._imu_time = 0.0
        self._pending: list[str] = []
        self.mocap_lost = False   # no motion capture for mocap_timeout: IMU-only estimate (reported)
        self._latency = float(params.horizon_latency)   # NMPC latency d, s
        self._delayed: collections.deque = collections.deque()   # (horizon, its interpolator or None)
        #: set by the caller for the ticks of an injected QP failure (fault qp_fail)
        self.inject_qp_failure = False
        self.counters = {"ticks": 0, "fallbacks": 0, "horizons": 0, "horizons_rejected": 0,
                         "qp_max_iter": 0, "qp_failed": 0, "qp_not_polished": 0, "qp_fallbacks": 0,
                         "qp_failures_injected": 0, **dict.fromkeys(supervisor.COUNTERS, 0),
                         "mocap_dropouts": 0, "mocap_lost_ticks": 0}
        # the failsafe supervisor (the NMPC late, lost, back): which reference a tick follows;
        # its braking limits (_configure's) from the nominal vehicle's force limits
        self.supervisor = supervisor.Supervisor(self.brake_limits, vehicle_nominal, self.dt, self.model_inv,
                                                self.counters)

    # ------------------------------------------------------------------ inputs
    def on_imu(self, t: float, specific_force_body, angular_velocity_body) -> None:
        t0 = time.perf_counter()
        if not self.estimator.on_imu(t, specific_force_body, angular_velocity_body):
            self._pending.append("IMU sample rejected (non-finite or not newer)")
        self._imu_time = time.perf_counter() - t0

    def on_mocap(self, t_measured: float, position, quaternion_wxyz) -> None:
        c = dict(self.estimator.counters)
        self.estimator.on_mocap(t_measured, position, quaternion_wxyz)
        ec = self.estimator.counters
        if ec["mocap_rejected"] > c["mocap_rejected"]:
            self._pending.append("mocap sample rejected (non-finite or not a unit quaternion)")
        elif ec["mocap_dropped"] > c["mocap_dropped"]:
            self._pending.append("mocap sample older than the estimator history, dropped")
        elif ec["resets"] > c["resets"]:
            self._pending.append("estimator reinitialised on a mocap jump")

    def on_horizon(self, h: Horizon) -> bool:
        """Use h from now on (if valid and not older than the current one); with an NMPC latency
        d = params.horizon_latency > 0, from the first tick t >= h.t0 + d on."""
        if self._latency > 0.0 and math.isfinite(h.t0):   # NMPC latency: queued, applied in step()
            # its interpolator made now, not in the tick that applies it (before that tick's command);
            # an invalid horizon is rejected when it is due, as without the latency
            try:
                h.validate(self.n)
                interp = HorizonInterpolator(h)
            except ValueError:
                interp = None
            self._delayed.append((h, interp))
            return True
        return self._use_horizon(h)

    def _use_horizon(self, h: Horizon, interp: HorizonInterpolator | None = None) -> bool:
        """h from now on if valid and not older than the one in use; `interp`: its interpolator,
        made (and h validated) when it came."""
        if interp is None:
            try:
                h.validate(self.n)
            except ValueError as e:
                self.counters["horizons_rejected"] += 1
                self._pending.append(f"horizon rejected: {e}")
                return False
        if self._interp is not None and h.t0 < self._interp.t0:
            self.counters["horizons_rejected"] += 1
            self._pending.append("horizon older than the one in use, ignored")
            return False
        if h.status != STATUS_OK:
            self._pending.append(f"horizon status {h.status}: {h.status_message}")
        self._interp = interp if interp is not None else HorizonInterpolator(h)
        self.counters["horizons"] += 1
        return True

    def estimate(self) -> EstimatedState:
        return self.estimator.estimate()

    # ------------------------------------------------------------------ the tick
    def step(self, t: float) -> InnerOutput:
        """One tick (module docstring): estimate -> the filters of Sec. IV-D -> the reference (the
        failsafe supervisor's choice) -> nu (12) -> the law of `inner_mode` (LAWS: (11), (13),
        (14)-(18)) -> the command (18), each one call to its kernel."""
        t_start = time.perf_counter()
        while self._delayed and self._delayed[0][0].t0 + self._latency <= t + 1e-9:   # NMPC latency d
            self._use_horizon(*self._delayed.popleft())
        self.counters["ticks"] += 1
        msgs = self._pending
        self._pending = []
        sup = self.supervisor
        if sup.deferred:                                  # its braking plan's line of the last tick first
            msgs[:0] = sup.take_deferred()
        est = self.estimator
        if not est.valid:
            msgs.append("waiting for motion capture: rotors idle")
            return self._idle_output(t, msgs, t_start)
        if self.mocap_lost or t - est.t_mocap > self.params.mocap_timeout:
            self._watch_mocap(t, est, msgs)
        x2dot0, u0a, u0, u_f = self._feedback(est)
        interp = self._interp
        ref = sup.reference(t, est, interp, x2dot0, self.params, msgs)
        if ref is None:                                   # no horizon yet: rotors idle
            return self._idle_output(t, msgs, t_start, u0=u0a, x2dot0=np.array(x2dot0))
        p_r, q_r, v_r, w_r, u_r, acc = ref
        holding = sup.holding
        nu = reference.nu(p_r, q_r, v_r, w_r, acc, est.p, est.q, est.v, est.omega,
                          self._kp, self._kv, self._kq, self._kw)
        R = quat.rotation_matrix_floats(*est.q)
        if self._adapt is not None:
            self._adapt_gbar(R, x2dot0, u_f, holding, est.p[2])
        law = LAWS[self.mode]
        ul, qp = law.tick(self, R, x2dot0, nu, u0a, u0, u_r, msgs)
        return self._output(t, t_start, law, ul, qp, nu, x2dot0, u0, u0a, u_r, interp, holding, msgs)

    def _watch_mocap(self, t: float, est, msgs: list) -> None:
        """The estimate runs on the IMU alone while no mocap sample comes (said, counted)."""
        if t - est.t_mocap > self.params.mocap_timeout:
            if not self.mocap_lost:
                self.mocap_lost = True
                self.counters["mocap_dropouts"] += 1
            self.counters["mocap_lost_ticks"] += 1
            msgs.append(f"no motion capture for {(t - est.t_mocap) * 1e3:.0f} ms: estimating on the IMU alone")
        elif self.mocap_lost:
            self.mocap_lost = False
            msgs.append("motion capture back")

    def _feedback(self, est) -> tuple:
        """The feedback signals through one low-pass (Sec. IV-D): x2dot_0 (6 floats), u0 (array
        and floats), and for gbar_adapt the model's input through the same low-pass (else None)."""
        if self.actuator is None:
            x2dot0, u0a, u0 = self.filter.step(est.a_world, est.omega, self._u_prev)
            return x2dot0, u0a, u0, None
        # the nominal rotors driven by the command they were sent (inside the speed limits)
        u_model = self.actuator.step(self._last_good_cmd.tolist())
        if self._u0_model:
            x2dot0, u0a, u0 = self.filter.step(est.a_world, est.omega, u_model)
        else:
            x2dot0, u0a, u0 = self.filter.step(est.a_world, est.omega, self._u_prev)
        u_f = u0 if self._u0_model or self._ufilter is None else self._ufilter.step(_ZERO3, _ZERO3, u_model)[2]
        return x2dot0, u0a, u0, u_f

    def _output(self, t, t_start, law, ul, qp, nu, x2dot0, u0, u0a, u_r, interp, holding, msgs) -> InnerOutput:
        """The command (18) of the law's u (a bounded one, never non-finite) and the tick's InnerOutput."""
        qp_status, qp_it, dual, polished, method = qp
        # --- safety: never a non-finite command
        if not math.isfinite(sum(ul) + sum(nu) + sum(x2dot0) + sum(u0)):
            self.counters["fallbacks"] += 1
            ul = self._fallback(u_r, msgs).tolist()
            self.filter.ready = False             # re-seed the filters from finite values
            if qp_status != laws.QP_NOT_USED:     # the QP's answer was not usable
                qp_status = laws.QP_FAILED
        umin, umax, tol = self.u_min, self.u_max, self._limit_tol
        cmd = _clip(ul, umin, umax)
        sqrt, two_pi = math.sqrt, units.TWO_PI
        n = self.n
        # one array, viewed: cmd (Hz^2) | command (rad/s) | nu | x2dot_0 | u | du = u - u0
        # (floats: the same IEEE operations numpy would do, one array instead of four)
        buf = np.array(cmd + [two_pi * sqrt(c) for c in cmd] + nu + x2dot0 + ul + [a - b for a, b in zip(ul, u0)])
        cmd_u = buf[:n]
        u = buf[2 * n + 12:3 * n + 12]
        self._last_good_cmd = cmd_u
        self._u_prev = cmd_u if law.bounded else u     # tdc/indi: no anti-windup (Sec. V-C)
        lo_t, hi_t = umin + tol, umax - tol
        at_limit = [c <= lo_t or c >= hi_t for c in ul]
        if holding:
            self.supervisor.at_bound(True in at_limit, self.params, msgs)
        # InnerOutput(t, mode, command_rad_s, u, u0, du, nu, acceleration, at_limit, qp_status,
        #   qp_iterations, compute_time, horizon_age, holding_hover, status_message,
        #   qp_dual_residual, qp_polished, qp_method)  -- positional: the field order
        out = InnerOutput(
            t, self.mode, buf[n:2 * n], u, u0a, buf[3 * n + 12:], buf[2 * n:2 * n + 6], buf[2 * n + 6:2 * n + 12],
            np.array(at_limit), int(qp_status), qp_it, 0.0,
            float(t - interp.t0 if interp is not None else math.nan), holding, "; ".join(msgs) if msgs else "",
            dual, polished, method)
        out.compute_time = time.perf_counter() - t_start + self._imu_time
        return out

    # ------------------------------------------------------------------ the laws (LAWS)
    def _none_law(self, R, x2dot0, nu, u0a, u0, u_ref, msgs) -> tuple:
        return laws.none(u_ref).tolist(), _NO_QP

    def _tdc_law(self, R, x2dot0, nu, u0a, u0, u_ref, msgs) -> tuple:
        return laws.tdc(R, x2dot0, nu, u0a, self._Gp, self._inv_gbar).tolist(), _NO_QP

    def _indi_law(self, R, x2dot0, nu, u0a, u0, u_ref, msgs) -> tuple:
        return laws.indi(R, x2dot0, nu, u0a, self._Gp_cf, self._M).tolist(), _NO_QP

    def _tdcqp_law(self, R, x2dot0, nu, u0a, u0, u_ref, msgs) -> tuple:
        """TDC-QP (14)-(18) (laws.TdcQp); an answer not solved or not polished through
        `_qp_not_solved`; which QP path answered, counted."""
        if self.inject_qp_failure:
            r = self._qp_failure_injected()
        elif self._slew_box:    # (17) within what the ESC slew lets act on the next tick
            lo, hi = self.actuator.reachable()
            umin, umax = self.u_min, self.u_max
            r = self._tick_qp(R, x2dot0, nu, u0, _clip(lo, umin, umax), _clip(hi, umin, umax))
        else:
            r = self._tick_qp(R, x2dot0, nu, u0)
        ul, qp_status, qp_it, dual, polished, method, _ = r
        if qp_status != laws.QP_SOLVED or not polished:
            ul, method = self._qp_not_solved(R, x2dot0, nu, u0a, r, msgs)
        path = _QP_PATHS.get(method)            # which QP path answered
        if path is None:
            path = _QP_PATHS[method] = "qp_path_" + (method or "none").replace("+", "_")
        self.counters[path] = self.counters.get(path, 0) + 1
        return ul, (qp_status, qp_it, dual, polished, method)

    def _qp_failure_injected(self) -> tuple:
        """The TDC-QP tick's answer when the qp_fail fault injects a failure (counted)."""
        self.counters["qp_failures_injected"] += 1
        return None, laws.QP_FAILED, 0, 0.0, False, "", "QP failure injected (fault qp_fail)"

    def _qp_not_solved(self, R, x2dot0, nu, u0a, r: tuple, msgs: list) -> tuple:
        """A TDC-QP (14)-(18) answer r that is not solved or not polished: counted and said; if
        neither, TDC (11) with the same G~ (7) clipped to the box (17) instead (module
        docstring).  Returns (u list, method)."""
        ul, qp_status, _, _, polished, method, qmsg = r
        if qp_status != laws.QP_SOLVED:
            msgs.append(qmsg)
            self.counters["qp_max_iter" if qp_status == laws.QP_MAX_ITER else "qp_failed"] += 1
        if not polished and self.params.qp_polish and not self.inject_qp_failure:
            self.counters["qp_not_polished"] += 1
        if qp_status != laws.QP_SOLVED and not polished:
            ul = _clip(laws.tdc(R, x2dot0, nu, u0a, self._Gp, self._inv_gbar).tolist(), self.u_min, self.u_max)
            method = "fallback_tdc"
            self.counters["qp_fallbacks"] += 1
            msgs.append("QP answer not usable: TDC (11) clipped to [u_min, u_max] applied")
        return ul, method

    def _adapt_gbar(self, R, x2dot0, u_f, holding: bool, z: float) -> None:
        """One tick of the effectiveness estimate (y = x2dot_0, v = Rbar Ghat u_f, frozen while a
        modelled rotor is at a speed limit or the loop holds), and every 10 ticks Gbar of (7) =
        Table I's times the estimate over the nominal effectiveness, per axis."""
        lo, hi = self._w_lim
        free = not holding and all(lo < w < hi for w in self.actuator.w)
        f = self.G_hat.dot(u_f).tolist()
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        v = (r00 * f[0] + r01 * f[1] + r02 * f[2], r10 * f[0] + r11 * f[1] + r12 * f[2],
             r20 * f[0] + r21 * f[1] + r22 * f[2], f[3], f[4], f[5])
        ratio = self._adapt.step(x2dot0, v, free)
        if self._rotor is not None:
            self._rotor.step(R, x2dot0, u_f, z, not holding)
        if self.counters["ticks"] % 10 == 0:
            if self._rotor is not None:
                self._set_rotor_effectiveness(self._rotor.estimate())
            g = self._gbar0 * ratio
            if not np.array_equal(g, self.gbar):
                self.gbar = g
                self._inv_gbar = tuple((1.0 / g).tolist())
                if self._tick_qp is not None:
                    self._tick_qp.set_gbar(g)

    def _set_rotor_effectiveness(self, k) -> None:
        """G_hat = G diag(k) for the laws, the reference and the per-axis estimate (rotor_adapt)."""
        if np.array_equal(k, self.rotor_effectiveness):
            return
        self.rotor_effectiveness = k.copy()
        self.G_hat = self._G0 * k[None, :]
        self.G_hat_pinv = np.linalg.pinv(self.G_hat)
        self._Gp = np.ascontiguousarray(self.G_hat_pinv)
        self._Gp_cf = np.ascontiguousarray(self.G_hat_pinv / self.cf_hat)
        self.model_inv.set_rotor_effectiveness(k)
        if self._tick_qp is not None:
            self._tick_qp.set_allocation(self.G_hat)

    # ------------------------------------------------------------------ internal functions
    def _fallback(self, ref_u, msgs: list) -> np.ndarray:
        if np.all(np.isfinite(self._last_good_cmd)):
            msgs.append("non-finite value in the law: last good command held")
            return self._last_good_cmd.copy()
        if ref_u is not None and np.all(np.isfinite(ref_u)):
            msgs.append("non-finite value in the law: interpolated NMPC input used")
            return np.clip(ref_u, self.u_min, self.u_max)
        msgs.append("non-finite value in the law: hover input used")
        return self.u_hover.copy()

    def _idle_output(self, t, msgs, t_start, u0=None, x2dot0=None) -> InnerOutput:
        u = self.u_min_vec.copy()
        self._u_prev = u
        self._last_good_cmd = u
        if u0 is None:
            u0 = u.copy()
        if x2dot0 is None:
            x2dot0 = np.zeros(6)
        interp = self._interp
        out = InnerOutput(
            t=t, mode=self.mode, command_rad_s=units.u_to_rad_s(u), u=u, u0=np.array(u0), du=u - u0,
            nu=np.zeros(6), acceleration=np.array(x2dot0), at_limit=np.ones(self.n, bool),
            qp_status=laws.QP_NOT_USED, qp_iterations=0, compute_time=0.0,
            horizon_age=(t - interp.t0) if interp is not None else math.nan, holding_hover=True,
            status_message="; ".join(msgs))
        out.compute_time = time.perf_counter() - t_start + self._imu_time
        return out

    # ------------------------------------------------------------------ live parameters
    def _configure(self, params: InnerParams) -> None:
        """What a runtime parameter set changes: the mode, the input bounds (17), the gains and
        weights, the QP; built from `params` at start-up and again on every live set (every live
        Field of tdcqp_inner.params.SPEC is read here or through self.params).  The state
        (estimator, filters, u_prev, horizon, hover hold, failsafe, counters) is built in
        __init__ only and carries on, so a mode switch is bumpless; parameters outside this (rate,
        filters, estimator, vehicle) are read-only while running."""
        vehicle, n = self.vehicle, self.n
        self.params = params
        self.mode = params.inner_mode
        # input bounds (17), Hz^2
        vmin, vmax = vehicle.u_min, vehicle.u_max
        if params.use_vehicle_u_bounds:
            self.u_min, self.u_max = vmin, vmax
        else:
            if not (vmin - 1e-9 <= params.u_min < params.u_max <= vmax + 1e-9):
                raise ValueError(f"parameters 'u_min' = {params.u_min}, 'u_max' = {params.u_max} Hz^2 must satisfy "
                                 f"{vmin:.6g} <= u_min < u_max <= {vmax:.6g} (the vehicle's speed limits)")
            self.u_min, self.u_max = params.u_min, params.u_max
        self.u_min_vec = np.full(n, self.u_min)
        self.u_max_vec = np.full(n, self.u_max)
        self._limit_tol = 1e-9 * self.u_max
        self.u_hover = np.clip(vehicle.hover_input(), self.u_min, self.u_max)
        self.gbar = np.array(params.effective_gbar(), float)
        self._gbar0 = self.gbar.copy()    # the nominal Gbar, which gbar_adapt scales
        self.q2 = np.array(params.q2, float)
        self.u2 = np.array(params.u2, float)
        self.k_p = np.array(params.k_p, float)
        self.k_v = np.array(params.k_v, float)
        self.k_q = np.array(params.k_q, float)
        self.k_omega = np.array(params.k_omega, float)
        self._slew_box = bool(params.qp_slew_box) and self.mode == "tdcqp"
        # the laws' constants (the kernels work on Python floats and a few numpy products)
        self._kp = tuple(self.k_p.tolist())
        self._kv = tuple(self.k_v.tolist())
        self._kq = tuple(self.k_q.tolist())
        self._kw = tuple(self.k_omega.tolist())
        self._inv_gbar = tuple((1.0 / self.gbar).tolist())
        self._tick_qp = self.qp = None          # TDC-QP (14)-(18) and its QP solver (laws.BoxQp)
        if self.mode == "tdcqp":
            self._tick_qp = laws.TdcQp(self.gbar, self.G_hat, self.q2, self.u2, self.u_min, self.u_max, laws.QpSettings(
                eps_abs=params.qp_eps_abs, eps_rel=params.qp_eps_rel, max_iter=params.qp_max_iter,
                initial_guess=params.qp_initial_guess, reset_proximal=params.qp_reset_proximal,
                check_duality_gap=params.qp_check_duality_gap, polish=params.qp_polish,
                polish_max_iter=params.qp_polish_max_iter, skip_unconstrained=params.qp_skip_unconstrained,
                warm_active_set=params.qp_warm_active_set))
            self.qp = self._tick_qp.qp
        # failsafe (the NMPC lost): braking limits from the nominal vehicle's force limits within the bounds
        self.brake_limits = failsafe.brake_limits(
            vehicle, self.u_min, self.u_max, math.radians(params.failsafe_tilt_max), params.failsafe_accel_z,
            params.failsafe_jerk, params.failsafe_yaw_accel, params.failsafe_attitude_blend)

    def apply_params(self, params: InnerParams, check_only: bool = False):
        """Use `params` from the next step() on (the start-up rules apply: ValueError if
        not valid for this vehicle, nothing changed then).  check_only: validate only."""
        fresh = InnerLoop(self.vehicle, params)
        if not check_only:
            self._configure(params)
            self.supervisor.limits = self.brake_limits
        return fresh


class Law(typing.NamedTuple):
    """One entry of LAWS.  tick(loop, R, x2dot0, nu, u0 array, u0 floats, u_ref, msgs) -> (u
    floats, (qp_status, qp_iterations, qp_dual_residual, qp_polished, qp_method)); bounded: its u
    is inside [u_min, u_max] (17) by construction, so A(z) gets the command sent (the others'
    own u: no anti-windup, Sec. V-C)."""

    tick: typing.Callable
    bounded: bool


#: inner_mode -> its law: a kernel (laws.py), its tick here, and the mode among
#: tdcqp_inner.params.MODES (the parameter's choices; a test checks the two agree)
LAWS = {
    "none": Law(InnerLoop._none_law, False),
    "tdc": Law(InnerLoop._tdc_law, False),
    "tdcqp": Law(InnerLoop._tdcqp_law, True),
    "indi": Law(InnerLoop._indi_law, False),
}

_NO_QP = (laws.QP_NOT_USED, 0, 0.0, False, "")    # a law without the QP: the output's QP fields
_ZERO3 = (0.0, 0.0, 0.0)

#: counter name of each QP method ('' none, 'proxqp+polish' -> qp_path_proxqp_polish), made once
_QP_PATHS: dict = {}


def _clip(u: list, u_min: float, u_max: float) -> list:
    """min(max(u, u_min), u_max) per entry, on floats."""
    return [u_max if c > u_max else (u_min if c < u_min else c) for c in u]


__all__ = ["InnerLoop", "InnerOutput", "LAWS", "Law"]
