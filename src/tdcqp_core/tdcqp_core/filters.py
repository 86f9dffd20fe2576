"""Discrete filters of Sec. IV-D, vectorised over channels, allocation-free per step.

`Butterworth2`: the second-order Butterworth low-pass (cutoff f of Table I)
applied alike to every feedback signal so that all share one delay.
`FirstOrderLag`: the actuator model A(z), a first-order lag with time constant
tau_1 (Table I), used to estimate u_0 from the most recent commands.
"""
from __future__ import annotations

import math

import numpy as np


def butterworth2_coefficients(cutoff_hz: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the bilinear-transform (pre-warped) 2nd-order Butterworth low-pass.

    Identical to scipy.signal.butter(2, cutoff_hz, fs=1/dt).
    """
    if not 0.0 < cutoff_hz < 0.5 / dt:
        raise ValueError(f"cutoff {cutoff_hz} Hz must be in (0, Nyquist={0.5 / dt} Hz)")
    k = math.tan(math.pi * cutoff_hz * dt)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm])
    return b, a


class Butterworth2:
    """Direct-form-II-transposed 2nd-order low-pass over a vector of channels."""

    def __init__(self, cutoff_hz: float, dt: float, n: int):
        self.b, self.a = butterworth2_coefficients(cutoff_hz, dt)
        self.n = n
        self._z1 = np.zeros(n)
        self._z2 = np.zeros(n)
        self.y = np.zeros(n)

    def reset(self, x0) -> None:
        """Set the state to the steady state for a constant input x0 (no start transient)."""
        x0 = np.broadcast_to(np.asarray(x0, float), (self.n,))
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        self.y = x0.copy()
        self._z2 = (b2 - a2) * x0
        self._z1 = (b1 - a1) * x0 + self._z2

    def step(self, x: np.ndarray) -> np.ndarray:
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        y = b0 * x + self._z1
        self._z1 = b1 * x - a1 * y + self._z2
        self._z2 = b2 * x - a2 * y
        self.y = y
        return y


class FirstOrderLag:
    """A(z): y_k = y_{k-1} + alpha (x_k - y_{k-1}), alpha = 1 - exp(-dt / tau) (exact ZOH)."""

    def __init__(self, tau: float, dt: float, n: int):
        if not tau > 0.0:
            raise ValueError(f"time constant must be > 0, got {tau}")
        self.alpha = 1.0 - math.exp(-dt / tau)
        self.y = np.zeros(n)

    def reset(self, x0) -> None:
        self.y = np.array(np.broadcast_to(np.asarray(x0, float), self.y.shape))

    def step(self, x: np.ndarray) -> np.ndarray:
        self.y = self.y + self.alpha * (x - self.y)
        return self.y
