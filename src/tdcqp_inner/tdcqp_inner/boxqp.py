"""The box-constrained QP solver of TDC-QP (15)-(17), ROS-free: `BoxQp` (ProxQP, dense, box
constraints, initialised once and updated every tick), the exact polish of its answer
(primal-dual active-set steps until the KKT conditions hold to round-off) and the shortcuts
that skip ProxQP where they are exact (the unconstrained minimiser inside the box; the last
tick's active set, verified).  tdcqp_inner.laws.TdcQp poses the QP; this module solves it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from proxsuite import proxqp
from scipy.linalg import lapack as _lapack

_dposv = _lapack.dposv          # P x = b for SPD P (Cholesky), no numpy-gufunc overhead

QP_NOT_USED, QP_SOLVED, QP_MAX_ITER, QP_FAILED = 0, 1, 2, 3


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
            r = polish_box_qp(Pl, ql, lz, uz, z, st.polish_max_iter, P,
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


def _unrolled_spd_solver(k: int):
    """x with P[F, F] x = b for systems of size k (P symmetric positive definite: lists; F: k
    indices), by Cholesky, written out as straight-line code; None if P[F, F] is not
    numerically positive definite.

    The active-set steps solve systems of size 1..n every tick, and at these sizes Python's
    loop and indexing overhead is most of the cost.  Checked bit for bit against the
    Cholesky loops of tests/support/oracles.py (the same operations in the same order).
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
    exec("\n".join(src), ns)        # noqa: S102  (generated here, no input)
    return ns[f"solve{k}"]


_SPD_SOLVERS = {k: _unrolled_spd_solver(k) for k in range(1, 9)}


def _spd_solve(P, F, b):
    """x with P[F, F] x = b (P symmetric positive definite: lists; F: indices), by Cholesky.

    None if P[F, F] is not numerically positive definite.
    """
    f = _SPD_SOLVERS.get(len(F))
    if f is None:                               # more than 8 rotors: generated once
        f = _SPD_SOLVERS[len(F)] = _unrolled_spd_solver(len(F))
    return f(P, F, b)


def polish_box_qp(P, q, lz, uz, z, max_iter: int = 12, Pa=None, pmax=None):
    """Exact minimiser of 1/2 z^T P z + q^T z on lz <= z <= uz, started from z (lists of floats).

    Primal-dual active set iterations (Hintermueller, Ito, Kunisch 2003, c = 1) seeded
    by z and its multiplier estimate.  Each iteration solves the KKT system of the
    current active set (the active components at their bounds, the free ones from the
    reduced system P_FF z_F = -q_F - P_FA z_A).  Returns (z*, gradient P z* + q, active set)
    once the KKT conditions hold to round-off, or None if they do not within max_iter
    iterations (or the active set cycles).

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


__all__ = ["QP_NOT_USED", "QP_SOLVED", "QP_MAX_ITER", "QP_FAILED", "QpSettings", "QpResult", "BoxQp",
           "polish_box_qp"]
