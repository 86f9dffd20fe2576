"""The inner-loop laws of Sec. IV as pure functions over explicit arrays.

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
no c_f): Gbar absorbs c_f/m and c_f J^-1 (gbar_fz = 6e-4 vs c_f/m = 3.3e-4 N/Hz^2/kg).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from proxsuite import proxqp

QP_NOT_USED, QP_SOLVED, QP_MAX_ITER, QP_FAILED = 0, 1, 2, 3


# --------------------------------------------------------------------------- gains
def tdc_gain_matrix(gbar: np.ndarray, R: np.ndarray, G_hat: np.ndarray) -> np.ndarray:
    """G~ = Gbar Rbar Ghat of (7) (6 x n); gbar = diag(Gbar) (6)."""
    Gt = np.empty_like(G_hat)
    Gt[:3] = gbar[:3, None] * (R @ G_hat[:3])
    Gt[3:] = gbar[3:, None] * G_hat[3:]
    return Gt


def tdc_gain_pinv(gbar: np.ndarray, R: np.ndarray, G_hat_pinv: np.ndarray) -> np.ndarray:
    """G~^+ = Ghat^+ Rbar^T Gbar^-1 (n x 6).

    Exact because Gbar Rbar is invertible and Ghat has full row rank (fully actuated).
    """
    Minv = np.zeros((6, 6))
    Minv[:3, :3] = R.T / gbar[None, :3]          # R^T diag(1/gbar_f)
    Minv[3:, 3:] = np.diag(1.0 / gbar[3:])
    return G_hat_pinv @ Minv


def indi_gain_matrix(M_hat: np.ndarray, cf_hat: float, R: np.ndarray, G_hat: np.ndarray) -> np.ndarray:
    """G~(x0) = M^-1 c_f Rbar Ghat of (13): the nominal model's own input gain (6 x n)."""
    Rbar = np.eye(6)
    Rbar[:3, :3] = R
    return np.linalg.solve(M_hat, cf_hat * (Rbar @ G_hat))


def indi_gain_pinv(M_hat: np.ndarray, cf_hat: float, R: np.ndarray, G_hat_pinv: np.ndarray) -> np.ndarray:
    """G~(x0)^+ = Ghat^+ Rbar^T M / c_f (n x 6), exact as for `tdc_gain_pinv`."""
    RbarT_M = M_hat.copy()
    RbarT_M[:3, :] = R.T @ M_hat[:3, :]
    return G_hat_pinv @ (RbarT_M / cf_hat)


# --------------------------------------------------------------------------- laws
def law_none(u_ref: np.ndarray) -> np.ndarray:
    """The interpolated NMPC input goes straight to the motors (the paper's 'NMPC' column)."""
    return np.array(u_ref, dtype=float)


def law_incremental(u0: np.ndarray, x2dot0: np.ndarray, nu: np.ndarray, G_pinv: np.ndarray) -> np.ndarray:
    """u = u0 + G^+ (nu - x2dot_0): (11) with G^+ = G~^+, (13) with G^+ = G~(x0)^+.

    No bounds, no anti-windup: whatever leaves [u_min, u_max] is cut by the motors.
    """
    return u0 + G_pinv @ (nu - x2dot0)


def qp_matrices(G_tilde: np.ndarray, q2: np.ndarray, u2: np.ndarray,
                x2dot0: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H and g of (16) for (15): cost du^T H du + g^T du (+ const) == (14a)."""
    QG = q2[:, None] * G_tilde
    H = G_tilde.T @ QG
    H.flat[::H.shape[0] + 1] += u2
    g = QG.T @ (2.0 * (x2dot0 - nu))
    return H, g


def qp_bounds(u0: np.ndarray, u_min, u_max) -> tuple[np.ndarray, np.ndarray]:
    """Box (17) on du: u_min - u0 <= du <= u_max - u0."""
    return u_min - u0, u_max - u0


# --------------------------------------------------------------------------- the QP
@dataclasses.dataclass(frozen=True)
class QpSettings:
    eps_abs: float = 1e-6
    eps_rel: float = 0.0
    max_iter: int = 50
    initial_guess: str = "cold"       # cold | warm
    reset_proximal: bool = True
    check_duality_gap: bool = False
    polish: bool = True
    polish_max_iter: int = 12
    skip_unconstrained: bool = True   # exact shortcut: the unconstrained minimiser is inside the box


@dataclasses.dataclass
class QpResult:
    du: np.ndarray
    status: int                # QP_SOLVED | QP_MAX_ITER | QP_FAILED
    iterations: int            # ProxQP iterations
    primal_residual: float     # max violation of the box, unscaled Hz^2
    dual_residual: float       # inf-norm of the KKT stationarity residual, scaled problem
    polished: bool             # the answer passed the exact active-set KKT check
    method: str = "proxqp"     # proxqp | proxqp+polish | unconstrained
    message: str = ""


class BoxQp:
    """ProxQP (dense, box constraints) for (15)-(17), initialised once, updated every tick.

    Scaling: du = s z with s = (u_max - u_min) / 2, so the box on z is O(1); the
    objective is divided by c (constant, from H at level attitude) so P = 2 s^2 H / c
    has O(1) entries.  Neither changes the minimiser.  `polish` then finds the exact
    minimiser: the active set read off ProxQP's answer is refined by primal-dual active
    set steps (Hintermueller-Ito-Kunisch) until the KKT conditions hold to round-off;
    if that fails the (clipped) ProxQP answer is kept and reported.
    """

    def __init__(self, n: int, u_range: float, h_scale: float, settings: QpSettings = QpSettings()):
        if not (u_range > 0.0 and h_scale > 0.0):
            raise ValueError("BoxQp needs u_range > 0 and h_scale > 0")
        self.n = n
        self.settings = settings
        self.s = 0.5 * u_range
        self.c = h_scale * self.s * self.s
        self._kH = 2.0 * self.s * self.s / self.c          # P = kH * H
        self._kg = self.s / self.c                          # q = kg * g
        qp = proxqp.dense.QP(n, 0, 0, True)
        st = qp.settings
        st.eps_abs = settings.eps_abs
        st.eps_rel = settings.eps_rel
        st.max_iter = settings.max_iter
        st.check_duality_gap = settings.check_duality_gap
        st.compute_timings = False
        st.verbose = False
        st.initial_guess = (proxqp.WARM_START_WITH_PREVIOUS_RESULT if settings.initial_guess == "warm"
                            else proxqp.NO_INITIAL_GUESS)
        self._rho = st.default_rho
        self._mu_in = st.default_mu_in
        one = np.ones(n)
        qp.init(H=np.eye(n), g=np.zeros(n), A=None, b=None, C=None, l=None, u=None,
                l_box=-one, u_box=one)
        self.qp = qp
        self._status_ok = proxqp.PROXQP_SOLVED
        self._status_maxit = proxqp.PROXQP_MAX_ITER_REACHED

    def solve(self, H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QpResult:
        """du* of (15)-(17) (Hz^2)."""
        st = self.settings
        if st.skip_unconstrained:
            # (15) without (17): 2 H du = -g.  Inside the box it satisfies the KKT conditions of
            # (15)-(17) with zero multipliers, i.e. it IS the constrained minimiser (H > 0).
            du = np.linalg.solve(H, -0.5 * g)
            if ((du > lo) & (du < hi)).all():
                return QpResult(du=du, status=QP_SOLVED, iterations=0, primal_residual=0.0,
                                dual_residual=0.0, polished=True, method="unconstrained")
        P = self._kH * H
        q = self._kg * g
        inv_s = 1.0 / self.s
        lz = lo * inv_s
        uz = hi * inv_s
        qp = self.qp
        if st.reset_proximal:
            qp.update(H=P, g=q, l_box=lz, u_box=uz, rho=self._rho, mu_in=self._mu_in)
        else:
            qp.update(H=P, g=q, l_box=lz, u_box=uz)
        qp.solve()
        res = qp.results
        info = res.info
        it = int(info.iter)
        z = res.x
        msg = ""
        if info.status == self._status_ok:
            status = QP_SOLVED
        elif info.status == self._status_maxit:
            status = QP_MAX_ITER
            msg = "ProxQP: max iterations"
        else:
            status = QP_FAILED
            msg = f"ProxQP: {info.status.name}"
        if not np.isfinite(z).all():
            z = np.zeros(self.n)
            status = QP_FAILED
            msg = "ProxQP returned non-finite x"
        primal = float(max(0.0, (z - uz).max(), (lz - z).max())) * self.s
        z = np.minimum(np.maximum(z, lz), uz)          # the box holds on every tick
        polished = False
        method = "proxqp"
        if st.polish:
            zp = polish_box_qp(P, q, lz, uz, z, st.polish_max_iter)
            if zp is not None:
                z = zp
                polished = True
                method = "proxqp+polish"
                if status != QP_SOLVED:
                    msg += "; exact active-set solution used"
        dual = float(np.abs(_projected_gradient(P @ z + q, z, lz, uz)).max())
        return QpResult(du=self.s * z, status=status, iterations=it, primal_residual=primal,
                        dual_residual=dual, polished=polished, method=method, message=msg)


def _projected_gradient(grad, z, lz, uz, tol=1e-12):
    """KKT stationarity residual of a box QP: gradient components not blocked by an active bound."""
    r = grad.copy()
    r[((z <= lz + tol) & (grad > 0.0)) | ((z >= uz - tol) & (grad < 0.0))] = 0.0
    return r


_EYE = {}


def polish_box_qp(P, q, lz, uz, z, max_iter: int = 12):
    """Exact minimiser of 1/2 z^T P z + q^T z on lz <= z <= uz, started from z.

    Primal-dual active set iterations (Hintermueller, Ito, Kunisch 2003, c = 1) seeded
    by z and its multiplier estimate.  Each iteration solves the KKT system of the
    current active set (active rows replaced by z_i = bound_i).  Returns the minimiser
    once the KKT conditions hold to round-off, or None if they do not within max_iter
    iterations (or the active set cycles).
    """
    n = z.size
    eye = _EYE.get(n)
    if eye is None:
        eye = _EYE[n] = np.eye(n)
    lam = -(P @ z + q)                 # multiplier estimate: lam = lam_hi - lam_lo
    tol = 1e-10 * (1.0 + float(np.abs(q).max()) + float(np.abs(P).max()))
    slack = 1e-12 * (1.0 + np.abs(uz) + np.abs(lz))
    prev = None
    for _ in range(max_iter + 1):
        hi = lam + (z - uz) > 0.0
        lo = (lam + (z - lz) < 0.0) & ~hi
        act = hi | lo
        zA = np.where(hi, uz, np.where(lo, lz, 0.0))
        K = np.where(act[:, None] | act[None, :], eye, P)
        rhs = np.where(act, zA, -q - P @ zA)
        zn = np.linalg.solve(K, rhs)
        lam = -(P @ zn + q)
        lam[~act] = 0.0
        if ((zn >= lz - slack).all() and (zn <= uz + slack).all()
                and (lam[hi] >= -tol).all() and (lam[lo] <= tol).all()):
            return np.minimum(np.maximum(zn, lz), uz)
        key = (hi.tobytes(), lo.tobytes())
        if key == prev:
            return None
        prev = key
        z = zn
    return None


def law_tdcqp(qp: BoxQp, G_tilde, q2, u2, u0, x2dot0, nu, u_min, u_max) -> tuple[np.ndarray, QpResult]:
    """TDC-QP: u* = u0 + du* (18), du* from (15)-(17)."""
    H, g = qp_matrices(G_tilde, q2, u2, x2dot0, nu)
    lo, hi = qp_bounds(u0, u_min, u_max)
    r = qp.solve(H, g, lo, hi)
    return u0 + r.du, r


__all__ = ["QP_NOT_USED", "QP_SOLVED", "QP_MAX_ITER", "QP_FAILED", "tdc_gain_matrix", "tdc_gain_pinv",
           "indi_gain_matrix", "indi_gain_pinv", "law_none", "law_incremental", "qp_matrices",
           "qp_bounds", "QpSettings", "QpResult", "BoxQp", "polish_box_qp", "law_tdcqp"]
