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


def true_acceleration(ts) -> tuple:
    """(t, y acceleration in world axes [m/s^2], roll acceleration in body axes [rad/s^2]) of the
    ground truth (200 Hz): centred differences of the positions and of the body rates, the rates from
    consecutive attitudes (2 vec(q_k^-1 q_k+1) / dt). No filter: no lag."""
    t, p, q = np.asarray(ts["truth_t"]), np.asarray(ts["truth_p"]), np.asarray(ts["truth_q"])
    a_y = np.gradient(np.gradient(p[:, 1], t), t)
    dq = np.array([quat.multiply(quat.conjugate(a), b) for a, b in zip(q[:-1], q[1:])])
    dq *= np.sign(dq[:, :1] + 1e-300)
    w_x = 2.0 * dq[:, 1] / np.diff(t)                         # body roll rate at the midpoints
    tm = 0.5 * (t[:-1] + t[1:])
    return t, a_y, np.interp(t, tm, np.gradient(w_x, tm))


def estimate_lag(t, estimate, t_true, truth, max_lag: float = 0.15) -> float:
    """s by which `estimate` (sampled at t) trails `truth` (at t_true): the shift in [0, max_lag], in
    1 ms steps, whose shifted truth correlates best with the estimate."""
    shifts = np.arange(0.0, max_lag + 1e-9, 1e-3)
    e = estimate - np.mean(estimate)
    best = [float(np.dot(e, np.interp(t - d, t_true, truth) - np.mean(truth))) for d in shifts]
    return float(shifts[int(np.argmax(best))])


def internals_figure(ts, window, path: Path) -> dict:
    """The time-delay estimate against the truth (tdcqp run --record-internals): x2dot_0 (the
    filtered measured acceleration of (9)) and nu (12) against the simulator's true acceleration, y
    and roll, and rotor 1's u0 against its command; returns the lag of x2dot_0 behind the truth over
    the tracking window, ms {"y", "roll"} (the figure's titles say it too; None and no figure with
    under 0.5 s of the window flown)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0, t1 = window
    st = np.asarray(ts["status_t"])
    acc, nu = np.asarray(ts["status_acceleration"]), np.asarray(ts["status_nu"])
    tt, a_y, a_r = true_acceleration(ts)
    k = (st >= t0) & (st < t1)
    if np.count_nonzero(k) < 500:            # under 0.5 s of ticks in the tracking window: nothing to say
        return {"y": None, "roll": None}
    lag = {"y": 1e3 * estimate_lag(st[k], acc[k, 1], tt, a_y), "roll": 1e3 * estimate_lag(st[k], acc[k, 3], tt, a_r)}
    kt = (tt >= t0) & (tt < t1)
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    for ax, i, truth, name, unit in ((axes[0], 1, a_y, "y", "m/s^2"), (axes[1], 3, a_r, "roll", "rad/s^2")):
        ax.plot(tt[kt], truth[kt], color="black", lw=1.0, label="true (simulator)")
        ax.plot(st[k], acc[k, i], color="tab:blue", lw=1.0, label="x2dot_0 (estimate)")
        ax.plot(st[k], nu[k, i], color="tab:orange", lw=0.8, alpha=0.8, label="nu (12)")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.set_title(f"{name}: x2dot_0 lags the true acceleration by {lag[name]:.0f} ms")
        ax.legend(loc="upper right", fontsize=8)
    u0 = np.asarray(ts["status_u0"])[:, 0]
    ct, cmd = np.asarray(ts["cmd_t"]), np.asarray(ts["cmd_speeds"])[:, 0] ** 2
    kc = (ct >= t0) & (ct < t1)
    axes[2].plot(ct[kc], cmd[kc], color="black", lw=0.8, label="command u_1")
    axes[2].plot(st[k], u0[k], color="tab:blue", lw=1.0, label="u0_1 (estimated applied input)")
    axes[2].set_ylabel("rotor 1 [(rad/s)^2]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return lag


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
