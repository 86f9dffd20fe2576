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

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from tdcqp_bringup.faults import check_faults
from tdcqp_bringup.scenario import RunConfig
from tdcqp_bringup.run_metrics import make_metrics, realtime_line, write_outputs
from tdcqp_bringup.twohosts import NODE_HOST, PLAN_ENV, LinkSchedule, TwoHosts

#: the processes of a run: name -> (package, executable), one per node ...
EXECUTABLES = {"sim_node": ("hexa_sim", "sim_node"), "nmpc_node": ("tdcqp_nmpc", "nmpc_node"),
               "inner_node": ("tdcqp_inner", "inner_node")}
#: ... or, with vehicle_process, the 1 kHz pair composed in one (docs/realtime.md "Processes")
VEHICLE_EXECUTABLES = {"vehicle": ("tdcqp_bringup", "vehicle"), "nmpc_node": ("tdcqp_nmpc", "nmpc_node")}


#: how a run is carried: the ROS 2 graph, or its nodes without DDS (tdcqp_bringup.direct)
ENGINES = ("graph", "direct")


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
        vehicle_process: bool = False, engine: str = "graph") -> dict:
    """Run one scenario to its end (duration, crash, Ctrl-C); write and return metrics.json.
    `vehicle_process`: sim_node and inner_node in one process (VEHICLE_EXECUTABLES).
    `engine`: "graph" (the ROS 2 graph: one process or several) or "direct" (the same nodes
    without DDS, tdcqp_bringup.direct)."""
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r}; allowed: {', '.join(ENGINES)}")
    direct = engine == "direct"
    if direct and (vehicle_process or executor):
        raise ValueError("--vehicle-process and --executor choose how the graph runs: not with --engine direct")
    if in_process and (vehicle_process or cfg.pin):
        raise ValueError("vehicle_process and pin place separate processes: not with in_process")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "bag"
    if record and bag.exists():
        raise RunFailed(f"{bag} exists already; choose another --out")
    duration = cfg.sim_duration()
    if direct:
        from tdcqp_bringup.direct import check_direct
        check_direct(cfg)
    check_faults(cfg.faults, duration, in_process or direct, cfg.inner, two_hosts=PLAN_ENV in os.environ)
    overrides = None if in_process else write_run_params(cfg, out_dir, record)   # (Flight writes its own)
    wall_timeout = wall_timeout or max(120.0, 20.0 * duration + 60.0)
    log(f"run: scenario {cfg.scenario} ({cfg.scenario_file.name}), inner {cfg.inner}, clock {cfg.clock}, "
        f"seed {cfg.seed}, {duration:.1f} s, "
        + ("direct engine" if direct else "in-process" if in_process else "processes: vehicle (sim + inner), nmpc" if vehicle_process else "processes")
        + (", pinned" if cfg.pin else "")
        + (", recording" if record else "") + (f", faults {' '.join(f.spec for f in cfg.faults)}" if cfg.faults else ""))
    with StopSignals(log) as stop:
        if direct:
            from tdcqp_bringup.direct import run_direct
            result = run_direct(cfg, overrides, bag if record else None, wall_timeout, stop)
        elif in_process:
            result = _run_in_process(cfg, out_dir, record, wall_timeout, executor, stop)
        else:
            result = _run_processes(cfg, overrides, bag if record else None, wall_timeout, executor, out_dir, log,
                                    stop, VEHICLE_EXECUTABLES if vehicle_process else EXECUTABLES)
    metrics = make_metrics(cfg, result, bag if record else None)
    write_outputs(out_dir, metrics, result["monitor"], cfg.trajectory().tracking_interval)
    if cfg.clock == "realtime":
        log(realtime_line(metrics))
    return metrics


def write_run_params(cfg: RunConfig, out_dir: Path, record: bool) -> Path:
    """The run's own params file, OUT/run_params.yaml (RunConfig.overrides)."""
    from tdcqp_bringup.monitor import taken_topics
    # the simulator starts once the inner loop (and the monitor, if it takes imu) listens to imu
    return cfg.write_overrides(Path(out_dir) / "run_params.yaml",
                               **({} if "imu" in taken_topics(record, bool(cfg.faults)) else {"min_imu_subscribers": 1}))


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
    return RunMonitor(bag, cfg.bag_metadata(), faults=bool(cfg.faults), vehicle_process=vehicle_process,
                      internals=cfg.record_internals, **kw), kw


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
def _run_in_process(cfg, out_dir, record, wall_timeout, executor_kind, stop):
    """The graph in one executor: tdcqp_bringup.testing.Flight, stepped to the run's end."""
    from tdcqp_bringup.testing import Flight
    with Flight(cfg=cfg, out=out_dir, record=record, executor=executor_kind, wall_timeout=wall_timeout,
                stop=stop, watch=False, log=print) as flight:
        flight.start(timeout=wall_timeout)
        flight.run_to_end()
        return flight.end()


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
