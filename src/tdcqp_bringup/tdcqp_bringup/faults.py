"""Fault injection for `tdcqp run --fault NAME@T[:DURATION]` (docs/faults-and-failsafes.md).

A fault is injected by parameters of the node concerned (its `fault.*` parameters, default
off, usable with `ros2 run ... -p fault.stall:=[12.0,12.5]` too), so that a lockstep run with
faults stays deterministic: the schedule is known in advance wherever it must be (the
simulator does not wait for horizons while the NMPC is stalled or dead:
`sim_node lockstep.horizon_gaps`).  T and DURATION are seconds of sim time.

  nmpc_stall@T:D        nmpc_node: no solve, no horizon in [T, T+D)   (fault.stall)
  nmpc_kill@T           nmpc_node: the process kills itself (SIGKILL) at T   (fault.kill_at;
                        separate processes only)
  mocap_dropout@T:D     sim_node: no mocap/pose in [T, T+D)   (fault.mocap_dropout)
  imu_nan@T:D           sim_node: IMU samples of NaN   (fault.imu_nan)
  horizon_nan@T:D       nmpc_node: horizons with NaN states   (fault.horizon_nan)
  horizon_bad_size@T:D  nmpc_node: horizons one state short   (fault.horizon_bad_size)
  cmd_nan@T:D           inner_node: rotor_speed_cmd of NaN instead of the command   (fault.cmd_nan)
  qp_fail@T:D           inner_node: the QP reports failure   (fault.qp_fail)
  rotor_loss@T:I:F      sim_node: from T on, rotor I (1..n) keeps 1 - F of its thrust and drag (a chipped
                        propeller; F in [0, 1])   (fault.rotor_loss)
  link_down@T:D         the launcher: the link between the two hosts of `--hosts two` goes down
                        at sim time T for D s of WALL time (in lockstep sim time stands still
                        meanwhile: the simulator waits for a horizon that cannot arrive)

Without DURATION a fault lasts one sample of the stream it hits (1 ms for the 1 kHz
streams, 5 ms for mocap, 10 ms for horizons).  `summarize` says, per fault, what the
run's data show it triggered (metrics.json "faults").  ROS-free.
"""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from tdcqp_core.ros.diagnostics import INNER, NMPC, SIM, count as _count

#: name -> (node, parameter, default duration [s] or None for a point in time, what it does)
FAULTS = {
    "nmpc_stall": ("nmpc_node", "fault.stall", 0.01, "the NMPC publishes no horizon"),
    "nmpc_kill": ("nmpc_node", "fault.kill_at", None, "the NMPC process dies (SIGKILL)"),
    "mocap_dropout": ("sim_node", "fault.mocap_dropout", 0.005, "no motion capture"),
    "imu_nan": ("sim_node", "fault.imu_nan", 0.001, "IMU samples are NaN"),
    "horizon_nan": ("nmpc_node", "fault.horizon_nan", 0.01, "horizons carry NaN states"),
    "horizon_bad_size": ("nmpc_node", "fault.horizon_bad_size", 0.01, "horizons are one state short"),
    "cmd_nan": ("inner_node", "fault.cmd_nan", 0.001, "rotor_speed_cmd carries NaN"),
    "qp_fail": ("inner_node", "fault.qp_fail", 0.001, "the QP reports failure"),
    "rotor_loss": ("sim_node", "fault.rotor_loss", None, "a rotor loses part of its thrust and drag"),
    # applied by the launcher, not a node (tdcqp_bringup.twohosts): DURATION in s of wall time
    "link_down": ("link", None, 0.5, "the link between the two hosts is down (tdcqp run --hosts two)"),
}
_SPEC = re.compile(r"^([a-z_]+)@([^:]+)(?::(.+))?$")


@dataclasses.dataclass(frozen=True)
class Fault:
    name: str
    t: float            # s of sim time
    duration: float     # s (0 for nmpc_kill and rotor_loss)
    rotor: int = 0      # rotor_loss: the rotor, 1..n
    fraction: float = 0.0   # rotor_loss: the fraction of its thrust and drag it loses

    @property
    def end(self) -> float:
        return self.t + self.duration

    @property
    def spec(self) -> str:
        if self.name == "rotor_loss":
            return f"{self.name}@{self.t:g}:{self.rotor}:{self.fraction:g}"
        return f"{self.name}@{self.t:g}" + (f":{self.duration:g}" if FAULTS[self.name][2] is not None else "")


def parse_fault(spec: str) -> Fault:
    """'NAME@T[:DURATION]' -> Fault; ValueError says what is allowed."""
    m = _SPEC.match(spec.strip())
    allowed = ", ".join(FAULTS)
    if not m:
        raise ValueError(f"fault {spec!r}: expected NAME@T[:DURATION] (s of sim time), NAME one of {allowed}")
    name, t_text, d_text = m.groups()
    if name not in FAULTS:
        raise ValueError(f"fault {spec!r}: unknown fault {name!r}; allowed: {allowed}")
    try:
        t = float(t_text)
    except ValueError:
        raise ValueError(f"fault {spec!r}: T = {t_text!r} is not a number of seconds") from None
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"fault {spec!r}: T = {t_text}; allowed: >= 0 s")
    if name == "rotor_loss":
        parts = (d_text or "").split(":")
        try:
            rotor, fraction = int(parts[0]), float(parts[1])
            if len(parts) != 2:
                raise ValueError
        except (ValueError, IndexError):
            raise ValueError(f"fault {spec!r}: expected rotor_loss@T:I:FRACTION (rotor I = 1..n, FRACTION in [0, 1])"
                             ) from None
        if not (rotor >= 1 and 0.0 <= fraction <= 1.0):
            raise ValueError(f"fault {spec!r}: rotor {rotor}, fraction {fraction:g}; allowed: rotor >= 1, "
                             f"fraction in [0, 1]")
        return Fault(name, t, 0.0, rotor, fraction)
    default = FAULTS[name][2]
    if default is None:
        if d_text is not None:
            raise ValueError(f"fault {spec!r}: {name} happens at one time, it takes no DURATION")
        return Fault(name, t, 0.0)
    if d_text is None:
        return Fault(name, t, default)
    try:
        d = float(d_text)
    except ValueError:
        raise ValueError(f"fault {spec!r}: DURATION = {d_text!r} is not a number of seconds") from None
    if not (math.isfinite(d) and d > 0.0):
        raise ValueError(f"fault {spec!r}: DURATION = {d_text}; allowed: > 0 s")
    return Fault(name, t, d)


def check_faults(faults, sim_duration: float, in_process: bool, inner: str = "tdcqp", two_hosts: bool = False) -> None:
    """ValueError if the faults cannot run as asked."""
    if any(f.name == "link_down" for f in faults) and not two_hosts:
        raise ValueError("fault link_down needs a link: tdcqp run --hosts two")
    if any(f.name == "qp_fail" for f in faults) and inner != "tdcqp":
        raise ValueError(f"fault qp_fail needs the QP: --inner tdcqp (not {inner})")
    kills = [f for f in faults if f.name == "nmpc_kill"]
    if kills and in_process:
        raise ValueError("fault nmpc_kill kills the NMPC's process: run with separate processes (no --in-process)")
    if len(kills) > 1:
        raise ValueError("fault nmpc_kill: the NMPC can be killed once")
    for f in faults:
        if f.t >= sim_duration:
            raise ValueError(f"fault {f.spec}: T = {f.t:g} s is not before the end of the run ({sim_duration:g} s)")


def node_overrides(faults, sim_duration: float) -> dict:
    """{node: {parameter: value}} that inject `faults` (merged into run_params.yaml)."""
    out: dict = {"sim_node": {}, "nmpc_node": {}, "inner_node": {}}
    gaps = []
    for f in sorted(faults, key=lambda f: f.t):
        node, param, _, _ = FAULTS[f.name]
        if node == "link":
            continue
        if f.name == "rotor_loss":
            out[node].setdefault(param, []).extend([float(f.t), float(f.rotor), float(f.fraction)])
            continue
        if f.name == "nmpc_kill":
            out[node][param] = float(f.t)
            gaps += [float(f.t), float(sim_duration) + 1.0]     # no horizon ever again
            continue
        out[node].setdefault(param, []).extend([float(f.t), float(f.end)])
        if f.name == "nmpc_stall":
            gaps += [float(f.t), float(f.end)]
    if faults:
        # the fault summaries read inner/status on every tick of their windows (summarize)
        from tdcqp_inner.params import yaml_defaults
        out["inner_node"]["status_rate"] = float(yaml_defaults()["rate"])
    if gaps:
        out["sim_node"]["lockstep.horizon_gaps"] = gaps
        out["inner_node"]["lockstep.horizon_gaps"] = list(gaps)   # (a copy: no YAML alias) the inner loop's lockstep gate waits for the same
    return {node: p for node, p in out.items() if p}


# --- what each fault triggered -------------------------------------------------------
def _in(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a - 1e-6) & (t < b - 1e-6)


def _first(t: np.ndarray, mask: np.ndarray):
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _messages(data, a: float, b: float, needle: str) -> int:
    return sum(1 for t, m in data.status_messages if a - 1e-6 <= t < b - 1e-6 and needle in m)


def summarize(faults, data, reports: dict, failed_nodes=(), crashed: bool = False,
              crash_time: float | None = None, trajectory=None) -> list[dict]:
    """One entry per fault for metrics.json: the fault, what the run's data show it triggered,
    and whether the vehicle survived it.

    data: monitor.RunData; reports: {diagnostics.SIM | INNER | NMPC: {key: value}} (the nodes'
    final reports, tdcqp_core.ros.diagnostics).  Keys ending in _in_run are the nodes' counters, totals over the
    run for that kind of fault; the others are measured in the fault's window from the topics."""
    sim, inner, nmpc = (reports.get(k) or {} for k in (SIM, INNER, NMPC))
    st_t = np.asarray(data.status_t, float)
    holding = np.asarray(data.status_holding, bool)
    age = np.asarray(data.status_age, float)
    qp = np.asarray(data.status_qp, int)
    hz_t = np.asarray(data.horizon_t, float)
    hz_bad = np.asarray(data.horizon_bad, bool)
    cmd_t = np.asarray(data.cmd_t, float)
    cmd_ok = (np.all(np.isfinite(np.asarray(data.cmd_speeds, float)), axis=1) if data.cmd_speeds
              else np.zeros(0, bool))
    motor_ok = np.asarray(data.motor_finite, bool)
    truth_t = np.asarray(data.truth_t, float)
    truth_p = np.asarray(data.truth_p, float).reshape(-1, 3)
    t_run = float(st_t[-1]) if st_t.size else 0.0
    nan_windows = np.zeros(cmd_t.shape, bool)
    for f in faults:
        if f.name == "cmd_nan":
            nan_windows |= _in(cmd_t, f.t, f.end)
    out = []
    for f in faults:
        a, b = f.t, (f.end if f.duration > 0 else t_run + 1.0)
        trig: dict = {}
        if f.name == "nmpc_stall":
            trig["horizons_in_window"] = int(np.sum(_in(hz_t, a, b)))
            trig["late_horizon_ticks"] = _messages(data, a, b + 0.05, "following the last one")
            trig["hover_hold_ticks"] = int(np.sum(holding & _in(st_t, a, b + 0.05)))
            fresh = _in(st_t, b, t_run + 1.0) & (age >= 0.0) & (age <= 0.0105)
            resumed = _first(st_t, fresh)
            trig["resumed_at_s"] = resumed
            if trajectory is not None and truth_t.size:
                k = _in(truth_t, a, (resumed if resumed is not None else b) + 1.0)
                if k.any():
                    P, _, _ = trajectory.sample_array(truth_t[k])
                    trig["max_position_error_m"] = float(np.max(np.linalg.norm(truth_p[k] - P, axis=1)))
        elif f.name == "nmpc_kill":
            trig["failed_nodes"] = [n for n in (failed_nodes or []) if str(n).startswith("nmpc_node")]
            trig["horizons_after"] = int(np.sum(hz_t >= a - 1e-6))
            hold_from = _first(st_t, holding & (st_t >= a))
            trig["hover_hold_from_s"] = hold_from
            trig["hover_hold_ticks"] = int(np.sum(holding & (st_t >= a)))
            if hold_from is not None and truth_t.size:
                k = truth_t >= hold_from
                if k.any():
                    p0 = truth_p[np.flatnonzero(k)[0]]
                    trig["hover_drift_m"] = float(np.max(np.linalg.norm(truth_p[k] - p0, axis=1)))
        elif f.name == "mocap_dropout":
            mt = np.asarray(data.mocap_t, float)
            k = _in(mt, a - 0.1, b + 0.1)
            trig["mocap_gap_s"] = float(np.max(np.diff(mt[k]))) if np.sum(k) > 1 else None
            trig["withheld_in_run"] = _count(sim, "faults_injected.mocap_dropout")
            trig["imu_only_ticks"] = _messages(data, a, b + 0.05, "estimating on the IMU alone")
            trig["dropouts_detected_in_run"] = _count(inner, "loop.mocap_dropouts")
            trig["estimate_error_before_m"] = _estimate_error(data, a - 0.5, a)
            trig["estimate_error_max_m"] = _estimate_error(data, a, b + 0.1)
        elif f.name == "imu_nan":
            trig["injected_in_run"] = _count(sim, "faults_injected.imu_nan")
            trig["rejected_in_run"] = _count(inner, "rejected.imu")
        elif f.name in ("horizon_nan", "horizon_bad_size"):
            trig["injected_in_run"] = _count(nmpc, f"faults_injected.{f.name}")
            trig["malformed_on_wire"] = int(np.sum(hz_bad & _in(hz_t, a, b)))
            trig["rejected_in_run"] = _count(inner, "rejected.mpc/horizon")
        elif f.name == "cmd_nan":
            trig["injected_in_run"] = _count(inner, "faults_injected.cmd_nan")
            trig["nonfinite_on_wire"] = int(np.sum(~cmd_ok & _in(cmd_t, a, b)))
            trig["rejected_in_run"] = _count(sim, "rejected.rotor_speed_cmd")
        elif f.name == "rotor_loss":
            trig["rotor"] = f.rotor
            trig["fraction"] = f.fraction
            if trajectory is not None and truth_t.size:
                k = truth_t >= a - 1e-6
                if k.any():
                    P, _, _ = trajectory.sample_array(truth_t[k])
                    trig["max_position_error_after_m"] = float(np.max(np.linalg.norm(truth_p[k] - P, axis=1)))
        elif f.name == "qp_fail":
            trig["injected_in_run"] = _count(inner, "faults_injected.qp_fail")
            trig["qp_failed_ticks"] = int(np.sum((qp == 3) & _in(st_t, a, b)))
            trig["fallbacks_in_run"] = _count(inner, "loop.qp_fallbacks")
        if f.name != "cmd_nan":    # from the fault on, outside any cmd_nan window
            trig["nonfinite_commands"] = int(np.sum(~cmd_ok & (cmd_t >= a - 1e-6) & ~nan_windows))
        trig["nonfinite_motor_speeds"] = int(np.sum(~motor_ok))
        survived = not crashed or (crash_time is not None and crash_time < f.t)
        out.append({"fault": f.name, "spec": f.spec, "t_s": f.t, "duration_s": f.duration,
                    "what": FAULTS[f.name][3], "triggered": trig, "survived": bool(survived)})
    return out


def _estimate_error(data, a: float, b: float):
    """max |p_estimate - p_true| [m] over [a, b) at the stamps where both exist."""
    truth = {round(t * 1e3): p for t, p in zip(data.truth_t, data.truth_p)}
    errs = [float(np.linalg.norm(np.asarray(p) - truth[round(t * 1e3)]))
            for t, p in zip(data.odom_t, data.odom_p) if a - 1e-6 <= t < b - 1e-6 and round(t * 1e3) in truth]
    return max(errs) if errs else None


__all__ = ["FAULTS", "Fault", "parse_fault", "check_faults", "node_overrides", "summarize"]
