"""tdcqp: the launcher.

  tdcqp run --scenario S1..S4|hover|figure8|FILE --inner none|tdc|tdcqp|indi [--duration T]
            [--seed N] [--clock lockstep|realtime] [--engine graph|direct] [--in-process] [--record]
            [--fault NAME@T[:DURATION] ...] --out DIR
  tdcqp demo [--out DIR]          the paper's headline scenario (S4) with the three controllers
  tdcqp table2 [--out DIR]        Table II: four scenarios x three controllers, figures like Fig. 3-5
  tdcqp report BAG --out DIR      metrics.json and figure from a recorded bag
  tdcqp bench [--out DIR]         every budget of the stack measured -> DIR/bench.json
  tdcqp sweep SPEC.yaml --out DIR [--jobs N | --scheduler ADDRESS]
                                  Monte Carlo flights -> crash map, RMS box plots, summary table

Exit status: 0 on a completed run, 1 on a crash, 2 on a failed node or bad arguments, 130 when
stopped by Ctrl-C or SIGTERM
(a node killed by an injected --fault nmpc_kill is reported, but is what was asked for).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from tdcqp_bringup.faults import FAULTS
from tdcqp_bringup.report import TITLES as CONTROLLER_TITLES
from tdcqp_bringup.runner import ENGINES
from tdcqp_bringup.scenario import CLOCK_MODES, INNER_MODES, PROFILES, RunConfig, split_controller

PAPER_CONTROLLERS = ("none", "tdc", "tdcqp")
#: Table II's columns: the paper's three, then TDC-QP with the robust profile
TABLE2_CONTROLLERS = PAPER_CONTROLLERS + ("tdcqp:robust",)


def _fmt_vec(v, digits):
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def cell(metrics: dict | None) -> tuple[str, str]:
    """(e_p, e_q) cells of Table II for one run."""
    if metrics is None:
        return "FAILED", "FAILED"
    if metrics["crashed"]:
        return f"CRASH ({metrics['crash_time_s']:.1f} s)", "CRASH"
    if metrics["rms_position_m"] is None:
        return "n/a", "n/a"
    return _fmt_vec(metrics["rms_position_m"], 3), _fmt_vec(metrics["rms_attitude_deg"], 3)


def table_markdown(results: dict, scenarios, controllers) -> str:
    head = "| Scenario | error | " + " | ".join(CONTROLLER_TITLES[c] for c in controllers) + " |"
    lines = [head, "|" + "---|" * (2 + len(controllers))]
    for s in scenarios:
        cells = [cell(results.get((s, c))) for c in controllers]
        lines.append(f"| {s} | e_p,RMS [m] | " + " | ".join(c[0] for c in cells) + " |")
        lines.append("| | e_q,RMS [deg] | " + " | ".join(c[1] for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _fault_line(f: dict) -> str:
    trig = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in f["triggered"].items())
    return f"fault {f['spec']} ({f['what']}): {'survived' if f['survived'] else 'NOT SURVIVED'}; {trig}"


def unexpected_failures(m: dict) -> list[str]:
    """failed_nodes of a run, less a node killed by the run's own nmpc_kill fault."""
    killed = any(f["fault"] == "nmpc_kill" for f in m.get("faults", []))
    return [n for n in m["failed_nodes"] if not (killed and n.startswith("nmpc_node"))]


def cmd_run(a) -> int:
    from tdcqp_bringup import twohosts
    from tdcqp_bringup.faults import check_faults
    from tdcqp_bringup.runner import RunFailed, run
    try:
        cfg = RunConfig(a.scenario, inner=a.inner, seed=a.seed, clock=a.clock, duration=a.duration,
                        sched_fifo=a.sched_fifo, cpu_dma_latency=a.cpu_dma_latency, pin=a.pin,
                        namespace=a.namespace or "", faults=tuple(a.fault or ()), profile=a.profile,
                        record_internals=a.record_internals)
        if a.hosts == "two" and twohosts.PLAN_ENV not in os.environ:
            if a.in_process:
                raise ValueError("--hosts two runs the NMPC on another host: separate processes (no --in-process)")
            check_faults(cfg.faults, cfg.sim_duration(), False, cfg.inner, two_hosts=True)
            return twohosts.launch_on_two_hosts(_launcher() + a.argv, Path(a.out), a.link_mtu, a.link_rate)
        if a.engine == "direct" and (a.in_process or a.hosts == "two"):
            raise ValueError("--engine direct has no processes or hosts: not with --in-process or --hosts two")
        m = run(cfg, Path(a.out), in_process=a.in_process, record=a.record, executor=a.executor,
                vehicle_process=a.vehicle_process, engine=a.engine)
    except (ValueError, RunFailed, twohosts.HostsError) as e:
        print(f"tdcqp run: {e}", file=sys.stderr)
        return 2
    e_p, e_q = cell(m)
    print(f"{m['scenario']} {m['inner']}: {m['end_state']}, e_p RMS {e_p} m, e_q RMS {e_q} deg, "
          f"bound violations {m['input_bound_violations']}, saturated {100 * m['saturated_fraction']:.1f} %, "
          f"{m['duration_s']:.1f} s sim in {m['wall_s']:.1f} s wall (x{m['realtime_factor'] or 0:.2f})")
    for f in m.get("faults", []):
        print(_fault_line(f))
    if m["failed_nodes"]:
        print(f"failed nodes: {', '.join(m['failed_nodes'])}")
    print(f"metrics: {Path(a.out) / 'metrics.json'}" + (f", bag: {m['bag']}" if m["bag"] else ""))
    if unexpected_failures(m) or m["end_state"] in ("failed", "lost", "timeout"):
        return 2
    if m["crashed"]:
        return 1
    return 130 if m["end_state"] == "interrupted" else 0   # 130: stopped by a signal, as a shell says


def cmd_dds_profile(a) -> int:
    from tdcqp_core.config import share_file
    from tdcqp_bringup.twohosts import write_host_profile
    out = write_host_profile(share_file("tdcqp_bringup", "config/fastdds.xml"), Path(a.out), a.address, a.peer)
    print(f"wrote {out}: export FASTRTPS_DEFAULT_PROFILES_FILE={out.resolve()} ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT")
    return 0


def _launcher() -> list[str]:
    return [sys.executable, "-m", "tdcqp_bringup.cli"]


def run_matrix(scenarios, controllers, out: Path, jobs: int = 2, engine: str = "direct") -> dict:
    """Every (scenario, controller) pair, `jobs` at a time in worker processes that each fly one
    run after another (the imports and the parsed files are paid once per worker, not per run),
    each worker on a ROS domain of its own (sweep.claim_domain from ROS_DOMAIN_ID, else 100, up)
    so that parallel runs do not hear each other.  `engine`: direct, or graph (in one process)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from tdcqp_bringup.sweep import _worker_init
    # the longest flights first (S2's 37 s before the 30 s ones): the last to start are short
    # and the two workers end together
    length = {s: RunConfig(s).sim_duration() for s in scenarios}
    pairs = sorted(((s, c) for s in scenarios for c in controllers), key=lambda sc: -length[sc[0]])
    lo = min(int(os.environ.get("ROS_DOMAIN_ID") or 100), 232 - jobs)
    domains = (lo, min(232, lo + 8 * jobs))
    results: dict = {}
    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(pairs)), mp_context=ctx, initializer=_worker_init) as pool:
        futs = {pool.submit(_matrix_run, s, c, str(out), domains, engine): (s, c) for s, c in pairs}
        for n, fut in enumerate(as_completed(futs), 1):
            s, c = futs[fut]
            mfile = out / f"{s}_{_dirname(c)}" / "metrics.json"
            fut.result()
            results[(s, c)] = json.loads(mfile.read_text()) if mfile.exists() else None
            e_p, e_q = cell(results[(s, c)])
            print(f"[{n}/{len(pairs)}] {s} {CONTROLLER_TITLES[c]}: e_p {e_p}, e_q {e_q} "
                  f"({time.monotonic() - t0:.0f} s)", flush=True)
    return {pair: results[pair] for pair in pairs}


def _matrix_run(s: str, c: str, out: str, domains: tuple[int, int], engine: str) -> None:
    """A worker's run of the matrix: the flight `tdcqp run --scenario s --inner c` flies, its log
    in OUT/<run>.log; a run that fails says why there (its metrics.json is then missing)."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.sweep import _output_to, claim_domain
    claim_domain(*domains)
    mode, profile = split_controller(c)
    with open(Path(out) / f"{s}_{_dirname(c)}.log", "w") as logf, _output_to(logf):
        try:
            run(RunConfig(s, inner=mode, profile=profile), Path(out) / f"{s}_{_dirname(c)}",
                in_process=engine == "graph", engine=engine, log=lambda line: print(line, file=logf, flush=True))
        except Exception as e:  # noqa: BLE001  one run that cannot fly is a missing cell, not a dead table
            print(f"run failed: {type(e).__name__}: {e}", file=logf, flush=True)


def _dirname(controller: str) -> str:
    """A run's directory name part: tdcqp:robust -> tdcqp_robust."""
    return controller.replace(":", "_")


def write_figures(results: dict, scenarios, out: Path) -> list[Path]:
    """One figure like Fig. 3-5 per scenario, from each run's timeseries.npz."""
    import numpy as np
    from tdcqp_bringup.report import scenario_figure
    figures = []
    for s in scenarios:
        runs = {}
        for (s2, c), m in results.items():
            f = out / f"{s}_{_dirname(c)}" / "timeseries.npz"
            if s2 == s and m and f.exists():
                runs[c] = {"ts": dict(np.load(f)), "metrics": m}
        if runs:
            figures.append(scenario_figure(s, runs, RunConfig(s).trajectory(), out / f"fig_{s}.png"))
    return figures


def cmd_report(a) -> int:
    from tdcqp_bringup.report import report_bag
    try:
        m = report_bag(Path(a.bag), Path(a.out))
    except (ValueError, FileNotFoundError) as e:
        print(f"tdcqp report: {e}", file=sys.stderr)
        return 2
    e_p, e_q = cell(m)
    print(f"{m['scenario']} {m['inner']}: e_p RMS {e_p} m, e_q RMS {e_q} deg; written to {a.out}")
    return 0


def cmd_matrix(a, scenarios) -> int:
    out = Path(a.out)
    t0 = time.monotonic()
    controllers = TABLE2_CONTROLLERS if a.cmd == "table2" else PAPER_CONTROLLERS
    results = run_matrix(scenarios, controllers, out, jobs=a.jobs, engine=a.engine)
    md = table_markdown(results, scenarios, controllers)
    wall = time.monotonic() - t0
    figures = write_figures(results, scenarios, out)
    (out / "table2.md").write_text(md + f"\nWall time: {wall:.0f} s for {len(results)} runs.\n")
    (out / "table2.json").write_text(json.dumps([m for m in results.values() if m], indent=2) + "\n")
    print(md)
    print(f"{len(results)} runs in {wall:.0f} s wall; table: {out / 'table2.md'}, metrics: {out / 'table2.json'}")
    print("figures: " + ", ".join(str(f) for f in figures))
    return 0 if all(results.values()) else 2


FAULT_HELP = ("inject a fault (repeatable): NAME@T[:DURATION], T and DURATION in s of sim time; NAME one of "
              + ", ".join(FAULTS) + " (docs/faults-and-failsafes.md)")


def add_run_parser(sub) -> None:
    r = sub.add_parser("run", help="run one scenario with one inner loop")
    r.add_argument("--scenario", required=True, help="S1..S4, hover, figure8, or a scenario YAML file")
    r.add_argument("--inner", default="tdcqp", choices=INNER_MODES)
    r.add_argument("--profile", default=None, choices=PROFILES,
                   help="inner_node's and nmpc_node's profile: paper (the paper's law, the packages' default) or "
                        "robust (the options beyond it; docs/profiles.md)")
    r.add_argument("--duration", type=float, default=None, help="s of sim time (default: the whole trajectory)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--clock", default="lockstep", choices=CLOCK_MODES)
    r.add_argument("--sched-fifo", type=int, default=0, metavar="PRIORITY",
                   help="the simulator's clock thread and the inner loop under SCHED_FIFO at this priority "
                        "(1-99, needs root or CAP_SYS_NICE; 0 = off, the default; docs/realtime.md)")
    r.add_argument("--cpu-dma-latency", type=int, default=-1, metavar="US",
                   help="the simulator and the inner loop hold /dev/cpu_dma_latency at this while they run: "
                        "no CPU enters an idle state slower to leave (0: idle CPUs poll; machine-wide, needs "
                        "root; -1 = off, the default; docs/realtime.md)")
    r.add_argument("--engine", default="graph", choices=ENGINES,
                   help="graph: the ROS 2 graph (default); direct: the same nodes in lockstep without DDS "
                        "(the same flight, several times faster; no realtime, nmpc_kill or link_down)")
    r.add_argument("--in-process", action="store_true", help="spin every node in one executor")
    r.add_argument("--vehicle-process", action="store_true",
                   help="sim_node and inner_node composed in one process (`ros2 run tdcqp_bringup vehicle`), "
                        "the NMPC in its own (docs/realtime.md)")
    r.add_argument("--pin", action="store_true",
                   help="the simulator and the inner loop on the last CPU, the NMPC on the one before, the launcher "
                        "on the others (each node's cpu_affinity; docs/realtime.md)")
    r.add_argument("--record", action="store_true", help="write a rosbag2 (MCAP) bag of every topic to OUT/bag")
    r.add_argument("--record-internals", action="store_true",
                   help="inner/status on every tick, and its nu, x2dot_0, u0, du (per tick, with their stamps) in "
                        "OUT/timeseries.npz (status_t, status_nu, status_acceleration, status_u0, status_du)")
    r.add_argument("--namespace", default="", help="run the vehicle's graph under this namespace")
    r.add_argument("--executor", default=None, choices=("events", "single", "multi"))
    r.add_argument("--fault", action="append", metavar="NAME@T[:DURATION]", help=FAULT_HELP)
    r.add_argument("--hosts", default="one", choices=("one", "two"),
                   help="two: the NMPC on a second host, DDS over UDP across a veth link (docs/two-machines.md)")
    r.add_argument("--link-mtu", type=int, default=1500, help="--hosts two: the link's MTU in bytes")
    r.add_argument("--link-rate", type=float, default=None, help="--hosts two: the link's rate limit in kbit/s (tbf)")
    r.add_argument("--out", required=True)
    r.set_defaults(func=cmd_run)


#: entry-point group of the launcher's subcommands that other packages bring (tdcqp_bench: `bench`);
#: each entry is a function add_parser(subparsers) that sets the subcommand's func
PLUGIN_GROUP = "tdcqp.commands"


def add_plugin_parsers(sub) -> None:
    """The subcommands of the installed packages that register one under PLUGIN_GROUP (the
    launcher imports none of them by name: `tdcqp bench` exists where tdcqp_bench is built)."""
    from importlib.metadata import entry_points
    for ep in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
        ep.load()(sub)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tdcqp", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    add_run_parser(sub)
    for name, default, engine, helptext in (
            ("demo", "out/demo", "graph", "the headline scenario S4 with NMPC, TDC, TDC-QP"),
            ("table2", "out/table2", "direct", "Table II: S1..S4 x NMPC, TDC, TDC-QP")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--out", default=default)
        p.add_argument("--jobs", type=int, default=2, help="runs at once (default 2: one per core)")
        p.add_argument("--engine", default=engine, choices=ENGINES,
                       help=f"direct: the nodes without DDS; graph: the ROS 2 graph in one process (default {engine})")
    rp = sub.add_parser("report", help="metrics.json and figure from a bag recorded with tdcqp run --record")
    rp.add_argument("bag")
    rp.add_argument("--out", required=True)
    add_plugin_parsers(sub)
    dp = sub.add_parser("dds-profile", help="a Fast DDS profile for one of two hosts: UDP on ADDRESS, "
                                            "unicast discovery to the peers, no multicast (docs/two-machines.md)")
    dp.add_argument("--address", required=True, help="this host's address on the link")
    dp.add_argument("--peer", action="append", required=True, help="the other host's address (repeatable)")
    dp.add_argument("--out", required=True, help="the profile file to write")
    dp.set_defaults(func=cmd_dds_profile)
    from tdcqp_bringup import sweep
    sweep.add_parser(sub)
    from tdcqp_bringup import paramdoc; paramdoc.add_parser(sub)
    argv = sys.argv[1:] if argv is None else list(argv)
    a = ap.parse_args(argv)
    a.argv = argv
    if getattr(a, "func", None) is not None:
        return a.func(a)
    if a.cmd == "report":
        return cmd_report(a)
    if a.cmd == "demo":
        return cmd_matrix(a, ["S4"])
    return cmd_matrix(a, ["S1", "S2", "S3", "S4"])


if __name__ == "__main__":
    sys.exit(main())
