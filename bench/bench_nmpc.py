#!/usr/bin/env python3
"""Benchmark of the NMPC (tdcqp_nmpc): solve time per call over a closed-loop chirp.

Plant: the nominal model (RK4 at 5 ms, zero-order hold of inputs[0] over 10 ms), NMPC at
100 Hz, chirp (19) with A = 1 m, f_m = 0.4 Hz, t_bar = 20 s (scenario 1).  Prints median,
p99 and max of Horizon.solve_time (the whole solve() call: reference sampling, warm
start, QP data, QP, packing) for RTI and converged mode, RTI by N (dt = 1 s / N), the
QP solver variants, and cold / warm construction time.

    tools/run python bench/bench_nmpc.py [--seconds 20] [--quick]      (the installed packages)

RTI and converged by N (10, 20, 40) are also in `tdcqp bench --sections nmpc`; the solver
variants and the construction times are here only.

    tools/run python bench/bench_nmpc.py --gaps [--seconds 8]

the same closed loop (RTI, N = 20) with a wait of 0-20 ms after each solve, slept or spun (a
loop on the clock: the CPU stays busy, touching no memory), the cases in turn, and each solve's CPU time (this
thread's): in the running graph a solve comes 10 ms after the last one (the solve is
~2x slower in the graph than back to back, on this 2-vCPU VM; the CPU time says that it is not
preemption).
"""
import argparse
import tempfile
import time

import numpy as np

from tdcqp_bench.bench import nmpc_closed_loop
from tdcqp_core.model import NominalModel
from tdcqp_core.trajectories import chirp_trajectory
from tdcqp_core.vehicle import load_vehicle
from tdcqp_nmpc.params import default_nmpc_params
from tdcqp_nmpc.solver import Nmpc


def run(nmpc, seconds, model, traj):
    """tdcqp bench's closed loop (tdcqp_bench.bench.nmpc_closed_loop): solve times [ms], rms, viol, fails."""
    r = nmpc_closed_loop(nmpc, seconds, model, traj)
    return r["ms"], r["rms_position_error_m"], r["bound_violation_hz2"], r["not_ok"]


def line(name, ms, rms, viol, fails):
    print(f"{name:34s} median {np.median(ms):7.3f}  p99 {np.percentile(ms, 99):7.3f}  max {ms.max():7.3f} ms"
          f"   |e_p| rms {rms * 1e3:6.2f} mm  bound viol {viol:.1e} Hz^2  non-OK {fails}")


def spun(ms):
    """A wait of `ms` ms on the clock, the CPU busy (no sleep, no memory touched)."""
    def wait():
        t_end = time.perf_counter() + ms * 1e-3
        while time.perf_counter() < t_end:
            pass
    return wait


def slept(ms):
    return lambda: time.sleep(ms * 1e-3)


def gaps(v, base, model, traj, seconds, rounds=4):
    """Solve time against the wait between two solves (module docstring): the cases in turn,
    `rounds` times over (the machine's speed drifts while it is shared: each case sees each
    part of the run), seconds / rounds of the closed loop each time."""
    nmpc = Nmpc(v, base)
    solve = nmpc.solve
    cpu = []

    def timed(t, x):
        c0 = time.thread_time()
        h = solve(t, x)
        cpu.append(time.thread_time() - c0)
        return h
    nmpc.solve = timed
    cases = [("back to back", None)] + [(f"spun {ms:g} ms", spun(ms)) for ms in (1, 4, 9, 20)] + \
        [(f"slept {ms:g} ms", slept(ms)) for ms in (1, 4, 9, 20)]
    wall, cpus = {name: [] for name, _ in cases}, {name: [] for name, _ in cases}
    for _ in range(rounds):
        for name, wait in cases:
            cpu.clear()
            wall[name].append(nmpc_closed_loop(nmpc, seconds / rounds, model, traj, between=wait)["ms"])
            cpus[name].append(np.asarray(cpu[1:]) * 1e3)
    print(f"\n-- RTI N = 20, a wait after each solve ({seconds:g} s per case in {rounds} turns; "
          f"the graph waits ~9 ms) --")
    for name, _ in cases:
        ms, c = np.concatenate(wall[name]), np.concatenate(cpus[name])
        print(f"{name:14s} median {np.median(ms):6.3f}  p99 {np.percentile(ms, 99):6.3f} ms   CPU median "
              f"{np.median(c):6.3f} ms", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--quick", action="store_true", help="skip the converged mode and the QP variants")
    ap.add_argument("--gaps", action="store_true", help="only the solve time against the wait between solves")
    a = ap.parse_args()
    v = load_vehicle()
    model = NominalModel(v)
    traj = chirp_trajectory(1.0, 0.4, 20.0)
    base = default_nmpc_params()
    if a.gaps:
        return gaps(v, base, model, traj, a.seconds)
    print(f"NMPC benchmark: {a.seconds:g} s closed-loop chirp (A 1 m, f_m 0.4 Hz, t_bar 20 s), 100 Hz, "
          f"nominal plant")

    with tempfile.TemporaryDirectory() as cache:
        p = base.replace(cache_dir=cache)
        t0 = time.perf_counter(); cold = Nmpc(v, p); t_cold = time.perf_counter() - t0
        t0 = time.perf_counter(); Nmpc(v, p); t_warm = time.perf_counter() - t0
        print(f"construction N=20 RTI: cold (generate + gcc) {t_cold:.2f} s (compiled: {cold.compiled}), "
              f"warm (cache hit) {t_warm:.3f} s")
        t0 = time.perf_counter(); Nmpc(v, p.replace(mode='converged')); t_conv = time.perf_counter() - t0
        print(f"construction N=20 converged (ipopt, expanded SX): {t_conv:.2f} s")

        print("\n-- by mode, N = 20, dt = 50 ms --")
        line("RTI (GN, hpipm, generated code)", *run(cold, a.seconds, model, traj))
        if not a.quick:
            line("converged (ipopt)", *run(Nmpc(v, p.replace(mode="converged")), a.seconds, model, traj))
            line("converged (fatrop)", *run(Nmpc(v, p.replace(mode="converged", converged_solver="fatrop")),
                                            a.seconds, model, traj))

        print("\n-- RTI by N (dt = 1 s / N) --")
        for N in (10, 20, 40):
            n = Nmpc(v, p.replace(N=N, dt=1.0 / N))
            line(f"RTI N={N:<3d} dt={1000.0 / N:.0f} ms", *run(n, a.seconds, model, traj))

        if not a.quick:
            print("\n-- RTI variants, N = 20 (same closed loop) --")
            line("RTI, no generated code (casadi VM)", *run(Nmpc(v, p.replace(codegen=False)), a.seconds,
                                                           model, traj))
            for mode in ("speed_abs", "balance", "robust"):
                line(f"RTI hpipm mode {mode}", *run(Nmpc(v, p.replace(hpipm_mode=mode)), a.seconds, model, traj))
            secs = min(a.seconds, 5.0)
            line(f"RTI qrqp ({secs:g} s)", *run(Nmpc(v, p.replace(qp_solver="qrqp", qp_max_iter=1000)),
                                                 secs, model, traj))
            line(f"RTI osqp ({secs:g} s)", *run(Nmpc(v, p.replace(qp_solver="osqp")), secs, model, traj))


if __name__ == "__main__":
    main()
