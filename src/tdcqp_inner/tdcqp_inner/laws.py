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
import math

import numpy as np
from proxsuite import proxqp
from scipy.linalg import lapack as _lapack

_dposv = _lapack.dposv          # P x = b for SPD P (Cholesky), no numpy-gufunc overhead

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
    eps_abs: float = 1e-4
    eps_rel: float = 0.0
    max_iter: int = 50
    initial_guess: str = "cold"       # cold | warm
    reset_proximal: bool = True
    check_duality_gap: bool = False
    polish: bool = True
    polish_max_iter: int = 12
    skip_unconstrained: bool = True   # exact shortcut: the unconstrained minimiser is inside the box
    # exact shortcut for saturated flight: primal-dual active-set steps seeded by the previous
    # tick's active set, accepted only if the KKT conditions hold (then ProxQP is not called;
    # method 'active_set'); ProxQP + polish otherwise.  See BoxQp; the node turns it on
    # (inner.yaml qp_warm_active_set).
    warm_active_set: bool = False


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

    `warm_active_set` (the inner loop's default, qp_warm_active_set): the active set of one tick is usually that of the
    previous one (a rotor stays at its limit for many ms), so after a tick with a bound active
    the same primal-dual active set steps are tried first, from that active set; when they end
    on a point that passes the same exact KKT check, it is THE minimiser (strictly convex QP)
    and ProxQP is not called (method 'active_set', 0 iterations; 'unconstrained' if the steps
    end with no bound active); otherwise ProxQP + polish as above.  After a tick without an
    active bound the unconstrained shortcut comes first, as without the option.  The answer is
    the same to round-off (bit-identical on the recorded ticks of bench/), the QP's cost in
    saturated flight about half.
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
        self._side = None      # active set of the last exact answer (warm_active_set)

    def solve(self, H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QpResult:
        """du* of (15)-(17) (Hz^2)."""
        inv_s = 1.0 / self.s
        P = np.ascontiguousarray(self._kH * H, dtype=float)
        q = np.ascontiguousarray(self._kg * g, dtype=float)
        lz = (np.asarray(lo, float) * inv_s).tolist()
        uz = (np.asarray(hi, float) * inv_s).tolist()
        z, status, it, primal, dual, polished, method, msg = self.solve_scaled(P, q, lz, uz)
        return QpResult(du=self.s * np.array(z), status=status, iterations=it, primal_residual=primal,
                        dual_residual=dual, polished=polished, method=method, message=msg)

    def solve_scaled(self, P: np.ndarray, q: np.ndarray, lz: list, uz: list) -> tuple:
        """The scaled problem min 1/2 z^T P z + q^T z, lz <= z <= uz (du = s z, P = kH H, q = kg g).

        P: (n, n) C-contiguous array, q: (n) array, lz/uz: lists of floats.  Returns the tuple
        (z list, status, iterations, primal_residual [Hz^2], dual_residual, polished, method,
        message): the fields of QpResult without building it (the per-tick path).
        """
        st = self.settings
        warm = st.warm_active_set and self._side is not None    # a bound was active on the last tick
        if st.skip_unconstrained and not warm:
            # (15) without (17): P z = -q.  Inside the box it satisfies the KKT conditions of
            # (15)-(17) with zero multipliers, i.e. it IS the constrained minimiser (H > 0).
            _, x, info = _dposv(P, q)
            if info == 0:
                zu = [-c for c in x.tolist()]
            else:                                    # not positive definite to round-off
                zu = np.linalg.solve(P, -q).tolist()
            inside = True
            for zi, li, ui in zip(zu, lz, uz):
                if not li < zi < ui:
                    inside = False
                    break
            if inside:
                self._side = None
                return zu, QP_SOLVED, 0, 0.0, 0.0, True, "unconstrained", ""
        if st.warm_active_set:
            n = self.n
            Pl = P.tolist()
            ql = q.tolist()
            side0 = self._side or (0,) * n
            r = _pdas(Pl, ql, lz, uz, None, None, list(side0), st.polish_max_iter, P.dot,
                      1e-10 * (1.0 + max(max(ql), -min(ql)) + max([Pl[i][i] for i in range(n)])))
            if r is not None:
                z, grad, side = r
                dual = _projected_gradient_max(grad, z, lz, uz)
                if any(side):
                    self._side = side
                    return z, QP_SOLVED, 0, 0.0, dual, True, "active_set", ""
                # every component free and the KKT conditions hold: the unconstrained minimiser
                self._side = None
                return z, QP_SOLVED, 0, 0.0, dual, True, "unconstrained", ""
            self._side = None
        qp = self.qp
        lza = np.array(lz)
        uza = np.array(uz)
        if st.reset_proximal:
            qp.update(H=P, g=q, l_box=lza, u_box=uza, rho=self._rho, mu_in=self._mu_in)
        else:
            qp.update(H=P, g=q, l_box=lza, u_box=uza)
        qp.solve()
        res = qp.results
        info = res.info
        it = info.iter
        z = res.x.tolist()
        msg = ""
        ist = info.status
        if ist == self._status_ok:
            status = QP_SOLVED
        elif ist == self._status_maxit:
            status = QP_MAX_ITER
            msg = "ProxQP: max iterations"
        else:
            status = QP_FAILED
            msg = f"ProxQP: {ist.name}"
        if not math.isfinite(sum(z)) and not all(map(math.isfinite, z)):
            z = [0.0] * self.n
            status = QP_FAILED
            msg = "ProxQP returned non-finite x"
        viol = 0.0
        zc = []
        for zi, li, ui in zip(z, lz, uz):       # max violation of the box, then the box holds
            d = zi - ui
            if d > viol:
                viol = d
            d = li - zi
            if d > viol:
                viol = d
            zc.append(ui if zi > ui else (li if zi < li else zi))
        primal = viol * self.s
        z = zc
        polished = False
        method = "proxqp"
        Pl = P.tolist()
        ql = q.tolist()
        grad = None
        if st.polish:
            r = _polish_lists(Pl, ql, lz, uz, z, st.polish_max_iter, P,
                              max([Pl[i][i] for i in range(self.n)]))   # P = kH H: SPD
            if r is not None:
                z, grad, self._side = r
                polished = True
                method = "proxqp+polish"
                if status != QP_SOLVED:
                    msg += "; exact active-set solution used"
        if grad is None:
            grad = [gi + qi for gi, qi in zip(P.dot(z).tolist(), ql)]
        dual = _projected_gradient_max(grad, z, lz, uz)
        return z, status, it, primal, dual, polished, method, msg


def _projected_gradient_max(grad, z, lz, uz, tol=1e-12) -> float:
    """max |KKT stationarity residual| of a box QP: gradient components not blocked by an active bound."""
    m = 0.0
    for gi, zi, li, ui in zip(grad, z, lz, uz):
        if (zi <= li + tol and gi > 0.0) or (zi >= ui - tol and gi < 0.0):
            continue
        a = gi if gi >= 0.0 else -gi
        if a > m:
            m = a
    return m


def _projected_gradient(grad, z, lz, uz, tol=1e-12):
    """KKT stationarity residual of a box QP: gradient components not blocked by an active bound."""
    r = grad.copy()
    r[((z <= lz + tol) & (grad > 0.0)) | ((z >= uz - tol) & (grad < 0.0))] = 0.0
    return r


def _spd_solve_loops(P, F, b):
    """x with P[F, F] x = b (P symmetric positive definite: lists; F: indices), by Cholesky.

    None if P[F, F] is not numerically positive definite.  Generic form (any size).
    """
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


def _unrolled_spd_solver(k: int):
    """`_spd_solve_loops` for systems of size k, written out as straight-line code.

    The same operations in the same order as the loops (bit-identical results); the
    active-set steps solve systems of size 1..n every tick, and at these sizes Python's
    loop and indexing overhead is most of the cost.
    """
    L = lambda i, j: f"l{i}_{j}"  # noqa: E731
    src = [f"def solve{k}(P, F, b):"]
    src.append("    " + "".join(f"f{i}, " for i in range(k)) + "= F")
    src.append("    " + "".join(f"b{i}, " for i in range(k)) + "= b")
    for i in range(k):
        src.append(f"    r{i} = P[f{i}]")
    for a in range(k):
        for c in range(a):
            expr = f"r{a}[f{c}]" + "".join(f" - {L(a, m)} * {L(c, m)}" for m in range(c))
            src.append(f"    {L(a, c)} = ({expr}) / {L(c, c)}")
        expr = f"r{a}[f{a}]" + "".join(f" - {L(a, m)} * {L(a, m)}" for m in range(a))
        src.append(f"    d = {expr}")
        src.append("    if not d > 0.0:")
        src.append("        return None")
        src.append(f"    {L(a, a)} = sqrt(d)")
    for a in range(k):
        expr = f"b{a}" + "".join(f" - {L(a, m)} * y{m}" for m in range(a))
        src.append(f"    y{a} = ({expr}) / {L(a, a)}")
    for a in range(k - 1, -1, -1):
        expr = f"y{a}" + "".join(f" - {L(m, a)} * x{m}" for m in range(a + 1, k))
        src.append(f"    x{a} = ({expr}) / {L(a, a)}")
    src.append("    return [" + ", ".join(f"x{i}" for i in range(k)) + "]")
    ns = {"sqrt": math.sqrt}
    exec("\n".join(src), ns)        # noqa: S102  (generated from the loops above, no input)
    return ns[f"solve{k}"]


_SPD_SOLVERS = {k: _unrolled_spd_solver(k) for k in range(1, 9)}


def _spd_solve(P, F, b):
    """x with P[F, F] x = b (P symmetric positive definite: lists; F: indices), by Cholesky.

    None if P[F, F] is not numerically positive definite.
    """
    f = _SPD_SOLVERS.get(len(F))
    return f(P, F, b) if f is not None else _spd_solve_loops(P, F, b)


def polish_box_qp(P, q, lz, uz, z, max_iter: int = 12):
    """Exact minimiser of 1/2 z^T P z + q^T z on lz <= z <= uz, started from z.

    Primal-dual active set iterations (Hintermueller, Ito, Kunisch 2003, c = 1) seeded
    by z and its multiplier estimate.  Each iteration solves the KKT system of the
    current active set (the active components at their bounds, the free ones from the
    reduced system P_FF z_F = -q_F - P_FA z_A).  Returns the minimiser once the KKT
    conditions hold to round-off, or None if they do not within max_iter iterations (or
    the active set cycles).
    """
    tl = lambda x: np.asarray(x, float).tolist()  # noqa: E731
    r = _polish_lists(tl(P), tl(q), tl(lz), tl(uz), tl(z), max_iter)
    return None if r is None else np.array(r[0])


def _polish_lists(P, q, lz, uz, z, max_iter, Pa=None, pmax=None):
    """`polish_box_qp` on lists of floats; returns (z*, gradient P z* + q, active set) or None.

    Pa: P as an (n, n) array (the matrix-vector products are numpy's), made if None.
    pmax: max |P_ij| (scale of the multiplier tolerance), computed if None; for a
    symmetric positive definite P it is max P_ii, which the per-tick path passes.
    """
    if Pa is None:
        Pa = np.array(P, dtype=float)
    if pmax is None:
        pmax = max(max(map(max, P)), -min(map(min, P)))
    dot = Pa.dot
    lam = [-(gi + qi) for gi, qi in zip(dot(z).tolist(), q)]   # multiplier estimate: lam_hi - lam_lo
    tol = 1e-10 * (1.0 + max(max(q), -min(q)) + pmax)
    return _pdas(P, q, lz, uz, z, lam, None, max_iter, dot, tol)


def _pdas(P, q, lz, uz, z, lam, side, max_iter, dot, tol):
    """Primal-dual active set iterations of `polish_box_qp`, from (z, lam) or, if `side` is given
    (+1 upper, -1 lower, 0 free per component), from that active set.  Returns (z*, P z* + q,
    active set as a tuple) once the KKT conditions hold to round-off (tol on the multipliers),
    None if not within max_iter iterations or if the active set cycles."""
    n = len(q)
    rng = range(n)
    prev = None
    for _ in range(max_iter + 1):
        if side is None:
            # active set: +1 at the upper bound (lam + (z - uz) > 0), -1 at the lower one, 0 free
            side = []
            zn = []
            for li, zi, lo, up in zip(lam, z, lz, uz):
                if li + (zi - up) > 0.0:
                    side.append(1)
                    zn.append(up)
                elif li + (zi - lo) < 0.0:
                    side.append(-1)
                    zn.append(lo)
                else:
                    side.append(0)
                    zn.append(0.0)
        else:
            zn = [uz[i] if si == 1 else (lz[i] if si == -1 else 0.0) for i, si in enumerate(side)]
        F = [i for i in rng if not side[i]]
        if F:
            # the free components from P_FF z_F = -q_F - P_FA z_A
            act = [i for i in rng if side[i]]
            rhs = []
            for i in F:
                Pi = P[i]
                v = -q[i]
                for j in act:
                    v -= Pi[j] * zn[j]
                rhs.append(v)
            x = _spd_solve(P, F, rhs)
            if x is None:
                try:
                    x = np.linalg.solve(np.array([[P[i][j] for j in F] for i in F]), np.array(rhs)).tolist()
                except np.linalg.LinAlgError:
                    return None
            for i, xi in zip(F, x):
                zn[i] = xi
        grad = [gi + qi for gi, qi in zip(dot(zn).tolist(), q)]
        ok = True
        for zi, si, gi, lo, up in zip(zn, side, grad, lz, uz):
            # z in the box to round-off, multipliers (-grad on the active set) of the right sign
            sl = 1e-12 * (1.0 + abs(up) + abs(lo))
            if (not (zi >= lo - sl and zi <= up + sl)
                    or (si == 1 and not -gi >= -tol) or (si == -1 and not -gi <= tol)):
                ok = False
                break
        if ok:
            zc = [up if zi > up else (lo if zi < lo else zi) for zi, lo, up in zip(zn, lz, uz)]
            if zc != zn:
                grad = [gi + qi for gi, qi in zip(dot(zc).tolist(), q)]
            return zc, grad, tuple(side)
        if side == prev:
            return None
        prev = side
        z = zn
        lam = [-gi if si else 0.0 for gi, si in zip(grad, side)]
        side = None
    return None


def law_tdcqp(qp: BoxQp, G_tilde, q2, u2, u0, x2dot0, nu, u_min, u_max) -> tuple[np.ndarray, QpResult]:
    """TDC-QP: u* = u0 + du* (18), du* from (15)-(17)."""
    H, g = qp_matrices(G_tilde, q2, u2, x2dot0, nu)
    lo, hi = qp_bounds(u0, u_min, u_max)
    r = qp.solve(H, g, lo, hi)
    return u0 + r.du, r


class TdcQpTick:
    """(15)-(18) for the per-tick pipeline, without forming G~, H or g as separate arrays.

    Same equations as `law_tdcqp`, in BoxQp's scaled variables (P = kH H, q = kg g):
      P = kH (Ghat^T Rbar^T Gbar Q2 Gbar Rbar Ghat + U2) = C + sum_{a<=b} M_ab B_ab,
          M = R^T diag(kH q2_f gbar_f^2) R (3 x 3 symmetric, 6 entries), B_ab constant
          (Ghat_f[a]^T Ghat_f[b] + transpose), C = kH (Ghat_t^T diag(q2_t gbar_t^2) Ghat_t + U2):
          one 36 x 7 matrix-vector product per tick;
      q = kg 2 G~^T Q2 (x2dot_0 - nu) = Ghat^T [R^T (c_f e_f); c_t e_t], c = 2 kg q2 gbar;
      box (17) / s.  Equal to `law_tdcqp` to round-off (checked in a test).
    """

    def __init__(self, qp: BoxQp, gbar, G_hat, q2, u2, u_min, u_max):
        gbar = np.asarray(gbar, float)
        G_hat = np.asarray(G_hat, float)
        q2 = np.asarray(q2, float)
        u2 = np.asarray(u2, float)
        n = G_hat.shape[1]
        self.qp = qp
        self.n = n
        kH, kg = qp._kH, qp._kg
        self.s = qp.s
        self.inv_s = 1.0 / qp.s
        Gf, Gtau = G_hat[:3], G_hat[3:]
        C = kH * (Gtau.T @ ((q2[3:] * gbar[3:] ** 2)[:, None] * Gtau))
        C[np.diag_indices(n)] += kH * u2
        B = np.empty((n * n, 7))
        for c, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            O = np.outer(Gf[a], Gf[b])
            B[:, c] = (O if a == b else O + O.T).ravel()
        B[:, 6] = C.ravel()
        self._B = B
        self._m = np.zeros(7)
        self._m[6] = 1.0
        self._Pflat = np.empty(n * n)
        self._P = self._Pflat.reshape(n, n)
        self._d = tuple((kH * q2[:3] * gbar[:3] ** 2).tolist())
        self._c = tuple((2.0 * kg * q2 * gbar).tolist())
        self._GT = np.ascontiguousarray(G_hat.T)
        self._w = np.empty(6)
        self.u_min = float(u_min)
        self.u_max = float(u_max)

    def __call__(self, R, x2dot0, nu, u0) -> tuple:
        """R: 9 floats (row-major), x2dot0, nu: 6 floats, u0: n floats.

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
        lz = [(umin - c) * inv_s for c in u0]
        uz = [(umax - c) * inv_s for c in u0]
        z, status, it, _, dual, polished, method, msg = self.qp.solve_scaled(P, q, lz, uz)
        s = self.s
        return [c + s * zi for c, zi in zip(u0, z)], status, it, dual, polished, method, msg


__all__ = ["QP_NOT_USED", "QP_SOLVED", "QP_MAX_ITER", "QP_FAILED", "tdc_gain_matrix", "tdc_gain_pinv",
           "indi_gain_matrix", "indi_gain_pinv", "law_none", "law_incremental", "qp_matrices",
           "qp_bounds", "QpSettings", "QpResult", "BoxQp", "polish_box_qp", "law_tdcqp", "TdcQpTick"]
