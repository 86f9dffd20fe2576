"""The inner-loop laws of Sec. IV: one kernel per equation, in the form the 1 kHz tick calls.

`none`, `tdc` (11) and `indi` (13) are pure functions of the tick's values and constant
matrices; `TdcQp` (14)-(18) is a callable that owns its QP solver (`BoxQp`: ProxQP, the
exact polish and the active-set shortcuts, whose state is the last active set).  Their
numpy forms, the oracles they are tested against, are tests/oracles.py.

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

import dataclasses
import math

import numpy as np
from proxsuite import proxqp
from scipy.linalg import lapack as _lapack

_dposv = _lapack.dposv          # P x = b for SPD P (Cholesky), no numpy-gufunc overhead

QP_NOT_USED, QP_SOLVED, QP_MAX_ITER, QP_FAILED = 0, 1, 2, 3


# --------------------------------------------------------------------------- laws
# Per tick: R is R(q) of the estimated attitude as 9 floats, row-major
# (quaternion.rotation_matrix_floats); x2dot0 and nu 6 floats; u0 the estimated applied
# input (n array, or n floats for TdcQp).  G~^+ = Ghat^+ Rbar^T W is applied as Rbar^T W
# on the 6-vector, then Ghat^+ (constant): exact because W Rbar is invertible and Ghat has
# full row rank (fully actuated).  The numpy forms of (7), (11), (13), (15)-(18) these are
# checked against are tests/oracles.py.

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
    Cholesky loops of tests/oracles.py (the same operations in the same order).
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
      box (17) / s.  Equal to the numpy form of (15)-(18) (tests/oracles.py) to round-off.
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

    def set_gbar(self, gbar) -> None:
        """Use diag(Gbar) = gbar (6) of (7) from the next call on (the QP's scaling stays the one of
        the Gbar it was built with: it does not change the minimiser)."""
        gbar = np.asarray(gbar, float)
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


__all__ = ["QP_NOT_USED", "QP_SOLVED", "QP_MAX_ITER", "QP_FAILED", "none", "tdc", "indi", "qp_scale",
           "QpSettings", "QpResult", "BoxQp", "polish_box_qp", "TdcQp"]
