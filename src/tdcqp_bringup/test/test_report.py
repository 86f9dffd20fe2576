"""The internals figure's two measurements (tdcqp_bringup.report): the true acceleration from the
ground truth, and the lag of an estimate behind it."""
from __future__ import annotations

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_bringup.report import estimate_lag, true_acceleration


def test_true_acceleration_of_a_sine_in_y_and_in_roll():
    t = np.arange(0.0, 4.0, 0.005)                       # the truth's 200 Hz
    w, A, B = 2 * np.pi * 0.8, 0.7, 0.3
    p = np.zeros((t.size, 3))
    p[:, 1] = A * np.sin(w * t)
    q = np.array([quat.from_euler_rpy(B * np.sin(w * ti), 0.0, 0.0) for ti in t])
    tt, a_y, a_r = true_acceleration({"truth_t": t, "truth_p": p, "truth_q": q})
    k = slice(20, -20)
    np.testing.assert_allclose(a_y[k], -A * w ** 2 * np.sin(w * t[k]), atol=0.01 * A * w ** 2)
    np.testing.assert_allclose(a_r[k], -B * w ** 2 * np.sin(w * t[k]), atol=0.01 * B * w ** 2)


def test_estimate_lag_finds_a_known_delay_under_noise():
    rng = np.random.default_rng(0)
    t_true = np.arange(0.0, 6.0, 0.005)
    f = lambda t: np.sin(2 * np.pi * 1.3 * t) + 0.5 * np.sin(2 * np.pi * 3.1 * t + 1.0)   # noqa: E731
    t = np.arange(0.5, 6.0, 0.001)
    est = f(t - 0.037) + 0.2 * rng.standard_normal(t.size)
    assert abs(estimate_lag(t, est, t_true, f(t_true)) - 0.037) <= 0.001
    assert estimate_lag(t, f(t), t_true, f(t_true)) == 0.0
