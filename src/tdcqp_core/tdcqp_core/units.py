"""Input units: the one place where rotor speeds become the controllers' u.

On the wire and in the simulator rotor speeds are SI, rad/s.  Inside the
controllers the input is u = w^2 with w in Hz (revolutions per second), i.e.
u is in Hz^2.  That Table I's gains hold in Hz^2 is a *premise*, not a finding:
the paper runs in Telekyb3, whose components command propeller speeds in Hz
(as we understand them; not checked against the sources here), and nothing else
in the paper fixes the unit.

What does *not* support it: the vehicle's c_f = 2.0e-3 N/Hz^2 and
inertia were chosen so that Table I's Gbar of (7) approximates c_f M^-1 in Hz^2
(g_fz = 6e-4 is 0.92 c_f/m, g_tau = 0.03 is 1.05 c_f/J_xx; src/hexa_sim/README.md),
so quoting those ratios as evidence for Hz^2 is circular.  Nor does the TDE
stability condition exclude (rad/s)^2: with r = c_f / (M_ii gbar_i) the TDE error
stays bounded for |1 - r| < 1, i.e. 0 < r < 2, or gbar above *half* the ideal
gain (gbar > c_f / (2 M_ii)).  In (rad/s)^2 Table I's gains would be 36 and 41
times the ideal one (r = 0.028, 0.024): that *satisfies* "gbar > ideal / 2".  What
such a loop would do is slow (per tick the acceleration error shrinks by r), and
this project's closed loop, with its 5 Hz feedback filter, was found to need
r above ~0.3 (hexa_sim README): a property of this simulated loop, not a theorem.
U = 1e-8 on (u - u_hover) in Hz^2 weighs a 1000 Hz^2 deviation like a 6 mm
position error.
"""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
#: (rad/s)^2 per Hz^2
RAD2_PER_HZ2 = TWO_PI * TWO_PI


def rad_s_to_u(w_rad_s):
    """Rotor speeds [rad/s] -> controller input u = w_Hz^2 [Hz^2]."""
    w = np.asarray(w_rad_s, dtype=float)
    return (w / TWO_PI) ** 2


def u_to_rad_s(u):
    """Controller input u [Hz^2] -> rotor speeds [rad/s] (element-wise sqrt of (18)).

    Negative u (never produced by a bounded law) maps to 0 rad/s.
    """
    u = np.asarray(u, dtype=float)
    return TWO_PI * np.sqrt(np.maximum(u, 0.0))


def coefficient_si_to_u(c_si: float) -> float:
    """A coefficient in N/(rad/s)^2 (or Nm/(rad/s)^2) -> per Hz^2."""
    return float(c_si) * RAD2_PER_HZ2
