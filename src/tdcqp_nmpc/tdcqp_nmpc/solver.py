"""The NMPC solver: real-time iteration (RTI) and converged modes for the OCP of ocp.py.

RTI (solver.mode: rti), as acados' SQP_RTI: per call one Gauss-Newton SQP step.
  1. warm start: the previous iterate shifted by the elapsed time (linear interpolation
     in node time, the last node extrapolated), node 0 replaced by the measured state;
  2. linearise at that point: one compiled casadi function returns the whole QP in the
     deltas z = [ds_0, dx_1, ds_1, ..., dx_{N-1}, ds_{N-1}, dx_N] (dx_0 = 0 is eliminated):
       min 1/2 z'Hz + g'z,  H = 2 J'WJ (Gauss-Newton), g = 2 J'W r,
       s.t. A_k dx_k + B_k ds_k - dx_{k+1} = x_{k+1} - F(x_k, s_k),  s_min <= s + ds <= s_max;
  3. solve it with HPIPM's Riccati-based interior point with the stage structure
     (nx = [0, 13, ..., 13], nu = [n_p, ..., n_p, 0]) through casadi's conic interface;
  4. take the full step.
The QP-data function is generated as C and compiled once into a shared library kept in a
cache directory under a key that hashes the generated source (which embeds the nominal
vehicle, N and dt), the compiler and its flags: a second construction loads it
without compiling.

Converged (solver.mode: converged): the same NLP solved to tolerance by ipopt (exact
Hessian, MUMPS) or fatrop, warm started the same way: the reference for tests.

Rejoin (rejoin.py): back after a gap in the solves with the estimate far from the reference,
the reference tracked is one from the estimate back onto the trajectory (Nmpc._check_rejoin).

Inputs reported are in Hz^2 and always inside [u_min, u_max]: the QP's bounds hold to
its tolerance, and the reported inputs are clipped on top of it (the clip amount is
recorded in `stats['bound_violation']`).  On failure the horizon is a bounded fallback
(the shifted previous horizon, or hover) with status STATUS_FAILED.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from tdcqp_core.horizon import (STATUS_FAILED, STATUS_INVALID_INPUT, STATUS_MAX_ITERATIONS, STATUS_OK,
                                Horizon, max_tilt)
from tdcqp_core.trajectories import DesiredState, hover_trajectory
from tdcqp_core.vehicle import Vehicle
from tdcqp_nmpc.ocp import NR, Ocp
from tdcqp_nmpc.params import NmpcParams
from tdcqp_nmpc.rejoin import Rejoin, RejoinLimits

CODE_VERSION = "tdcqp_nmpc-qp-1"


# ======================================================================================
# Generated code, cached on disk
# ======================================================================================
class CodeCache:
    """Compile casadi Functions to shared libraries in a directory, keyed by their source.

    `load(fun)` generates C for `fun`, hashes it together with the compiler command, and
    loads <dir>/<name>_<hash>.so if present; else compiles it first (atomically, so
    concurrent processes are safe).  `last_compiled` tells whether the last load compiled.
    """

    def __init__(self, directory: Path, compiler: str = "gcc", flags=("-O2",)):
        self.dir = Path(directory)
        self.compiler = compiler
        self.flags = tuple(flags)
        self.last_compiled = False
        self.last_path: Path | None = None

    def load(self, fun: ca.Function) -> ca.Function:
        name = fun.name()
        cg = ca.CodeGenerator(name + ".c", {"with_header": False})
        cg.add(fun)
        src = cg.dump()
        key = hashlib.sha256("\n".join([CODE_VERSION, ca.__version__, self.compiler, *self.flags, src])
                             .encode()).hexdigest()[:16]
        so = self.dir / f"{name}_{key}.so"
        self.last_path = so
        self.last_compiled = False
        if not so.exists():
            self.dir.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=self.dir) as tmp:
                c_file = Path(tmp) / f"{name}.c"
                c_file.write_text(src)
                tmp_so = Path(tmp) / f"{name}.so"
                cmd = [self.compiler, *self.flags, "-fPIC", "-shared", str(c_file), "-o", str(tmp_so), "-lm"]
                try:
                    subprocess.run(cmd, check=True, capture_output=True, text=True)
                except FileNotFoundError as e:
                    raise RuntimeError(f"codegen.compiler {self.compiler!r} not found; set codegen.enabled: "
                                       f"false to run without generated code") from e
                except subprocess.CalledProcessError as e:
                    raise RuntimeError(f"compiling {name} failed: {' '.join(cmd)}\n{e.stderr[-2000:]}") from e
                os.replace(tmp_so, so)
            self.last_compiled = True
        return ca.external(name, str(so))


# ======================================================================================
# The RTI QP
# ======================================================================================
def build_qp_data(ocp: Ocp) -> ca.Function:
    """qp_data(X, S, Xd, Sd, W, WN, K) -> (H, g, A, b, lbz, ubz, cost): the RTI QP at (X, S).

    X (nx, N+1) with X[:, 0] = measured state, S (nu, N) scaled inputs, Xd (nx, N+1) and
    Sd (nu, N) references, W (12+nu) stage weights, WN (12) terminal weights, K (nu) the rotors'
    effectiveness of the model (ocp.py; ones: (2)).
    """
    nx, nu, N = ocp.nx, ocp.nu, ocp.N
    x = ca.SX.sym("x", nx)
    s = ca.SX.sym("s", nu)
    xn = ca.SX.sym("xn", nx)
    xd = ca.SX.sym("xd", nx)
    sd = ca.SX.sym("sd", nu)
    w = ca.SX.sym("w", NR + nu)
    kr = ca.SX.sym("k", nu)
    xs = ca.vertcat(x, s)
    x_next = ocp.F(x, s, kr)
    r = ocp.residual(x, s, xd, sd)
    J = ca.jacobian(r, xs)
    WJ = ca.diag(w) @ J
    stage = ca.Function(
        "stage", [x, s, xn, xd, sd, w, kr],
        [x_next - xn, ca.jacobian(x_next, x), ca.jacobian(x_next, s),
         2 * J.T @ WJ, 2 * J.T @ (w * r), ca.dot(r, w * r)],
        ["x", "s", "xn", "xd", "sd", "w", "k"], ["d", "A", "B", "H", "g", "c"])
    wN = ca.SX.sym("wN", NR)
    rN = ocp.residual_N(x, xd)
    JN = ca.jacobian(rN, x)
    terminal = ca.Function("terminal", [x, xd, wN],
                           [2 * JN.T @ ca.diag(wN) @ JN, 2 * JN.T @ (wN * rN), ca.dot(rN, wN * rN)],
                           ["x", "xd", "wN"], ["H", "g", "c"])

    X = ca.MX.sym("X", nx, N + 1)
    S = ca.MX.sym("S", nu, N)
    Xd = ca.MX.sym("Xd", nx, N + 1)
    Sd = ca.MX.sym("Sd", nu, N)
    W = ca.MX.sym("W", NR + nu)
    WN = ca.MX.sym("WN", NR)
    K = ca.MX.sym("K", nu)
    st = stage.map(N)(X[:, :N], S, X[:, 1:], Xd[:, :N], Sd, ca.repmat(W, 1, N), ca.repmat(K, 1, N))
    d, Aall, Ball, Hall, gall, call = st
    HN, gN, cN = terminal(X[:, N], Xd[:, N], WN)
    nz = nx + nu

    def blk(M, k, width):
        return M[:, k * width:(k + 1) * width]

    # z = [s_0 | x_1 s_1 | ... | x_{N-1} s_{N-1} | x_N]
    widths = [nu] + [nz] * (N - 1) + [nx]
    H_blocks = [blk(Hall, 0, nz)[nx:, nx:]] + [blk(Hall, k, nz) for k in range(1, N)] + [HN]
    H = ca.diagcat(*H_blocks)
    g = ca.vertcat(blk(gall, 0, 1)[nx:], *[blk(gall, k, 1) for k in range(1, N)], gN)
    eye = ca.MX(-ca.DM.eye(nx))
    rows = []
    for k in range(N):
        row = [ca.MX(nx, wd) for wd in widths]
        Ak, Bk = blk(Aall, k, nx), blk(Ball, k, nu)
        if k == 0:
            row[0] = Bk
        else:
            row[k] = ca.horzcat(Ak, Bk)
        if k + 1 < N:
            row[k + 1] = ca.horzcat(eye, ca.MX(nx, nu))
        else:
            row[k + 1] = eye
        rows.append(row)
    A = ca.blockcat(rows)
    b = -ca.vec(d)
    inf = ca.inf * ca.DM.ones(nx)
    lbz = [ocp.s_min - S[:, 0]]
    ubz = [ocp.s_max - S[:, 0]]
    for k in range(1, N):
        lbz += [-inf, ocp.s_min - S[:, k]]
        ubz += [inf, ocp.s_max - S[:, k]]
    lbz.append(-inf)
    ubz.append(inf)
    cost = ca.sum2(call) + cN
    return ca.Function("tdcqp_nmpc_qp_data", [X, S, Xd, Sd, W, WN, K],
                       [H, g, A, b, ca.vertcat(*lbz), ca.vertcat(*ubz), cost],
                       ["X", "S", "Xd", "Sd", "W", "WN", "K"], ["H", "g", "A", "b", "lbz", "ubz", "cost"])


def qp_layout(N: int, nx: int, nu: int):
    """Index arrays of z: states (N, nx) for nodes 1..N, inputs (N, nu) for nodes 0..N-1."""
    ix = np.zeros((N, nx), dtype=int)
    iu = np.zeros((N, nu), dtype=int)
    iu[0] = np.arange(nu)
    off = nu
    for k in range(1, N):
        ix[k - 1] = off + np.arange(nx)
        iu[k] = off + nx + np.arange(nu)
        off += nx + nu
    ix[N - 1] = off + np.arange(nx)
    return ix, iu


def make_qp_solver(ocp: Ocp, H_sp: ca.Sparsity, A_sp: ca.Sparsity, params: NmpcParams) -> ca.Function:
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    common = {"error_on_fail": False}
    if params.qp_solver == "hpipm":
        opts = dict(common, N=N, nx=[0] + [nx] * N, nu=[nu] * N + [0], ng=[0] * (N + 1),
                    hpipm={"mode": params.hpipm_mode, "iter_max": params.qp_max_iter,
                           "res_g_max": params.qp_tol, "res_b_max": params.qp_tol,
                           "res_d_max": params.qp_tol, "res_m_max": params.qp_tol})
    elif params.qp_solver == "qrqp":
        opts = dict(common, max_iter=params.qp_max_iter, print_iter=False, print_header=False,
                    constr_viol_tol=params.qp_tol, dual_inf_tol=params.qp_tol)
    else:  # osqp
        opts = dict(common, osqp={"verbose": False, "eps_abs": params.qp_tol, "eps_rel": params.qp_tol,
                                  "max_iter": max(params.qp_max_iter, 4000), "polish": True})
    return ca.conic("nmpc_qp", params.qp_solver, {"h": H_sp, "a": A_sp}, opts)


# ======================================================================================
# The converged NLP
# ======================================================================================
def build_nlp(ocp: Ocp, params: NmpcParams):
    """The NLP (3) over w = [x_0, s_0, x_1, ..., s_{N-1}, x_N] for ipopt / fatrop.

    Parameters p = [x_hat, vec(Xd), vec(Sd), W, WN, K]; constraints, stage by stage:
    [x_0 - x_hat] then x_{k+1} - F(x_k, s_k) (all equalities); s bounds as variable bounds.
    """
    nx, nu, N = ocp.nx, ocp.nu, ocp.N
    xs = [ca.MX.sym(f"x{k}", nx) for k in range(N + 1)]
    ss = [ca.MX.sym(f"s{k}", nu) for k in range(N)]
    x_hat = ca.MX.sym("x_hat", nx)
    Xd = ca.MX.sym("Xd", nx, N + 1)
    Sd = ca.MX.sym("Sd", nu, N)
    W = ca.MX.sym("W", NR + nu)
    WN = ca.MX.sym("WN", NR)
    K = ca.MX.sym("K", nu)
    w, g, J = [], [xs[0] - x_hat], 0
    for k in range(N):
        w += [xs[k], ss[k]]
        r = ocp.residual(xs[k], ss[k], Xd[:, k], Sd[:, k])
        J += ca.dot(r, W * r)
        g.append(xs[k + 1] - ocp.F(xs[k], ss[k], K))
    w.append(xs[N])
    rN = ocp.residual_N(xs[N], Xd[:, N])
    J += ca.dot(rN, WN * rN)
    p = ca.vertcat(x_hat, ca.vec(Xd), ca.vec(Sd), W, WN, K)
    nlp = {"x": ca.vertcat(*w), "p": p, "f": J, "g": ca.vertcat(*g)}
    if params.converged_solver == "ipopt":
        opts = {"expand": True, "print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": params.converged_tol,
                          "constr_viol_tol": params.converged_tol, "max_iter": params.converged_max_iter,
                          "mu_strategy": "adaptive", "warm_start_init_point": "yes",
                          "warm_start_bound_push": 1e-8, "warm_start_mult_bound_push": 1e-8}}
    else:
        opts = {"expand": True, "print_time": False, "error_on_fail": False,
                "structure_detection": "auto", "debug": False,
                "equality": [True] * int(nlp["g"].numel()),
                "fatrop": {"print_level": 0, "tol": params.converged_tol, "max_iter": params.converged_max_iter}}
    solver = ca.nlpsol("nmpc_nlp", params.converged_solver, nlp, opts)
    # layout of w
    ix = np.zeros((N + 1, nx), dtype=int)
    iu = np.zeros((N, nu), dtype=int)
    off = 0
    for k in range(N):
        ix[k] = off + np.arange(nx)
        iu[k] = off + nx + np.arange(nu)
        off += nx + nu
    ix[N] = off + np.arange(nx)
    lbw = np.full(off + nx, -np.inf)
    ubw = np.full(off + nx, np.inf)
    lbw[iu] = np.broadcast_to(ocp.s_min, (N, nu))
    ubw[iu] = np.broadcast_to(ocp.s_max, (N, nu))
    return solver, ix, iu, lbw, ubw


# ======================================================================================
# The controller
# ======================================================================================
def _normalize_quaternions(X: np.ndarray) -> None:
    n = np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    X[:, 3:7] /= np.where(n > 1e-9, n, 1.0)


class Nmpc:
    """NMPC of Sec. III on the nominal vehicle; ROS-free.

    nmpc = Nmpc(vehicle_nominal, params)     # builds / loads generated code
    nmpc.set_trajectory(traj)                # a tdcqp_core.trajectories trajectory
    h = nmpc.solve(t, x0)                    # Horizon; inputs in Hz^2, always in bounds
    nmpc.reference_at(t) -> DesiredState
    nmpc.rejoin, nmpc.rejoins                # the rejoin reference running (rejoin.py), how many
    """

    def __init__(self, vehicle_nominal: Vehicle, params: NmpcParams):
        t_start = time.perf_counter()
        self.params = params
        self.vehicle = vehicle_nominal
        self.ocp = ocp = Ocp(vehicle_nominal, params.N, params.dt, params.input_share, params.rotor_effectiveness)
        self.N, self.nx, self.nu, self.dt = ocp.N, ocp.nx, ocp.nu, ocp.dt
        self.u_min, self.u_max, self.u_hover = ocp.u_min, ocp.u_max, ocp.u_hover
        self.W = ocp.weights(params.Q_diag, params.U_diag(ocp.nu))
        self.WN = params.terminal_scale * params.Q_diag
        self.Sd = np.tile(ocp.s_of_u(ocp.u_hover)[:, None], (1, self.N))  # u_d = u_hover
        self.rotor_effectiveness = np.ones(ocp.nu)   # k of the model (ocp.py): (2) until set
        self.mode = params.mode
        self.compiled = False
        self.cache_path = None
        if self.mode == "rti":
            f = build_qp_data(ocp)
            if params.codegen:
                cache = CodeCache(params.resolved_cache_dir(), params.compiler, params.compiler_flags)
                f = cache.load(f)
                self.compiled = cache.last_compiled
                self.cache_path = cache.last_path
            self._qp_data = f
            self._H_sp = f.sparsity_out(0)
            self._A_sp = f.sparsity_out(2)
            self._qp = make_qp_solver(ocp, self._H_sp, self._A_sp, params)
            self._ix, self._iu = qp_layout(self.N, self.nx, self.nu)
            self._bind_buffers()
        else:
            self._nlp, self._wx, self._wu, self._lbw, self._ubw = build_nlp(ocp, params)
            self._lam_g = None
        self.trajectory = None
        self.rejoin_limits = RejoinLimits(params.rejoin_gap, params.rejoin_window, params.rejoin_distance,
                                          params.rejoin_speed, params.rejoin_accel, params.rejoin_time_min,
                                          params.rejoin_time_max, math.radians(params.rejoin_tilt))
        self.rejoin: Rejoin | None = None    # the reference back onto the trajectory, while one runs
        self._gap_end = -math.inf            # the first solve after the last gap in the solves
        self._gap = math.inf                 # s, the length of that gap
        self.rejoins = 0
        self.reset()
        self.construction_time = time.perf_counter() - t_start
        self.stats: dict = {}

    # --- public API ----------------------------------------------------------------
    def set_trajectory(self, traj) -> None:
        """Track `traj` (anything with sample_array(ts) -> (P, V, A) and sample(t))."""
        self.trajectory = traj
        self.rejoin = None

    def reference_at(self, t: float) -> DesiredState:
        """The desired state the NMPC tracks at time t."""
        if self.trajectory is None:
            return DesiredState(np.zeros(3), np.zeros(3), np.zeros(3))
        return self.trajectory.sample(t)

    def set_weights(self, params: NmpcParams) -> None:
        """Use the weights of `params` (Q, U, terminal scale of (3a)) from the next solve on
        (a runtime `ros2 param set`; everything else of `params` is read-only while running)."""
        self.W[:] = self.ocp.weights(params.Q_diag, params.U_diag(self.nu))
        self.WN[:] = params.terminal_scale * params.Q_diag
        if self.mode == "rti":
            self._qd_in[4][:] = self.W
            self._qd_in[5][:] = self.WN
        self.params = params

    def set_rotor_effectiveness(self, k) -> None:
        """Plan with each rotor's effectiveness k (n_p; ones: (2)) from the next solve on (the option
        reach.rotor_effectiveness: the inner loop's estimate of the vehicle's; ValueError without it)."""
        if not self.ocp.rotor_effectiveness:
            raise ValueError("this NMPC was built without reach.rotor_effectiveness: its model has k = 1")
        self.rotor_effectiveness[:] = k
        if self.mode == "rti":
            self._qd_in[6][:] = self.rotor_effectiveness

    def reset(self) -> None:
        """Forget the warm start (the next solve starts from hover at the measured state)."""
        self._X = None   # (N+1, nx) current iterate
        self._S = None   # (N, nu) scaled inputs
        self._t = None
        self._failures = 0
        if self.mode == "converged":
            self._lam_g = None

    def solve(self, t: float, x0: np.ndarray) -> Horizon:
        """One NMPC step at time t from state x0 = [p, q(wxyz), v, omega]."""
        tic = time.perf_counter()
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        t = float(t)
        why = self._check_input(t, x0)
        if why:
            return self._fallback(t, x0, tic, STATUS_INVALID_INPUT, why)
        x0 = x0.copy()
        x0[3:7] /= np.linalg.norm(x0[3:7])
        if self.trajectory is None:
            self.trajectory = hover_trajectory(x0[0:3].copy())
        first = self._X is None or self._failures >= self.params.max_failures
        if not first:
            tau = (t - self._t) / self.dt
            if not (0.0 <= tau <= self.N):
                first = True
        if first:
            X = np.tile(x0, (self.N + 1, 1))
            S = self.Sd.T.copy()
            iterations = self.params.initial_iterations
            self._lam_g = None
        else:
            X, S = self._shifted(tau)
            if float(np.dot(X[0, 3:7], x0[3:7])) < 0.0:
                x0[3:7] = -x0[3:7]  # same attitude, keep the warm start's hemisphere
            iterations = 1
        X[0] = x0
        lim = self.rejoin_limits
        if (t - self._t > lim.gap) if self._t is not None else (t > lim.window):
            self._gap_end = t      # back after a gap in the solves, or started (again) in flight
            self._gap = t - self._t if self._t is not None else math.inf
        after_gap = t - self._gap_end <= lim.window
        self._check_rejoin(t, x0, after_gap)
        ok, status, msg, Xs, Ss, cost, it = self._iterate(x0, X, S, self._reference(t), iterations)
        if ok and self._check_plan_tilt(t, x0, Xs, after_gap):
            ok, status, msg, Xs, Ss, cost, it = self._iterate(x0, X, S, self._reference(t), iterations)
        X, S = Xs, Ss
        if not ok:
            self._failures += 1
            Xs, Ss = (self._shifted(tau) if (self._X is not None and not first) else
                      (np.tile(x0, (self.N + 1, 1)), self.Sd.T.copy()))
            return self._fallback(t, x0, tic, STATUS_FAILED, msg, Xs, Ss)
        self._failures = 0
        _normalize_quaternions(X)
        X[0] = x0
        self._X, self._S, self._t = X, S, t
        u = self.ocp.u_of_s(S)
        u_clip = np.clip(u, self.u_min, self.u_max)
        self.stats["bound_violation"] = float(np.max(np.abs(u - u_clip)))
        h = Horizon(t0=t, dt=self.dt, states=X.copy(), inputs=u_clip, status=status, status_message=msg,
                    cost=float(cost), solve_time=time.perf_counter() - tic, iterations=it)
        return h

    # --- internals -----------------------------------------------------------------
    def _check_input(self, t, x0) -> str:
        if x0.shape != (self.nx,):
            return f"x0 has shape {x0.shape}, need ({self.nx},)"
        if not math.isfinite(t):
            return f"t = {t} is not finite"
        if not np.all(np.isfinite(x0)):
            return "x0 contains NaN or Inf"
        qn = float(np.linalg.norm(x0[3:7]))
        if not 0.5 < qn < 1.5:
            return f"x0 quaternion norm {qn:.3g} is not ~1"
        return ""

    def _check_rejoin(self, t: float, x0: np.ndarray, after_gap: bool) -> None:
        """Within rejoin_window of a gap in the solves (none for more than rejoin_gap: the NMPC
        was lost, the inner loop's failsafe may be braking; or a first solve, after reset() or a
        restart, later than rejoin_window into the flight) or during a rejoin: start (or
        re-plan) one when the estimate is more than rejoin_distance from the reference tracked
        now, or its velocity more than rejoin_speed from the reference's while that velocity
        difference does not close the distance ((p - p_d) . (v - v_d) >= 0: a vehicle braked or
        held behind a reference that runs on); end it once it has merged into the trajectory
        (rejoin.py).  A vehicle already closing in is left to the NMPC: after a 0.5 s link outage
        in S4 (realtime, two hosts) one 0.1 m behind, catching up at 0.9 m/s, started a rejoin
        that braked it to rest and took it 4.5 m off the trajectory.  Tracking without a gap
        never starts one: an error grown under a running NMPC (an inner law losing the vehicle)
        is its own to correct."""
        if self.rejoin is not None and self.rejoin.done(t):
            self.rejoin = None
        lim = self.rejoin_limits
        if lim.distance <= 0.0 or not (after_gap or self.rejoin is not None):
            return
        ref = self.rejoin if self.rejoin is not None else self.trajectory
        P, V, _ = ref.sample_array(np.array([t]))
        dp, dv = x0[0:3] - P[0], x0[7:10] - V[0]
        if (float(np.linalg.norm(dp)) > lim.distance
                or (float(np.linalg.norm(dv)) > lim.speed and float(dp @ dv) >= 0.0)):
            self.rejoin = Rejoin(self.trajectory, t, x0[0:3], x0[7:10], lim)
            self.rejoins += 1

    def _check_plan_tilt(self, t: float, x0: np.ndarray, X: np.ndarray, after_gap: bool) -> bool:
        """Within rejoin_window of a gap in the solves no longer than the horizon (N dt: the inner
        loop may have followed the last horizon through it rather than braked) and outside a
        rejoin: a plan tilting more than rejoin_tilt (nodes 1..N; 0 = off) starts a rejoin from the
        state that follows the mission (rejoin.py), and the solve is done again on it (True).
        After a longer gap the failsafe has braked: the distance and speed criteria decide.

        The vehicle need not be far for the NMPC's catch-up to be steep: in S4 after a 0.5 s
        stall or link outage at 15.9 s, the inner loop had followed the last horizon to 8 cm and
        0.26 m/s behind the chirp at its turn (a_d 5.6 m/s^2), and the plan (converged or RTI
        alike) tilted 36-38 deg, then 46; the vehicle, with its two unmodelled masses and often at
        a rotor bound, rolled to 42-58 deg in realtime, and in one of 7 flights over two hosts
        lost 128 deg of yaw and sank to 0.24 m."""
        lim = self.rejoin_limits
        if (lim.tilt <= 0.0 or lim.distance <= 0.0 or not after_gap or self.rejoin is not None
                or self._gap > self.N * self.dt):
            return False
        tilt = max_tilt(X[1:])
        if tilt <= lim.tilt:
            return False
        self.rejoin = Rejoin(self.trajectory, t, x0[0:3], x0[7:10], lim, follows=True, why=f"the plan tilts "
                             f"{math.degrees(tilt):.0f} deg > rejoin.tilt {math.degrees(lim.tilt):.0f} deg")
        self.rejoins += 1
        return True

    def _iterate(self, x0, X, S, Xd, iterations):
        """One solve from the warm start (X, S) towards Xd: RTI steps or the converged NLP."""
        if self.mode == "rti":
            return self._rti(X, S, Xd, iterations)
        return self._converged(x0, X, S, Xd)

    def _reference(self, t: float) -> np.ndarray:
        ts = t + self.dt * np.arange(self.N + 1)
        P, V, _ = (self.rejoin if self.rejoin is not None else self.trajectory).sample_array(ts)
        Xd = np.zeros((self.N + 1, self.nx))
        Xd[:, 0:3] = P
        Xd[:, 3] = 1.0          # desired attitude: identity
        Xd[:, 7:10] = V         # desired rates: zero
        return Xd

    def _shifted(self, tau: float):
        """Previous iterate re-sampled at t + k dt (node time k + tau), last node extrapolated."""
        N = self.N
        Xe = np.vstack([self._X, 2 * self._X[-1] - self._X[-2]])
        Se = np.vstack([self._S, self._S[-1:]])
        pos = np.arange(N + 1) + tau
        i0 = np.minimum(np.floor(pos).astype(int), N)
        f = (pos - i0)[:, None]
        X = (1 - f) * Xe[i0] + f * Xe[i0 + 1]
        pos_u = pos[:N]
        j0 = np.minimum(np.floor(pos_u).astype(int), N - 1)
        fu = np.clip(pos_u - j0, 0.0, 1.0)[:, None]
        S = (1 - fu) * Se[j0] + fu * Se[j0 + 1]
        _normalize_quaternions(X)
        return X, S

    def _bind_buffers(self):
        """Zero-copy evaluation: numpy arrays bound to the functions' inputs and outputs.

        qp_data's outputs are the QP solver's inputs, so no numpy <-> DM conversion happens
        per call (a conversion costs ~40 us per argument; the whole QP-data call ~40 us)."""
        f, q = self._qp_data, self._qp
        self._qd_in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._qd_out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._qd_in[3][:] = self.Sd.T.reshape(-1)
        self._qd_in[4][:] = self.W
        self._qd_in[5][:] = self.WN
        self._qd_in[6][:] = self.rotor_effectiveness
        self._qd_buf, self._qd_eval = f.buffer()
        for i, a in enumerate(self._qd_in):
            self._qd_buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._qd_out):
            self._qd_buf.set_res(i, memoryview(a))
        H, g, A, b, lbz, ubz, _ = self._qd_out
        bound = {"h": H, "g": g, "a": A, "lba": b, "uba": b, "lbx": lbz, "ubx": ubz}
        self._qp_in = [bound.get(name, np.zeros(q.nnz_in(i))) for i, name in enumerate(q.name_in())]
        self._qp_out = [np.zeros(q.nnz_out(i)) for i in range(q.n_out())]
        self._qp_buf, self._qp_eval = q.buffer()
        self._qp_views = ([memoryview(a) for a in self._qp_in], [memoryview(a) for a in self._qp_out])
        self._qp_rebind()

    def _qp_rebind(self):
        # The conic's buffer must be re-bound before every evaluation: evaluating a bound
        # buffer repeatedly was observed to solve a stale QP (casadi 3.8.2, hpipm).
        buf = self._qp_buf
        for i, a in enumerate(self._qp_views[0]):
            buf.set_arg(i, a)
        for i, a in enumerate(self._qp_views[1]):
            buf.set_res(i, a)

    def _rti(self, X, S, Xd, iterations):
        status, msg, cost, qp_iters = STATUS_OK, "", 0.0, 0
        x_in, s_in, xd_in = self._qd_in[0], self._qd_in[1], self._qd_in[2]
        xd_in[:] = Xd.reshape(-1)
        name = self.params.qp_solver
        st = {}
        for _ in range(iterations):
            x_in[:] = X.reshape(-1)
            s_in[:] = S.reshape(-1)
            self._qd_eval()
            self._qp_rebind()
            self._qp_eval()
            st = self._qp_buf.stats()
            z = self._qp_out[0]
            qp_iters += int(st.get("iter_count", 0) or 0)
            if not np.all(np.isfinite(z)):
                return False, STATUS_FAILED, f"QP ({name}) returned NaN: {st.get('return_status', '?')}", \
                    X, S, 0.0, qp_iters
            if not st.get("success", False):
                rs = str(st.get("unified_return_status", st.get("return_status", "?")))
                if "MAX_ITER" in rs.upper() or "iter" in rs.lower():
                    status, msg = STATUS_MAX_ITERATIONS, f"QP ({name}): {rs}"
                else:
                    return False, STATUS_FAILED, f"QP ({name}) failed: {rs}", X, S, 0.0, qp_iters
            X = X.copy()
            S = S + z[self._iu]
            X[1:] += z[self._ix]
            cost = float(self._qd_out[6][0]) + float(self._qp_out[1][0])
        self.stats = {"qp_iterations": qp_iters, "qp_status": str(st.get("return_status", ""))}
        return True, status, msg, X, S, cost, iterations

    def _converged(self, x0, X, S, Xd):
        nlp = self._nlp
        w0 = np.zeros(self._lbw.size)
        w0[self._wx] = X
        w0[self._wu] = np.clip(S, self.ocp.s_min, self.ocp.s_max)
        # vec() of the (nx, N+1) / (nu, N) parameters is node after node
        p = np.concatenate([x0, Xd.reshape(-1), self.Sd.T.reshape(-1), self.W, self.WN, self.rotor_effectiveness])
        args = dict(x0=w0, p=p, lbx=self._lbw, ubx=self._ubw, lbg=0.0, ubg=0.0)
        if self._lam_g is not None:
            args.update(lam_g0=self._lam_g, lam_x0=self._lam_x)
        sol = nlp(**args)
        st = nlp.stats()
        w = np.asarray(sol["x"]).reshape(-1)
        rs = str(st.get("return_status", "?"))
        it = int(st.get("iter_count", 0) or 0)
        self.stats = {"nlp_iterations": it, "nlp_status": rs}
        if not np.all(np.isfinite(w)):
            return False, STATUS_FAILED, f"NLP ({self.params.converged_solver}) returned NaN: {rs}", X, S, 0.0, it
        status, msg = STATUS_OK, ""
        if not st.get("success", False):
            if "maximum" in rs.lower() or "max_iter" in rs.lower() or "iter" in rs.lower():
                status, msg = STATUS_MAX_ITERATIONS, f"NLP: {rs}"
            else:
                return False, STATUS_FAILED, f"NLP ({self.params.converged_solver}) failed: {rs}", X, S, 0.0, it
        self._lam_g = np.asarray(sol["lam_g"]).reshape(-1)
        self._lam_x = np.asarray(sol["lam_x"]).reshape(-1)
        X = w[self._wx].copy()
        S = w[self._wu].copy()
        self.raw_solution = (X.copy(), S.copy())
        return True, status, msg, X, S, float(sol["f"]), it

    def _fallback(self, t, x0, tic, status, why, X=None, S=None) -> Horizon:
        """A bounded horizon when the solver cannot be trusted: shifted previous or hover."""
        if X is None:
            if self._X is not None and self._t is not None and 0.0 <= (t - self._t) / self.dt <= self.N:
                X, S = self._shifted((t - self._t) / self.dt)
            else:
                xh = x0.copy() if (x0.shape == (self.nx,) and np.all(np.isfinite(x0))) else \
                    (self._X[0].copy() if self._X is not None else np.r_[np.zeros(3), 1.0, np.zeros(9)])
                qn = np.linalg.norm(xh[3:7])
                xh[3:7] = xh[3:7] / qn if 0.5 < qn < 1.5 else [1.0, 0.0, 0.0, 0.0]
                X, S = np.tile(xh, (self.N + 1, 1)), self.Sd.T.copy()
        X = X.copy()
        if x0.shape == (self.nx,) and np.all(np.isfinite(x0)) and 0.5 < np.linalg.norm(x0[3:7]) < 1.5:
            X[0] = x0
        _normalize_quaternions(X)
        u = np.clip(self.ocp.u_of_s(S), self.u_min, self.u_max)
        t0 = t if math.isfinite(t) else (self._t if self._t is not None else 0.0)
        return Horizon(t0=t0, dt=self.dt, states=X, inputs=u, status=status, status_message=why,
                       cost=float("nan"), solve_time=time.perf_counter() - tic, iterations=0)


def first_nodes(h: Horizon, k: int) -> Horizon:
    """h with nodes 0..k-1 only (k >= 2; 0 or k > N: h itself): what nmpc_node publishes with
    horizon.nodes_sent on a thin link (docs/two-machines.md "A thin link")."""
    if not k or k >= h.states.shape[0]:
        return h
    k = max(2, int(k))
    return dataclasses.replace(h, states=h.states[:k], inputs=h.inputs[:k - 1])


__all__ = ["Nmpc", "CodeCache", "build_qp_data", "build_nlp", "qp_layout", "first_nodes"]
