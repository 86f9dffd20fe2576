"""The floor under the graph's figures (`tdcqp bench`, section graph.floor): what rclpy
itself allows on this machine, measured in the same bench run as the graph so that a loaded
machine is recognised (each graph figure is also given as a ratio to it).

A bare ping-pong of one raw message pair (tdcqp_msgs/RotorSpeeds, 6 speeds, as CDR bytes;
no deserialisation) through rmw_fastrtps, with the executor the nodes use:
- lockstep: each pong triggers the next ping; round trips per second, between two processes
  and with both ends in one executor (one round trip per tick is what the graph's lockstep
  needs at least: the IMU sample out, the command back);
- realtime: the pinger ticks at 1 kHz from its own thread (tdcqp_core.rtclock, as sim_node's
  realtime clock); a tick is late when its pong has not come by the next tick; latency
  ping -> pong, CPU of both processes.  With SCHED_FIFO, as the graph runs with
  `realtime.sched_fifo_priority` on sim_node and inner_node: the pinger's clock thread, its
  executor thread (one below), the echo's thread and both processes' Fast DDS shared-memory
  receive threads.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

PING, PONG = "tdcqp_floor/ping", "tdcqp_floor/pong"


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def _echo_node(context=None):
    """A node answering every ping with a pong of the same bytes."""
    import rclpy
    from tdcqp_msgs.msg import RotorSpeeds
    node = rclpy.create_node("tdcqp_floor_echo", context=context)
    pub = node.create_publisher(RotorSpeeds, PONG, _qos())
    node.create_subscription(RotorSpeeds, PING, pub.publish, _qos(), raw=True)
    return node


def echo_main() -> int:
    """`python -m tdcqp_bench.floor --echo`: the other process of the ping-pong."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tdcqp_core.ros.node_util import make_executor
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: stop.append(s))
    node = _echo_node()
    ex = make_executor()
    ex.add_node(node)
    while not stop:
        ex.spin_once(timeout_sec=0.1)
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return 0


class _Pinger:
    def __init__(self, context):
        import rclpy
        from tdcqp_core.ros import cdr
        from tdcqp_msgs.msg import RotorSpeeds
        self.node = rclpy.create_node("tdcqp_floor_ping", context=context)
        self.pub = self.node.create_publisher(RotorSpeeds, PING, _qos())
        self.node.create_subscription(RotorSpeeds, PONG, self._on_pong, _qos(), raw=True)
        self.enc = cdr.RotorSpeedsEncoder("base_link", 6)
        self.decode = cdr.decode_rotor_speeds
        self.k = 0
        self.lockstep = True
        self.sent, self.answered = {}, {}
        self.lock = threading.Lock()

    def ping(self, k: int) -> None:
        self.sent[k] = time.perf_counter()
        self.pub.publish(self.enc.encode(k // 1000, (k % 1000) * 1_000_000, [400.0] * 6))

    def _on_pong(self, raw: bytes) -> None:
        sec, nsec, _ = self.decode(raw)
        k = sec * 1000 + nsec // 1_000_000
        with self.lock:
            self.answered[k] = time.perf_counter()
        if self.lockstep and k == self.k:
            self.k += 1
            self.ping(self.k)


def _spin_until(ex, cond, timeout: float) -> bool:
    t_end = time.monotonic() + timeout
    while not cond() and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    return cond()


def _lockstep(ex, pinger, seconds: float) -> float:
    """Round trips per second over `seconds` of wall time (after a short warm-up)."""
    pinger.lockstep = True
    pinger.k = 0
    pinger.ping(0)
    _spin_until(ex, lambda: pinger.k >= 200, 10.0)
    k0, t0 = pinger.k, time.monotonic()
    while time.monotonic() - t0 < seconds:
        ex.spin_once(timeout_sec=0.1)
    rate = (pinger.k - k0) / (time.monotonic() - t0)
    pinger.lockstep = False
    _spin_until(ex, lambda: False, 0.2)           # the last pong in flight
    return rate


def _realtime(ex, pinger, seconds: float, sched_fifo: int = 0, echo_pid: int | None = None) -> dict:
    """Ticks at 1 kHz from a thread; late = pong of tick k not in by tick k + 1."""
    from tdcqp_core.rtclock import set_sched_fifo, set_sched_fifo_threads, set_timer_slack, wait_until
    pinger.lockstep = False
    pinger.sent, pinger.answered = {}, {}
    n = int(seconds * 1000)
    due = []
    done = threading.Event()
    status = {}

    def clock():
        set_timer_slack(1000)
        if sched_fifo:
            status["sched_fifo"] = set_sched_fifo(sched_fifo)
        t = time.monotonic() + 0.01
        for k in range(1, n + 1):
            wait_until(t)
            due.append(time.perf_counter())
            with pinger.lock:
                pinger.ping(k)
            t += 1e-3
        done.set()

    if sched_fifo:
        set_sched_fifo(max(1, sched_fifo - 1))      # this (executor) thread: it takes the pongs
        set_sched_fifo_threads(sched_fifo)
        if echo_pid is not None:                    # the echo's thread and its DDS receive threads
            status["echo_sched_fifo"] = set_sched_fifo(sched_fifo, echo_pid)
            set_sched_fifo_threads(sched_fifo, pid=echo_pid)
    th = threading.Thread(target=clock, daemon=True)
    th.start()
    while not done.is_set():
        ex.spin_once(timeout_sec=0.05)
    _spin_until(ex, lambda: False, 0.2)
    th.join()
    if sched_fifo:                                  # this process's threads back to normal scheduling
        set_sched_fifo(0)
        set_sched_fifo_threads(0)
    late = 0
    lat = []
    for k in range(1, n):
        a = pinger.answered.get(k)
        if a is None or a > pinger.sent[k + 1]:
            late += 1
        if a is not None:
            lat.append(a - pinger.sent[k])
    lat = np.asarray(lat) * 1e6
    return {"ticks": n, "late_fraction": late / max(1, n - 1),
            "latency_us": {"p50": float(np.percentile(lat, 50)) if lat.size else None,
                           "p99": float(np.percentile(lat, 99)) if lat.size else None},
            **status}


def bench_floor(seconds: float = 3.0, log=print) -> dict:
    """graph.floor: the ping-pong figures (module docstring)."""
    import rclpy
    from rclpy.context import Context
    from tdcqp_core.ros.node_util import make_executor
    from tdcqp_bringup.runner import process_cpu_seconds
    context = Context()
    rclpy.init(context=context)
    out = {"setup": f"raw RotorSpeeds ping-pong, rmw_fastrtps, executor {os.environ.get('TDCQP_EXECUTOR', 'events')}, "
                    f"{seconds:g} s per figure"}
    pinger = _Pinger(context)
    ex = make_executor(context=context)
    ex.add_node(pinger.node)
    try:
        echo = _echo_node(context)            # both ends in one executor
        ex.add_node(echo)
        _spin_until(ex, lambda: pinger.pub.get_subscription_count() >= 1, 10.0)
        out["lockstep_in_process_round_trips_per_s"] = _lockstep(ex, pinger, seconds)
        ex.remove_node(echo)
        echo.destroy_node()
        _spin_until(ex, lambda: pinger.pub.get_subscription_count() == 0, 5.0)
        proc = subprocess.Popen([sys.executable, "-m", "tdcqp_bench.floor", "--echo"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            if not _spin_until(ex, lambda: pinger.pub.get_subscription_count() >= 1
                               and pinger.node.count_publishers(PONG) >= 1, 30.0):
                raise RuntimeError("the echo process did not match")
            _spin_until(ex, lambda: False, 0.5)
            out["lockstep_processes_round_trips_per_s"] = _lockstep(ex, pinger, seconds)
            for key, prio in (("realtime_processes", 0), ("realtime_processes_sched_fifo", 50)):
                c0, w0, own0 = process_cpu_seconds(proc.pid), time.monotonic(), time.process_time()
                r = _realtime(ex, pinger, seconds, prio, proc.pid)
                wall = time.monotonic() - w0
                c1 = process_cpu_seconds(proc.pid)
                if c0 is not None and c1 is not None:
                    r["cpu_percent_both"] = 100.0 * (c1 - c0 + time.process_time() - own0) / wall
                out[key] = r
        finally:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    finally:
        ex.shutdown()
        pinger.node.destroy_node()
        rclpy.shutdown(context=context)
    rt, ff = out["realtime_processes"], out["realtime_processes_sched_fifo"]
    log(f"  floor: lockstep {out['lockstep_in_process_round_trips_per_s']:.0f} round trips/s in one process, "
        f"{out['lockstep_processes_round_trips_per_s']:.0f} between two; realtime 1 kHz from a thread: "
        f"{100 * rt['late_fraction']:.2f} % late (SCHED_FIFO {100 * ff['late_fraction']:.2f} %), latency p50 "
        f"{rt['latency_us']['p50'] or 0:.0f} / p99 {rt['latency_us']['p99'] or 0:.0f} us, "
        f"{rt.get('cpu_percent_both') or 0:.0f} % of a core")
    return out


if __name__ == "__main__":
    if sys.argv[1:] == ["--echo"]:
        sys.exit(echo_main())
    import json
    print(json.dumps(bench_floor(), indent=2))
