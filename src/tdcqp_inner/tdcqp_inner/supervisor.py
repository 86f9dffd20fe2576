"""The inner loop's failsafe supervisor: which reference a tick follows while the NMPC is on
time, late, lost or back (ROS-free).

An explicit state machine in the manner of PX4's failsafe state machine: one state at a time,
each change a named transition (`TRANSITIONS`) that says its reason in the tick's messages
(InnerOutput.status_message) and is counted (`Supervisor.transitions`); the events the run
reports keep their names in InnerLoop.counters (`COUNTERS`).  The braking reference itself is
failsafe.BrakePlan; this module decides when it starts and when it ends.

| state | the tick's reference | holding_hover |
|---|---|---|
| IDLE | none: no horizon yet, rotors at u_min (`idle_before_first_horizon`) | yes |
| TRACKING | the latest horizon, nodes 0/1 at t (Sec. IV-D) | no |
| PROBATION | as TRACKING, within `failsafe_probation_time` of a hand-back | no |
| FOLLOW_LAST | the last horizon along its later nodes (none new by node 1 + `horizon_timeout`) | no |
| BRAKING | the braking plan from the estimated state to rest (failsafe.BrakePlan) | yes |
| HOLDING | the plan's end: hover at the stop point | yes |

A horizon is *late* once t > node 1's time + horizon_timeout, *fresh* before.  Each tick, in
this order: with a fresh horizon, FOLLOW_LAST's gap gate, then BRAKING/HOLDING's hand-back
gate, or else the entry into TRACKING/PROBATION and PROBATION's revocation; then the
reference of the state reached (a braking starts where none is and the loop must hold).

| transition | from -> to | when (counter) |
|---|---|---|
| first_horizon | IDLE -> TRACKING | a fresh horizon |
| late | IDLE, TRACKING, PROBATION -> FOLLOW_LAST | the horizon late, t within failsafe_follow_time of node 1 + horizon_timeout and within the horizon (`late_horizon_ticks` per tick) |
| resumed | FOLLOW_LAST -> TRACKING, PROBATION | a fresh horizon planning no more tilt than failsafe_handback_tilt or the one followed, plus failsafe.GAP_TILT_MARGIN |
| gap_refused | FOLLOW_LAST -> BRAKING | a fresh horizon planning more (`gap_handbacks_refused`, `brakes`) |
| lost | IDLE, TRACKING, PROBATION, FOLLOW_LAST -> BRAKING | no horizon at all, or late past failsafe_follow_time or the horizon's last node (`brakes`) |
| stopped | BRAKING -> HOLDING | the plan's stop time reached |
| replanned | BRAKING, HOLDING -> BRAKING | position error from the plan beyond failsafe_max_error (`brake_failures`, `brakes`) |
| handback | BRAKING, HOLDING -> PROBATION (TRACKING if failsafe_probation_time is 0) | fresh horizons within failsafe_handback_tilt for failsafe_handback_wait (`handbacks`; a fresh horizon beyond it: `handbacks_refused`, once per horizon) |
| probation_over | PROBATION -> TRACKING | failsafe_probation_time after the hand-back |
| revoked | PROBATION -> BRAKING | a fresh horizon, not refused before, beyond failsafe_handback_tilt (`handbacks_revoked`, `brakes`) |

Within a state, not transitions: BRAKING and HOLDING count `hover_ticks`, BRAKING
`brake_ticks`; a rotor at a bound for failsafe_saturation_time while holding is a braking
failure (`brake_failures`, said, no re-plan); with failsafe_handback_time > 0 the reference
after a hand-back is blended from the braking one (failsafe.blend) whatever the state.  The
braking plan's own line (from what speed, where it stops) goes out with the next tick's
messages.
"""
from __future__ import annotations

import collections
import enum
import math

import numpy as np

from tdcqp_inner import failsafe


class State(enum.Enum):
    IDLE = "idle"
    TRACKING = "tracking"
    PROBATION = "probation"
    FOLLOW_LAST = "follow_last"
    BRAKING = "braking"
    HOLDING = "holding"


_S = State
_TRACKING, _FOLLOW_LAST = State.TRACKING, State.FOLLOW_LAST     # the per-tick tests, as globals
#: name -> (the states it leaves, the states it enters): the module docstring's table
TRANSITIONS = {
    "first_horizon": ({_S.IDLE}, {_S.TRACKING}),
    "late": ({_S.IDLE, _S.TRACKING, _S.PROBATION}, {_S.FOLLOW_LAST}),
    "resumed": ({_S.FOLLOW_LAST}, {_S.TRACKING, _S.PROBATION}),
    "gap_refused": ({_S.FOLLOW_LAST}, {_S.BRAKING}),
    "lost": ({_S.IDLE, _S.TRACKING, _S.PROBATION, _S.FOLLOW_LAST}, {_S.BRAKING}),
    "stopped": ({_S.BRAKING}, {_S.HOLDING}),
    "replanned": ({_S.BRAKING, _S.HOLDING}, {_S.BRAKING}),
    "handback": ({_S.BRAKING, _S.HOLDING}, {_S.PROBATION, _S.TRACKING}),
    "probation_over": ({_S.PROBATION}, {_S.TRACKING}),
    "revoked": ({_S.PROBATION}, {_S.BRAKING}),
}
#: the transition into TRACKING or PROBATION with a fresh horizon, by the state it leaves
_ENTRY = {_S.IDLE: "first_horizon", _S.FOLLOW_LAST: "resumed", _S.PROBATION: "probation_over"}

#: the supervisor's event counters, in InnerLoop.counters (they feed metrics.json)
COUNTERS = ("hover_ticks", "late_horizon_ticks", "brakes", "brake_ticks", "brake_failures", "handbacks",
            "handbacks_refused", "handbacks_revoked", "gap_handbacks_refused")


class Supervisor:
    """The state machine of the module docstring, one `reference` call per tick.

    limits: the braking limits (failsafe.brake_limits); vehicle: the nominal one (the plan's
    model inverse); dt: the tick, s; model_inverse: reference.ModelInverse (x2dot_ref of a
    horizon's reference); counters: the dict the event counters (`COUNTERS`) are kept in.
    The parameters come with each call (InnerParams: horizon_timeout is live).
    """

    def __init__(self, limits: failsafe.BrakeLimits, vehicle, dt: float, model_inverse, counters: dict):
        self.limits = limits
        self.vehicle = vehicle
        self.dt = dt
        self.model_inverse = model_inverse
        self.counters = counters
        for name in COUNTERS:
            counters.setdefault(name, 0)
        self.state = State.IDLE
        self.transitions = dict.fromkeys(TRANSITIONS, 0)
        self.history: collections.deque = collections.deque(maxlen=64)   # (t, transition, from, to)
        self.plan: failsafe.BrakePlan | None = None   # the braking reference (BRAKING, HOLDING)
        self.deferred: list[str] = []   # said with the next tick's messages (the braking plan's line)
        self._last_ref = None           # the reference of the last tick (p, q, v, omega, u, x2dot_ref)
        self._followed = None           # FOLLOW_LAST: the horizon followed (its tilt, for the gap gate)
        self._blend = None              # (t, reference) of a blend to a returning horizon
        self._refused_t0 = None         # t0 of the last horizon refused (gates, revocation)
        self._gentle_since = None       # t0 of the first of the returning horizons within the tilt limit
        self._probation_end = -math.inf
        self._sat_ticks = 0             # consecutive holding ticks with a rotor at a bound
        self.holding = False            # the last tick followed the braking plan (BRAKING, HOLDING)

    def take_deferred(self) -> list[str]:
        said, self.deferred = self.deferred, []
        return said

    # ------------------------------------------------------------------ the tick
    def reference(self, t: float, est, interp, x2dot0, params, msgs: list):
        """The tick's reference (p, q, v, omega, u, x2dot_ref), or None for IDLE (rotors idle).

        est: the estimate (p, q, v, omega); interp: the latest horizon's HorizonInterpolator
        (None: none yet); x2dot0: the filtered measured acceleration (6 floats); params:
        InnerParams; msgs: the tick's messages (transitions and state said here)."""
        if interp is None and params.idle_before_first_horizon:
            msgs.append("no horizon yet: rotors idle")
            return None
        late = interp is None or t > interp.t_node1 + params.horizon_timeout
        if not late:
            state = self.state
            if state is _FOLLOW_LAST:
                self._gap_gate(t, est, x2dot0, interp, params)
            if self.plan is not None:
                self._handback_gate(t, interp, params, msgs)
            elif state is not _TRACKING or t < self._probation_end:     # (TRACKING stays: the common tick)
                self._track(t, est, x2dot0, interp, params, msgs)
        if self.plan is None and late and (interp is None or t > interp.t_end or t > interp.t_node1
                                           + params.horizon_timeout + params.failsafe_follow_time):
            self._start_brake(t, est, x2dot0, "lost")
        if self.plan is not None:
            ref = self._braking(t, est, x2dot0, interp, params, msgs)
        else:
            ref = self._horizon(t, interp, late, params, msgs)
        self._last_ref = ref
        self.holding = self.plan is not None
        return ref

    def at_bound(self, at_bound: bool, params, msgs: list) -> None:
        """After the law, on a holding tick: a rotor at a bound (the law's u) for
        failsafe_saturation_time is a braking failure, said and counted once per span."""
        self._sat_ticks = self._sat_ticks + 1 if at_bound else 0
        if self._sat_ticks == max(1, int(round(params.failsafe_saturation_time * params.rate))):
            self.counters["brake_failures"] += 1
            msgs.append(f"failsafe: braking saturated: a rotor at a bound for {self._sat_ticks * self.dt * 1e3:.0f} ms "
                        f"(failsafe_saturation_time {params.failsafe_saturation_time:g} s)")

    # ------------------------------------------------------------------ transitions
    def _go(self, t: float, name: str, to: State, msgs: list | None = None, reason: str = "") -> None:
        self.history.append((t, name, self.state, to))
        self.transitions[name] += 1
        self.state = to
        if reason:
            msgs.append(reason)

    def _gap_gate(self, t, est, x2dot0, interp, params) -> None:
        """FOLLOW_LAST, a fresh horizon: gap_refused if it plans more tilt than
        failsafe_handback_tilt and the horizon followed, by failsafe.GAP_TILT_MARGIN (else
        `_track` resumes; the hand-back gate then decides about a refused one, this tick on)."""
        limit = max(math.radians(params.failsafe_handback_tilt), self._followed.max_tilt) + failsafe.GAP_TILT_MARGIN
        if interp.max_tilt <= limit:
            return
        self._refused_t0 = interp.t0
        self.counters["gap_handbacks_refused"] += 1
        self._start_brake(t, est, x2dot0, "gap_refused", why=f"horizons back after a gap, but tilting "
                          f"{math.degrees(interp.max_tilt):.0f} deg > {math.degrees(limit):.0f} deg")

    def _handback_gate(self, t, interp, params, msgs: list) -> None:
        """BRAKING or HOLDING, a fresh horizon (the NMPC is back): handback once its horizons
        have planned no more tilt than failsafe_handback_tilt for failsafe_handback_wait (one
        the vehicle can follow from where it holds); until then the braking plan goes on."""
        if interp.max_tilt > math.radians(params.failsafe_handback_tilt):
            self._gentle_since = None
            if interp.t0 != self._refused_t0:
                self._refused_t0 = interp.t0
                self.counters["handbacks_refused"] += 1
            msgs.append(f"NMPC back, but its horizon tilts {math.degrees(interp.max_tilt):.0f} deg > "
                        f"failsafe_handback_tilt {params.failsafe_handback_tilt:g} deg: still holding")
            return
        if self._gentle_since is None:
            self._gentle_since = interp.t0
        waited = t - self._gentle_since
        if waited < params.failsafe_handback_wait - 1e-9:
            msgs.append(f"NMPC back: its horizons within failsafe_handback_tilt for {waited * 1e3:.0f} of "
                        f"{params.failsafe_handback_wait * 1e3:.0f} ms: still holding")
            return
        self.plan = None
        self._gentle_since = None
        self.counters["handbacks"] += 1
        self._probation_end = t + params.failsafe_probation_time
        if params.failsafe_handback_time > 0.0:
            self._blend = (t, self._last_ref)
        self._go(t, "handback", State.PROBATION if t < self._probation_end else State.TRACKING, msgs,
                 f"failsafe: NMPC back: handed back after {waited * 1e3:.0f} ms of horizons within "
                 f"failsafe_handback_tilt")

    def _track(self, t, est, x2dot0, interp, params, msgs: list) -> None:
        """A fresh horizon and no braking: TRACKING, or PROBATION until failsafe_probation_time
        after the hand-back, in which a horizon beyond failsafe_handback_tilt (not one refused
        before) brakes again: the vehicle cannot follow it from where it was held."""
        to = State.PROBATION if t < self._probation_end else State.TRACKING
        if self.state is not to:
            name = _ENTRY[self.state]
            if name == "first_horizon":
                reason = "first horizon: tracking"
            elif name == "resumed":
                reason = f"failsafe: horizons back within the gap gate: {to.value}"
            else:
                reason = f"failsafe: probation over ({params.failsafe_probation_time:g} s after the hand-back): tracking"
            self._go(t, name, to, msgs, reason)
        if (to is State.PROBATION and interp.max_tilt > math.radians(params.failsafe_handback_tilt)
                and interp.t0 != self._refused_t0):
            self._refused_t0 = interp.t0
            self.counters["handbacks_revoked"] += 1
            self._start_brake(t, est, x2dot0, "revoked", why=f"the returned NMPC plans "
                              f"{math.degrees(interp.max_tilt):.0f} deg of tilt within failsafe_probation_time "
                              f"of the hand-back")

    def _start_brake(self, t: float, est, x2dot0, transition: str, why: str = "") -> None:
        """-> BRAKING: a braking plan from the estimate (p, v, attitude, body rates) and the
        reference acceleration of the last tick (so the feedforward of (12) has no step; the
        filtered measured x2dot_0 if there was none), clipped to the limits' scale."""
        a_last = self._last_ref[5][:3] if self._last_ref is not None else x2dot0[:3]
        lim = 2.0 * self.limits.accel_h + 1.0
        a0 = np.clip(np.array(a_last, float), -lim, lim)
        self.plan = plan = failsafe.BrakePlan(t, est.p, est.v, a0, est.q, est.omega, self.limits, self.vehicle,
                                              self.dt)
        self._sat_ticks = 0
        self._blend = None
        self.counters["brakes"] += 1
        self._go(t, transition, State.BRAKING)
        self.deferred.append(f"failsafe: {why or 'NMPC lost'}: braking from {plan.v_start:.2f} m/s, stop in "
                             f"{plan.stop_duration:.2f} s at ({plan.p_stop[0]:.2f}, {plan.p_stop[1]:.2f}, "
                             f"{plan.p_stop[2]:.2f})")

    # ------------------------------------------------------------------ the states' references
    def _braking(self, t, est, x2dot0, interp, params, msgs: list) -> tuple:
        """BRAKING, HOLDING: the plan at t; a braking the vehicle no longer follows (position
        error beyond failsafe_max_error) is a failure: counted, said, and re-planned from where it is."""
        self.counters["hover_ticks"] += 1
        plan = self.plan
        ref = plan.sample(t)
        p_r = ref[0]
        where = "no horizon yet" if interp is None else f"no new horizon for {(t - interp.t0) * 1e3:.0f} ms"
        if plan.stopped(t):
            if self.state is State.BRAKING:
                self._go(t, "stopped", State.HOLDING, msgs, f"failsafe: at rest after {plan.stop_duration:.2f} s "
                         f"of braking")
            msgs.append(f"{where}: holding hover at the stop point ({p_r[0]:.2f}, {p_r[1]:.2f}, {p_r[2]:.2f})")
        else:
            self.counters["brake_ticks"] += 1
            msgs.append(f"{where}: braking from {plan.v_start:.2f} m/s to a stop at "
                        f"({plan.p_stop[0]:.2f}, {plan.p_stop[1]:.2f}, {plan.p_stop[2]:.2f})")
        p = est.p
        err = math.sqrt((p_r[0] - p[0]) ** 2 + (p_r[1] - p[1]) ** 2 + (p_r[2] - p[2]) ** 2)
        if err > params.failsafe_max_error:
            self.counters["brake_failures"] += 1
            msgs.append(f"failsafe: braking failed: position error {err:.2f} m > failsafe_max_error "
                        f"{params.failsafe_max_error:g} m: re-planned from the current state")
            self._start_brake(t, est, x2dot0, "replanned", why="re-planned")
        return ref

    def _horizon(self, t, interp, late: bool, params, msgs: list) -> tuple:
        """TRACKING, PROBATION, FOLLOW_LAST: the horizon at t, x2dot_ref by the nominal model (2);
        blended from the braking reference for failsafe_handback_time after a hand-back."""
        p_r, q_r, v_r, w_r, u_r = interp.sample(t)
        if late:
            if self.state is not State.FOLLOW_LAST:
                self._go(t, "late", State.FOLLOW_LAST, msgs, f"failsafe: no new horizon by node 1 + horizon_timeout "
                         f"({params.horizon_timeout * 1e3:.0f} ms): flying on along the last one")
            self._followed = interp
            self.counters["late_horizon_ticks"] += 1
            msgs.append(f"no new horizon for {(t - interp.t0) * 1e3:.0f} ms: following the last one "
                        f"(node {interp.segment} of {interp.n_segments})")
        acc = self.model_inverse.acceleration(q_r, w_r, u_r)
        blend = self._blend
        if blend is not None:
            tau = t - blend[0]
            T = params.failsafe_handback_time
            if tau >= T:
                self._blend = None
            else:
                msgs.append(f"NMPC back: blending to its horizon ({tau * 1e3:.0f} of {T * 1e3:.0f} ms)")
                return failsafe.blend(blend[1], (p_r, q_r, v_r, w_r, u_r, acc), tau, T)
        return p_r, q_r, v_r, w_r, u_r, acc


__all__ = ["COUNTERS", "State", "Supervisor", "TRANSITIONS"]
