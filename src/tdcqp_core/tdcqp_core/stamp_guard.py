"""Stamps of an input stream checked against the receiver's own clock (ROS-free).

A ROS graph may carry messages whose stamps are wrong: from the far future (a hand-typed
`ros2 topic pub`, a node on another clock), the far past (a replayed bag), or going
backwards (a second publisher, a restarted node).  One such message must not take over a
loop: a horizon stamped t0 = 100000 s, if followed, would make every real horizon after it
"older than the one in use".  The receiver's clock is the latest stamp of the stream that
drives it (the inner loop: its latest IMU tick), not the wall clock.

    guard = StampGuard(max_lead=0.01, max_age=0.5)
    why = guard.check(stamp, now)   # None: accept; else the reason to reject, plain numbers
"""
from __future__ import annotations

import math


class StampGuard:
    """Reject stamps more than `max_lead` s ahead of `now` or more than `max_age` s behind
    it, non-finite ones, and (when `monotonic`) ones older than the last accepted stamp.
    Equal stamps pass (a re-sent message)."""

    def __init__(self, max_lead: float, max_age: float, monotonic: bool = True):
        self.max_lead = float(max_lead)
        self.max_age = float(max_age)
        self.monotonic = monotonic
        self.last: float | None = None      # last accepted stamp

    def check(self, stamp: float, now: float | None) -> str | None:
        """None if `stamp` is acceptable at receiver time `now` (then it becomes the last
        accepted stamp); otherwise a one-line reason."""
        if not math.isfinite(stamp):
            return f"stamp {stamp} is not a finite time"
        if now is None:
            return f"stamp {stamp:.6f} s arrived before the receiver's clock started: cannot be checked"
        lead = stamp - now
        if lead > self.max_lead:
            return (f"stamp {stamp:.6f} s is {lead:.6f} s ahead of the receiver's clock {now:.6f} s "
                    f"(allowed: {self.max_lead} s)")
        if -lead > self.max_age:
            return (f"stamp {stamp:.6f} s is {-lead:.6f} s older than the receiver's clock {now:.6f} s "
                    f"(allowed: {self.max_age} s)")
        if self.monotonic and self.last is not None and stamp < self.last:
            return f"stamp {stamp:.6f} s goes backwards: older than the one in use ({self.last:.6f} s)"
        self.last = stamp
        return None


class JumpGuard:
    """The stream that *is* the receiver's clock (the inner loop's IMU): a sample more than
    `max_jump` s after the previous one is rejected, unless `confirm` consecutive samples
    continue from it (each within max_jump of the one before): then the clock really
    jumped and is followed.  One far-future sample therefore cannot make every real one
    "older than the last tick"."""

    def __init__(self, max_jump: float, confirm: int = 10):
        self.max_jump = float(max_jump)
        self.confirm = int(confirm)
        self._run: list[float] = []          # a run of samples after a jump, not yet followed

    def check(self, t: float, last: float | None) -> str | None:
        if last is None or t - last <= self.max_jump:
            self._run = []
            return None
        if self._run and 0.0 < t - self._run[-1] <= self.max_jump:
            self._run.append(t)
        else:
            self._run = [t]
        if len(self._run) >= self.confirm:
            self._run = []
            return None
        return (f"stamp {t:.6f} s jumps {t - last:.6f} s ahead of the last tick {last:.6f} s "
                f"(allowed: {self.max_jump} s; followed after {self.confirm} consistent samples)")


__all__ = ["StampGuard", "JumpGuard"]
