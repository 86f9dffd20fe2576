"""The inner loop's failsafe supervisor (tdcqp_inner.supervisor), one transition at a time.

The state machine is driven with synthetic inputs: hover horizons (level, or planning a roll
from node 5 on) handed in at chosen times, and an estimate that follows the tick's reference
exactly (a perfect vehicle), or is moved off it.  Every tick checks that each transition taken
is one of supervisor.TRANSITIONS, from one of its states to one of its states.  ROS-free."""
from __future__ import annotations

import dataclasses
import inspect
import math
from types import SimpleNamespace

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.horizon import Horizon
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import failsafe
from tdcqp_inner.inner_loop import LAWS, InnerLoop
from tdcqp_inner.params import MODES, default_inner_params
from tdcqp_inner.reference import HorizonInterpolator, ModelInverse
from tdcqp_inner.supervisor import COUNTERS, TRANSITIONS, State, Supervisor

VEH = load_vehicle()
P = default_inner_params()
LIM = failsafe.brake_limits(VEH, VEH.u_min, VEH.u_max, math.radians(P.failsafe_tilt_max), P.failsafe_accel_z,
                            P.failsafe_jerk, P.failsafe_yaw_accel, P.failsafe_attitude_blend)
DT = 1e-3


def hover_horizon(t0: float, tilt_deg: float = 0.0, n: int = 20, dt: float = 0.05, p=(0.0, 0.0, 1.0)) -> Horizon:
    """Hover at p; from node 5 on the plan rolls by tilt_deg (max_tilt = tilt_deg)."""
    X = np.zeros((n + 1, 13))
    X[:, 0:3] = p
    X[:, 3] = 1.0
    if tilt_deg:
        X[min(5, n):, 3:7] = quat.from_euler_rpy(math.radians(tilt_deg), 0.0, 0.0)
    return Horizon(t0=t0, dt=dt, states=X, inputs=np.tile(VEH.hover_input(), (n, 1)))


class Run:
    """A Supervisor, its parameters, the latest horizon and a perfect vehicle (est = the last
    reference), ticked on the 1 ms grid."""

    def __init__(self, **over):
        self.params = dataclasses.replace(P, **over)
        self.counters: dict = {}
        self.sup = Supervisor(LIM, VEH, DT, ModelInverse(VEH), self.counters)
        self.est = SimpleNamespace(p=(0.0, 0.0, 1.0), q=(1.0, 0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0),
                                   omega=(0.0, 0.0, 0.0))
        self.interp = None
        self.k = 0
        self.msgs: list[str] = []
        self.later: list[str] = []        # the braking plan's line of the last tick (said on the next)
        self.ref = None
        self.horizon_p = (0.0, 0.0, 1.0)

    @property
    def t(self) -> float:
        return self.k * DT

    def horizon(self, tilt_deg: float = 0.0, **kw) -> HorizonInterpolator:
        """A new horizon stamped at the next tick's time."""
        self.interp = HorizonInterpolator(hover_horizon(self.t, tilt_deg, p=self.horizon_p, **kw))
        return self.interp

    def tick(self, x2dot0=(0.0,) * 6):
        seen = len(self.sup.history)
        self.msgs = []
        self.ref = self.sup.reference(self.t, self.est, self.interp, list(x2dot0), self.params, self.msgs)
        self.later = self.sup.take_deferred()
        for _, name, frm, to in list(self.sup.history)[seen:]:
            assert frm in TRANSITIONS[name][0] and to in TRANSITIONS[name][1], (name, frm, to)
        if self.ref is not None:
            p, q, v, w = self.ref[:4]
            self.est = SimpleNamespace(p=tuple(p), q=tuple(q), v=tuple(v), omega=tuple(w))
        self.k += 1
        return self.ref

    def run_until(self, done, limit: float = 10.0, horizon_every: int | None = None, tilt_deg: float = 0.0):
        """Tick (a new horizon every `horizon_every` ticks from the first) until done(self) after
        a tick; the time of that tick."""
        k0 = self.k
        while self.t < limit:
            if horizon_every and (self.k - k0) % horizon_every == 0:
                self.horizon(tilt_deg)
            self.tick()
            if done(self):
                return (self.k - 1) * DT
        raise AssertionError(f"not reached by {limit} s; state {self.sup.state}")

    def said(self, text: str) -> bool:
        return any(text in m for m in self.msgs)

    def names(self) -> list[str]:
        return [h[1] for h in self.sup.history]


def tracking(**over) -> Run:
    """A run in TRACKING: horizons every 10 ms for 0.1 s."""
    r = Run(**over)
    r.run_until(lambda r: r.t >= 0.1, horizon_every=10)
    assert r.sup.state is State.TRACKING
    return r


def following(**over) -> Run:
    """A run in FOLLOW_LAST: tracking, then no horizon for 0.2 s."""
    r = tracking(**over)
    r.run_until(lambda r: r.t >= 0.3)
    assert r.sup.state is State.FOLLOW_LAST
    return r


def holding(**over) -> Run:
    """A run in HOLDING: the NMPC lost (follow time short), braked, at rest."""
    r = tracking(**{"failsafe_follow_time": 0.1, **over})
    r.run_until(lambda r: r.sup.state is State.HOLDING)
    return r


def handed_back(**over) -> Run:
    """A run just handed back: holding, then level horizons until the hand-back."""
    r = holding(**over)
    r.run_until(lambda r: not r.sup.holding, horizon_every=10)
    return r


# --------------------------------------------------------------------------- IDLE
def test_idle_until_the_first_horizon_then_first_horizon_to_tracking():
    r = Run(idle_before_first_horizon=True)
    assert r.tick() is None and r.sup.state is State.IDLE and r.said("no horizon yet: rotors idle")
    assert r.sup.holding is False and r.counters["hover_ticks"] == 0
    interp = r.horizon()
    ref = r.tick()
    assert r.sup.state is State.TRACKING and r.names() == ["first_horizon"] and r.said("first horizon: tracking")
    p, q, v, w, u = interp.sample(r.t - DT)
    assert ref[0] == p and ref[1] == q and np.array_equal(ref[4], u)
    assert ref[5] == ModelInverse(VEH).acceleration(q, w, u)          # x2dot_ref by the model (2)
    assert not r.sup.holding and r.counters["brakes"] == 0


def test_no_horizon_and_no_idling_is_lost_at_once():
    """idle_before_first_horizon false: no horizon at all brakes from the estimate (IDLE -> BRAKING)."""
    r = Run(idle_before_first_horizon=False)
    ref = r.tick()
    assert ref is not None and r.sup.holding and r.names()[0] == "lost"
    assert r.counters["brakes"] == 1 and r.counters["hover_ticks"] == 1
    assert r.said("no horizon yet: ") and r.later and "NMPC lost: braking from" in r.later[0]


# --------------------------------------------------------------------------- TRACKING, FOLLOW_LAST
def test_late_at_the_first_tick_past_node_1_plus_horizon_timeout():
    r = tracking()
    t_late = r.interp.t_node1 + r.params.horizon_timeout
    t = r.run_until(lambda r: r.sup.state is not State.TRACKING)
    assert r.sup.state is State.FOLLOW_LAST and r.names()[-1] == "late"
    assert t > t_late and t - DT <= t_late                             # the first tick past it
    assert r.counters["late_horizon_ticks"] == 1 and r.said("following the last one (node 2 of 20)")
    assert not r.sup.holding
    r.tick()                                                           # stays: counted, not a transition
    assert r.counters["late_horizon_ticks"] == 2 and r.names().count("late") == 1


def test_resumed_by_a_fresh_horizon_within_the_gap_gate():
    r = following()
    interp = r.horizon(tilt_deg=40.0)       # 40 deg <= max(30, 0) + GAP_TILT_MARGIN 15
    r.tick()
    assert r.sup.state is State.TRACKING and r.names()[-1] == "resumed"
    assert r.counters["gap_handbacks_refused"] == 0 and r.counters["brakes"] == 0
    assert r.ref[0] == interp.sample(r.t - DT)[0]


def test_gap_refused_brakes_on_a_fresh_horizon_tilting_beyond_the_gate():
    r = following()
    r.horizon(tilt_deg=50.0)                # 50 > 45 deg
    r.tick()
    assert r.sup.state is State.BRAKING and r.names()[-1] == "gap_refused" and r.sup.holding
    assert r.counters["gap_handbacks_refused"] == 1 and r.counters["brakes"] == 1
    assert "horizons back after a gap, but tilting 50 deg > 45 deg" in r.later[0]
    # the hand-back gate decides from there (this tick on): not counted again as refused
    assert r.said("failsafe_handback_tilt 30 deg: still holding") and r.counters["handbacks_refused"] == 0


def test_the_gap_gate_allows_the_tilt_of_the_horizon_followed():
    """Followed a 40 deg plan: a fresh 50 deg one is within 40 + 15 deg and resumes."""
    r = Run()
    r.run_until(lambda r: r.t >= 0.1, horizon_every=10, tilt_deg=40.0)
    r.run_until(lambda r: r.sup.state is State.FOLLOW_LAST)
    r.horizon(tilt_deg=50.0)
    r.tick()
    assert r.sup.state is State.TRACKING and r.names()[-1] == "resumed" and r.counters["brakes"] == 0


def test_lost_past_failsafe_follow_time():
    r = tracking(failsafe_follow_time=0.2)
    t_lost = r.interp.t_node1 + r.params.horizon_timeout + r.params.failsafe_follow_time
    t = r.run_until(lambda r: r.sup.holding)
    assert r.names()[-2:] == ["late", "lost"] and t > t_lost and t - DT <= t_lost
    assert r.counters["brakes"] == 1 and r.counters["hover_ticks"] == 1
    assert r.said("no new horizon for ") and "NMPC lost: braking from" in r.later[0]


def test_lost_past_the_horizons_last_node():
    """failsafe_follow_time beyond the horizon (1 s): the braking starts past its last node."""
    r = tracking(failsafe_follow_time=5.0)
    t_end = r.interp.t_end
    t = r.run_until(lambda r: r.sup.holding)
    assert r.names()[-1] == "lost" and t > t_end and t - DT <= t_end


# --------------------------------------------------------------------------- BRAKING, HOLDING
def test_stopped_once_the_plan_has_come_to_rest():
    """Lost at 1.5 m/s: BRAKING until the plan's stop time, then HOLDING at its stop point."""
    r = Run(failsafe_follow_time=0.0, idle_before_first_horizon=False)
    r.est.v = (0.0, 1.5, 0.0)
    r.tick()
    plan = r.sup.plan
    assert r.sup.state is State.BRAKING and plan.stop_duration > 0.5
    t = r.run_until(lambda r: r.sup.state is not State.BRAKING)
    assert r.sup.state is State.HOLDING and r.names() == ["lost", "stopped"]
    assert t - plan.t0 >= plan.stop_duration > t - DT - plan.t0
    assert r.counters["brake_ticks"] == round((t - plan.t0) / DT)      # the ticks before the stop
    assert r.counters["hover_ticks"] == r.counters["brake_ticks"] + 1 and r.counters["brake_failures"] == 0
    assert r.said("holding hover at the stop point") and np.allclose(r.ref[0], plan.p_stop)


def test_replanned_when_the_vehicle_is_off_the_braking_reference():
    r = holding(failsafe_max_error=0.5)
    old = r.sup.plan
    off = r.est.p = (r.est.p[0] + 0.6, r.est.p[1], r.est.p[2])       # 0.6 m off
    r.tick()
    assert r.names()[-1] == "replanned" and r.sup.state is State.BRAKING and r.sup.plan is not old
    assert r.counters["brake_failures"] == 1 and r.counters["brakes"] == 2
    assert r.said("braking failed: position error 0.60 m") and "re-planned: braking from" in r.later[0]
    assert np.allclose(r.sup.plan.p_stop, off, atol=0.01)           # from where the vehicle is
    r2 = holding(failsafe_max_error=0.5)
    r2.est.p = (r2.est.p[0] + 0.4, r2.est.p[1], r2.est.p[2])          # within the limit: no failure
    r2.tick()
    assert r2.sup.state is State.HOLDING and r2.counters["brake_failures"] == 0


def test_a_rotor_at_a_bound_for_the_saturation_time_is_a_braking_failure_once():
    r = holding(failsafe_saturation_time=0.005)
    for k in range(12):
        r.tick()
        r.sup.at_bound(k != 6, r.params, r.msgs)          # a span of 6 ticks, then one of 5 and more
        assert r.counters["brake_failures"] == (1 if 4 <= k < 11 else (2 if k >= 11 else 0))
    assert r.sup.state is State.HOLDING                   # said and counted, not re-planned


# --------------------------------------------------------------------------- the hand-back
def test_handback_after_failsafe_handback_wait_of_level_horizons():
    r = holding()
    t_back = r.t
    t = r.run_until(lambda r: not r.sup.holding, horizon_every=10)
    assert r.names()[-1] == "handback" and r.sup.state is State.PROBATION
    assert t == pytest.approx(t_back + r.params.failsafe_handback_wait, abs=1e-9)
    assert r.counters["handbacks"] == 1 and r.said("handed back after 500 ms")
    r2 = holding()
    r2.run_until(lambda r: r.t >= t_back + 0.25, horizon_every=10)
    assert r2.sup.state is State.HOLDING and r2.said("horizons within failsafe_handback_tilt for 249 of 500 ms: still holding")


def test_handback_without_probation_goes_to_tracking():
    r = handed_back(failsafe_probation_time=0.0)
    assert r.names()[-1] == "handback" and r.sup.state is State.TRACKING


def test_a_horizon_tilting_beyond_the_handback_tilt_is_refused_once_per_horizon_and_restarts_the_wait():
    r = holding()
    for _ in range(3):                                    # 3 tilted horizons, 30 ticks
        r.horizon(tilt_deg=35.0)
        for _ in range(10):
            r.tick()
            assert r.sup.state is State.HOLDING and r.said("tilts 35 deg > failsafe_handback_tilt 30 deg")
    assert r.counters["handbacks_refused"] == 3 and r.counters["handbacks"] == 0
    t_level = r.t
    t = r.run_until(lambda r: not r.sup.holding, horizon_every=10)
    assert t == pytest.approx(t_level + r.params.failsafe_handback_wait, abs=1e-9)


def test_the_handback_blend_starts_at_the_braking_reference_and_ends_on_the_horizon():
    """failsafe_handback_time 0.1 s, horizons 0.3 m from the hold point: the hand-back tick's
    reference is the last braking one; it moves over to the horizon's in 0.1 s, then is it."""
    r = holding(failsafe_handback_time=0.1)
    hold = r.ref[0]
    r.horizon_p = (hold[0] + 0.3, hold[1], hold[2])
    r.run_until(lambda r: not r.sup.holding, horizon_every=10)
    assert r.names()[-1] == "handback" and r.said("blending to its horizon (0 of 100 ms)")
    assert np.allclose(r.ref[0], hold, atol=1e-12)
    xs = [r.ref[0][0]]
    r.run_until(lambda r: xs.append(r.ref[0][0]) or not r.said("blending"), horizon_every=10)
    assert len(xs) == 101 and np.all(np.diff(xs[:-1]) > 0.0) and xs[-2] < hold[0] + 0.3
    assert r.ref[0] == r.interp.sample(r.t - DT)[0]                      # on the horizon itself
    assert r.sup.state is State.PROBATION


# --------------------------------------------------------------------------- PROBATION
def test_probation_over_after_failsafe_probation_time():
    r = handed_back()
    t_h = r.sup.history[-1][0]
    t = r.run_until(lambda r: r.sup.state is not State.PROBATION, horizon_every=10)
    assert r.sup.state is State.TRACKING and r.names()[-1] == "probation_over"
    assert t >= t_h + r.params.failsafe_probation_time > t - DT


def test_revoked_by_a_tilted_horizon_in_probation_but_not_after_it():
    r = handed_back()
    r.run_until(lambda r: r.t >= r.sup.history[-1][0] + 1.0, horizon_every=10)
    r.horizon(tilt_deg=35.0)
    r.tick()
    assert r.names()[-1] == "revoked" and r.sup.state is State.BRAKING
    assert r.counters["handbacks_revoked"] == 1 and r.counters["brakes"] == 2
    assert "within failsafe_probation_time of the hand-back" in r.later[0]
    r = handed_back()
    r.run_until(lambda r: r.sup.state is State.TRACKING, horizon_every=10)
    r.horizon(tilt_deg=35.0)
    r.tick()
    assert r.sup.state is State.TRACKING and r.counters["handbacks_revoked"] == 0


def test_a_gap_within_the_probation_resumes_into_probation():
    r = handed_back()
    r.run_until(lambda r: r.sup.state is State.FOLLOW_LAST)
    r.horizon()
    r.tick()
    assert r.names()[-2:] == ["late", "resumed"] and r.sup.state is State.PROBATION


# --------------------------------------------------------------------------- the table and the loop
def test_every_transition_is_in_the_table_and_the_counters_in_the_loop():
    assert set(State) == {s for frm, to in TRANSITIONS.values() for s in frm | to}
    loop = InnerLoop(VEH, P)
    assert all(loop.counters[c] == 0 for c in COUNTERS) and loop.supervisor.counters is loop.counters


def test_the_law_table_is_the_inner_mode_parameters_choices():
    assert tuple(LAWS) == MODES
    with pytest.raises(ValueError, match="allowed: none, tdc, tdcqp, indi"):
        InnerLoop(VEH, dataclasses.replace(P, inner_mode="bogus"))


def test_the_tick_reads_as_its_pipeline_in_at_most_40_lines():
    assert len(inspect.getsource(InnerLoop.step).splitlines()) <= 40
