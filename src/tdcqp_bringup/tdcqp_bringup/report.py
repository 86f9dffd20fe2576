"""Figures like the paper's Fig. 3-5, and metrics from a recorded bag.

Figure of a scenario: one column per controller; rows: positions against the
desired ones, roll/pitch/yaw errors, each rotor's input u_i / u_max = (w_i / w_max)^2
(normalised by its maximum, as the paper plots it) with the limits dashed and the
spans where a rotor is at a limit shaded red, and the crash time marked.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tdcqp_core.metrics import attitude_error_rpy
from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import load_vehicle
from tdcqp_bringup.scenario import INNER_MODES

#: column titles of Table II and the figures
TITLES = {"none": "NMPC", "tdc": "NMPC+TDC no QP", "tdcqp": "NMPC+TDC-QP", "indi": "NMPC+INDI",
          "tdcqp:robust": "NMPC+TDC-QP robust", "tdc:robust": "NMPC+TDC robust", "indi:robust": "NMPC+INDI robust",
          "none:robust": "NMPC robust"}


def _spans(mask: np.ndarray, t: np.ndarray):
    """[(t_start, t_end)] of the runs where mask is True."""
    if mask.size == 0:
        return []
    d = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [(t[s], t[e]) for s, e in zip(starts, ends)]


def scenario_figure(scenario: str, runs: dict, trajectory, path: Path, vehicle=None) -> Path:
    """runs: {controller: {"ts": npz-like dict, "metrics": dict}}; writes a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vehicle = vehicle or load_vehicle()
    t0, t1 = trajectory.tracking_interval
    cols = [c for c in INNER_MODES if c in runs] + [c for c in runs if c not in INNER_MODES]   # then mode:profile
    fig, axes = plt.subplots(3, len(cols), figsize=(5.2 * len(cols), 9.0), sharex=True, squeeze=False)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    for j, c in enumerate(cols):
        ts, m = runs[c]["ts"], runs[c]["metrics"]
        t = np.asarray(ts["truth_t"])
        keep = (t >= t0) & (t < t1)
        ax_p, ax_q, ax_u = axes[0, j], axes[1, j], axes[2, j]
        title = TITLES.get(c, c)
        if m.get("crashed"):
            title += f" - CRASH at {m['crash_time_s']:.1f} s"
        ax_p.set_title(title)
        if keep.any():
            tt = t[keep]
            P = np.asarray(ts["truth_p"])[keep]
            Pd, _, _ = trajectory.sample_array(tt)
            for i, lab in enumerate("xyz"):
                ax_p.plot(tt, P[:, i], color=colors[i], lw=1.0, label=f"{lab}")
                ax_p.plot(tt, Pd[:, i], color=colors[i], lw=0.8, ls="--")
            E = np.degrees([attitude_error_rpy(q, quat.IDENTITY) for q in np.asarray(ts["truth_q"])[keep]])
            for i, lab in enumerate(("roll", "pitch", "yaw")):
                ax_q.plot(tt, E[:, i], color=colors[i], lw=0.8, label=f"e_{lab}")
        tc = np.asarray(ts["cmd_t"])
        kc = (tc >= t0) & (tc < t1)
        if kc.any():
            W = np.asarray(ts["cmd_speeds"])[kc]
            U = (W / vehicle.speed_max) ** 2
            for i in range(U.shape[1]):
                ax_u.plot(tc[kc], U[:, i], color=colors[i % 6], lw=0.6, label=f"motor {i + 1}")
            lo, hi = (vehicle.speed_min / vehicle.speed_max) ** 2, 1.0
            tol = 1e-6
            at_limit = np.any((U <= lo + tol) | (U >= hi - tol), axis=1)
            for a, b in _spans(at_limit, tc[kc]):
                ax_u.axvspan(a, b + 1e-3, color="red", alpha=0.25, lw=0)
            for level in (lo, hi):
                ax_u.axhline(level, color="red", ls="--", lw=1.0)
        if m.get("crashed") and m.get("crash_time_s") is not None:
            for ax in (ax_p, ax_q, ax_u):
                ax.axvspan(m["crash_time_s"], t1, color="red", alpha=0.15, lw=0)
        ax_p.set_ylabel("position [m] (dashed: desired)")
        ax_q.set_ylabel("attitude error [deg]")
        ax_u.set_ylabel("u / u_max")
        ax_u.set_xlabel("t [s]")
        for ax in (ax_p, ax_q, ax_u):
            ax.grid(True, lw=0.3)
            ax.set_xlim(t0, t1)
        if j == 0:
            ax_p.legend(loc="upper right", fontsize=7)
            ax_q.legend(loc="upper right", fontsize=7)
            ax_u.legend(loc="upper right", fontsize=6, ncol=3)
    fig.suptitle(f"Scenario {scenario}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def data_from_bag(bag: Path):
    """(RunData, custom_data) of a bag recorded by `tdcqp run --record` (or `ros2 bag record`)."""
    from rosbags.rosbag2 import Reader
    from tdcqp_bringup.monitor import GRAPH_TOPICS, RunData

    data = RunData()
    with Reader(bag) as reader:
        by_suffix = {}
        for conn in reader.connections:
            for name in GRAPH_TOPICS:
                if conn.topic == name or conn.topic.endswith("/" + name.lstrip("/")):
                    by_suffix[conn.id] = name
        for conn, _, raw in reader.messages():
            name = by_suffix.get(conn.id)
            if name is None:
                continue
            data.counts[name] += 1
            if data.wants(name):
                data.add(name, raw)
    import yaml
    info = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return data, dict(info.get("custom_data") or {})


def report_bag(bag: Path, out: Path) -> dict:
    """metrics.json and the scenario figure of one recorded run, from the bag alone."""
    from tdcqp_bringup.faults import summarize
    from tdcqp_bringup.run_metrics import metrics_from_data
    from tdcqp_bringup.scenario import RunConfig

    out.mkdir(parents=True, exist_ok=True)
    data, custom = data_from_bag(Path(bag))
    if "tdcqp.run" not in custom:
        raise ValueError(f"{bag}: no tdcqp.run in metadata custom_data (not recorded by tdcqp run --record)")
    run = json.loads(custom["tdcqp.run"])
    scen = out / "scenario.yaml"
    scen.write_text(custom["tdcqp.scenario_yaml"])
    cfg = RunConfig(str(scen), inner=run["inner"], seed=run["seed"], clock=run["clock"],
                    duration=run["duration"], namespace=run.get("namespace", ""),
                    faults=tuple(run.get("faults", ())), sched_fifo=int(run.get("sched_fifo", 0)),
                    cpu_dma_latency=int(run.get("cpu_dma_latency", -1)), pin=bool(run.get("pin", False)),
                    profile=run.get("profile"))
    m = metrics_from_data(cfg, data, None, Path(bag))
    m["scenario"] = run["scenario"]
    # the faults and what they triggered, from the recorded topics and the nodes' last reports
    m["faults"] = summarize(cfg.faults, data, data.node_reports(), crashed=m["crashed"],
                            crash_time=m["crash_time_s"], trajectory=cfg.trajectory()) if cfg.faults else []
    (out / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
    ts = {"truth_t": data.truth_t, "truth_p": data.truth_p, "truth_q": data.truth_q,
          "cmd_t": data.cmd_t, "cmd_speeds": data.cmd_speeds}
    scenario_figure(run["scenario"], {run["inner"]: {"ts": ts, "metrics": m}}, cfg.trajectory(),
                    out / f"{run['scenario']}_{run['inner']}.png")
    return m
