#!/usr/bin/env python3
"""The QP study of the inner loop (tdcqp_inner): the settings in config/inner.yaml and why.

    tools/run python bench/bench_inner.py [--qp-ticks 20000]      (the installed packages)

The QPs (15)-(17) of a saturated flight (tdcqp bench's, tdcqp_bench.bench.INNER_FLIGHTS)
are recorded and re-solved by ProxQP with several settings; prints iterations (first / last
10 % of the run), max error against the exact solution (active-set, verified KKT) and solve
time.  The compute time per tick of each mode, unsaturated and saturated, with and without
the warm active set, is `tdcqp bench --sections inner` (this script's timing part before).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from proxsuite import proxqp

from tdcqp_bench.bench import fly_inner_raw
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import laws
from tdcqp_inner.params import default_inner_params


def record_qps(seconds: float, **overrides):
    """tdcqp bench's saturated flight (tdcqp_bench.bench.fly_inner_raw), recording (H, g, lo, hi)
    of every QP the loop poses (it poses the scaled form); and whether the flight crashed."""
    problems = []

    def spy_on(loop):
        bq = loop.qp
        orig = bq.solve_scaled

        def spy(P, q, lz, uz):
            problems.append((P / bq._kH, q / bq._kg, np.array(lz) * bq.s, np.array(uz) * bq.s))
            return orig(P, q, lz, uz)
        bq.solve_scaled = spy
    r = fly_inner_raw("tdcqp", "saturated", seconds, loop_hook=spy_on, **overrides)
    return problems, r["crashed"]


def exact_solution(H, g, lo, hi):
    """Reference minimiser of (15)-(17): bounded least squares (scipy BVLS, an exact active-set method)."""
    import scipy.optimize
    L = np.linalg.cholesky(H)
    b = -np.linalg.solve(L, 0.5 * g)
    return scipy.optimize.lsq_linear(L.T, b, bounds=(lo, hi), method="bvls", tol=1e-14).x


def qp_study(n_ticks: int):
    print(f"\n== QP study: {n_ticks} recorded QPs of a saturated flight, re-solved with ProxQP ==")
    seconds = max(1.0, n_ticks / 1000.0)
    problems, crashed = record_qps(seconds, qp_skip_unconstrained=False)
    probs = problems[:n_ticks]
    exact = [exact_solution(*p) for p in probs]
    ok = [i for i, e in enumerate(exact) if e is not None]
    n_act = np.mean([np.sum((np.abs(exact[i] - probs[i][2]) < 1e-9) | (np.abs(exact[i] - probs[i][3]) < 1e-9))
                     for i in ok])
    print(f"{len(probs)} QPs, BVLS reference for {len(ok)}; mean active bounds {n_act:.2f}; "
          f"flight crashed: {crashed}")
    veh = load_vehicle()
    u_range = veh.u_max - veh.u_min
    p = default_inner_params()
    h_scale = laws.qp_scale(p.effective_gbar(), veh.allocation_matrix(), p.q2, p.u2)
    variants = [
        ("unscaled, warm, eps 1e-9 (no polish)", None, dict(initial_guess="warm", reset_proximal=False, polish=False)),
        ("scaled, warm, eps 1e-9 (no polish)", "s", dict(initial_guess="warm", reset_proximal=False, polish=False)),
        ("scaled, warm + prox reset, 1e-9", "s", dict(initial_guess="warm", reset_proximal=True, polish=False)),
        ("scaled, cold, eps 1e-9 (no polish)", "s", dict(initial_guess="cold", reset_proximal=False, polish=False)),
        ("scaled, cold + prox reset, 1e-9", "s", dict(initial_guess="cold", reset_proximal=True, polish=False)),
        ("scaled, cold + reset, 1e-6 + polish", "s", dict(initial_guess="cold", reset_proximal=True, polish=True,
                                                   eps_abs=1e-6)),
        ("scaled, cold + reset, 1e-4 + polish [yaml]", "s", dict(initial_guess="cold", reset_proximal=True, polish=True,
                                                          eps_abs=1e-4)),
        ("scaled, cold + reset, 1e-2 + polish", "s", dict(initial_guess="cold", reset_proximal=True, polish=True,
                                                   eps_abs=1e-2)),
        ("scaled, cold + reset, 1e-9 + polish", "s", dict(initial_guess="cold", reset_proximal=True,
                                                           polish=True)),
    ]
    print(f"{'settings':44s} {'it first10%':>11s} {'it last10%':>10s} {'it max':>6s} {'max|du-du*|':>12s} "
          f"{'err last10%':>11s} {'not solved':>10s} {'solve us med/p99':>17s}")
    m = len(probs)
    for name, scaled, kw in variants:
        st = laws.QpSettings(**{"eps_abs": 1e-9, "skip_unconstrained": False, **kw})
        if scaled is None:
            solver = _UnscaledQp(veh.n_rotors, st)
        else:
            solver = laws.BoxQp(veh.n_rotors, u_range, h_scale, st)
        its = np.zeros(m)
        err = np.full(m, np.nan)
        times = np.zeros(m)
        bad = 0
        polished = 0
        for i, (H, g, lo, hi) in enumerate(probs):
            t0 = time.perf_counter()
            res = solver.solve(H, g, lo, hi)
            times[i] = time.perf_counter() - t0
            its[i] = res.iterations
            bad += res.status != laws.QP_SOLVED
            polished += res.polished
            if exact[i] is not None:
                err[i] = np.max(np.abs(res.du - exact[i]))
        k = max(1, m // 10)
        print(f"{name:44s} {its[:k].mean():11.2f} {its[-k:].mean():10.2f} {int(its.max()):6d} "
              f"{np.nanmax(err):12.3e} {np.nanmax(err[-k:]):11.3e} {bad:10d} "
              f"{np.median(times) * 1e6:8.1f}/{np.percentile(times, 99) * 1e6:7.1f}"
              + (f"  polished {polished / m:.4f}" if st.polish else ""))
    print("(du in Hz^2; u ranges over [%.0f, %.0f] Hz^2)" % (veh.u_min, veh.u_max))


class _UnscaledQp:
    """ProxQP on (15)-(17) as printed (P = 2H, q = g, box on du in Hz^2), for comparison."""

    def __init__(self, n, st: laws.QpSettings):
        qp = proxqp.dense.QP(n, 0, 0, True)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = st.eps_abs, st.eps_rel, st.max_iter
        qp.settings.initial_guess = (proxqp.WARM_START_WITH_PREVIOUS_RESULT if st.initial_guess == "warm"
                                     else proxqp.NO_INITIAL_GUESS)
        qp.settings.check_duality_gap = False
        qp.init(H=np.eye(n), g=np.zeros(n), A=None, b=None, C=None, l=None, u=None,
                l_box=-np.ones(n), u_box=np.ones(n))
        self.qp = qp

    def solve(self, H, g, lo, hi):
        self.qp.update(H=2.0 * H, g=g, l_box=lo, u_box=hi)
        self.qp.solve()
        r = self.qp.results
        du = np.clip(r.x, lo, hi)
        status = laws.QP_SOLVED if r.info.status == proxqp.PROXQP_SOLVED else laws.QP_MAX_ITER
        return laws.QpResult(du=du, status=status, iterations=int(r.info.iter), primal_residual=0.0,
                             dual_residual=0.0, polished=False)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--qp-ticks", type=int, default=20000, help="QPs in the QP study")
    qp_study(ap.parse_args().qp_ticks)


if __name__ == "__main__":
    main()
