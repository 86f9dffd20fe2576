"""The feedback filters of Sec. IV-D, as one object that owns its state.

Every feedback signal goes through ONE second-order Butterworth low-pass (cutoff f of
Table I), so that all share one delay: the linear acceleration a_W, the angular velocity
omega (differenced after the filter into the angular acceleration) and u_A = A(z) u_prev,
where A(z) is the actuator model, a first-order lag with time constant tau_1 (Table I)
applied to the most recently computed input.  The outputs are x2dot_0 = [a_W; omega_dot]
and u0 of (11), (13) and (14).

The reference forms these are checked against (scipy's butter / lfilter, a plain lag) are
in tests/support/oracles.py and src/tdcqp_inner/test/test_inner.py.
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


def lag_coefficient(tau: float, dt: float) -> float:
    """alpha of A(z): y_k = y_{k-1} + alpha (x_k - y_{k-1}), alpha = 1 - exp(-dt / tau) (exact ZOH)."""
    if not tau > 0.0:
        raise ValueError(f"time constant must be > 0, got {tau}")
    return 1.0 - math.exp(-dt / tau)


class FeedbackFilter:
    """A(z) then the Butterworth low-pass on the 6 + n feedback channels [a_W, omega, u], at `rate` Hz.

    The state is the vector `state` = V = [x (6 + n) | z1 (6 + n) | z2 (6 + n) | y_lag (n)]:
    the tick's inputs, the Butterworth's direct-form-II-transposed states and the lag's
    output.  One step is ONE linear map Y = M V (M built once), Y = [y | z1' | z2' | y_lag'],
    with the Butterworth's input x_f = x for a_W and omega and x_f = y_lag' for the inputs:
        y_lag' = y_lag + alpha (u - y_lag),
        y = b0 x_f + z1,  z1' = b1 x_f - a1 y + z2,  z2' = b2 x_f - a2 y.
    One numpy product instead of a dozen (per-call overhead, not flops, is the cost at these sizes).

    `y` is the last output (6 + n); `ready` False makes the next step start from the steady
    state of its own sample (no start transient), as after a non-finite value.

    tau None: no lag (alpha = 1, y_lag' = u exactly): the input channels take an estimate of the
    applied input made elsewhere (tdcqp_core.actuator.ActuatorModel), through the same low-pass.
    """

    def __init__(self, cutoff_hz: float, tau: float | None, rate: float, n: int):
        dt = 1.0 / rate
        b, a = butterworth2_coefficients(cutoff_hz, dt)
        self.b, self.a = b, a
        self.alpha = 1.0 if tau is None else lag_coefficient(tau, dt)
        self.rate = rate
        self.n = n
        N = self._N = 6 + n
        m = 3 * N + n
        b0, b1, b2 = (float(c) for c in b)
        a1, a2 = float(a[1]), float(a[2])
        al = self.alpha
        I = np.eye(m)
        X, Z1, Z2, LG = I[0:N], I[N:2 * N], I[2 * N:3 * N], I[3 * N:]
        lag_new = (1.0 - al) * LG + al * X[6:]
        x_f = np.vstack((X[:6], lag_new))
        y = b0 * x_f + Z1
        z1 = b1 * x_f - a1 * y + Z2
        z2 = b2 * x_f - a2 * y
        self._M = np.ascontiguousarray(np.vstack((y, z1, z2, lag_new)))
        self.state = np.zeros(m)
        self.y = np.zeros(N)
        self._omega_prev = (0.0, 0.0, 0.0)
        self.ready = False

    def reset(self, a_world, omega, u) -> None:
        """The steady state for constant inputs (a_world, omega, u): y = x, omega_dot = 0."""
        N, V = self._N, self.state
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        x = np.concatenate((a_world, omega, u))
        z2 = (b2 - a2) * x
        V[N:2 * N] = (b1 - a1) * x + z2
        V[2 * N:3 * N] = z2
        V[3 * N:] = u
        self.y = x
        self._omega_prev = tuple(x[3:6].tolist())
        self.ready = True

    def step(self, a_world, omega, u) -> tuple[list, np.ndarray, list]:
        """One tick: (x2dot_0 (6 floats), u0 (n array), u0 (n floats)) from a_W (3), omega (3), u (n)."""
        V, N = self.state, self._N
        if not self.ready:
            self.reset(a_world, omega, u)
        V[0:3] = a_world
        V[3:6] = omega
        V[6:N] = u
        Y = self._M.dot(V)
        V[N:] = Y[N:]
        yf = self.y = Y[:N]
        yl = yf.tolist()
        rate = self.rate
        of = self._omega_prev
        self._omega_prev = (yl[3], yl[4], yl[5])
        return ([yl[0], yl[1], yl[2], (yl[3] - of[0]) * rate, (yl[4] - of[1]) * rate, (yl[5] - of[2]) * rate],
                yf[6:], yl[6:])


__all__ = ["butterworth2_coefficients", "lag_coefficient", "FeedbackFilter"]
