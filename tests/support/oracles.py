"""The inner loop's equations in their plain numpy forms: the oracles the per-tick kernels of
src/ (tdcqp_inner.laws, tdcqp_inner.reference, tdcqp_core.filters) are checked against.

Each is written as the paper prints it (matrices formed, pseudo-inverses taken, the QP
posed in Hz^2), independent of the kernels' arithmetic; src/ holds only the fast forms.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.signal

from tdcqp_core import quaternion as quat
from tdcqp_core.filters import butterworth2_coefficients, lag_coefficient


# --------------------------------------------------------------------------- (7), (11), (13)
def rbar(R: np.ndarray) -> np.ndarray:
    """Rbar = diag(R, I3) (6 x 6)."""
    Rb = np.eye(6)
    Rb[:3, :3] = R
    return Rb


def tdc_gain_matrix(gbar, R, G_hat) -> np.ndarray:
    """G~ = Gbar Rbar Ghat of (7) (6 x n); gbar = diag(Gbar) (6)."""
    return np.diag(gbar) @ rbar(R) @ G_hat


def indi_gain_matrix(M_hat, cf_hat, R, G_hat) -> np.ndarray:
    """G~(x0) = M^-1 c_f Rbar Ghat of (13): the nominal model's own input gain (6 x n)."""
    return np.linalg.solve(M_hat, cf_hat * (rbar(R) @ G_hat))


def law_incremental(u0, x2dot0, nu, G) -> np.ndarray:
    """u = u0 + G^+ (nu - x2dot_0): (11) with G = G~, (13) with G = G~(x0) (pseudo-inverse taken)."""
    return np.asarray(u0) + np.linalg.pinv(G) @ (np.asarray(nu) - np.asarray(x2dot0))


# --------------------------------------------------------------------------- (14)-(18)
def qp_matrices(G_tilde, q2, u2, x2dot0, nu) -> tuple[np.ndarray, np.ndarray]:
    """H and g of (16) for (15): cost du^T H du + g^T du (+ const) == (14a)."""
    Q2 = np.diag(q2)
    H = G_tilde.T @ Q2 @ G_tilde + np.diag(u2)
    g = 2.0 * G_tilde.T @ Q2 @ (np.asarray(x2dot0) - np.asarray(nu))
    return H, g


def qp_bounds(u0, u_min, u_max) -> tuple[np.ndarray, np.ndarray]:
    """Box (17) on du: u_min - u0 <= du <= u_max - u0."""
    return u_min - np.asarray(u0), u_max - np.asarray(u0)


def law_tdcqp(qp, G_tilde, q2, u2, u0, x2dot0, nu, u_min, u_max):
    """TDC-QP: u* = u0 + du* (18), du* from (15)-(17) posed in Hz^2 and solved by the BoxQp `qp`.
    Returns (u*, laws.QpResult)."""
    H, g = qp_matrices(G_tilde, q2, u2, x2dot0, nu)
    lo, hi = qp_bounds(u0, u_min, u_max)
    r = qp.solve(H, g, lo, hi)
    return np.asarray(u0) + r.du, r


def spd_solve_loops(P, F, b):
    """x with P[F, F] x = b (P symmetric positive definite: lists; F: indices), by Cholesky in
    loops; None if P[F, F] is not numerically positive definite.  The generated solvers of
    tdcqp_inner.laws do the same operations in the same order."""
    k = len(F)
    L = []
    for a in range(k):
        Pa = P[F[a]]
        row = []
        for c in range(a):
            v = Pa[F[c]]
            Lc = L[c]
            for m in range(c):
                v -= row[m] * Lc[m]
            row.append(v / Lc[c])
        d = Pa[F[a]]
        for m in range(a):
            d -= row[m] * row[m]
        if not d > 0.0:
            return None
        row.append(math.sqrt(d))
        L.append(row)
    y = []
    for a in range(k):
        v = b[a]
        La = L[a]
        for m in range(a):
            v -= La[m] * y[m]
        y.append(v / La[a])
    x = [0.0] * k
    for a in range(k - 1, -1, -1):
        v = y[a]
        for m in range(a + 1, k):
            v -= L[m][a] * x[m]
        x[a] = v / L[a][a]
    return x


# --------------------------------------------------------------------------- reference, (2), (12)
def model_acceleration(vehicle, R, omega, u) -> np.ndarray:
    """[v_dot; omega_dot] of the nominal model (2): [R c_f G_f u / m - g e_z; J^-1 (c_f G_t u - w x J w)]."""
    G = vehicle.allocation_matrix()
    cf = vehicle.thrust_coefficient_u
    J = np.asarray(vehicle.inertia)
    omega = np.asarray(omega, float)
    lin = R @ (cf * G[:3] @ u) / vehicle.mass - np.array([0.0, 0.0, vehicle.gravity])
    ang = np.linalg.solve(J, cf * G[3:] @ u - np.cross(omega, J @ omega))
    return np.concatenate((lin, ang))


def interpolate(h, t: float):
    """The horizon h at t: nodes k, k+1 around t (held before t0 and after the last node),
    linear for p, v, omega and u (the last input held on the last segment), slerp for q.
    Returns (p, q, v, omega, u) arrays."""
    X, U = np.asarray(h.states, float), np.asarray(h.inputs, float)
    N = X.shape[0] - 1
    s = (t - h.t0) / h.dt
    k = min(max(int(math.floor(s)), 0), N - 1) if s > 1.0 else 0
    s = min(max(s - k, 0.0), 1.0)
    xa, xb = X[k], X[k + 1]
    ua = U[k]
    ub = U[k + 1] if k + 1 < U.shape[0] else U[k]
    qa, qb = xa[3:7] / np.linalg.norm(xa[3:7]), xb[3:7] / np.linalg.norm(xb[3:7])
    if qa @ qb < 0.0:                               # the short arc
        qb = -qb
    th = math.acos(min(1.0, float(qa @ qb)))
    q = (math.sin((1.0 - s) * th) * qa + math.sin(s * th) * qb) / math.sin(th) if th > 1e-6 else (1.0 - s) * qa + s * qb
    lin = lambda a, b: (1.0 - s) * a + s * b  # noqa: E731
    return lin(xa[0:3], xb[0:3]), q / np.linalg.norm(q), lin(xa[7:10], xb[7:10]), lin(xa[10:13], xb[10:13]), lin(ua, ub)


def attitude_error_body(q, q_ref) -> np.ndarray:
    """vec(q^-1 (x) q_ref), sign fixed by a non-negative scalar part (cf. (4))."""
    e = quat.multiply(quat.conjugate(np.asarray(q, float)), np.asarray(q_ref, float))
    return -e[1:] if e[0] < 0.0 else e[1:]


def pd_acceleration(p_r, q_r, v_r, w_r, acc_r, p, q, v, omega, k_p, k_v, k_q, k_omega) -> np.ndarray:
    """nu of (12) (6): x2dot_ref + [K_p (p_ref - p) + K_v (v_ref - v); K_q q_err + K_w (w_ref - w)]."""
    a = lambda x: np.asarray(x, float)  # noqa: E731
    nu = a(acc_r).copy()
    nu[:3] += np.diag(k_p) @ (a(p_r) - a(p)) + np.diag(k_v) @ (a(v_r) - a(v))
    nu[3:] += np.diag(k_q) @ attitude_error_body(q, q_r) + np.diag(k_omega) @ (a(w_r) - a(omega))
    return nu


# --------------------------------------------------------------------------- filters (Sec. IV-D)
def feedback_filter(a_world, omega, u_prev, cutoff_hz: float, tau: float, rate: float):
    """x2dot_0 and u0 over a whole record (rows = ticks): A(z) on u_prev, then the Butterworth
    low-pass (scipy's lfilter) on [a_W, omega, A(z) u_prev], started at the steady state of the
    first sample; omega_dot by the backward difference of the filtered omega."""
    dt = 1.0 / rate
    b, a = butterworth2_coefficients(cutoff_hz, dt)
    al = lag_coefficient(tau, dt)
    u_prev = np.asarray(u_prev, float)
    # y_k = (1 - alpha) y_{k-1} + alpha x_k, from y_{-1} = x_0
    u_a, _ = scipy.signal.lfilter([al], [1.0, -(1.0 - al)], u_prev, axis=0, zi=((1.0 - al) * u_prev[:1]))
    x = np.hstack((np.asarray(a_world, float), np.asarray(omega, float), u_a))
    zi = scipy.signal.lfilter_zi(b, a)[:, None] * x[:1]
    y, _ = scipy.signal.lfilter(b, a, x, axis=0, zi=zi)
    w_dot = np.diff(np.vstack((y[:1, 3:6], y[:, 3:6])), axis=0) * rate
    return np.hstack((y[:, :3], w_dot)), y[:, 6:]
