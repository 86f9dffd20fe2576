"""The inner-loop laws of Sec. IV: one kernel per equation, in the form the 1 kHz tick calls.

`none`, `tdc` (11) and `indi` (13) are pure functions of the tick's values and constant
matrices; `TdcQp` (14)-(18) is a callable that owns its QP solver (tdcqp_inner.boxqp.BoxQp:
ProxQP, the exact polish and the active-set shortcuts, whose state is the last active set).  Their
numpy forms, the oracles they are tested against, are tests/support/oracles.py.

Notation (paper Sec. IV):
    x2 = [v (world); omega (body)],  x2dot_0 the filtered measured acceleration,
    u0 the estimated applied input, nu the desired acceleration (12), all u in Hz^2.

    (7)   G~ = Gbar Rbar Ghat,                 Rbar = diag(R, I3)
    (11)  u  = u0 + G~^+ (nu - x2dot_0)                          TDC
    (13)  u  = u0 + G~(x0)^+ (nu - x2dot_0),  G~(x0) = M^-1 c_f Rbar Ghat    INDI
    (14)  min ||x2dot_0 + G~ du - nu||^2_Q2 + ||du||^2_U2   s.t.  u_min <= u0 + du <= u_max
    (15)  min du^T H du + g^T du,   (16) H = G~^T Q2 G~ + U2,  g = 2 G~^T Q2 (x2dot_0 - nu)
    (17)  box  u_min - u0 <= du <= u_max - u0
    (18)  u* = u0 + du*
          (16) prints g = 2 Q2^T G~^T (...), whose factors do not conform for n_p != 6;
          the expansion of (14a) gives 2 G~^T Q2 (...) (Q2 symmetric): that is used.

ProxQP minimises 1/2 x^T P x + q^T x, so (15) is passed as P = 2 H, q = g.

`Ghat` is the allocation matrix of the nominal vehicle (Vehicle.allocation_matrix(),
no c_f): Gbar absorbs c_f/m and c_f J^-1 (gbar_fz = 6e-4 vs c_f/m = 6.6e-4 N/Hz^2/kg).
"""
from __future__ import annotations

import numpy as np

# the QP's solver and its statuses: the laws' callers name them through this module too
from tdcqp_inner.boxqp import QP_FAILED, QP_MAX_ITER, QP_NOT_USED, QP_SOLVED, BoxQp, QpResult, QpSettings  # noqa: F401


# --------------------------------------------------------------------------- laws
# Per tick: R is R(q) of the estimated attitude as 9 floats, row-major
# (quaternion.rotation_matrix_floats); x2dot0 and nu 6 floats; u0 the estimated applied
# input (n array, or n floats for TdcQp).  G~^+ = Ghat^+ Rbar^T W is applied as Rbar^T W
# on the 6-vector, then Ghat^+ (constant): exact because W Rbar is invertible and Ghat has
# full row rank (fully actuated).  The numpy forms of (7), (11), (13), (15)-(18) these are
# checked against are tests/support/oracles.py.

def none(u_ref) -> np.ndarray:
    """The interpolated NMPC input goes straight to the motors (the paper's 'NMPC' column)."""
    return np.array(u_ref, dtype=float)


def tdc(R, x2dot0, nu, u0: np.ndarray, G_hat_pinv: np.ndarray, inv_gbar) -> np.ndarray:
    """TDC (11): u = u0 + G~^+ (nu - x2dot_0), G~^+ = Ghat^+ Rbar^T Gbar^-1 of (7).

    G_hat_pinv: Ghat^+ (n x 6, C-contiguous); inv_gbar: 1 / diag(Gbar), 6 floats.  No bounds,
    no anti-windup: whatever leaves [u_min, u_max] is cut by the motors.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    i0, i1, i2, i3, i4, i5 = inv_gbar
    f0, f1, f2 = (nu[0] - x2dot0[0]) * i0, (nu[1] - x2dot0[1]) * i1, (nu[2] - x2dot0[2]) * i2
    w = np.array((r00 * f0 + r10 * f1 + r20 * f2, r01 * f0 + r11 * f1 + r21 * f2, r02 * f0 + r12 * f1 + r22 * f2,
                  (nu[3] - x2dot0[3]) * i3, (nu[4] - x2dot0[4]) * i4, (nu[5] - x2dot0[5]) * i5))
    return u0 + G_hat_pinv.dot(w)


def indi(R, x2dot0, nu, u0: np.ndarray, G_hat_pinv_cf: np.ndarray, M_hat: np.ndarray) -> np.ndarray:
    """INDI (13): u = u0 + G~(x0)^+ (nu - x2dot_0), G~(x0) = M^-1 c_f Rbar Ghat (the nominal
    model's own input gain), so G~(x0)^+ = Ghat^+ Rbar^T M / c_f.

    G_hat_pinv_cf: Ghat^+ / c_f (n x 6); M_hat: the generalised inertia M (6 x 6), both C-contiguous.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    f0, f1, f2, t3, t4, t5 = M_hat.dot((nu[0] - x2dot0[0], nu[1] - x2dot0[1], nu[2] - x2dot0[2],
                                        nu[3] - x2dot0[3], nu[4] - x2dot0[4], nu[5] - x2dot0[5])).tolist()
    w = np.array((r00 * f0 + r10 * f1 + r20 * f2, r01 * f0 + r11 * f1 + r21 * f2, r02 * f0 + r12 * f1 + r22 * f2,
                  t3, t4, t5))
    return u0 + G_hat_pinv_cf.dot(w)


def qp_scale(gbar, G_hat, q2, u2) -> float:
    """The mean diagonal of H (16) at level attitude (R = I): the constant BoxQp divides the
    objective by (it does not change the minimiser)."""
    gbar, G_hat = np.asarray(gbar, float), np.asarray(G_hat, float)
    Gt = gbar[:, None] * G_hat                       # G~ (7) at R = I
    H = Gt.T @ (np.asarray(q2, float)[:, None] * Gt)
    H.flat[::H.shape[0] + 1] += np.asarray(u2, float)
    return float(np.mean(np.diag(H)))


class TdcQp:
    """The TDC-QP law (14)-(18), one tick a call: u* = u0 + du* (18), du* the minimiser of (15)
    with H, g of (16) and the box (17) (module docstring), for G~ = Gbar Rbar Ghat (7) at the tick's R.

    Solved by `qp` (a BoxQp built here), in its scaled variables (du = s z, P = kH H, q = kg g),
    without forming G~, H or g as separate arrays:
      P = kH (Ghat^T Rbar^T Gbar Q2 Gbar Rbar Ghat + U2) = C + sum_{a<=b} M_ab B_ab,
          M = R^T diag(kH q2_f gbar_f^2) R (3 x 3 symmetric, 6 entries), B_ab constant
          (Ghat_f[a]^T Ghat_f[b] + transpose), C = kH (Ghat_t^T diag(q2_t gbar_t^2) Ghat_t + U2):
          one 36 x 7 matrix-vector product per tick;
      q = kg 2 G~^T Q2 (x2dot_0 - nu) = Ghat^T [R^T (c_f e_f); c_t e_t], c = 2 kg q2 gbar;
      box (17) / s.  Equal to the numpy form of (15)-(18) (tests/support/oracles.py) to round-off.
    """

    def __init__(self, gbar, G_hat, q2, u2, u_min, u_max, settings: QpSettings = QpSettings()):
        gbar = np.asarray(gbar, float)
        G_hat = np.asarray(G_hat, float)
        q2 = np.asarray(q2, float)
        u2 = np.asarray(u2, float)
        n = G_hat.shape[1]
        self.qp = qp = BoxQp(n, u_max - u_min, qp_scale(gbar, G_hat, q2, u2), settings)
        self.n = n
        self.s = qp.s
        self.inv_s = 1.0 / qp.s
        self._q2, self._u2, self._G_hat = q2, u2, G_hat
        self._B = np.empty((n * n, 7))
        self._m = np.zeros(7)
        self._m[6] = 1.0
        self._Pflat = np.empty(n * n)
        self._P = self._Pflat.reshape(n, n)
        self._GT = np.ascontiguousarray(G_hat.T)
        self._w = np.empty(6)
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.set_gbar(gbar)

    def set_allocation(self, G_hat) -> None:
        """Use the allocation matrix G_hat (6 x n, no c_f) from the next call on: the nominal one with
        each rotor's column scaled by its effectiveness (inner loop option rotor_adapt)."""
        self._G_hat = np.asarray(G_hat, float)
        self._GT = np.ascontiguousarray(self._G_hat.T)
        self.set_gbar(self._gbar)

    def set_gbar(self, gbar) -> None:
        """Use diag(Gbar) = gbar (6) of (7) from the next call on (the QP's scaling stays the one of
        the Gbar it was built with: it does not change the minimiser)."""
        gbar = self._gbar = np.asarray(gbar, float)
        q2, u2, G_hat, n = self._q2, self._u2, self._G_hat, self.n
        kH, kg = self.qp._kH, self.qp._kg
        Gf, Gtau = G_hat[:3], G_hat[3:]
        C = kH * (Gtau.T @ ((q2[3:] * gbar[3:] ** 2)[:, None] * Gtau))
        C[np.diag_indices(n)] += kH * u2
        B = self._B
        for c, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            O = np.outer(Gf[a], Gf[b])
            B[:, c] = (O if a == b else O + O.T).ravel()
        B[:, 6] = C.ravel()
        self._d = tuple((kH * q2[:3] * gbar[:3] ** 2).tolist())
        self._c = tuple((2.0 * kg * q2 * gbar).tolist())

    def __call__(self, R, x2dot0, nu, u0, lo=None, hi=None) -> tuple:
        """R: 9 floats (row-major), x2dot0, nu: 6 floats, u0: n floats.

        lo, hi: n floats (Hz^2), per-rotor bounds on u = u0 + du inside [u_min, u_max] that
        replace the box (17) (the ESC's slew bound, inner loop option qp_slew_box); None: (17).
        Returns (u* list, status, iterations, dual_residual, polished, method, message).
        """
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        d0, d1, d2 = self._d
        m = self._m
        m[0] = d0 * r00 * r00 + d1 * r10 * r10 + d2 * r20 * r20
        m[1] = d0 * r01 * r01 + d1 * r11 * r11 + d2 * r21 * r21
        m[2] = d0 * r02 * r02 + d1 * r12 * r12 + d2 * r22 * r22
        m[3] = d0 * r00 * r01 + d1 * r10 * r11 + d2 * r20 * r21
        m[4] = d0 * r00 * r02 + d1 * r10 * r12 + d2 * r20 * r22
        m[5] = d0 * r01 * r02 + d1 * r11 * r12 + d2 * r21 * r22
        P = self._P
        np.dot(self._B, m, out=self._Pflat)
        c0, c1, c2, c3, c4, c5 = self._c
        e0 = c0 * (x2dot0[0] - nu[0])
        e1 = c1 * (x2dot0[1] - nu[1])
        e2 = c2 * (x2dot0[2] - nu[2])
        w = self._w
        w[0] = r00 * e0 + r10 * e1 + r20 * e2
        w[1] = r01 * e0 + r11 * e1 + r21 * e2
        w[2] = r02 * e0 + r12 * e1 + r22 * e2
        w[3] = c3 * (x2dot0[3] - nu[3])
        w[4] = c4 * (x2dot0[4] - nu[4])
        w[5] = c5 * (x2dot0[5] - nu[5])
        q = self._GT.dot(w)
        inv_s, umin, umax = self.inv_s, self.u_min, self.u_max
        if lo is None:
            lz = [(umin - c) * inv_s for c in u0]
            uz = [(umax - c) * inv_s for c in u0]
        else:
            lz = [(a - c) * inv_s for a, c in zip(lo, u0)]
            uz = [(b - c) * inv_s for b, c in zip(hi, u0)]
        z, status, it, _, dual, polished, method, msg = self.qp.solve_scaled(P, q, lz, uz)
        s = self.s
        return [c + s * zi for c, zi in zip(u0, z)], status, it, dual, polished, method, msg


__all__ = ["none", "tdc", "indi", "qp_scale", "TdcQp"]
