"""Running a graph: all nodes in one process (one executor), each node as its own
process (as `ros2 run` would), or the simulator and the inner loop composed in one process
(`vehicle`, tdcqp_bringup.vehicle) and the NMPC in its own; the RunMonitor beside them;
metrics.json.

Stopping: SIGINT (Ctrl-C) or SIGTERM to the launcher ends the run cleanly: every node is
sent SIGINT (it publishes its final /diagnostics with its published-message counts), the
monitor drains until the graph is quiet, the bag is closed, metrics.json is written with
end_state "interrupted".  A node that dies during a run is reported in failed_nodes and
ends the run (a lockstep graph would wait for it for ever; `tdcqp run` exits 2), except the
NMPC killed by the run's own nmpc_kill fault: then the run goes on (the inner loop holds
hover).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from tdcqp_core.metrics import command_bounds, input_bounds_sq, percentiles, tracking_errors
from tdcqp_core.ros import diagnostics
from tdcqp_core.vehicle import load_vehicle
from tdcqp_bringup.faults import check_faults, summarize
from tdcqp_bringup.scenario import RunConfig
from tdcqp_bringup.twohosts import NODE_HOST, PLAN_ENV, LinkSchedule, TwoHosts

#: the processes of a run: name -> (package, executable), one per node ...
EXECUTABLES = {"sim_node": ("hexa_sim", "sim_node"), "nmpc_node": ("tdcqp_nmpc", "nmpc_node"),
               "inner_node": ("tdcqp_inner", "inner_node")}
#: ... or, with vehicle_process, the 1 kHz pair composed in one (README "Processes")
VEHICLE_EXECUTABLES = {"vehicle": ("tdcqp_bringup", "vehicle"), "nmpc_node": ("tdcqp_nmpc", "nmpc_node")}


class RunFailed(RuntimeError):
    pass


#: sim_node's exit codes when the run ended by itself (hexa_sim.sim_node.EXIT_CODES: finished, crashed)
SIM_ENDED_CODES = (0, 1)


class StopSignals:
    """While active (main thread only), SIGINT and SIGTERM set `signum` instead of killing the
    launcher or raising in the middle of an executor: the run loop polls `stop` and shuts the
    graph down in order.  A third signal raises KeyboardInterrupt (the bag is still closed)."""

    def __init__(self, log=print):
        self.log = log
        self.signum = None
        self.count = 0
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum, frame):
        self.signum = signum
        self.count += 1
        if self.count == 1:
            self.log(f"run: {signal.Signals(signum).name}: stopping every node, closing the bag")
        elif self.count >= 3:
            raise KeyboardInterrupt

    @property
    def stop(self) -> bool:
        return self.signum is not None

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        return False


def _ros_args(cfg: RunConfig, overrides: Path) -> list[str]:
    args = ["--ros-args", "--params-file", str(cfg.scenario_file), "--params-file", str(overrides)]
    if cfg.namespace:
        args += ["-r", f"__ns:={cfg.namespace}"]
    return args


def run(cfg: RunConfig, out_dir: Path, in_process: bool = False, record: bool = False,
        wall_timeout: float | None = None, executor: str | None = None, log=print,
        vehicle_process: bool = False) -> dict:
    """Run one scenario to its end (duration, crash, Ctrl-C); write and return metrics.json.
    `vehicle_process`: sim_node and inner_node in one process (VEHICLE_EXECUTABLES)."""
    if in_process and (vehicle_process or cfg.pin):
        raise ValueError("vehicle_process and pin place separate processes: not with in_process")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "bag"
    if record and bag.exists():
        raise RunFailed(f"{bag} exists already; choose another --out")
    duration = cfg.sim_duration()
    check_faults(cfg.faults, duration, in_process, cfg.inner, two_hosts=PLAN_ENV in os.environ)
    # the simulator starts once the inner loop (and the monitor, if it takes imu) listens to imu
    from tdcqp_bringup.monitor import taken_topics
    overrides = cfg.write_overrides(out_dir / "run_params.yaml",
                                    **({} if "imu" in taken_topics(record, bool(cfg.faults))
                                       else {"min_imu_subscribers": 1}))
    wall_timeout = wall_timeout or max(120.0, 20.0 * duration + 60.0)
    log(f"run: scenario {cfg.scenario} ({cfg.scenario_file.name}), inner {cfg.inner}, clock {cfg.clock}, "
        f"seed {cfg.seed}, {duration:.1f} s, "
        + ("in-process" if in_process else "processes: vehicle (sim + inner), nmpc" if vehicle_process else "processes")
        + (", pinned" if cfg.pin else "")
        + (", recording" if record else "") + (f", faults {' '.join(f.spec for f in cfg.faults)}" if cfg.faults else ""))
    with StopSignals(log) as stop:
        if in_process:
            result = _run_in_process(cfg, overrides, bag if record else None, wall_timeout, executor, stop)
        else:
            result = _run_processes(cfg, overrides, bag if record else None, wall_timeout, executor, out_dir, log,
                                    stop, VEHICLE_EXECUTABLES if vehicle_process else EXECUTABLES)
    metrics = make_metrics(cfg, result, bag if record else None)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    if cfg.clock == "realtime":
        log(realtime_line(metrics))
    result["monitor"].data.save(out_dir / "timeseries.npz")
    return metrics


# --- shared by both modes ---------------------------------------------------------
#: s of wall time between two polls of the monitor (it takes what has queued, in a batch): in
#: one process, where the graph's events return from spin_once one by one, and in the launcher
#: of separate processes, where spin_once waits for nothing but the start service's answer
POLL_PERIOD = 0.005
POLL_PERIOD_PROCESSES = 0.01


def _start_monitor(cfg: RunConfig, bag, context, vehicle_process: bool = False):
    """The RunMonitor in the run's context and namespace."""
    from tdcqp_bringup.monitor import RunMonitor
    kw = {"context": context}
    if cfg.namespace:
        kw["namespace"] = cfg.namespace
    # not use_sim_time: its clock is the stamps it sees
    return RunMonitor(bag, cfg.bag_metadata(), faults=bool(cfg.faults), vehicle_process=vehicle_process, **kw), kw


class _Starter:
    """Calls the simulator's ~/start (startup.wait_for_start) once the monitor has matched
    every publisher of the graph: the recorder sees tick 0 and every message after it."""

    def __init__(self, monitor, log, warn_after: float = 10.0):
        from std_srvs.srv import Trigger
        self.monitor, self.log = monitor, log
        self.request = Trigger.Request()
        self.client = monitor.create_client(Trigger, "sim_node/start")
        self.future = None
        self.started = False
        self.warn_at = time.monotonic() + warn_after

    def poll(self) -> None:
        if self.future is not None:
            if not self.started and self.monitor.data.counts["/clock"] > 0:
                self.started = True
                self.log("run: started (the simulator's clock runs)")
            return
        unmatched = self.monitor.unmatched_topics()
        if not unmatched and self.client.service_is_ready():
            self.future = self.client.call_async(self.request)
        elif time.monotonic() > self.warn_at:
            self.log(f"run: still waiting to start: monitor lacks publishers of {unmatched or 'none'}, "
                     f"sim_node/start {'ready' if self.client.service_is_ready() else 'not found'}")
            self.warn_at = time.monotonic() + 10.0


def _drain(executor, context, monitor, quiet: float = 0.3, limit: float = 15.0, expected=None) -> None:
    """Spin until no message has reached the monitor for `quiet` s (at most `limit` s), so
    that a monitor lagging behind the graph still gets every message of the run.  In one
    process, `expected()` ({topic: messages}: the nodes' own published counts, live) ends it
    sooner: once the executor has had nothing to do for two spins of 10 ms (the last IMU
    sample answered, every callback run) and the monitor has taken that many of every topic
    it takes."""
    t_end = time.monotonic() + limit
    last_total, last_change = -1, time.monotonic()
    counts = monitor.data.counts
    idle = 0
    while context.ok() and time.monotonic() < t_end:
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=0.01)
        idle = idle + 1 if time.monotonic() - t0 >= 0.009 else 0   # it waited: no event was ready
        monitor.poll()
        if expected is not None and idle >= 2 and all(counts[t] >= n for t, n in expected().items() if t in counts):
            return
        total = sum(counts.values())
        now = time.monotonic()
        if total != last_total:
            last_total, last_change = total, now
        elif now - last_change >= quiet:
            return


# --- in one process -------------------------------------------------------------
def _run_in_process(cfg, overrides, bag, wall_timeout, executor_kind, stop):
    import rclpy
    from rclpy.context import Context
    from tdcqp_core.ros.node_util import make_executor
    from hexa_sim.sim_node import SimNode
    from tdcqp_inner.inner_node import InnerNode
    from tdcqp_nmpc.nmpc_node import NmpcNode

    context = Context()
    rclpy.init(args=["tdcqp"] + _ros_args(cfg, overrides), context=context)
    cpu_start = time.process_time()
    nodes, executor = [], None
    interrupted = False
    try:
        monitor, kw = _start_monitor(cfg, bag, context)
        nodes.append(monitor)
        nodes += [NmpcNode(**kw), InnerNode(**kw), SimNode(**kw)]
        executor = make_executor(executor_kind, context)
        for n in nodes:
            executor.add_node(n)
        starter = _Starter(monitor, print)
        t_end = time.monotonic() + wall_timeout
        spin_once, clock = executor.spin_once, time.monotonic
        next_poll = 0.0
        try:
            while True:
                spin_once(timeout_sec=POLL_PERIOD)   # one event (the graph's) or POLL_PERIOD idle
                now = clock()
                if now < next_poll:
                    continue
                next_poll = now + POLL_PERIOD         # the rest only every POLL_PERIOD s
                monitor.poll()
                starter.poll()
                if not context.ok() or monitor.done or now >= t_end or stop.stop:
                    break
        except KeyboardInterrupt:
            interrupted = True
        interrupted = interrupted or stop.stop
        n_diagnostics = monitor.data.counts["/diagnostics"] + 1
        nodes[2].publish_diagnostics()   # the inner loop's final counts, in the bag too (tdcqp report)

        def published() -> dict:
            out = {"/diagnostics": n_diagnostics}
            for n in nodes[1:]:
                out.update(n.published)
            return out
        _drain(executor, context, monitor, expected=published)
        return {"monitor": monitor, "sim": nodes[-1].summary(), "interrupted": interrupted,
                "cpu_start": cpu_start,
                "node_summaries": {"inner_node": nodes[2].summary(), "nmpc_node": nodes[1].summary()},
                "failed_nodes": []}
    finally:
        if nodes:
            nodes[0].close()  # the monitor: close the bag
        if executor is not None:
            executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=context)


# --- separate processes -----------------------------------------------------------
def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix(package)) / "lib" / package / name
    if not path.exists():
        raise RunFailed(f"executable {path} not found: build the workspace (make build)")
    return str(path)


def process_of(node: str, executables: dict) -> str:
    """The process that runs `node` (a key of `executables`)."""
    return node if node in executables else "vehicle"


def _run_processes(cfg, overrides, bag, wall_timeout, executor_kind, out_dir, log, stop, executables):
    import rclpy
    from rclpy.context import Context
    from tdcqp_core.ros.node_util import make_executor

    env = dict(os.environ)
    if executor_kind:
        env["TDCQP_EXECUTOR"] = executor_kind
    hosts = TwoHosts.from_environment()       # tdcqp run --hosts two: this launcher is on the vehicle host
    if hosts is not None:
        link = LinkSchedule(hosts, cfg.faults, log)
    sim, inner = process_of("sim_node", executables), process_of("inner_node", executables)
    # a node the run kills itself (nmpc_kill) may die: the run goes on without it; any other loss ends it
    expected_death = {"nmpc_node"} if any(f.name == "nmpc_kill" for f in cfg.faults) else set()
    affinity = os.sched_getaffinity(0)
    if cfg.pin:   # before any thread of rclpy's: they inherit it (restored at the end)
        os.sched_setaffinity(0, cfg.placement["launcher"])
    context = Context()
    rclpy.init(args=["tdcqp"] + _ros_args(cfg, overrides), context=context)
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    monitor = None
    executor = None
    interrupted = False
    failed = []
    try:
        monitor, _ = _start_monitor(cfg, bag, context, vehicle_process=sim == inner)
        executor = make_executor(executor_kind, context)
        executor.add_node(monitor)
        for node, (pkg, exe) in executables.items():
            logs[node] = open(out_dir / f"{node}.log", "w")
            argv, node_env = [executable(pkg, exe)] + _ros_args(cfg, overrides), env
            if hosts is not None:
                host = NODE_HOST[node]
                argv, node_env = hosts.command(host, argv), hosts.env(host, env, hosts.profile(host, out_dir))
            procs[node] = subprocess.Popen(argv, stdout=logs[node], stderr=subprocess.STDOUT, env=node_env,
                                           start_new_session=True)
        starter = _Starter(monitor, log)
        t_end = time.monotonic() + wall_timeout
        cpu0 = link0 = None
        sim_exited = None
        try:
            while not monitor.done and time.monotonic() < t_end and not stop.stop:
                executor.spin_once(timeout_sec=POLL_PERIOD_PROCESSES)   # the monitor's node has no subscription
                monitor.poll()
                starter.poll()
                if hosts is not None:
                    link.poll(monitor.sim_time_ns * 1e-9)
                if cpu0 is None and monitor.data.counts["/clock"] > 0:  # the run has started
                    cpu0 = {n: process_cpu_seconds(p.pid) for n, p in procs.items()}
                    cpu0["monitor"] = time.process_time()
                    link0 = hosts.counters() if hosts is not None else None
                for n, p in procs.items():
                    if n == sim and p.poll() in SIM_ENDED_CODES:
                        # the simulator ended the run by itself (its last /diagnostics, acked,
                        # says how); give the monitor a moment to take it, then stop the rest
                        sim_exited = sim_exited or time.monotonic()
                        continue
                    if p.poll() is not None and not any(f[0] == n for f in failed):
                        failed.append((n, p.returncode))
                        t_sim = monitor.sim_time_ns * 1e-9
                        started = cpu0 is not None
                        log(f"run: FAILED NODE {n} (exit {p.returncode}) at t = {t_sim:.3f} s"
                            + ("; the run goes on without it (the run's own nmpc_kill)" if n in expected_death
                               and started else
                               f" before the run started (a bad parameter? {out_dir / (n + '.log')}): "
                               "stopping the run" if not started else
                               f": lost {n}, stopping the run (its log: {out_dir / (n + '.log')})"))
                if any(f[0] not in expected_death for f in failed) or (failed and cpu0 is None):
                    break   # a node lost (a lockstep graph would wait for it for ever), or a graph never whole
                if sim_exited and time.monotonic() - sim_exited > 5.0:
                    code = procs[sim].returncode
                    log(f"run: FAILED NODE {sim} (exit {code}): sim_node's end-of-run /diagnostics never arrived")
                    failed.append((sim, code))
                    break
        except KeyboardInterrupt:
            interrupted = True
        interrupted = interrupted or stop.stop
        if monitor.done:   # the simulator ends by itself (exit 0 / 1): do not interrupt its last acks,
            t_exit = time.monotonic() + 5.0   # and let the inner loop answer the last IMU sample
            answer = cfg.clock == "lockstep" and inner != sim
            while ((procs[sim].poll() is None or (answer and monitor.last_imu_unanswered()))
                   and time.monotonic() < t_exit and procs[inner].poll() is None):
                executor.spin_once(timeout_sec=0.01)
                monitor.poll()
        cpu = {n: process_cpu_seconds(p.pid) for n, p in procs.items()}
        cpu["monitor"] = time.process_time()
        if cpu0:  # CPU of the run itself, start-up excluded
            cpu = {n: (c - cpu0[n]) if c is not None and cpu0.get(n) is not None else None for n, c in cpu.items()}
        if cpu.get(sim) is None and "cpu_s" in monitor.data.sim_status:   # it has exited: its own count
            cpu[sim] = float(monitor.data.sim_status["cpu_s"])
        # stop the nodes while the monitor still listens: each one's last /diagnostics
        # carries its published-message counts, to be compared with what was recorded
        _stop_processes(procs, spin=lambda: (executor.spin_once(timeout_sec=0.01), monitor.poll()))
        _drain(executor, context, monitor)
        two_hosts = None
        if hosts is not None:
            link.close()
            two_hosts = {"plan": hosts.plan(), "link_events": link.events,
                         "counters": hosts.counters(), "counters_at_start": link0}
        return {"monitor": monitor, "sim": None, "interrupted": interrupted,
                "failed_nodes": failed, "node_summaries": {}, "cpu_s": cpu, "two_hosts": two_hosts}
    finally:
        codes = _stop_processes(procs)
        for n, code in codes.items():
            if n == sim and code in SIM_ENDED_CODES and monitor is not None and monitor.done:
                continue   # exited by itself at the end of the run (finished 0, crashed 1)
            if code not in (0, None) and not any(f[0] == n for f in failed):
                failed.append((n, code))
        for f in logs.values():
            f.close()
        if monitor is not None:
            monitor.close()
            monitor.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.shutdown(context=context)
        os.sched_setaffinity(0, affinity)


def process_cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of a live process (Linux /proc), None if unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _stop_processes(procs: dict, timeout: float = 10.0, spin=lambda: time.sleep(0.05)) -> dict:
    """SIGINT every node (a clean ROS shutdown), calling `spin` while they stop; SIGKILL
    what is left after `timeout` s.  Returns each node's exit code."""
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and any(p.poll() is None for p in procs.values()):
        spin()
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    return {n: p.wait() for n, p in procs.items()}


# --- metrics ---------------------------------------------------------------------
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
               if any(v not in (None, "off") for v in dma.values()) else ""))


def inner_tick_metrics(report: dict | None) -> dict | None:
    """The inner loop's own per-tick counts (its report's keys `metrics.*`, diagnostics.METRICS)
    as floats, or None if the report has none."""
    if not report or diagnostics.METRICS + "window_ticks" not in report:
        return None
    return {k: None if v is None else float(v) for k, v in diagnostics.section(report, diagnostics.METRICS).items()}


def saturated_fraction(m, trajectory, inner: dict | None = None) -> float:
    """Fraction of the tracking phase's ticks with a rotor at a limit (take-off and landing,
    where idle rotors sit at u_min on the ground, are excluded like the RMS errors).
    `inner`: the loop's own counts over metrics.window (= the tracking interval), when
    inner/status is decimated (status_rate)."""
    t0, t1 = trajectory.tracking_interval
    if inner is not None and (inner.get("window_start"), inner.get("window_end")) == (float(t0), float(t1)):
        n = int(inner["window_ticks"])
        return int(inner["saturated_ticks"]) / n if n else 0.0
    # else (a run whose loop counted in another window, e.g. started by the launch file): the
    # status stream, every status_rate-th tick
    t = np.asarray(m.status_t)
    keep = (t >= t0) & (t < t1)
    return float(np.mean(np.asarray(m.status_at_limit)[keep])) if keep.any() else 0.0


def make_metrics(cfg: RunConfig, result: dict, bag: Path | None) -> dict:
    data = result["monitor"].data
    inner_summary = result.get("node_summaries", {}).get("inner_node")
    m = metrics_from_data(cfg, data, result["monitor"].wall_start, bag,
                          interrupted=result["interrupted"], failed_nodes=result["failed_nodes"],
                          inner_report=diagnostics.report(inner_summary) or None)
    published = {}
    for summary in [result.get("sim") or {}, *result.get("node_summaries", {}).values()]:
        published.update(summary.get("published", {}))
    # what each node reported (README "Time"): its own summary in-process, else its last /diagnostics
    reports = data.node_reports()
    summaries = {diagnostics.SIM: result.get("sim"), diagnostics.INNER: inner_summary,
                 diagnostics.NMPC: result.get("node_summaries", {}).get("nmpc_node")}
    last = {node: summaries[key] or reports.get(key) or {} for key, node in diagnostics.NODE_OF.items()}
    m["cpu_affinity"] = {node: s.get("cpu_affinity") for node, s in last.items()}
    # and the PM QoS request of the two nodes that have one (realtime.cpu_dma_latency)
    m["cpu_dma_latency"] = {node: last[node].get("cpu_dma_latency") for node in ("sim_node", "inner_node")}
    # rejoins the NMPC started (README "The NMPC lost at speed"): its own summary, else its last /diagnostics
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
    # which QP path answered how many ticks (issue 14): the inner loop's own counters, else its last /diagnostics
    inner = diagnostics.report(inner_summary) or result["monitor"].data.node_reports().get(diagnostics.INNER, {})
    m["qp_paths"] = {k.split("qp_path_")[1]: int(v) for k, v in inner.items() if "qp_path_" in k} or None
    cpu = result.get("cpu_s") or {"process": time.process_time() - result.get("cpu_start", 0.0)}
    m["cpu_s"] = cpu
    m["two_hosts"] = result.get("two_hosts")
    m["cpu_percent_total"] = 100.0 * sum(v for v in cpu.values() if v) / m["wall_s"] if m["wall_s"] else None
    return m


def metrics_from_data(cfg: RunConfig, m, wall_start: float | None, bag: Path | None,
                      interrupted: bool = False, failed_nodes=(), inner_report: dict | None = None) -> dict:
    """metrics.json (README "metrics.json") from a run's data.

    The per-tick figures of the inner loop (saturated_fraction, input_bound_violations,
    hover_hold_s, horizon_age_ms, inner_compute_us) come from inner/status when it went at
    every tick, else from the loop's own counts (inner_report, default: its last /diagnostics),
    which apply the same tests to every tick (inner_node._count_tick)."""
    sim_status = m.sim_status
    crashed = sim_status.get("crashed") is True
    crash_time = sim_status.get("crash_time") if crashed else None
    traj = cfg.trajectory()
    err = tracking_errors(m.truth_t, m.truth_p, m.truth_q, traj) if m.truth_t else {
        "rms_position_m": None, "rms_attitude_deg": None}
    vehicle = load_vehicle(cfg.node_parameters("inner_node").get("vehicle_file") or None)
    if inner_report is None and hasattr(m, "node_reports"):
        inner_report = m.node_reports().get(diagnostics.INNER)
    inner = inner_tick_metrics(inner_report)
    if "rotor_speed_cmd" in m.counts:       # the commands on the wire
        cmds = np.asarray(m.cmd_speeds) if m.cmd_speeds else np.zeros((0, vehicle.n_rotors))
        w_lo, w_hi = command_bounds(vehicle)
        cmd_violations = int(np.sum(np.any((cmds < w_lo) | (cmds > w_hi), axis=1)))
    else:                                   # they never left the vehicle process: the loop's own count
        cmd_violations = None if inner is None or inner.get("command_bound_violations") is None else \
            int(inner["command_bound_violations"])
    # the law's own input u = u0 + du against [u_min, u_max] (metrics.input_bounds_sq)
    if inner is not None and inner.get("status_every", 1.0) <= 1.0 and m.status_t:
        inner = None        # inner/status at every tick: the stream itself (as recorded)
    if inner is None:
        u_rng = np.asarray(m.status_u_range) if m.status_u_range else np.zeros((0, 2))
        u_lo, u_hi = input_bounds_sq(vehicle)
        violations = int(np.sum((u_rng[:, 0] < u_lo) | (u_rng[:, 1] > u_hi)))
        compute_us = percentiles(m.status_compute, 1e6)
        age_ms = percentiles([a for a in m.status_age if a >= 0.0], 1e3)
        hover_hold = float(np.sum(m.status_holding)) * 1e-3
    else:
        violations = int(inner["input_bound_violations"])
        compute_us = {k: inner[f"inner_compute_us_{k}"] for k in ("p50", "p99", "max")}
        age_ms = {k: inner[f"horizon_age_ms_{k}"] for k in ("p50", "p99", "max")}
        hover_hold = inner["hover_ticks"] * 1e-3
    wall = float(sim_status.get("wall_time", time.monotonic() - wall_start if wall_start else 0.0))
    sim_time = float(sim_status.get("sim_time", 0.0))
    ticks = int(sim_status.get("ticks", 0))
    return {
        "scenario": cfg.scenario, "inner": cfg.inner, "seed": cfg.seed, "clock": cfg.clock,
        "duration_s": sim_time,
        "crashed": crashed, "crash_time_s": crash_time,
        "crash_reason": sim_status.get("crash_reason") or None,
        "rms_position_m": None if crashed else err["rms_position_m"],
        "rms_attitude_deg": None if crashed else err["rms_attitude_deg"],
        "input_bound_violations": violations,
        "command_bound_violations": cmd_violations,
        "saturated_fraction": saturated_fraction(m, traj, inner),
        "nmpc_solve_ms": percentiles(m.solve_times, 1e3),
        "inner_compute_us": compute_us,
        "horizon_latency_ms": percentiles(m.horizon_latency_ns, 1e-6),
        "horizon_age_ms": age_ms,
        "hover_hold_s": hover_hold,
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
