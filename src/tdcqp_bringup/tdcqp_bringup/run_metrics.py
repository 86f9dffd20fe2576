"""A run's metrics (metrics.json, docs/metrics-and-bags.md) from what the run monitor kept:
one module for `tdcqp run` (runner), the testing API and `tdcqp report` (a recorded bag).

    make_metrics(cfg, result, bag)     -> metrics.json's dict of a run (runner / direct / testing result)
    metrics_from_data(cfg, data, ...)  -> the figures every run has, from a RunData (live or a bag)
    realtime_line(m), starvation(...)  -> the last line of a realtime run, and why it was starved
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from tdcqp_core.metrics import percentiles, tracking_errors
from tdcqp_core.ros import diagnostics
from tdcqp_bringup.faults import summarize
from tdcqp_bringup.scenario import RunConfig


def write_outputs(out_dir: Path, metrics: dict, monitor, window=None) -> None:
    """A run's files: OUT/metrics.json and OUT/timeseries.npz; with the loop's internals recorded
    (tdcqp run --record-internals) and the tracking window given, OUT/internals.png (the time-delay
    estimate against the truth) and its lags in metrics.json (tde_lag_ms)."""
    out_dir = Path(out_dir)
    ts = monitor.data.arrays()
    monitor.data.save(out_dir / "timeseries.npz", ts)
    if window is not None and ts.get("status_t") is not None and ts["status_t"].size:
        from tdcqp_bringup.report import internals_figure
        metrics["tde_lag_ms"] = internals_figure(ts, window, out_dir / "internals.png")
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")


def realtime_line(m: dict) -> str:
    """The one line a realtime run ends with: late ticks, latency, CPU."""
    frac, lat, cpu = m.get("deadline_miss_fraction"), m.get("latency_imu_cmd_us") or {}, m.get("cpu_percent_total")
    dma = m.get("cpu_dma_latency") or {}
    per = ", ".join(f"{k} {100 * v / m['wall_s']:.0f}" for k, v in (m.get("cpu_s") or {}).items()
                    if v is not None and m.get("wall_s"))
    return (f"realtime: late 1 kHz ticks {m['deadline_misses']}"
            + (f" ({100 * frac:.2f} %)" if frac is not None else "")
            + (f", latency imu->rotor_speed_cmd p50 {lat['p50']:.0f} / p99 {lat['p99']:.0f} us" if lat else "")
            + (f", CPU {cpu:.0f} % of a core ({per})" if cpu is not None else "")
            + f", SCHED_FIFO sim {m.get('sched_fifo') or 'off'}, inner {m.get('sched_fifo_inner') or 'off'}"
            + (f", cpu_dma_latency sim {dma.get('sim_node') or 'off'}, inner {dma.get('inner_node') or 'off'}"
               if any(v not in (None, "off") for v in dma.values()) else "")
            + (f"; STARVED: {', '.join(m['starved'])}" if m.get("starved") else "; kept up"))


#: a realtime run with more late 1 kHz ticks than this was starved of CPU
STARVED_LATE_FRACTION = 0.01


def starvation(m: dict, sim: dict, inner: dict, faults: bool) -> list[str]:
    """Why a realtime run counts as starved (the computer ran late), each reason a short
    phrase; [] if it kept up: late 1 kHz ticks above STARVED_LATE_FRACTION, ESC timeouts
    (no command for esc.timeout), horizons the inner loop had to follow past their time or
    brake without (its late-horizon ticks, unless a fault was injected)."""
    why = []
    frac = m.get("deadline_miss_fraction")
    if frac is not None and frac > STARVED_LATE_FRACTION:
        why.append(f"{100 * frac:.1f} % of the 1 kHz ticks late")
    if sim.get("esc_timeouts"):
        why.append(f"{int(sim['esc_timeouts'])} ESC timeouts (longest command gap "
                   f"{float(sim.get('longest_command_gap_ms', 0.0)):.0f} ms)")
    late = diagnostics.count(inner, "loop.late_horizon_ticks") if inner else 0
    if late and not faults:
        why.append(f"{late} ticks on a late horizon")
    return why


def inner_tick_metrics(report: dict | None) -> dict | None:
    """The inner loop's own per-tick counts (its report's keys `metrics.*`, diagnostics.METRICS)
    as floats, or None if the report has none."""
    if not report or diagnostics.METRICS + "window_ticks" not in report:
        return None
    return {k: None if v is None else float(v) for k, v in diagnostics.section(report, diagnostics.METRICS).items()}


def saturated_fraction(inner: dict, trajectory) -> float | None:
    """Fraction of the tracking phase's ticks with a rotor at a limit (take-off and landing,
    where idle rotors sit at u_min on the ground, are excluded like the RMS errors), from the
    loop's counts over metrics.window (inner_tick_metrics; tdcqp run sets it to the tracking
    interval); None if the loop counted its ticks over another interval."""
    t0, t1 = trajectory.tracking_interval
    n = int(inner.get("window_ticks", 0))
    if n and (inner.get("window_start"), inner.get("window_end")) != (float(t0), float(t1)):
        return None
    return int(inner["saturated_ticks"]) / n if n else 0.0


def make_metrics(cfg: RunConfig, result: dict, bag: Path | None) -> dict:
    data = result["monitor"].data
    inner_summary = result.get("node_summaries", {}).get("inner_node")
    m = metrics_from_data(cfg, data, result["monitor"].wall_start, bag,
                          interrupted=result["interrupted"], failed_nodes=result["failed_nodes"],
                          inner_report=diagnostics.report(inner_summary) or None)
    published = {}
    for summary in [result.get("sim") or {}, *result.get("node_summaries", {}).values()]:
        published.update(summary.get("published", {}))
    # what each node reported (docs/time-and-lockstep.md "Rates"): its own summary in-process, else its last /diagnostics
    reports = data.node_reports()
    summaries = {diagnostics.SIM: result.get("sim"), diagnostics.INNER: inner_summary,
                 diagnostics.NMPC: result.get("node_summaries", {}).get("nmpc_node")}
    last = {node: summaries[key] or reports.get(key) or {} for key, node in diagnostics.NODE_OF.items()}
    m["cpu_affinity"] = {node: s.get("cpu_affinity") for node, s in last.items()}
    # and the PM QoS request of the two nodes that have one (realtime.cpu_dma_latency)
    m["cpu_dma_latency"] = {node: last[node].get("cpu_dma_latency") for node in ("sim_node", "inner_node")}
    # rejoins the NMPC started (docs/faults-and-failsafes.md "The rejoin"): its own summary, else its last /diagnostics
    m["nmpc_rejoins"] = diagnostics.count(diagnostics.report(summaries[diagnostics.NMPC]) or reports.get(diagnostics.NMPC),
                                          "rejoins")
    if cfg.faults:
        # the nodes' own summaries (in-process), else what they last said on /diagnostics
        reports = {k: diagnostics.report(v) for k, v in summaries.items() if v} or data.node_reports()
        m["faults"] = summarize(cfg.faults, data, reports, failed_nodes=m["failed_nodes"], crashed=m["crashed"],
                                crash_time=m["crash_time_s"], trajectory=cfg.trajectory())
    else:
        m["faults"] = []
    # publisher-side counts: the nodes' own (in-process), else their last /diagnostics
    m["published"] = published or result["monitor"].data.published_counts() or None
    # which QP path answered how many ticks: the inner loop's own counters, else its last /diagnostics
    inner = diagnostics.report(inner_summary) or result["monitor"].data.node_reports().get(diagnostics.INNER, {})
    m["qp_paths"] = {k.split("qp_path_")[1]: int(v) for k, v in inner.items() if "qp_path_" in k} or None
    cpu = result.get("cpu_s") or {"process": time.process_time() - result.get("cpu_start", 0.0)}
    m["cpu_s"] = cpu
    m["two_hosts"] = result.get("two_hosts")
    m["engine"] = result.get("engine", "graph")
    if cfg.clock == "realtime":
        m["starved"] = starvation(m, data.sim_status or result.get("sim") or {}, inner, bool(cfg.faults))
    m["cpu_percent_total"] = 100.0 * sum(v for v in cpu.values() if v) / m["wall_s"] if m["wall_s"] else None
    return m


def metrics_from_data(cfg: RunConfig, m, wall_start: float | None, bag: Path | None,
                      interrupted: bool = False, failed_nodes=(), inner_report: dict | None = None) -> dict:
    """metrics.json (docs/metrics-and-bags.md "metrics.json") from a run's data.

    The per-tick figures of the inner loop (input_bound_violations, command_bound_violations,
    saturated_fraction, inner_compute_us, horizon_age_ms, hover_hold_s) are the loop's own
    counts over every tick (inner_node._count_tick, the one place they are computed), read from
    its report (inner_report, default: its last /diagnostics); a loop that never reported
    counted no tick."""
    sim_status = m.sim_status
    crashed = sim_status.get("crashed") is True
    crash_time = sim_status.get("crash_time") if crashed else None
    traj = cfg.trajectory()
    err = tracking_errors(m.truth_t, m.truth_p, m.truth_q, traj) if m.truth_t else {
        "rms_position_m": None, "rms_attitude_deg": None}
    if inner_report is None and hasattr(m, "node_reports"):
        inner_report = m.node_reports().get(diagnostics.INNER)
    inner = inner_tick_metrics(inner_report) or {}
    count = lambda key: int(inner.get(key, 0))                                            # noqa: E731
    # {p50, p99, max} (metrics.percentiles) of the loop's samples, reported as NAME_p50, ...
    samples = lambda name: {k: inner.get(f"{name}_{k}") for k in percentiles(())}         # noqa: E731
    wall = float(sim_status.get("wall_time", time.monotonic() - wall_start if wall_start else 0.0))
    sim_time = float(sim_status.get("sim_time", 0.0))
    ticks = int(sim_status.get("ticks", 0))
    return {
        "scenario": cfg.scenario, "inner": cfg.inner,
        "profile": cfg.node_parameters("inner_node").get("profile", "paper"),
        "seed": cfg.seed, "clock": cfg.clock,
        "duration_s": sim_time,
        "crashed": crashed, "crash_time_s": crash_time,
        "crash_reason": sim_status.get("crash_reason") or None,
        "rms_position_m": None if crashed else err["rms_position_m"],
        "rms_attitude_deg": None if crashed else err["rms_attitude_deg"],
        # the law's input u = u0 + du against [u_min, u_max], each command against [w_min, w_max]
        # (tdcqp_core.metrics.input_bounds_sq, command_bounds)
        "input_bound_violations": count("input_bound_violations"),
        "command_bound_violations": count("command_bound_violations"),
        "saturated_fraction": saturated_fraction(inner, traj),
        "nmpc_solve_ms": percentiles(m.solve_times, 1e3),
        "inner_compute_us": samples("inner_compute_us"),
        "horizon_latency_ms": percentiles(m.horizon_latency_ns, 1e-6),
        "horizon_age_ms": samples("horizon_age_ms"),
        "hover_hold_s": count("hover_ticks") * 1e-3,
        "deadline_misses": int(sim_status.get("deadline_misses", 0)),
        "deadline_miss_fraction": int(sim_status.get("deadline_misses", 0)) / ticks if ticks else None,
        # realtime: wall time from an IMU sample's publish to its command's arrival, at the simulator
        "latency_imu_cmd_us": ({k: float(sim_status[f"latency_us_{k}"]) for k in ("p50", "p99")}
                               if "latency_us_p50" in sim_status else None),
        "sched_fifo": sim_status.get("sched_fifo"),                       # the sim's clock thread
        "sched_fifo_inner": (inner_report or {}).get("sched_fifo"),       # the inner loop's thread
        "wall_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else None,
        "messages": dict(m.counts),
        "bag": str(bag) if bag else None,
        "end_state": m.end_state or ("interrupted" if interrupted else "failed" if failed_nodes else "timeout"),
        "failed_nodes": [f"{n} (exit {c})" for n, c in failed_nodes],
    }
