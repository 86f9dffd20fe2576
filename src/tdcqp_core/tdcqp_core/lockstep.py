"""The lockstep protocol of DESIGN.md "Time", ROS-free (the nodes only feed it stamps).

Ticks are indices on the simulator's grid (t_k = k dt); NMPC ticks are the multiples of
`nmpc_every`.  Three parties, each with an object here:

- `SimGate` (simulator): after sending the IMU sample of tick j it steps to j+1 only once a
  command stamped t_j has come and, if g = j - lead is an NMPC tick, a horizon stamped t_g
  (unless g lies in a horizon gap: the NMPC is known to be silent, or has died).  `lead`
  (`horizon_lead`) is the NMPC latency d in ticks less one: the inner loop applies a horizon
  stamped t_g from tick g + lead + 1 on (tdcqp_inner.inner_loop, `horizon_latency`), so the
  ticks before it do not need it, and the simulator and the inner loop step them while the
  NMPC solves (lead 0, d <= one tick: the horizon is awaited at once, as before).
- `InnerGate` (inner loop): the simulator's guarantee is its own, not the inner loop's: the
  horizon stamped t_g that let the simulator step past NMPC tick g reaches the inner loop on
  a DDS delivery of its own, and the IMU sample of tick g + lead + 1 may come first.  Ticked
  at once, that tick would use the old horizon on a loaded machine and the previous one on an
  idle one: separate-process runs of one seed differed.  So tick j waits until
  the horizon the simulator had before it sent IMU j has arrived (or a wall timeout, logged
  and counted, or the NMPC is known to be silent there).
- `FusionDelay` (inner loop): a motion-capture sample stamped t is fused at the first tick
  t_k >= t + delay, the same tick in every run (the sample must have arrived by then: one
  that comes later is fused late and counted, `late`).
"""
from __future__ import annotations

from tdcqp_core.time_windows import in_windows


def horizon_lead(latency: float, dt: float) -> int:
    """Ticks a horizon stamped t_g is not yet needed after tick g: the inner loop applies it
    from the first tick at t_g + latency on (latency <= dt: the next tick, lead 0)."""
    import math
    return max(1, math.ceil(latency / dt - 1e-9)) - 1


class SimGate:
    """May the simulator step past the tick whose IMU sample it sent last?"""

    def __init__(self, nmpc_every: int, dt: float, wait_for_horizon: bool = True, horizon_gaps=(), lead: int = 0):
        self.nmpc_every = max(1, int(nmpc_every))
        self.dt = dt
        self.lead = max(0, int(lead))  # ticks after NMPC tick g stepped without horizon g (horizon_lead)
        self.wait_for_horizon = bool(wait_for_horizon)
        self.horizon_gaps = tuple(horizon_gaps)
        self.awaited = None            # tick of the IMU sample last sent (None: none on this tick)
        self.cmd_tick = -1             # newest command stamp received (tick)
        self.horizon_tick = -1         # newest horizon stamp received (tick)
        self.horizon_ticks_not_awaited = 0   # NMPC ticks stepped without their horizon (gaps, dead NMPC)

    def sent(self, tick: int | None) -> None:
        self.awaited = tick

    def add_gaps(self, windows) -> None:
        """More horizon gaps ((start, end), ...): the NMPC announced them (mpc/gaps)."""
        self.horizon_gaps = tuple(sorted(set(self.horizon_gaps) | {(float(a), float(b)) for a, b in windows}))

    def on_command(self, tick: int) -> None:
        self.cmd_tick = max(self.cmd_tick, tick)

    def on_horizon(self, tick: int) -> None:
        self.horizon_tick = max(self.horizon_tick, tick)

    def horizon_awaited(self, g: int) -> bool:
        """Is a horizon stamped t_g (g an NMPC tick) awaited, lead ticks after g?"""
        return (self.wait_for_horizon and g >= 0 and g % self.nmpc_every == 0
                and not (self.horizon_gaps and in_windows(g * self.dt, self.horizon_gaps)))

    def ready(self) -> bool:
        """Has the IMU sample last sent (t_j) been answered by a command stamped t_j and, if
        g = j - lead is an NMPC tick whose horizon is awaited, by a horizon stamped t_g?"""
        j = self.awaited
        if j is None:
            return True
        if self.cmd_tick < j:
            return False
        g = j - self.lead
        if g >= 0 and g % self.nmpc_every == 0 and self.horizon_tick < g:
            if self.horizon_awaited(g):
                return False
            if self.wait_for_horizon:
                self.horizon_ticks_not_awaited += 1
        return True

    def waiting_only_for_horizon(self) -> bool:
        """The command of the awaited tick has come, the horizon due has not (a dead NMPC?)."""
        j = self.awaited
        return (j is not None and self.cmd_tick >= j and self.horizon_tick < j - self.lead
                and self.horizon_awaited(j - self.lead))


class InnerGate:
    """May the inner loop run tick j now?  Holds a tick until the horizon the simulator had
    when it sent IMU j has arrived here too (see the module docstring).

    Feed it `on_horizon(tick)` for every valid horizon and `admit(j, sample, now)` for every
    IMU sample; both return the (tick, sample) pairs to run now, in order.  `expire(now)`
    (from a wall timer) releases a tick held longer than `timeout` s, counted in
    `timed_out`; `deferred` counts the ticks that had to wait (each one would have used an
    older horizon had it run at once)."""

    def __init__(self, nmpc_every: int, dt: float, enabled: bool = True, horizon_gaps=(),
                 timeout: float = 0.5, lead: int = 0):
        self.nmpc_every = max(1, int(nmpc_every))
        self.dt = dt
        self.lead = max(0, int(lead))  # the simulator's SimGate.lead (horizon_lead of the loop's latency)
        self.enabled = bool(enabled)
        self.horizon_gaps = tuple(horizon_gaps)
        self.timeout = float(timeout)
        self.horizon_tick = -1
        self.pending = None            # (tick, sample, wall time admitted)
        self.early = 0                 # IMU samples that came before the horizon due for them (the race)
        self.deferred = 0              # ... and were held for it
        self.timed_out = 0
        self.overtaken = 0             # a held tick released because a newer IMU sample came

    def horizon_needed(self, j: int) -> int | None:
        """Tick of the horizon the simulator waited for before it sent IMU j: the NMPC tick
        g = j - 1 - lead (only tick g + lead + 1 can be early: later ones come after it), if
        the simulator waited for it."""
        g = j - 1 - self.lead
        if g < 0 or g % self.nmpc_every != 0:
            return None
        if self.horizon_gaps and in_windows(g * self.dt, self.horizon_gaps):
            return None
        return g

    def add_gaps(self, windows) -> list:
        """More horizon gaps ((start, end), ...), announced by the NMPC (mpc/gaps): a tick held for
        a horizon in one of them runs now (returned, as on_horizon)."""
        self.horizon_gaps = tuple(sorted(set(self.horizon_gaps) | {(float(a), float(b)) for a, b in windows}))
        if self.pending is not None and self.horizon_needed(self.pending[0]) is None:
            return self._release()
        return []

    def on_horizon(self, tick: int) -> list:
        self.horizon_tick = max(self.horizon_tick, tick)
        if self.pending is not None and self.horizon_tick >= self.horizon_needed(self.pending[0]):
            return self._release()
        return []

    def admit(self, j: int, sample, now: float) -> list:
        out = []
        if self.pending is not None:          # not in lockstep: never hold two ticks
            self.overtaken += 1
            out = self._release()
        g = self.horizon_needed(j)
        if g is None or self.horizon_tick >= g:
            return out + [(j, sample)]
        self.early += 1
        if not self.enabled:
            return out + [(j, sample)]
        self.deferred += 1
        self.pending = (j, sample, now)
        return out

    def expire(self, now: float) -> list:
        if self.pending is not None and now - self.pending[2] > self.timeout:
            self.timed_out += 1
            return self._release()
        return []

    def stop_waiting(self) -> list:
        """No NMPC any more (nobody publishes horizons): release and wait no more."""
        self.enabled = False
        return self._release() if self.pending is not None else []

    def _release(self) -> list:
        j, sample, _ = self.pending
        self.pending = None
        return [(j, sample)]

    @property
    def counters(self) -> dict:
        return {"early": self.early, "deferred": self.deferred, "timed_out": self.timed_out, "overtaken": self.overtaken}


class FusionDelay:
    """Motion-capture samples held until their fusion tick: stamp t fused at the first tick
    t_k >= t + delay (a fixed tick after the stamp, so lockstep runs are repeatable)."""

    def __init__(self, delay: float):
        self.delay = float(delay)
        self._buffer: list = []        # (stamp, payload...), any order
        self._last_due = None          # the newest tick time `due` was asked for
        self.late = 0                  # samples that came after their fusion tick had run

    def push(self, stamp: float, *payload) -> None:
        if self._last_due is not None and stamp <= self._last_due - self.delay + 1e-9:
            self.late += 1             # its tick has passed: fused at the next one
        self._buffer.append((stamp, *payload))

    def due(self, t: float) -> list:
        """The samples to fuse at the tick of time t, oldest first."""
        self._last_due = t
        cut = t - self.delay + 1e-9
        if not self._buffer or min(s[0] for s in self._buffer) > cut:
            return []
        self._buffer.sort(key=lambda s: s[0])
        n = next((i for i, s in enumerate(self._buffer) if s[0] > cut), len(self._buffer))
        out, self._buffer = self._buffer[:n], self._buffer[n:]
        return out
