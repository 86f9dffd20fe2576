"""The ESCs' command link: what the motors do when rotor commands stop coming.

Real ESCs do not hold a command forever: without a new one for a timeout of tens to
hundreds of ms they disarm (the motors stop) or hold, by their firmware's setting.  A
starved flight computer is then visible where it matters, at the motors, and a dead inner
loop drops the vehicle as it would drop a real one.  ROS-free; sim_node feeds it the tick of
every valid command and asks it, tick by tick, what the motors get.

  action "stop": after `timeout` s without a valid command the motors are commanded 0 rad/s
                 until the next valid command (which re-arms them);
  action "hold": the last command stays (the gap is counted, nothing else changes).

In lockstep every tick waits for its command, so no gap can occur there.
"""
from __future__ import annotations

import numpy as np

ACTIONS = ("stop", "hold")


class EscLink:
    def __init__(self, timeout: float, action: str, dt: float, n_rotors: int):
        if action not in ACTIONS:
            raise ValueError(f"esc.timeout_action {action!r}; allowed: {', '.join(ACTIONS)}")
        self.timeout_ticks = int(round(timeout / dt)) if timeout > 0.0 else 0   # 0: off
        self.action = action
        self.dt = dt
        self.stopped = np.zeros(n_rotors)
        self.last_tick = None        # tick at which the last valid command arrived
        self.timed_out = False       # in a timeout now
        self.timeouts = 0            # gaps longer than the timeout
        self.timeout_ticks_total = 0 # ticks stepped in a timeout
        self.longest_gap_ticks = 0   # the longest run of ticks without a valid command (after the first)

    def on_command(self, tick: int) -> None:
        """A valid command arrived while tick `tick` was the newest stepped."""
        self.last_tick = tick
        self.timed_out = False

    def motors(self, tick: int, cmd):
        """The command the motors take for the step from tick `tick`: `cmd` (the last valid
        one), or 0 rad/s in a "stop" timeout."""
        if self.last_tick is None:
            return cmd
        gap = tick - self.last_tick
        if gap > self.longest_gap_ticks:
            self.longest_gap_ticks = gap
        if not self.timeout_ticks or gap <= self.timeout_ticks:
            return cmd
        if not self.timed_out:
            self.timed_out = True
            self.timeouts += 1
        self.timeout_ticks_total += 1
        return self.stopped if self.action == "stop" else cmd

    @property
    def counters(self) -> dict:
        return {"esc_timeouts": self.timeouts, "esc_timeout_ticks": self.timeout_ticks_total,
                "longest_command_gap_ms": 1e3 * self.longest_gap_ticks * self.dt}
