"""Rejoin: a reference from where the vehicle is back onto the mission's p_d(t) (ROS-free).

The NMPC's cost (3a) weighs p - p_d with Q_p = 250: started from a state far from the
reference (after the inner loop's failsafe braked to a stop and held while p_d(t) ran on),
RTI plans the steepest catch-up its input bounds allow (on the nominal model, at rest 0.4 s
of chirp behind S1's at its fastest: 57 deg of tilt in the plan; in the S1 flight after a
1.5 s stall, 43-77 deg), which the inner loop's hand-back gate refuses for good (docs/faults-and-failsafes.md
"The NMPC lost at speed").  So when, within `window` of a gap in the solves longer than `gap` (the
NMPC stalled or was cut off by the link; the failsafe may still be braking when it returns)
or of a first solve later than `window` into the flight (an NMPC restarted in flight; not one
started with the flight, whose first estimate may lie anywhere), the estimate is more than
`distance` from the reference, or its velocity more than `speed` from the reference's, the
NMPC tracks instead the blend

    r(t) = h(tau) + beta(tau) (p_d(t) - h(tau)),   tau = t - t_s,  beta = s(tau / T),
    s(x) = 10 x^3 - 15 x^4 + 6 x^5 (1 beyond x = 1),
    h(tau) = p_0 + v_0 (tau - tau^2 / T_h + tau^3 / (3 T_h^2))  (tau <= T_h; h(T_h) after),
    T_h = min(T, 2 |v_0| / accel),

from the estimate (p_0, v_0) at t_s: h runs from the vehicle's own position and velocity to
rest in T_h, decelerating at first by `accel` (h'' = -2 v_0 / T_h at tau = 0), as a vehicle
braked by the inner loop's failsafe does (with h coasting over the whole T instead, the
reference ran ahead of the braking vehicle and the NMPC planned 31-32 deg, above the hand-back
gate's 30), and beta moves the reference from h onto p_d.  So r(t_s) = p_0, r'(t_s) = v_0
(beta, beta' are 0 there: no step for the NMPC to chase) and r = p_d from t_s + T on;
|r - p_d| = (1 - beta) |h - p_d| shrinks to 0 (a quintic offset added to p_d instead would
carry the initial velocity difference -v_d for seconds: measured 5.5 m off the chirp).  With
d = p_d - h,

    r'' = beta a_d + [(1 - beta) h'' + 2 beta' (v_d - h') + beta'' d],

the mission's own acceleration, weighed by beta, plus the bracket: the acceleration the
rejoin adds.  T is the shortest time in [t_min, t_max] for which the bracket stays within
`accel` (sampled on [0, T]; bisection), t_max if none is.  The tilt the NMPC plans is then
roughly that of the mission plus that of `accel` (1.5 m/s^2: with 2.5 a rejoin's plan reached
31 deg just after a hand-back, the hand-back was revoked and that braking lost the vehicle).

A rejoin also starts, within `window` of a gap no longer than the horizon, when the NMPC's plan
tilts more than `tilt` (solver.Nmpc._check_plan_tilt): a vehicle that followed the last horizon
through a short gap may be close in position and speed and still get a steep catch-up at a
sharp turn of the mission.
That vehicle is not braked: h then follows the mission, offset by the initial error e_0 =
p_0 - p_d(t_s) whose rate e_0' = v_0 - v_d(t_s) is brought to rest at accel / 2 (half of the
bound; the other half is left to beta's terms),

    h(t) = p_d(t) + e_0 + e_0' (tau - tau^2 / T_e + tau^3 / (3 T_e^2)),  T_e = min(T, 4 |e_0'| / accel),

and the bracket's first term is (1 - beta)(h'' - a_d): the added acceleration is counted
against a_d itself.  So r = p_d + (1 - beta)(h - p_d): the reference starts at the vehicle and
slides onto the mission without leaving it (from rest behind a moving mission the first shape
stays: there h - p_d would grow by the mission's own motion).

A rejoin is re-planned from the state whenever the estimate is again more than `distance`
from r(t), or `speed` from r'(t) (the vehicle was held longer, or lost the NMPC again).
Without a gap none starts: an error that grows while the NMPC runs (an inner law losing the
vehicle: S2 with TDC diverged by 0.2-0.9 m over its last 0.5 s) is the NMPC's own to correct,
and a rejoin there changed that crash (21.5 s instead of 22.0 s).
"""
from __future__ import annotations

import dataclasses

import numpy as np


#: relative slack of the added-acceleration bound when T is chosen (rounding only)
ADDED_ACCEL_RTOL = 1e-9


@dataclasses.dataclass(frozen=True)
class RejoinLimits:
    gap: float        # s: a rejoin may start only after no solve for longer than this (or during one)
    window: float     # s: ... and within this time of the first solve after that gap
    distance: float   # m: |p - r(t)| beyond this starts (or re-plans) a rejoin; 0 = off
    speed: float      # m/s: so does |v - r'(t)| beyond this
    accel: float      # m/s^2: bound of the acceleration the rejoin adds
    t_min: float      # s: shortest rejoin
    t_max: float      # s: longest rejoin (the bound `accel` is given up beyond it)
    tilt: float = 0.0  # rad: after a gap, a plan tilting more than this starts one too (0 = off; solver.py)


class Rejoin:
    """r(t) of the module docstring from the state (p0, v0) at t_s onto `base`.

    `sample_array(ts)` -> (P, V, A) like tdcqp_core.trajectories.Trajectory; `done(t)`."""

    def __init__(self, base, t_s: float, p0, v0, limits: RejoinLimits, samples: int = 200, why: str = "",
                 follows: bool = False):
        self.base = base
        self.t_s = float(t_s)
        self.p0 = np.asarray(p0, float).reshape(3).copy()
        self.v0 = np.asarray(v0, float).reshape(3).copy()
        P, V, _ = base.sample_array(np.array([self.t_s]))
        self._e0, self._de0 = self.p0 - P[0], self.v0 - V[0]        # the initial error and its rate
        self.offset = float(np.linalg.norm(self._e0))               # m, |p0 - p_d(t_s)|
        self.speed_offset = float(np.linalg.norm(self._de0))        # m/s, |v0 - v_d(t_s)|
        self.why = why or f"the estimate is {self.offset:.2f} m and {self.speed_offset:.2f} m/s from the reference"
        self._t_stop = 2.0 * float(np.linalg.norm(self.v0)) / limits.accel
        self._t_stop_offset = 4.0 * self.speed_offset / limits.accel     # at accel / 2: half left to beta
        self.follows = follows
        lo, hi = limits.t_min, limits.t_max
        # h's braking alone adds exactly `accel` at tau = 0 (h'' = -2 v_0 / T_h), so the bracket's
        # maximum is `accel` itself for every long enough T: compared exactly, rounding decided
        # between the shortest T and t_max (4.4 or 10 s for states 1e-13 apart)
        bound = limits.accel * (1.0 + ADDED_ACCEL_RTOL)
        if self._added(lo, samples) > bound:
            if self._added(hi, samples) > bound:
                lo = hi
            else:
                for _ in range(25):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (lo, mid) if self._added(mid, samples) <= bound else (mid, hi)
                lo = hi
        self.T = lo
        self.max_added_accel = self._added(self.T, samples)

    def done(self, t: float) -> bool:
        return t - self.t_s >= self.T

    def _parts(self, ts, T, P=None, V=None, A=None):
        """beta, beta', beta'' (K, 1) and h, h', h'' (K, 3) at ts for rejoin time T (the mission's
        P, V, A at ts for the shape that follows it)."""
        tau = np.clip(np.atleast_1d(np.asarray(ts, float)) - self.t_s, 0.0, T)[:, None]
        x = tau / T
        b = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
        bd = 30.0 * x * x * (1.0 - x) ** 2 / T
        bdd = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (T * T)
        if self.follows:       # the mission offset by the initial error, its rate brought to rest
            e, de, dde = _to_rest(tau, self._de0, max(1e-6, min(T, self._t_stop_offset)))
            return b, bd, bdd, P + self._e0 + e, V + de, A + dde
        h, hd, hdd = _to_rest(tau, self.v0, max(1e-6, min(T, self._t_stop)))
        return b, bd, bdd, self.p0 + h, hd, hdd

    def _added(self, T: float, samples: int) -> float:
        """max over [0, T] of the acceleration the rejoin adds: |(1 - beta) h'' + 2 beta' (v_d - h')
        + beta'' (p_d - h)| (to beta a_d) from rest; with a_d in place of the first h'' (to a_d)
        for the shape that follows the mission."""
        ts = self.t_s + np.linspace(0.0, T, samples)
        P, V, A = self.base.sample_array(ts)
        b, bd, bdd, h, hd, hdd = self._parts(ts, T, P, V, A)
        a = (1.0 - b) * (hdd - A if self.follows else hdd) + 2.0 * bd * (V - hd) + bdd * (P - h)
        return float(np.max(np.linalg.norm(a, axis=1)))

    def sample_array(self, ts):
        P, V, A = self.base.sample_array(ts)
        b, bd, bdd, h, hd, hdd = self._parts(ts, self.T, P, V, A)
        d, dv = P - h, V - hd
        return h + b * d, hd + b * dv + bd * d, hdd + b * (A - hdd) + 2.0 * bd * dv + bdd * d


def _to_rest(tau, v0, Th):
    """Displacement, velocity and acceleration (K, 3) at tau (K, 1) of a motion from velocity v0
    brought to rest in Th, decelerating at 2 |v0| / Th at first: v0 (t - t^2 / Th + t^3 / (3 Th^2)),
    t = min(tau, Th)."""
    th = np.minimum(tau, Th)
    return (v0 * (th - th * th / Th + th ** 3 / (3.0 * Th * Th)), v0 * (1.0 - th / Th) ** 2,
            v0 * (2.0 * th / (Th * Th) - 2.0 / Th) * (tau < Th))


__all__ = ["Rejoin", "RejoinLimits"]
