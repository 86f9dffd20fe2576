"""tdcqp bench: every budget of the stack, measured in one run on the machine at hand.

    tdcqp bench --out DIR [--quick] [--sections nmpc,inner,sim,graph,cold]

Prints a table (each target met / missed with the figure) and writes DIR/bench.json
(DIR/bench.md: the same table) with these keys:

  nmpc.rti, nmpc.converged      {p50, p99, max} ms per solve() call, N = 20, over a 20 s
                                closed-loop chirp (nominal plant), plus by_N {10, 20, 40}
  inner.<tdc|tdcqp|indi>        {p50, p99, max} us per tick (on_imu + step: estimation,
                                reference, law, QP), unsaturated flight; ProxQP iterations
  inner_saturated.<mode>        likewise, heavily saturated flight
  sim.step_us                   {p50, p99, max} us, HexaSim.step (motor model, mj_step, sensors)
  graph.in_process_lockstep     {wall_s, realtime_factor, ...}: S1, 20 s, all nodes in one executor
  graph.processes_lockstep      likewise, one process per node
  graph.vehicle_lockstep        likewise, sim_node + inner_node composed in one process, the NMPC in
                                its own, pinned (tdcqp run --vehicle-process --pin)
  graph.realtime                {deadline_miss_fraction_1khz, deadline_miss_fraction_100hz,
                                cpu_percent_total, latency_us {p50, p99}, cpu_s per node, ...}
  graph.realtime_sched_fifo     likewise, the sim's clock thread and the inner loop under
                                SCHED_FIFO (SCHED_FIFO_PRIORITY; `sched_fifo` says what the OS allowed)
  graph.realtime_vehicle        likewise, the vehicle process and the NMPC pinned (--vehicle-process --pin)
  graph.realtime_tuned, graph.realtime_vehicle_tuned, graph.processes_lockstep_tuned
                                likewise, with SCHED_FIFO (realtime) and idle CPUs polling
                                (--cpu-dma-latency CPU_DMA_LATENCY_US; `cpu_dma_latency` says what the
                                OS allowed)
  cold_start_s                  {cold, warm}: `tdcqp run` launch -> first mpc/horizon, with the
                                NMPC's generated-code cache empty / filled
  machine, date                 and the load other processes put on the machine meanwhile

ROS-free parts call the core objects directly (tdcqp_nmpc.solver.Nmpc; tdcqp_inner.inner_loop
.InnerLoop in tdcqp_inner.synthetic.fly, the one flight loop, whose per-tick hook gives the
timings, on the synthetic plant and, for the simulator section, on hexa_sim.sim.HexaSim);
graph runs go through tdcqp_bringup.runner.run.  The realtime run and the cold starts add a
probe process that listens (best effort, no deserialisation) to imu, rotor_speed_cmd and mpc/horizon and keeps
each message's header stamp and its DDS source timestamp (the publisher's wall clock): the
imu -> rotor_speed_cmd latency is cmd source time - imu source time of the same stamp.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tdcqp_bringup.hostload import LoadMeter, machine_info

SECTIONS = ("nmpc", "inner", "sim", "graph", "cold")
INNER_MODES = ("tdc", "tdcqp", "indi")
NMPC_NS = (10, 20, 40)
#: the second realtime run: the sim's clock thread and the inner loop under SCHED_FIFO (tdcqp run --sched-fifo)
SCHED_FIFO_PRIORITY = 40
#: the "tuned" runs: idle CPUs poll instead of halting while the graph runs (tdcqp run --cpu-dma-latency 0)
CPU_DMA_LATENCY_US = 0


def _quiet(*args, **kwargs) -> None:
    """The runs' log: the bench prints its own lines."""


#: (json path, field, op, limit, label): the targets (2-core machine; docs/benchmarks.md "Targets")
TARGETS = {
    "nmpc_p50": 1.0, "nmpc_p99": 2.0,            # ms, RTI, N = 20
    "inner_p50": 50.0, "inner_p99": 150.0,       # us per tick
    "rtf_direct": 6.0,                            # the direct engine, lockstep, x real time
    "rtf_in_process": 3.0,                        # in-process lockstep, x real time
    "rtf_record": 2.0,                            # ... recording
    "rtf_processes": 2.0,                         # separate processes, lockstep
    "graph_nmpc_p99": 2.0,                        # ms, NMPC solve inside a lockstep graph of processes
    "graph_inner_p99": 150.0,                     # us, inner tick inside it
    "miss_1khz": 0.01,                            # realtime, separate processes
    "cpu_total": 100.0,                           # % of one core
    "warm_start": 5.0,                            # s, launch -> first horizon, warm cache
}


@dataclasses.dataclass
class Sizes:
    """How much to measure: the full run (20 s chirps, ...) or --quick (tiny, for tests)."""
    nmpc_seconds: float = 20.0          # closed-loop chirp, RTI
    converged_seconds: float = 20.0     # closed-loop chirp, converged, N = 20
    converged_by_n_seconds: float = 20.0
    inner_seconds: float = 6.0          # per mode and flight (ticks at 1 kHz)
    sim_ticks: int = 20000
    graph_duration: float = 20.0        # s of sim time per graph run
    floor_seconds: float = 3.0          # s of wall time per ping-pong figure (graph.floor)
    cold_duration: float = 0.5          # s of sim time of the cold-start runs
    repeat: int = 3                     # RTI, inner and sim runs, interleaved; the lowest median is kept

    @classmethod
    def quick(cls) -> "Sizes":
        return cls(nmpc_seconds=0.5, converged_seconds=0.1, converged_by_n_seconds=0.05, inner_seconds=0.3,
                   sim_ticks=500, graph_duration=0.5, floor_seconds=0.3, cold_duration=0.1, repeat=1)


def pct(values, scale: float = 1.0, keys=("p50", "p99", "max")) -> dict:
    """tdcqp_core.metrics.percentiles restricted to `keys`, plus the sample size `n`."""
    from tdcqp_core.metrics import percentiles
    n = int(np.size(values))
    if n == 0:
        return {k: None for k in keys}
    out = percentiles(values, scale)
    return {**{k: out[k] for k in keys}, "n": n}


def best_of(runs: list[dict]) -> dict:
    """The run with the lowest median (the machine is shared: the others were slowed by other
    jobs), with every run's median and p99 under 'repeats'."""
    best = dict(min(runs, key=lambda r: r["p50"] if r["p50"] is not None else math.inf))
    if len(runs) > 1:
        best["repeats"] = {"p50": [r["p50"] for r in runs], "p99": [r["p99"] for r in runs]}
    return best


# ============================================================================ NMPC
def nmpc_closed_loop(nmpc, seconds: float, model, traj, between=None) -> dict:
    """Solve time per call of Nmpc.solve (the whole call: reference, warm start, QP data, QP,
    packing) at 100 Hz on the nominal plant (RK4 at 5 ms, zero-order hold of inputs[0]).
    `between()`, if given, runs after each solve's plant step (bench/bench_nmpc.py --gaps: the
    wait of the running graph between two solves)."""
    from tdcqp_core.model import hover_state
    nmpc.reset()
    nmpc.set_trajectory(traj)
    x = hover_state((0.0, 0.0, 1.0))
    times, err, fails, viol = [], [], 0, 0.0
    for i in range(max(2, int(round(seconds / 0.01)))):
        t = 0.01 * i
        h = nmpc.solve(t, x)
        times.append(h.solve_time)
        fails += h.status != 0
        viol = max(viol, nmpc.stats.get("bound_violation", 0.0))
        for _ in range(2):
            x = model.rk4_step(x, h.inputs[0], 0.005)
        err.append(np.linalg.norm(x[0:3] - traj.sample(t + 0.01).p))
        if between is not None:
            between()
    out = pct(np.asarray(times[1:]), 1e3)   # the first call does the initial iterations
    out["not_ok"] = int(fails)
    out["rms_position_error_m"] = float(np.sqrt(np.mean(np.square(err))))
    out["bound_violation_hz2"] = float(viol)
    out["ms"] = np.asarray(times[1:]) * 1e3      # dropped from bench.json
    return out


def bench_nmpc(sizes: Sizes, log=print) -> dict:
    from tdcqp_core.model import NominalModel
    from tdcqp_core.trajectories import chirp_trajectory
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_nmpc.params import default_nmpc_params
    from tdcqp_nmpc.solver import Nmpc
    v = load_vehicle()
    model = NominalModel(v)
    traj = chirp_trajectory(1.0, 0.4, 20.0)   # scenario 1's chirp: A 1 m, f_m 0.4 Hz, t_bar 20 s
    base = default_nmpc_params()
    res = {"rti": {"by_N": {}}, "converged": {"by_N": {}},
           "setup": {"plant": "nominal model, RK4 5 ms", "chirp": "A 1 m, f_m 0.4 Hz, t_bar 20 s",
                     "rate_hz": 100, "horizon_s": 1.0}}
    for mode, seconds_20, seconds_other, repeat in (
            ("rti", sizes.nmpc_seconds, sizes.nmpc_seconds, sizes.repeat),
            ("converged", sizes.converged_seconds, sizes.converged_by_n_seconds, 1)):
        solvers, runs = {}, {N: [] for N in NMPC_NS}
        for N in NMPC_NS:
            t0 = time.perf_counter()
            solvers[N] = Nmpc(v, base.replace(mode=mode, N=N, dt=1.0 / N))
            solvers[N].construction_s = round(time.perf_counter() - t0, 3)
        for _ in range(repeat):             # interleaved: a burst of load hits every N alike
            for N in NMPC_NS:
                r = nmpc_closed_loop(solvers[N], seconds_20 if N == 20 else seconds_other, model, traj)
                del r["ms"]
                runs[N].append(r)
        for N in NMPC_NS:
            r = best_of(runs[N])
            r["seconds"] = seconds_20 if N == 20 else seconds_other
            r["construction_s"] = solvers[N].construction_s
            res[mode]["by_N"][str(N)] = r
            log(f"  nmpc {mode:9s} N={N:<3d} median {r['p50']:7.3f}  p99 {r['p99']:7.3f}  max {r['max']:7.3f} ms"
                f"  ({r['n']} solves, non-OK {r['not_ok']}, |e_p| rms {r['rms_position_error_m'] * 1e3:.1f} mm)"
                + (f"  [medians of {repeat} runs: " + ", ".join(f"{x:.3f}" for x in r["repeats"]["p50"]) + "]"
                   if "repeats" in r else ""))
        res[mode].update({k: res[mode]["by_N"]["20"][k] for k in ("p50", "p99", "max", "n")})
        if mode == "converged":
            res[mode]["solver"] = base.converged_solver if hasattr(base, "converged_solver") else None
    return res


# ============================================================================ inner loop
INNER_FLIGHTS = {
    # name: (the chirp (19): amplitude m, peak frequency Hz, duration s; mismatch), the chirp
    # repeated (a whole number of cycles: smooth where it starts again).  The flights of
    # tdcqp bench (6 s) stay in the first chirp: unsaturated, 0.06 Hz/s up to 0.36 Hz at 6 s
    # and no rotor at a bound; saturated, 0.44 Hz/s up to 1.75 Hz at 4 s, a rotor at a bound
    # on 94 % of the ticks.
    "unsaturated": (0.2, 0.6, 20.0, None),
    "saturated": (1.0, 1.75, 8.0, {"mass_scale": 1.15}),
}


def fly_inner_raw(mode: str, flight: str, seconds: float, seed: int = 0, loop_hook=None, **overrides) -> dict:
    """InnerLoop of `mode` in tdcqp_inner.synthetic's closed loop (`fly`: rigid body, rotor lag,
    noisy IMU / mocap, a feed-forward horizon every 10 ticks), `seconds` at 1 kHz.  Per tick (the
    first 0.1 s dropped: idle until the first horizon, filter start): `total` on_imu + step
    (InnerOutput.compute_time) and `step` alone [s], `its` ProxQP iterations, `sat` a rotor at a
    bound; `methods` the QP methods' counts.  loop_hook(loop) runs once before the flight."""
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_inner.inner_loop import InnerLoop
    from tdcqp_inner.params import default_inner_params
    from tdcqp_inner.synthetic import Chirp, Sensors, TruthPlant, fly
    veh = load_vehicle()
    amp, f_m, dur, mismatch = INNER_FLIGHTS[flight]
    loop = InnerLoop(veh, dataclasses.replace(default_inner_params(), inner_mode=mode, **overrides))
    if loop_hook is not None:
        loop_hook(loop)
    plant = TruthPlant(veh.perturbed(mismatch))
    n = max(200, int(seconds * 1000))
    t_step, t_total = np.zeros(n), np.zeros(n)
    its = np.zeros(n, int)
    sat = np.zeros(n, bool)
    methods: dict = {}

    def tick(k, t, out, step_s):
        t_step[k], t_total[k] = step_s, out.compute_time
        its[k], sat[k] = out.qp_iterations, out.at_limit.any()
        if out.qp_method:
            methods[out.qp_method] = methods.get(out.qp_method, 0) + 1
    crashed = False
    sensors, desired = Sensors(plant, np.random.default_rng(seed)), Chirp(amp, f_m, dur, repeat=True)
    for k, _, _ in fly(loop, veh, plant, sensors, desired, n, on_tick=tick):
        if not np.all(np.isfinite(plant.x)) or abs(plant.x[2]) > 50:
            crashed, n = True, k + 1
            break
    warm = slice(100, n)
    return dict(step=t_step[warm], total=t_total[warm], its=its[warm], sat=sat[warm], methods=methods,
                crashed=crashed, loop=loop)


def fly_inner(mode: str, flight: str, seconds: float, seed: int = 0, loop_hook=None, **overrides) -> dict:
    """`fly_inner_raw`, summarised: {p50, p99, max} us of on_imu + step, and the rest."""
    raw = fly_inner_raw(mode, flight, seconds, seed, loop_hook, **overrides)
    r = pct(raw["total"], 1e6)
    r["step_only"] = pct(raw["step"], 1e6, keys=("p50", "p99"))
    r["at_limit_fraction"] = float(raw["sat"].mean()) if raw["sat"].size else 0.0
    if mode == "tdcqp":
        it = raw["its"]
        r["qp_iterations"] = {"mean": float(it.mean()), "max": int(it.max()),
                              "mean_when_proxqp_ran": float(it[it > 0].mean()) if np.any(it > 0) else 0.0}
        r["qp_methods"] = raw["methods"]
    r["crashed"] = raw["crashed"]
    return r


def _proxqp_only(loop) -> None:
    """The QP without the warm active set (qp_warm_active_set off): ProxQP + polish on every
    constrained tick, for comparison with the node's default."""
    loop.qp.settings = dataclasses.replace(loop.qp.settings, warm_active_set=False)


def bench_inner(sizes: Sizes, log=print) -> tuple[dict, dict, dict]:
    """inner (unsaturated), inner_saturated, and variants: tdcqp with ProxQP + polish only."""
    res = {"unsaturated": {}, "saturated": {}}
    variants = {}
    configs = [(flight, mode, mode, None) for flight in ("unsaturated", "saturated") for mode in INNER_MODES]
    configs += [(flight, "tdcqp", "tdcqp_proxqp_only", _proxqp_only) for flight in ("unsaturated", "saturated")]
    runs = {c[:3]: [] for c in configs}
    for _ in range(sizes.repeat):           # interleaved: a burst of load hits every mode alike
        for flight, mode, name, hook in configs:
            runs[(flight, mode, name)].append(fly_inner(mode, flight, sizes.inner_seconds, loop_hook=hook))
    for flight in ("unsaturated", "saturated"):
        for (fl, mode, name), rs in runs.items():
            if fl != flight:
                continue
            r = best_of(rs)
            if name == mode:
                res[flight][mode] = r
            else:
                variants.setdefault(name, {})[flight] = r
            extra = ""
            if "qp_iterations" in r:
                extra = (f"  ProxQP it/tick mean {r['qp_iterations']['mean']:.2f} max {r['qp_iterations']['max']}"
                         f"  {r['qp_methods']}")
            if "repeats" in r:
                extra += "  [medians of the runs: " + ", ".join(f"{x:.1f}" for x in r["repeats"]["p50"]) + "]"
            log(f"  inner {name:6s} {flight:11s} median {r['p50']:6.1f}  p99 {r['p99']:6.1f}  max {r['max']:7.1f} us"
                f"  at a bound {100 * r['at_limit_fraction']:5.1f} %{extra}{' CRASH' if r['crashed'] else ''}")
    return res["unsaturated"], res["saturated"], variants


# ============================================================================ simulator
class _SimPlant:
    """HexaSim as tdcqp_inner.synthetic.fly's plant and sensors (the inner loop flies it, as in
    the graph), keeping the commands it was given."""

    START = (0.0, 0.0, 2.0)

    def __init__(self, sim):
        self.sim = sim
        self.commands = []
        self._imu = (np.array([0.0, 0.0, sim.gravity]), np.zeros(3))     # at rest, before the first sample
        self._mocap = []
        self._take(sim.reset(position=self.START, rotor_speeds=sim.hover_rotor_speeds()))

    def _take(self, out) -> None:
        if out.imu is not None:
            self._imu = out.imu[1:]
        if out.mocap is not None:
            self._mocap.append(out.mocap)

    def step(self, command_rad_s) -> None:
        self.commands.append(np.array(command_rad_s, float))
        self._take(self.sim.step(command_rad_s))

    def imu(self):
        return self._imu

    def mocap(self, t: float):
        due, self._mocap = self._mocap, []
        return due


def sim_step_times(vehicle, params, ticks: int) -> tuple[np.ndarray, float, bool]:
    """Wall time of HexaSim.step per 1 ms tick (us), the bare mj_step (us), crashed.  The inner
    loop (TDC, synthetic.fly's feed-forward horizons of a 0.2 m chirp to 0.3 Hz at 2 m) flies the
    simulator `ticks` ticks; then the same flight again (the simulator reset to the same seed,
    the same commands), HexaSim.step alone timed: no controller's work between the steps."""
    import mujoco
    from hexa_sim.sim import HexaSim
    from tdcqp_inner.inner_loop import InnerLoop
    from tdcqp_inner.params import default_inner_params
    from tdcqp_inner.synthetic import Chirp, fly
    sim = HexaSim(vehicle, params, seed=0)
    plant = _SimPlant(sim)
    loop = InnerLoop(vehicle, dataclasses.replace(default_inner_params(), inner_mode="tdc"))
    for _ in fly(loop, vehicle, plant, plant, Chirp(0.2, 0.3, 20.0, z=plant.START[2], repeat=True), ticks):
        pass
    crashed = sim.crashed
    sim.reset(position=plant.START, rotor_speeds=sim.hover_rotor_speeds(), seed=0)
    dt = np.empty(ticks)
    clock = time.perf_counter
    for k, cmd in enumerate(plant.commands):
        t0 = clock()
        sim.step(cmd)
        dt[k] = clock() - t0
    sim.reset(position=plant.START, rotor_speeds=sim.hover_rotor_speeds())
    m, d = sim.model, sim.data
    t0 = clock()
    for _ in range(2000):
        mujoco.mj_step(m, d)
    return dt * 1e6, (clock() - t0) / 2000 * 1e6, crashed


def bench_sim(sizes: Sizes, log=print) -> dict:
    from tdcqp_core.vehicle import load_vehicle
    from hexa_sim.params import default_sim_params
    runs = []
    for _ in range(sizes.repeat):
        us, bare, crashed = sim_step_times(load_vehicle(), default_sim_params(), sizes.sim_ticks)
        runs.append(dict(pct(us), bare=bare, crashed=crashed))
    best = best_of(runs)
    r = {"step_us": {k: best[k] for k in ("p50", "p99", "max", "n")}, "bare_mj_step_us": round(best["bare"], 2),
         "crashed": best["crashed"], "setup": "default sim.yaml (Euler 1 ms, every sensor, noise on), the inner loop's "
         "(TDC) flight in tdcqp_inner.synthetic.fly replayed (same seed and commands), no ROS"}
    if "repeats" in best:
        r["step_us"]["repeats"] = best["repeats"]
    log(f"  sim step + sensors  median {r['step_us']['p50']:6.1f}  p99 {r['step_us']['p99']:6.1f}  "
        f"max {r['step_us']['max']:7.1f} us  (bare mj_step {bare:.1f} us)")
    return r


# ============================================================================ the probe
PROBE_TOPICS = ("imu", "rotor_speed_cmd", "mpc/horizon")


def probe_main(out_file: str, poll_period: float = 0.005) -> int:
    """A listener process: for every imu, rotor_speed_cmd, mpc/horizon message, (header stamp,
    DDS source timestamp, received timestamp) in ns, saved to out_file (.npz) on SIGINT/SIGTERM.

    No executor: every poll_period s it takes what the (best-effort, deep) subscription queues
    hold, raw (no deserialisation), with the message info.  This costs a few % of a core where
    a SingleThreadedExecutor cost 40 % (and rclpy 7.1's EventsExecutor fails on raw callbacks
    that take the message info: "SystemError: null argument to internal routine")."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Imu
    from tdcqp_msgs.msg import MpcHorizon, RotorSpeeds
    from tdcqp_core.ros import cdr
    from tdcqp_core.ros.node_util import take_all
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: stop.append(s))
    node = rclpy.create_node("tdcqp_bench_probe")
    data = {name: [] for name in PROBE_TOPICS}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    types = {"imu": Imu, "rotor_speed_cmd": RotorSpeeds, "mpc/horizon": MpcHorizon}
    subs = [(data[name].append, node.create_subscription(types[name], name, lambda m: None, qos, raw=True))
            for name in PROBE_TOPICS]

    def drain() -> None:
        for rec, sub in subs:
            for raw, info in take_all(sub):
                rec((cdr.stamp_ns(raw), info["source_timestamp"], info["received_timestamp"]))
    Path(out_file + ".ready").write_text("ready\n")
    try:
        while not stop:
            drain()
            time.sleep(poll_period)
        drain()
    finally:
        np.savez(out_file, **{name.replace("/", "_"): np.asarray(v, dtype=np.int64).reshape(-1, 3)
                              for name, v in data.items()})
        node.destroy_node()
        rclpy.shutdown()
    return 0


class Probe:
    """Runs probe_main in its own process for the duration of a `with` block."""

    def __init__(self, out_file: Path, log=print, cpus=None):
        self.file = Path(out_file)
        self.log = log
        self.cpus = cpus           # the CPUs it may use (a pinned run: the launcher's), None: any
        self.proc = None
        self.cpu_s = self.cpu_percent = self._cpu0 = None

    def __enter__(self) -> "Probe":
        ready = Path(str(self.file) + ".ready")
        ready.unlink(missing_ok=True)
        pin = (lambda: os.sched_setaffinity(0, self.cpus)) if self.cpus else None
        self.proc = subprocess.Popen([sys.executable, "-m", "tdcqp_bench.bench", "--probe", str(self.file)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                     preexec_fn=pin)
        t_end = time.monotonic() + 30.0
        while not ready.exists() and time.monotonic() < t_end and self.proc.poll() is None:
            time.sleep(0.05)
        if not ready.exists():
            self.log("bench: the probe did not start; latency figures will be missing")
        time.sleep(0.5)   # discovery of the probe's subscriptions
        self._cpu0 = self.cpu_seconds()
        self._t0 = time.monotonic()
        return self

    def cpu_seconds(self):
        from tdcqp_bringup.runner import process_cpu_seconds
        return process_cpu_seconds(self.proc.pid) if self.proc else None

    def __exit__(self, *exc):
        if self.proc is None:
            return False
        c = self.cpu_seconds()
        if c is not None and self._cpu0 is not None:
            self.cpu_s = c - self._cpu0          # after its start-up (imports, node)
            self.cpu_percent = 100.0 * self.cpu_s / max(1e-9, time.monotonic() - self._t0)
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            self.proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        return False

    def data(self) -> dict | None:
        f = self.file if self.file.suffix == ".npz" else Path(str(self.file) + ".npz")
        if not f.exists():
            return None
        with np.load(f) as z:
            return {name: z[name.replace("/", "_")] for name in PROBE_TOPICS}


def analyse_probe(d: dict, dt_ns: int = 1_000_000, nmpc_period_ns: int = 10_000_000) -> dict:
    """Latency and deadline figures from the probe's (stamp, source, received) rows.

    - latency imu -> rotor_speed_cmd: source time of the command stamped t_j minus source
      time of the IMU sample stamped t_j (both publishers' wall clocks, same machine);
    - 1 kHz: tick j is late if its command was published after the IMU sample of tick j+1
      (or never): the sim's own count (deadline_misses) is the reference, this one checks it;
    - 100 Hz: the NMPC period [t_k, t_k + 10 ms) of sim time (mapped to wall time through the
      IMU samples' source times) is missed if no horizon was published inside it.
    Both deadline figures count from the first command / horizon the probe heard: a best-effort
    listener that matched a publisher late must not count that as misses.
    """
    imu, cmd, hor = (np.asarray(d[n]) for n in PROBE_TOPICS)
    out = {"imu_seen": int(len(imu)), "cmd_seen": int(len(cmd)), "horizons_seen": int(len(hor))}
    if len(imu) < 2:
        out.update(latency_us={"p50": None, "p99": None, "max": None}, deadline_miss_fraction_100hz=None)
        return out
    # first occurrence of each stamp (a re-sent sample keeps its first publish time)
    imu = imu[np.unique(imu[:, 0], return_index=True)[1]]
    cmd = cmd[np.unique(cmd[:, 0], return_index=True)[1]] if len(cmd) else cmd
    idx = np.searchsorted(imu[:, 0], cmd[:, 0]) if len(cmd) else np.zeros(0, int)
    ok = (idx < len(imu))
    ok[ok] &= imu[idx[ok], 0] == cmd[ok, 0]
    lat = (cmd[ok, 1] - imu[idx[ok], 1]) / 1e3
    out["latency_us"] = pct(lat)
    out["commands_matched"] = int(ok.sum())
    # 1 kHz by the probe: command of tick j published before the IMU sample of tick j+1
    nxt = np.searchsorted(imu[:, 0], imu[:, 0] + dt_ns)
    has_next = (nxt < len(imu)) & (imu[np.minimum(nxt, len(imu) - 1), 0] == imu[:, 0] + dt_ns)
    answered = np.full(len(imu), np.iinfo(np.int64).max)
    answered[idx[ok]] = cmd[ok, 1]
    # from the first command heard on (a best-effort listener may match a publisher late)
    has_next &= imu[:, 0] >= (cmd[:, 0].min() if len(cmd) else np.iinfo(np.int64).max)
    late = answered[has_next] > imu[nxt[has_next], 1]
    out["late_fraction_1khz_probe"] = float(late.mean()) if late.size else None
    # 100 Hz: wall time of sim time t from the IMU samples (sim time follows the wall clock)
    t_sim, t_wall = imu[:, 0].astype(float), imu[:, 1].astype(float)
    k0 = int(math.ceil(t_sim[0] / nmpc_period_ns))
    k1 = int(math.floor(t_sim[-1] / nmpc_period_ns))   # last complete period starts before the end
    if len(hor):   # from the period of the first horizon heard on (late discovery is not a miss)
        k0 = max(k0, int(np.interp(float(hor[:, 1].min()), t_wall, t_sim) // nmpc_period_ns))
    if k1 <= k0:
        out["deadline_miss_fraction_100hz"] = None
        return out
    edges = np.interp(np.arange(k0, k1 + 1) * float(nmpc_period_ns), t_sim, t_wall)
    h_src = np.sort(hor[:, 1].astype(float)) if len(hor) else np.zeros(0)
    counts = np.diff(np.searchsorted(h_src, edges))
    out["nmpc_periods"] = int(counts.size)
    out["deadline_miss_fraction_100hz"] = float(np.mean(counts == 0))
    if len(hor):
        age = (hor[:, 1] - np.interp(hor[:, 0].astype(float), t_sim, t_wall)) / 1e3
        out["horizon_age_at_publish_us"] = pct(age, keys=("p50", "p99"))
    return out


# ============================================================================ the graph
def _bench_domain() -> None:
    """Runs of the bench on a ROS domain of their own (other jobs may run graphs too)."""
    if "ROS_DOMAIN_ID" not in os.environ:
        os.environ["ROS_DOMAIN_ID"] = str(201 + os.getpid() % 30)


def _graph_summary(m: dict) -> dict:
    keys = ("wall_s", "realtime_factor", "duration_s", "cpu_s", "cpu_percent_total", "deadline_misses",
            "end_state", "crashed", "crash_time_s", "nmpc_solve_ms", "inner_compute_us")
    r = {k: m.get(k) for k in keys}
    # CPU seconds per simulated second: what the graph costs, much less sensitive to other load
    # than the realtime factor (1 / this = the realtime factor it would reach on one free core)
    cpu = sum(v for v in (m.get("cpu_s") or {}).values() if v)
    r["cpu_s_per_sim_s"] = cpu / m["duration_s"] if m.get("duration_s") else None
    return r


def bench_graph(sizes: Sizes, out: Path, log=print) -> dict:
    import shutil
    from tdcqp_bringup.runner import run
    # the graph runs' directories are the bench's own: a second `make bench` must not find the
    # last one's bags there (the runner refuses to record over a bag)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    from tdcqp_bringup.scenario import RunConfig
    res = {"setup": f"S1 (chirp), TDC-QP, seed 0, {sizes.graph_duration:g} s of sim time, executor "
                    f"{os.environ.get('TDCQP_EXECUTOR', 'events')}"}
    from tdcqp_bench.floor import bench_floor
    meter = LoadMeter().start()
    res["floor"] = bench_floor(sizes.floor_seconds, log)
    res["floor"]["load"] = meter.stop()
    # the direct engine first: the same flight without DDS (tdcqp_bringup.direct), what the control costs
    cfg = RunConfig("S1", inner="tdcqp", clock="lockstep", duration=sizes.graph_duration)
    meter = LoadMeter().start()
    m = run(cfg, out / "direct_lockstep", engine="direct", log=_quiet)
    res["direct_lockstep"] = dict(_graph_summary(m), load=meter.stop())
    log(f"  direct engine        {m['duration_s']:.1f} s sim in {m['wall_s']:.1f} s wall: realtime factor "
        f"{m['realtime_factor'] or 0:.2f}, {m['end_state']}")
    for key, in_process, record, vehicle, dma in (("in_process_lockstep", True, False, False, -1),
                                                  ("in_process_lockstep_record", True, True, False, -1),
                                                  ("processes_lockstep", False, False, False, -1),
                                                  ("processes_lockstep_tuned", False, False, False, CPU_DMA_LATENCY_US),
                                                  ("vehicle_lockstep", False, False, True, -1)):
        cfg = RunConfig("S1", inner="tdcqp", clock="lockstep", duration=sizes.graph_duration, pin=vehicle,
                        cpu_dma_latency=dma)
        meter = LoadMeter().start()
        m = run(cfg, out / key, in_process=in_process, record=record, log=_quiet, vehicle_process=vehicle)
        r = _graph_summary(m)
        r["load"] = meter.stop()   # the nodes are waited-for children: their CPU is counted as ours
        r["cpu_dma_latency"] = m.get("cpu_dma_latency")
        res[key] = r
        log(f"  graph {key:20s} {r['duration_s']:.1f} s sim in {r['wall_s']:.1f} s wall: realtime factor "
            f"{r['realtime_factor'] or 0:.2f}, {r['cpu_percent_total'] or 0:.0f} % of a core, {r['end_state']}")
    # realtime, recording, with the probe listening: separate processes under normal scheduling,
    # the 1 kHz path's two threads under SCHED_FIFO (tdcqp run --sched-fifo), both tuned (SCHED_FIFO
    # and --cpu-dma-latency); then the vehicle process pinned, plain and tuned
    fifo = SCHED_FIFO_PRIORITY
    for key, prio, dma, vehicle in (("realtime", 0, -1, False), ("realtime_sched_fifo", fifo, -1, False),
                                    ("realtime_tuned", fifo, CPU_DMA_LATENCY_US, False),
                                    ("realtime_vehicle", 0, -1, True),
                                    ("realtime_vehicle_tuned", fifo, CPU_DMA_LATENCY_US, True)):
        res[key] = _bench_realtime(RunConfig("S1", inner="tdcqp", clock="realtime", duration=sizes.graph_duration,
                                             sched_fifo=prio, cpu_dma_latency=dma, pin=vehicle), out / key, log,
                                   vehicle_process=vehicle)
    return res


def _bench_realtime(cfg, out: Path, log=print, vehicle_process: bool = False) -> dict:
    """One realtime run of `cfg` (separate processes, recording) with the probe listening."""
    from tdcqp_bringup.runner import run
    cfg = _probed(cfg)
    meter = LoadMeter().start()
    with Probe(out.parent / f"{out.name}_probe.npz", log, cfg.placement and cfg.placement["launcher"]) as probe:
        m = run(cfg, out, in_process=False, record=True, log=_quiet, vehicle_process=vehicle_process)
    r = _graph_summary(m)
    cpu = m.get("cpu_s") or {}
    node_cpu = sum(v for k, v in cpu.items() if v and k != "monitor")
    r["load"] = meter.stop()
    ticks = max(1, int(round((m.get("duration_s") or 0.0) / 1e-3)))
    r["ticks"] = ticks
    r["deadline_miss_fraction_1khz"] = m.get("deadline_misses", 0) / ticks
    wall = m.get("wall_s") or 0.0
    r["cpu_percent_nodes"] = 100.0 * node_cpu / wall if wall else None
    r["cpu_percent_per_node"] = {k: (100.0 * v / wall if wall and v is not None else None) for k, v in cpu.items()}
    pd = probe.data()
    if pd is not None:
        a = analyse_probe(pd)
        r["latency_us"] = a.pop("latency_us")
        r["deadline_miss_fraction_100hz"] = a.pop("deadline_miss_fraction_100hz")
        r["probe"] = a
        r["probe"]["cpu_percent"] = probe.cpu_percent   # while it listened, start-up excluded
    else:
        r["latency_us"] = {"p50": None, "p99": None, "max": None}
        r["deadline_miss_fraction_100hz"] = None
    lat = r["latency_us"]
    log(f"  graph {out.name} (processes)  {r['duration_s']:.1f} s: missed 1 kHz deadlines "
        f"{100 * r['deadline_miss_fraction_1khz']:.1f} %, 100 Hz "
        + (f"{100 * r['deadline_miss_fraction_100hz']:.1f} %" if r["deadline_miss_fraction_100hz"] is not None
           else "n/a")
        + f", CPU {r['cpu_percent_total'] or 0:.0f} % of a core, latency imu->cmd "
        + (f"p50 {lat['p50']:.0f} / p99 {lat['p99']:.0f} us" if lat.get("p50") is not None else "n/a")
        + f", {r['end_state']}" + (f" at {r['crash_time_s']:.1f} s" if r.get("crashed") else ""))
    r["sched_fifo"] = m.get("sched_fifo")
    r["cpu_dma_latency"] = m.get("cpu_dma_latency")
    return r


def _ready_time(log_file: Path, t_launch_ns: int):
    """s from the launch to the node's 'ready' log line (its ROS log stamp, wall clock)."""
    import re
    try:
        for line in log_file.read_text(errors="replace").splitlines():
            m = re.match(r"\[INFO\] \[(\d+)\.(\d+)\] \[[^\]]*\]: \S+ ready", line)
            if m:
                return (int(m.group(1)) * 10**9 + int(m.group(2).ljust(9, "0")[:9]) - t_launch_ns) / 1e9
    except OSError:
        pass
    return None


def _probed(cfg):
    """The run's config with the simulator holding tick 0 until the probe listens to imu too
    (startup.min_imu_subscribers 3: inner loop, run monitor, probe): a best-effort listener
    that discovered the graph late would miss its first messages."""
    from tdcqp_bringup.scenario import RunConfig

    @dataclasses.dataclass
    class ProbedRunConfig(RunConfig):
        def overrides(self, min_imu_subscribers: int = 3) -> dict:
            return super().overrides(min_imu_subscribers=min_imu_subscribers)
    return ProbedRunConfig(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(RunConfig)})


def bench_cold_start(sizes: Sizes, out: Path, log=print, attempts: int = 2) -> dict:
    """`tdcqp run` (separate processes, lockstep) launch -> the first mpc/horizon on the wire,
    with the NMPC's generated-code cache (TDCQP_CACHE_DIR) empty, then filled.  A run whose
    first horizon (stamp 0) the probe did not hear is run again (a cold one with a new empty
    cache)."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    res, detail = {}, {}
    saved = os.environ.get("TDCQP_CACHE_DIR")
    caches = []
    try:
        for key in ("cold", "warm"):
            for attempt in range(attempts):
                if key == "cold" or not caches:
                    caches.append(tempfile.TemporaryDirectory(prefix="tdcqp-bench-cache-"))
                os.environ["TDCQP_CACHE_DIR"] = caches[-1].name
                name = f"cold_start_{key}" + (f"_{attempt + 1}" if attempt else "")
                cfg = _probed(RunConfig("hover", inner="tdcqp", clock="lockstep", duration=sizes.cold_duration))
                with Probe(out / f"{name}_probe.npz", log) as probe:
                    t_launch = time.time_ns()
                    run(cfg, out / name, in_process=False, log=_quiet)
                d = probe.data()
                hor = d["mpc/horizon"] if d is not None else np.zeros((0, 3))
                imu = d["imu"] if d is not None else np.zeros((0, 3))
                heard_first = len(hor) > 0 and hor[:, 0].min() <= 10_000_000   # the horizon of tick 0
                res[key] = float((hor[:, 1].min() - t_launch) / 1e9) if heard_first else None
                detail[key] = {f"{node}_ready_s": _ready_time(out / name / f"{node}.log", t_launch)
                               for node in ("sim_node", "nmpc_node", "inner_node")}
                detail[key]["first_imu_s"] = float((imu[:, 1].min() - t_launch) / 1e9) if len(imu) else None
                detail[key]["first_horizon_s"] = res[key]
                detail[key]["attempts"] = attempt + 1
                log(f"  cold start ({key:4s} code cache): launch -> first horizon "
                    + (f"{res[key]:.2f} s" if res[key] is not None else "n/a (the probe missed it)")
                    + " (nodes ready: " + ", ".join(f"{k[:-8]} {_f(v)} s" for k, v in detail[key].items()
                                                     if k.endswith("_ready_s"))
                    + f"; first tick {_f(detail[key]['first_imu_s'])} s)")
                if heard_first:
                    break
    finally:
        for c in caches:
            c.cleanup()
        if saved is None:
            os.environ.pop("TDCQP_CACHE_DIR", None)
        else:
            os.environ["TDCQP_CACHE_DIR"] = saved
    res["detail"] = detail
    res["setup"] = ("tdcqp run --scenario hover (separate processes, lockstep): from the launch to the first "
                    "mpc/horizon published; cold = empty NMPC code cache (C code generated and compiled), warm = "
                    "the same cache filled; includes discovery and startup.settle (0.5 s)")
    return res


# ============================================================================ table
def _f(x, fmt="{:.2f}"):
    return "n/a" if x is None else fmt.format(x)


def _verdict(ok) -> str:
    return "n/a" if ok is None else ("**met**" if ok else "**missed**")


def _le(x, lim):
    return None if x is None else x <= lim


def table_rows(b: dict) -> list[tuple[str, str, str, str]]:
    """(what, figure, target, verdict) rows of the table."""
    rows = []
    n = b.get("nmpc")
    if n:
        r = n["rti"]
        rows.append(("NMPC RTI solve, N = 20, 20 s closed-loop chirp",
                     f"median {_f(r['p50'], '{:.3f}')} / p99 {_f(r['p99'], '{:.3f}')} / max {_f(r['max'], '{:.2f}')} ms",
                     "median <= 1 ms, p99 <= 2 ms",
                     _verdict(_le(r["p50"], TARGETS["nmpc_p50"]) and _le(r["p99"], TARGETS["nmpc_p99"]))))
        for mode in ("rti", "converged"):
            byn = n[mode]["by_N"]
            rows.append((f"NMPC {'RTI' if mode == 'rti' else 'converged'} by N = 10 / 20 / 40",
                         "median " + " / ".join(_f(byn[k]["p50"], "{:.2f}") for k in ("10", "20", "40"))
                         + ", p99 " + " / ".join(_f(byn[k]["p99"], "{:.2f}") for k in ("10", "20", "40")) + " ms",
                         "reference", ""))
    for key, title in (("inner", "unsaturated"), ("inner_saturated", "saturated")):
        for mode, r in (b.get(key) or {}).items():
            fig = f"median {_f(r['p50'], '{:.0f}')} / p99 {_f(r['p99'], '{:.0f}')} / max {_f(r['max'], '{:.0f}')} us"
            if "qp_iterations" in r:
                fig += f"; ProxQP {r['qp_iterations']['mean']:.2f} it/tick (max {r['qp_iterations']['max']})"
            fig += f"; {100 * r['at_limit_fraction']:.0f} % of ticks at a bound"
            rows.append((f"inner tick {mode}, {title}", fig, "median <= 50 us, p99 <= 150 us",
                         _verdict(_le(r["p50"], TARGETS["inner_p50"]) and _le(r["p99"], TARGETS["inner_p99"]))))
    for name, flights in (b.get("inner_variants") or {}).items():
        for title, r in flights.items():
            fig = (f"median {_f(r['p50'], '{:.0f}')} / p99 {_f(r['p99'], '{:.0f}')} / max {_f(r['max'], '{:.0f}')} us"
                   f"; ProxQP {r['qp_iterations']['mean']:.2f} it/tick; methods {r.get('qp_methods')}")
            rows.append((f"inner tick {name} (qp_warm_active_set off: ProxQP + polish), {title}", fig,
                         "reference", ""))
    s = b.get("sim")
    if s:
        st = s["step_us"]
        rows.append(("simulator step + sensors per tick",
                     f"median {_f(st['p50'], '{:.0f}')} / p99 {_f(st['p99'], '{:.0f}')} / max {_f(st['max'], '{:.0f}')} us",
                     "reference", ""))
    g = b.get("graph")
    if g:
        fl = g.get("floor") or {}
        if fl:
            rt, ff = fl["realtime_processes"], fl["realtime_processes_sched_fifo"]
            rows.append(("graph.floor: bare ping-pong, lockstep round trips/s (one process / two)",
                         f"{_f(fl['lockstep_in_process_round_trips_per_s'], '{:.0f}')} / "
                         f"{_f(fl['lockstep_processes_round_trips_per_s'], '{:.0f}')}", "reference", ""))
            rows.append(("graph.floor: realtime 1 kHz from a thread, two processes",
                         f"{_f(100 * rt['late_fraction'], '{:.2f}')} % late (SCHED_FIFO "
                         f"{_f(100 * ff['late_fraction'], '{:.2f}')} %), latency p50 {_f(rt['latency_us']['p50'], '{:.0f}')}"
                         f" / p99 {_f(rt['latency_us']['p99'], '{:.0f}')} us, {_f(rt.get('cpu_percent_both'), '{:.0f}')}"
                         f" % of a core", "reference", ""))

        def of_floor(rtf, key):   # a graph's realtime factor against the floor's (1 round trip per tick)
            f = fl.get(key)
            return f" = {rtf / (f / 1000.0):.2f} of the floor's {f / 1000.0:.1f}x" if f and rtf else ""
        for key, title, target in (("direct_lockstep", "direct engine, lockstep (S1, 20 s; no DDS)",
                                    TARGETS["rtf_direct"]),
                                   ("in_process_lockstep", "graph, in-process lockstep (S1, 20 s)",
                                    TARGETS["rtf_in_process"]),
                                   ("in_process_lockstep_record", "graph, in-process lockstep, recording",
                                    TARGETS["rtf_record"]),
                                   ("processes_lockstep", "graph, separate processes, lockstep",
                                    TARGETS["rtf_processes"]),
                                   ("processes_lockstep_tuned", f"graph, separate processes, lockstep, "
                                    f"cpu_dma_latency {CPU_DMA_LATENCY_US}", TARGETS["rtf_processes"]),
                                   ("vehicle_lockstep", "graph, vehicle process (sim + inner) + NMPC, pinned, lockstep",
                                    TARGETS["rtf_processes"])):
            r = g.get(key)
            if not r:
                continue
            floor_key = "lockstep_in_process_round_trips_per_s" if "in_process" in key or "direct" in key else \
                "lockstep_processes_round_trips_per_s"
            rows.append((title, f"realtime factor {_f(r['realtime_factor'])}{of_floor(r['realtime_factor'], floor_key)}"
                         f" ({_f(r['wall_s'], '{:.1f}')} s wall, {_f(r['cpu_percent_total'], '{:.0f}')} % of a core, "
                         f"{_f(r.get('cpu_s_per_sim_s'), '{:.2f}')} CPU-s per sim-s)",
                         f">= {target:g}x real time", _verdict(None if r["realtime_factor"] is None
                                                              else r["realtime_factor"] >= target)))
            if "in_process" in key or "direct" in key:
                continue
            # inside the running graph, where the processes compete for the cores
            ns, us = r.get("nmpc_solve_ms") or {}, r.get("inner_compute_us") or {}
            rows.append(("... NMPC solve inside this graph", f"median {_f(ns.get('p50'))} / p99 {_f(ns.get('p99'))} ms",
                         f"p99 <= {TARGETS['graph_nmpc_p99']:g} ms",
                         _verdict(None if ns.get("p99") is None else ns["p99"] <= TARGETS["graph_nmpc_p99"])))
            rows.append(("... inner tick inside this graph", f"median {_f(us.get('p50'), '{:.0f}')} / p99 "
                         f"{_f(us.get('p99'), '{:.0f}')} us", f"p99 <= {TARGETS['graph_inner_p99']:g} us",
                         _verdict(None if us.get("p99") is None else us["p99"] <= TARGETS["graph_inner_p99"])))
        for key, how in (("realtime", "separate processes"),
                         ("realtime_sched_fifo", f"separate processes, SCHED_FIFO {SCHED_FIFO_PRIORITY}"),
                         ("realtime_tuned", f"separate processes, SCHED_FIFO {SCHED_FIFO_PRIORITY}, "
                                            f"cpu_dma_latency {CPU_DMA_LATENCY_US}"),
                         ("realtime_vehicle", "vehicle process (sim + inner) + NMPC, pinned"),
                         ("realtime_vehicle_tuned", f"vehicle process + NMPC, pinned, SCHED_FIFO "
                                                    f"{SCHED_FIFO_PRIORITY}, cpu_dma_latency {CPU_DMA_LATENCY_US}")):
            r = g.get(key)
            if not r:
                continue
            per = ", ".join(f"{k} {_f(v, '{:.0f}')}" for k, v in (r.get("cpu_percent_per_node") or {}).items())
            lat = r.get("latency_us") or {}
            crash = f"; vehicle lost at {r['crash_time_s']:.1f} s" if r.get("crashed") and r.get("crash_time_s") else ""
            fl_late = (fl.get("realtime_processes") or {}).get("late_fraction")
            rows.append((f"graph, realtime, {how}, recording: missed 1 kHz deadlines",
                         f"{_f(100 * r['deadline_miss_fraction_1khz'], '{:.1f}')} % of {r['ticks']} ticks{crash}"
                         + (f" (floor {100 * fl_late:.2f} %)" if fl_late is not None else ""),
                         "< 1 %", _verdict(r["deadline_miss_fraction_1khz"] < TARGETS["miss_1khz"])))
            m100 = r.get("deadline_miss_fraction_100hz")
            rows.append(("... missed 100 Hz (NMPC) deadlines", f"{_f(None if m100 is None else 100 * m100, '{:.1f}')} %",
                         "reference", ""))
            rows.append(("... CPU in total (per node, % of a core)",
                         f"{_f(r['cpu_percent_total'], '{:.0f}')} % ({per})", "< 100 % of one core",
                         _verdict(None if r["cpu_percent_total"] is None
                                  else r["cpu_percent_total"] < TARGETS["cpu_total"])))
            rows.append(("... latency imu -> rotor_speed_cmd",
                         f"p50 {_f(lat.get('p50'), '{:.0f}')} / p99 {_f(lat.get('p99'), '{:.0f}')} us", "reference", ""))
    c = b.get("cold_start_s")
    if c:
        rows.append(("cold start, launch -> first horizon",
                     f"cold cache {_f(c.get('cold'))} s, warm {_f(c.get('warm'))} s", "warm < 5 s",
                     _verdict(None if c.get("warm") is None else c["warm"] < TARGETS["warm_start"])))
    return rows


def table_markdown(b: dict, dated: bool = True) -> str:
    """The bench's one table with its conditions (`dated`: with the date of the run, as bench.md
    has it; the docs page keeps the machine and the load, not the day)."""
    m = b.get("machine", {})
    head = (("Measured " + (f"{b.get('date', '?')} " if dated else ""))
            + f"on {m.get('cores', '?')} cores ({m.get('cpu', '?')}, "
            f"{m.get('memory_gib', '?')} GiB, {m.get('os', '?')}, Python {m.get('python', '?')}); "
            f"other processes used {_f(b.get('load', {}).get('others_cpu_percent'), '{:.0f}')} % of a core on average "
            f"during the run (load average {_f(b.get('load', {}).get('loadavg_1min'))}); "
            f"`tdcqp bench` took {_f(b.get('wall_s'), '{:.0f}')} s{' (--quick: tiny samples)' if b.get('quick') else ''}."
            + (f" NMPC RTI, inner-loop and simulator rows: the run with the lowest median of "
               f"{b['sizes']['repeat']} interleaved runs (all runs' medians in bench.json)."
               if b.get("sizes", {}).get("repeat", 1) > 1 else "") + "\n\n")
    lines = ["| what | measured | target | |", "|---|---|---|---|"]
    lines += [f"| {a} | {f} | {t} | {v} |" for a, f, t, v in table_rows(b)]
    lines += [f"| section {k} | FAILED: {v} | | |" for k, v in (b.get("errors") or {}).items()]
    by = (b.get("load") or {}).get("by_section") or {}
    tail = ""
    if by:
        tail = ("\nCPU used by other processes while each section ran (% of one core; 200 = both cores): "
                + ", ".join(f"{k} {_f(v.get('others_cpu_percent'), '{:.0f}')}" for k, v in by.items()) + ".\n")
    return head + "\n".join(lines) + "\n" + tail


# ============================================================================ command
def run_bench(out: Path, sizes: Sizes, sections=SECTIONS, quick: bool = False, log=print) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _bench_domain()
    b: dict = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
               "machine": machine_info(), "quick": quick, "sizes": dataclasses.asdict(sizes),
               "sections": list(sections)}
    t0 = time.monotonic()
    total = LoadMeter().start()
    loads, errors = {}, {}

    def section(name, title, fn):
        """One section; a failure is reported in bench.json / the table, the others still run."""
        if name not in sections:
            return
        log(title)
        meter = LoadMeter().start()
        try:
            fn()
        except Exception as e:   # noqa: BLE001  (the run goes on; the exit status says it failed)
            import traceback
            errors[name] = f"{type(e).__name__}: {e}"
            log(f"  {name} FAILED: {errors[name]}\n" + traceback.format_exc())
        loads[name] = meter.stop()

    def inner():
        b["inner"], b["inner_saturated"], b["inner_variants"] = bench_inner(sizes, log)
    section("nmpc", "NMPC (closed-loop chirp, nominal plant):", lambda: b.__setitem__("nmpc", bench_nmpc(sizes, log)))
    section("inner", "inner loop (synthetic closed loop):", inner)
    section("sim", "simulator:", lambda: b.__setitem__("sim", bench_sim(sizes, log)))
    section("graph", "graph (tdcqp_bringup.runner):",
            lambda: b.__setitem__("graph", bench_graph(sizes, out / "graph", log)))
    section("cold", "cold start:", lambda: b.__setitem__("cold_start_s", bench_cold_start(sizes, out, log)))
    if errors:
        b["errors"] = errors
    b["wall_s"] = time.monotonic() - t0
    b["load"] = total.stop()
    b["load"]["by_section"] = loads
    (out / "bench.json").write_text(json.dumps(b, indent=2) + "\n")
    md = table_markdown(b)
    (out / "bench.md").write_text(md)
    log("\n" + md)
    log(f"written: {out / 'bench.json'}, {out / 'bench.md'}")
    return b


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("bench", help="measure every budget of the stack -> DIR/bench.json",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/bench", help="directory for bench.json, bench.md and the graph runs")
    p.add_argument("--quick", action="store_true", help="tiny sample counts (checks the harness, not the budgets)")
    p.add_argument("--docs", default=None, metavar="FILE",
                   help="also put the table into FILE between its tdcqp bench --docs markers (make bench: "
                        "docs/benchmarks.md), replacing the last one")
    p.add_argument("--sections", default=",".join(SECTIONS),
                   help=f"comma-separated subset of {','.join(SECTIONS)} (default: all)")
    p.set_defaults(func=cmd_bench)
    return p


def cmd_bench(args) -> int:
    sections = tuple(s.strip() for s in args.sections.split(",") if s.strip())
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        print(f"tdcqp bench: unknown section(s) {bad}; allowed: {', '.join(SECTIONS)}", file=sys.stderr)
        return 2
    sizes = Sizes.quick() if args.quick else Sizes()
    b = run_bench(Path(args.out), sizes, sections, quick=args.quick)
    if args.docs:
        write_docs_table(Path(args.docs), table_markdown(b, dated=False))
        print(f"the table replaced in {args.docs}")
    return 1 if b.get("errors") else 0


#: the lines between which `tdcqp bench --docs FILE` puts its table (the rest of FILE is kept)
DOCS_BEGIN, DOCS_END = "<!-- tdcqp bench --docs: begin -->", "<!-- tdcqp bench --docs: end -->"


def write_docs_table(path: Path, table: str) -> None:
    """Replace the block between DOCS_BEGIN and DOCS_END of `path` with `table` (one table of
    the latest figures: replaced, never appended).  ValueError if the markers are missing."""
    text = path.read_text()
    a, b = text.find(DOCS_BEGIN), text.find(DOCS_END)
    if a < 0 or b < a:
        raise ValueError(f"{path}: no block {DOCS_BEGIN} ... {DOCS_END} to put the table in")
    path.write_text(text[:a + len(DOCS_BEGIN)] + "\n" + table.rstrip() + "\n" + text[b:])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--probe"]:
        return probe_main(argv[1])
    ap = argparse.ArgumentParser(prog="tdcqp")
    sub = ap.add_subparsers(dest="cmd")
    add_parser(sub)
    return cmd_bench(ap.parse_args(["bench", *argv]))


if __name__ == "__main__":
    sys.exit(main())
