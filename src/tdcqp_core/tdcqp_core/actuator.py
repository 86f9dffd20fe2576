"""An actuator model for the input feedback u0 of (9)-(11), (14): the rotors' response to the
commands, from the NOMINAL vehicle description (never the simulator's true motors).

The paper (Sec. IV-D) estimates the applied input by a first-order lag A(z) with one time
constant tau_1 on the most recently computed input u (Hz^2), then the feedback low-pass.
Real rotors differ from that lag in four ways the vehicle file states:

  * the command reaches the motors `command_delay` s later (bus + ESC loop): a pure delay of
    d = ceil(command_delay / dt) ticks;
  * the ESC cuts the command to [speed_min, speed_max] (rad/s);
  * the speed follows the command with a direction-dependent first-order lag, spin-up
    `time_constant` (actively driven) and spin-down `time_constant_down` (mostly drag);
  * the ESC slews the speed by at most `max_acceleration` (rad/s^2) (0: no limit).

This model runs those four steps on the commanded speeds w_cmd = 2 pi sqrt(u), per tick:

    c_k     = clip(w_cmd_{k-d}, speed_min, speed_max)
    w_{k+1} = w_k + clip(alpha_i (c_k - w_k), -a_max dt, a_max dt),
              alpha_i = 1 - exp(-dt / tau_up) if c_k > w_k else 1 - exp(-dt / tau_down)

and returns u_A = (w_{k+1} / 2 pi)^2, the estimate of the applied input in Hz^2, which then
goes through the same low-pass as the accelerations (Sec. IV-D: "the estimated input ... is
further filtered with the same filter used for the accelerations").  With equal time
constants, no delay, no slew limit and commands inside the limits it is the exact (ZOH) first-order lag of the
rotor speed with the nominal time constant.
"""
from __future__ import annotations

import collections
import math

from tdcqp_core import units

_TWO_PI = units.TWO_PI


class ActuatorModel:
    """The nominal rotors: delay, speed limits, spin-up / spin-down lag, slew (module docstring).

    vehicle: the nominal tdcqp_core.vehicle.Vehicle; dt: the tick, s.
    """

    def __init__(self, vehicle, dt: float):
        if not dt > 0.0:
            raise ValueError(f"ActuatorModel needs dt > 0, got {dt}")
        self.n = vehicle.n_rotors
        self.dt = dt
        self.w_min = float(vehicle.speed_min)
        self.w_max = float(vehicle.speed_max)
        self.alpha_up = 1.0 - math.exp(-dt / vehicle.time_constant)
        self.alpha_down = 1.0 - math.exp(-dt / vehicle.time_constant_down)
        a_max = float(getattr(vehicle, "max_acceleration", 0.0))
        self.slew = a_max * dt if a_max > 0.0 else 0.0          # rad/s per tick
        delay = float(getattr(vehicle, "command_delay", 0.0))
        self.delay_ticks = int(math.ceil(delay / dt - 1e-9)) if delay > 0.0 else 0
        self.w = [self.w_min] * self.n
        self._queue: collections.deque = collections.deque()
        self.ready = False

    def reset(self, u) -> None:
        """Rotors settled at the command u (Hz^2, cut to the limits); the delay line full of it."""
        w = [min(max(_TWO_PI * math.sqrt(max(c, 0.0)), self.w_min), self.w_max) for c in u]
        self.w = w
        self._queue = collections.deque([list(w) for _ in range(self.delay_ticks)])
        self.ready = True

    def reachable(self) -> tuple[list, list]:
        """[lo, hi] per rotor, in Hz^2, of the commands that still change the rotor's response:
        beyond w -+ a_max tau (tau of that direction, a_max dt / alpha exactly) the slew limit
        binds and a larger step changes nothing (the ESC slew as a rate bound on the input).
        Within the speed limits; the whole range if the vehicle states no slew limit."""
        inv = 1.0 / _TWO_PI
        if not self.slew:
            return [(self.w_min * inv) ** 2] * self.n, [(self.w_max * inv) ** 2] * self.n
        up, down = self.slew / self.alpha_up, self.slew / self.alpha_down
        lo = [(max(self.w_min, w - down) * inv) ** 2 for w in self.w]
        hi = [(min(self.w_max, w + up) * inv) ** 2 for w in self.w]
        return lo, hi

    def step(self, u) -> list:
        """One tick: the command u (n floats, Hz^2) in, the estimated applied input u_A (Hz^2) out."""
        if not self.ready:
            self.reset(u)
        sqrt = math.sqrt
        cmd = [_TWO_PI * sqrt(c) if c > 0.0 else 0.0 for c in u]
        if self.delay_ticks:
            self._queue.append(cmd)
            cmd = self._queue.popleft()
        lo, hi, slew = self.w_min, self.w_max, self.slew
        up, down = self.alpha_up, self.alpha_down
        w = []
        for c, wi in zip(cmd, self.w):
            c = c if c >= lo else lo
            c = c if c <= hi else hi
            dw = c - wi
            dw *= down if dw < 0.0 else up
            if slew:
                dw = -slew if dw < -slew else slew if dw > slew else dw
            w.append(wi + dw)
        self.w = w
        inv = 1.0 / _TWO_PI
        return [(wi * inv) ** 2 for wi in w]


__all__ = ["ActuatorModel"]
