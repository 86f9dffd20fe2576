"""Reference trajectories x_d(t) of the paper (Sec. III and V-C), world frame ENU.

A flight is three phases on one time axis that starts at t = 0 on the ground:

    takeoff   [0, T_to)          climb from the ground to the tracking start at height
                                 z_bar (quintic, rest to rest), then hover there for
                                 `takeoff_hold` s so the climb transient dies out;
    tracking  [T_to, T_to+T)     the motion itself (chirp, hover, step, figure-eight);
    landing   [T_to+T, end)      hover `landing_hold` s at the tracking end point, then
                                 descend to the ground (quintic, rest to rest);
    done      [end, inf)         on the ground (or at the end point if landing_duration
                                 is 0: then there is no descent).

Metrics exclude take-off and landing (paper Sec. V-C): use `phase(t)` or
`tracking_interval`.  Every join is at rest (zero velocity and acceleration on the
quintic side, zero velocity on the motion side), so the desired velocity is
continuous and the NMPC is not kicked at a join; only the `step` motion jumps, by
design.  Desired attitude is the identity and desired angular velocity zero, as in
the paper; the motions are pure position references p_d(t), v_d(t), a_d(t).

The double symmetric chirp (19)
-------------------------------
The paper writes p_y = A sin(xi(t) t) with xi(t) rising linearly from 0 Hz at t = 0
to f_m at t_bar/2 and back to 0 Hz at t_bar.  Read literally (phase xi(t) t) the
instantaneous frequency d(xi(t) t)/dt / 2pi is 2 xi t in the first half -- peaking at
2 f_m, not f_m -- and it jumps from 2 f_m to 0 at t_bar/2 (a velocity discontinuity)
and ends at -2 f_m with non-zero velocity at t_bar.  We read xi(t) as what the text
calls it, the *instantaneous frequency in Hz*, so the phase is its integral:

    phi(t) = 2 pi int_0^t xi(s) ds,   xi(s) = f_m (1 - |2 s / t_bar - 1|),
    p_y(t) = A sin(phi(t)).

Then the frequency peaks at exactly f_m at t_bar/2, velocity is continuous
everywhere and zero at both ends, and the chirp makes f_m t_bar / 2 cycles -- which
is 4 for scenario 1 (0.40 Hz, 20 s) and 6.994 ~ 7 for scenario 2 (0.52 Hz, 26.9 s):
t_bar = 26.9 s is what makes an integer number of cycles, so the chirp ends back on
the axis.  The literal reading would also make scenario 1 need ~25 m/s^2 lateral
acceleration (4x), contradicting "no saturation"; ours needs A (2 pi f_m)^2 =
6.3 m/s^2 (scenario 1) and 10.7 m/s^2 (scenario 2, which does saturate).
The desired acceleration jumps by at most 4 pi A xi at t_bar/2 (0.49 m/s^2 in
scenario 2) where the slope of xi flips sign; position and velocity are smooth.

API: `traj.sample(t) -> DesiredState(p, v, a)`, `traj.sample_array(ts) -> (P, V, A)`,
`traj.duration`, `traj.phase(t)`, `traj.tracking_interval`, and
`trajectory_from_dict(d)` from a flat config dict (`trajectory.type: chirp`, ...), whose
defaults are tdcqp_nmpc's config/nmpc.yaml (the NMPC node's parameters), the only place that
holds them.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

PHASES = ("takeoff", "tracking", "landing", "done")
IDENTITY_Q = np.array([1.0, 0.0, 0.0, 0.0])


@dataclasses.dataclass
class DesiredState:
    """Desired state at one time: position, velocity, acceleration (world, SI).

    q (wxyz) and omega are the desired attitude and body rates: identity and zero.
    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q: np.ndarray = dataclasses.field(default_factory=lambda: IDENTITY_Q.copy())
    omega: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def state(self) -> np.ndarray:
        """The desired state x_d = [p, q, v, omega] (13) in the core's order."""
        return np.concatenate((self.p, self.q, self.v, self.omega))


# --------------------------------------------------------------------------------------
# Motions: the tracking phase, as functions of tau in [0, T] (vectorised over tau).
# Each returns (P, V, A), arrays (n, 3).  Outside [0, T] they hold the end points.
# --------------------------------------------------------------------------------------
class Motion:
    """A tracking-phase motion p(tau), tau in [0, duration], starting and ending at rest
    (except `Step`, which jumps on purpose)."""

    duration: float
    name: str = "motion"

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def start(self) -> np.ndarray:
        return self.evaluate(np.array([0.0]))[0][0]

    def end(self) -> np.ndarray:
        return self.evaluate(np.array([self.duration]))[0][0]


class HoverMotion(Motion):
    name = "hover"

    def __init__(self, center, duration: float):
        self.center = np.asarray(center, float)
        self.duration = float(duration)

    def evaluate(self, tau):
        n = tau.size
        return np.tile(self.center, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3))


class StepMotion(Motion):
    """Hover at `center` until `step_time`, then at center + offset (a position jump)."""

    name = "step"

    def __init__(self, center, offset, step_time: float, duration: float):
        self.center = np.asarray(center, float)
        self.offset = np.asarray(offset, float)
        self.step_time = float(step_time)
        self.duration = float(duration)

    def evaluate(self, tau):
        n = tau.size
        after = (tau >= self.step_time)[:, None]
        P = self.center[None, :] + after * self.offset[None, :]
        return P, np.zeros((n, 3)), np.zeros((n, 3))


class ChirpMotion(Motion):
    """Double symmetric chirp (19) along `axis`, instantaneous frequency 0 -> f_m -> 0 Hz.

    phi(t) = 2 pi int_0^t xi, xi(t) = f_m (1 - |2t/t_bar - 1|); p_axis = A sin(phi).
    """

    name = "chirp"

    def __init__(self, center, amplitude: float, peak_frequency: float, duration: float, axis: int = 1):
        self.center = np.asarray(center, float)
        self.amplitude = float(amplitude)
        self.peak_frequency = float(peak_frequency)
        self.duration = float(duration)
        self.axis = int(axis)
        self.slope = 2.0 * self.peak_frequency / self.duration  # xi, Hz/s

    def frequency(self, tau):
        """Instantaneous frequency xi(tau) [Hz]."""
        tau = np.clip(np.asarray(tau, float), 0.0, self.duration)
        return self.peak_frequency * (1.0 - np.abs(2.0 * tau / self.duration - 1.0))

    def phase_terms(self, tau):
        """phi, phi_dot, phi_ddot of the chirp at tau (clamped to [0, t_bar])."""
        T, k = self.duration, self.slope
        t = np.clip(np.asarray(tau, float), 0.0, T)
        first = t <= 0.5 * T
        s = T - t
        phi_end = math.pi * self.peak_frequency * T  # 2 pi * (area of the triangle)
        phi = np.where(first, math.pi * k * t * t, phi_end - math.pi * k * s * s)
        phid = np.where(first, 2.0 * math.pi * k * t, 2.0 * math.pi * k * s)
        phidd = np.where(first, 2.0 * math.pi * k, -2.0 * math.pi * k)
        inside = (np.asarray(tau) >= 0.0) & (np.asarray(tau) <= T)
        return phi, phid * inside, phidd * inside

    def evaluate(self, tau):
        phi, phid, phidd = self.phase_terms(tau)
        A = self.amplitude
        s, c = np.sin(phi), np.cos(phi)
        n = phi.size
        P = np.tile(self.center, (n, 1))
        V = np.zeros((n, 3))
        Acc = np.zeros((n, 3))
        P[:, self.axis] += A * s
        V[:, self.axis] = A * c * phid
        Acc[:, self.axis] = A * (c * phidd - s * phid * phid)
        return P, V, Acc


class FigureEightMotion(Motion):
    """Lemniscate of Gerono in the horizontal plane, started and stopped smoothly.

    p = center + [a sin(th), (b/2) sin(2 th), 0], th(tau) = 2 pi / period * s(tau), where
    the warped time s ramps the speed up (and down) with a smoothstep over `ramp_duration`,
    so velocity and acceleration are continuous and zero at both ends.  Duration
    laps * period + ramp_duration makes exactly `laps` laps, ending at the centre.
    """

    name = "figure_eight"

    def __init__(self, center, radius_x: float, radius_y: float, period: float, laps: float,
                 ramp_duration: float):
        self.center = np.asarray(center, float)
        self.a, self.b = float(radius_x), float(radius_y)
        self.period, self.laps, self.ramp = float(period), float(laps), float(ramp_duration)
        self.duration = self.laps * self.period + self.ramp
        self.omega = 2.0 * math.pi / self.period

    def _warp(self, tau):
        """s, s_dot, s_ddot: s_dot rises 0 -> 1 over the ramp (smoothstep) and falls back."""
        T, r = self.duration, self.ramp
        t = np.clip(np.asarray(tau, float), 0.0, T)
        s = np.empty_like(t)
        sd = np.ones_like(t)
        sdd = np.zeros_like(t)
        if r <= 0.0:
            return t.copy(), sd * ((tau >= 0) & (tau <= T)), sdd
        up = t < r
        down = t > T - r
        mid = ~(up | down)
        x = t[up] / r  # smoothstep sigma = 3x^2 - 2x^3; its integral r (x^3 - x^4 / 2)
        s[up] = r * (x ** 3 - 0.5 * x ** 4)
        sd[up] = 3 * x ** 2 - 2 * x ** 3
        sdd[up] = (6 * x - 6 * x ** 2) / r
        s[mid] = t[mid] - 0.5 * r
        y = (T - t[down]) / r
        s_total = T - r
        s[down] = s_total - r * (y ** 3 - 0.5 * y ** 4)
        sd[down] = 3 * y ** 2 - 2 * y ** 3
        sdd[down] = -(6 * y - 6 * y ** 2) / r
        inside = (np.asarray(tau) >= 0.0) & (np.asarray(tau) <= T)
        return s, sd * inside, sdd * inside

    def evaluate(self, tau):
        s, sd, sdd = self._warp(tau)
        w = self.omega
        th, thd, thdd = w * s, w * sd, w * sdd
        n = th.size
        P = np.tile(self.center, (n, 1))
        V = np.zeros((n, 3))
        Acc = np.zeros((n, 3))
        a, hb = self.a, 0.5 * self.b
        P[:, 0] += a * np.sin(th)
        P[:, 1] += hb * np.sin(2 * th)
        dx, dy = a * np.cos(th), 2 * hb * np.cos(2 * th)
        ddx, ddy = -a * np.sin(th), -4 * hb * np.sin(2 * th)
        V[:, 0], V[:, 1] = dx * thd, dy * thd
        Acc[:, 0] = ddx * thd ** 2 + dx * thdd
        Acc[:, 1] = ddy * thd ** 2 + dy * thdd
        return P, V, Acc


def _quintic(tau: np.ndarray, T: float):
    """Rest-to-rest minimum-jerk profile s, s_dot, s_ddot from 0 to 1 over [0, T]."""
    x = np.clip(tau / T, 0.0, 1.0)
    s = 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5
    sd = (30 * x ** 2 - 60 * x ** 3 + 30 * x ** 4) / T
    sdd = (60 * x - 180 * x ** 2 + 120 * x ** 3) / (T * T)
    return s, sd, sdd


# --------------------------------------------------------------------------------------
class Trajectory:
    """A flight: take-off, a tracking motion, landing (see the module docstring)."""

    def __init__(self, motion: Motion, takeoff_duration: float, takeoff_hold: float,
                 landing_hold: float, landing_duration: float, ground_height: float):
        for name, val in (("takeoff_duration", takeoff_duration), ("takeoff_hold", takeoff_hold),
                          ("landing_hold", landing_hold), ("landing_duration", landing_duration)):
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"trajectory.{name} must be a finite number >= 0, got {val}")
        self.motion = motion
        self.takeoff_duration = float(takeoff_duration)
        self.takeoff_hold = float(takeoff_hold)
        self.landing_hold = float(landing_hold)
        self.landing_duration = float(landing_duration)
        self.ground_height = float(ground_height)
        self._start = motion.start()
        self._end = motion.end()
        self.t_tracking = self.takeoff_duration + self.takeoff_hold
        self.t_landing = self.t_tracking + motion.duration
        self.duration = self.t_landing + self.landing_hold + self.landing_duration

    @property
    def tracking_interval(self) -> tuple[float, float]:
        """[t_start, t_end) of the tracking phase, the window of the metrics."""
        return self.t_tracking, self.t_landing

    def phase(self, t: float) -> str:
        """'takeoff' | 'tracking' | 'landing' | 'done' at time t (t < 0 counts as take-off)."""
        if t < self.t_tracking:
            return "takeoff"
        if t < self.t_landing:
            return "tracking"
        if t < self.duration:
            return "landing"
        return "done"

    def sample(self, t: float) -> DesiredState:
        P, V, A = self.sample_array(np.array([float(t)]))
        return DesiredState(P[0], V[0], A[0])

    def sample_array(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised sample: (P, V, A), each (len(ts), 3)."""
        ts = np.atleast_1d(np.asarray(ts, float))
        n = ts.size
        P = np.empty((n, 3))
        V = np.zeros((n, 3))
        A = np.zeros((n, 3))
        # take-off: ground below the start point -> start point, then hold
        m = ts < self.t_tracking
        if np.any(m):
            ground = self._start.copy()
            ground[2] = self.ground_height
            if self.takeoff_duration > 0.0:
                s, sd, sdd = _quintic(ts[m], self.takeoff_duration)
            else:
                s, sd, sdd = np.ones(m.sum()), np.zeros(m.sum()), np.zeros(m.sum())
            d = self._start - ground
            P[m] = ground + s[:, None] * d
            V[m] = sd[:, None] * d
            A[m] = sdd[:, None] * d
        m = (ts >= self.t_tracking) & (ts < self.t_landing)
        if np.any(m):
            P[m], V[m], A[m] = self.motion.evaluate(ts[m] - self.t_tracking)
        m = ts >= self.t_landing
        if np.any(m):
            ground = self._end.copy()
            ground[2] = self.ground_height
            tl = ts[m] - self.t_landing - self.landing_hold
            if self.landing_duration > 0.0:
                s, sd, sdd = _quintic(np.maximum(tl, 0.0), self.landing_duration)
            else:  # no landing phase: hold the end point
                s, sd, sdd = np.zeros(m.sum()), np.zeros(m.sum()), np.zeros(m.sum())
            d = ground - self._end
            P[m] = self._end + s[:, None] * d
            V[m] = sd[:, None] * d
            A[m] = sdd[:, None] * d
        return P, V, A

    def __repr__(self) -> str:
        return (f"Trajectory({self.motion.name}, tracking {self.motion.duration:.3g} s, "
                f"takeoff {self.takeoff_duration}+{self.takeoff_hold} s, "
                f"landing {self.landing_hold}+{self.landing_duration} s)")


# --------------------------------------------------------------------------------------
# Construction from a flat config dict
# --------------------------------------------------------------------------------------
_COMMON = {"type", "height", "origin", "takeoff_duration", "takeoff_hold", "landing_hold",
           "landing_duration", "ground_height"}
_BY_TYPE = {
    "hover": {"duration"},
    "step": {"duration", "step_time", "step_offset"},
    "chirp": {"duration", "amplitude", "peak_frequency", "axis"},
    "figure_eight": {"radius_x", "radius_y", "period", "laps", "ramp_duration"},
}


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> tuple:
    """(name, value) of every trajectory.* parameter in tdcqp_nmpc's config/nmpc.yaml."""
    from tdcqp_core.config import ros_parameters, share_file
    params = ros_parameters(share_file("tdcqp_nmpc", "config/nmpc.yaml"), "nmpc_node")
    return tuple((k[len("trajectory."):], v) for k, v in params.items() if k.startswith("trajectory."))


def defaults() -> dict:
    """{name: default} of the trajectory parameters (without the prefix), from config/nmpc.yaml."""
    return dict(_yaml_defaults())


def _num(d: dict, key: str, lo: float | None = None, hi: float | None = None, lo_open=False,
         prefix="trajectory.") -> float:
    v = d[key]
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{prefix}{key} must be a number, got {v!r}") from None
    bad = not math.isfinite(x) or (lo is not None and (x <= lo if lo_open else x < lo)) or \
        (hi is not None and x > hi)
    if bad:
        rng = f"{'(' if lo_open else '['}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        raise ValueError(f"{prefix}{key} = {v!r} out of range, allowed {rng}")
    return x


def _vec(d: dict, key: str, n: int, prefix="trajectory.") -> np.ndarray:
    v = d[key]
    try:
        a = np.asarray(v, float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{prefix}{key} must be a list of {n} numbers, got {v!r}") from None
    if a.size != n or not np.all(np.isfinite(a)):
        raise ValueError(f"{prefix}{key} must be a list of {n} finite numbers, got {v!r}")
    return a


def trajectory_from_dict(d: dict, prefix: str = "trajectory.", strict: bool = True) -> Trajectory:
    """Build a Trajectory from a flat dict, e.g. ROS parameters.

    Keys are `<prefix><name>`; keys without the prefix are ignored (so a node's whole
    parameter dict can be passed).  Names (SI units), a missing one taken from
    config/nmpc.yaml (`defaults()`):
      type: hover | step | chirp | figure_eight  (required)
      height (z_bar, m), origin (x, y of the motion centre, m), takeoff_duration,
      takeoff_hold, landing_hold, landing_duration (s, >= 0), ground_height (m);
      hover: duration;  step: duration, step_time (s into tracking), step_offset (m);
      chirp: duration (t_bar), amplitude (A), peak_frequency (f_m, Hz), axis (x|y|z);
      figure_eight: radius_x, radius_y (m), period (s per lap), laps, ramp_duration (s).
    Raises ValueError naming the parameter and its allowed range.  With
    strict=False, names that belong to other trajectory types are ignored (a
    node declares them all).
    """
    sub = {k[len(prefix):]: v for k, v in d.items() if k.startswith(prefix)}
    if "type" not in sub:
        raise ValueError(f"{prefix}type is required; allowed: {sorted(_BY_TYPE)}")
    kind = str(sub["type"]).strip().lower().replace("-", "_")
    if kind == "figure8":
        kind = "figure_eight"
    if kind not in _BY_TYPE:
        raise ValueError(f"{prefix}type = {sub['type']!r} unknown; allowed: {sorted(_BY_TYPE)}")
    allowed = _COMMON | _BY_TYPE[kind]
    unknown = set(sub) - allowed
    if not strict:
        unknown -= set().union(*_BY_TYPE.values())
    if unknown:
        raise ValueError(f"{prefix}{sorted(unknown)[0]} is not a parameter of a {kind} trajectory; "
                         f"allowed: {sorted(prefix + a for a in allowed)}")
    dflt = defaults()
    p = {k: sub[k] if k in sub else dflt[k] for k in allowed if k != "type"}
    num = lambda k, *a, **kw: _num(p, k, *a, prefix=prefix, **kw)  # noqa: E731
    height = num("height", 0.0, 100.0, lo_open=True)
    ground = num("ground_height", -100.0, 100.0)
    if height <= ground:
        raise ValueError(f"{prefix}height ({height}) must be above {prefix}ground_height ({ground})")
    origin = _vec(p, "origin", 2, prefix)
    center = np.array([origin[0], origin[1], height])
    phases = dict(takeoff_duration=num("takeoff_duration", 0.0, 600.0),
                  takeoff_hold=num("takeoff_hold", 0.0, 600.0),
                  landing_hold=num("landing_hold", 0.0, 600.0),
                  landing_duration=num("landing_duration", 0.0, 600.0),
                  ground_height=ground)
    if kind == "hover":
        motion: Motion = HoverMotion(center, num("duration", 0.0, 1e5, lo_open=True))
    elif kind == "step":
        dur = num("duration", 0.0, 1e5, lo_open=True)
        motion = StepMotion(center, _vec(p, "step_offset", 3, prefix), num("step_time", 0.0, dur), dur)
    elif kind == "chirp":
        axis = str(p["axis"]).lower()
        if axis not in ("x", "y", "z"):
            raise ValueError(f"{prefix}axis = {p['axis']!r}; allowed: x, y, z")
        motion = ChirpMotion(center, num("amplitude", 0.0, 10.0),
                             num("peak_frequency", 0.0, 5.0, lo_open=True),
                             num("duration", 0.0, 1e5, lo_open=True), "xyz".index(axis))
        if axis == "z" and height - motion.amplitude <= ground:
            raise ValueError(f"{prefix}amplitude {motion.amplitude} along z would hit the ground "
                             f"(height {height}, ground {ground})")
    else:
        if num("ramp_duration", 0.0, 1e4) > num("laps", 0.0, 1e4, lo_open=True) * num("period", 0.0, 1e4, lo_open=True):
            raise ValueError(f"{prefix}ramp_duration must be <= laps * period")
        motion = FigureEightMotion(center, num("radius_x", 0.0, 100.0), num("radius_y", 0.0, 100.0),
                                   num("period", 0.0, 1e4, lo_open=True), num("laps", 0.0, 1e4, lo_open=True),
                                   num("ramp_duration", 0.0, 1e4))
    return Trajectory(motion, **phases)


def hover_trajectory(position=(0.0, 0.0, 1.0), duration: float = 1e9) -> Trajectory:
    """Hover at `position` for `duration` s, no take-off or landing (tests, benchmarks)."""
    return Trajectory(HoverMotion(position, duration), 0.0, 0.0, 0.0, 0.0,
                      ground_height=float(position[2]) - 1.0)


def chirp_trajectory(amplitude: float, peak_frequency: float, duration: float, height: float = 1.0) -> Trajectory:
    """The chirp (19) along y at height z_bar, no take-off or landing (tests, benchmarks)."""
    motion = ChirpMotion([0.0, 0.0, height], amplitude, peak_frequency, duration, 1)
    return Trajectory(motion, 0.0, 0.0, 0.0, 0.0, ground_height=height - 1.0)


__all__ = ["DesiredState", "Trajectory", "Motion", "HoverMotion", "StepMotion", "ChirpMotion",
           "FigureEightMotion", "trajectory_from_dict", "defaults", "hover_trajectory", "chirp_trajectory", "PHASES"]
