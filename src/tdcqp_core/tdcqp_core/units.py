"""Input units: the one place where rotor speeds become the controllers' u.

On the wire and in the simulator rotor speeds are SI, rad/s.  Inside the
controllers the input is u = w^2 with w in Hz (revolutions per second), i.e.
u is in Hz^2: the unit of Telekyb3, in which the paper's Table I holds.
Evidence: with the vehicle's thrust coefficient in N/Hz^2 the TDC-QP vertical
gain g_fz = 6e-4 of Table I is ~1.8 x c_f/m (the ideal TDC gain is c_f/m),
while in (rad/s)^2 it would be ~70 x c_f/m; U = 1e-8 on (u - u_hover) in Hz^2
weighs a 1000 Hz^2 input deviation like a 6 mm position error.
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
