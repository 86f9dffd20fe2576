"""A realtime clock for Python threads: a precise wait and optional SCHED_FIFO (ROS-free).

Measured on this 2-core machine kind (issue 12): an rclpy timer at 1 kHz left ~15 % of the
ticks late (jitter and catch-up bursts); a thread that sleeps to ~0.3 ms before the tick and
then yields until it is due, ~0.4 %.
"""
from __future__ import annotations

import os
import time


def wait_until(deadline: float, spin: float = 3e-4) -> None:
    """Sleep until `spin` s before `deadline` (time.monotonic), then yield the GIL until it."""
    rest = deadline - time.monotonic()
    if rest > spin:
        time.sleep(rest - spin)
    while time.monotonic() < deadline:
        time.sleep(0)


def set_cpu_affinity(cpu: int) -> str:
    """Every thread of this process on CPU `cpu` (threads started later inherit it); what
    happened, for the metrics ("off" for cpu < 0)."""
    if cpu < 0:
        return "off"
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    try:
        for tid in tids:
            try:
                os.sched_setaffinity(tid, {cpu})
            except ProcessLookupError:      # a thread that has ended meanwhile
                pass
        return f"cpu {cpu}"
    except (OSError, AttributeError, ValueError) as e:
        return f"refused ({e})"


def set_sched_fifo(priority: int) -> str:
    """The calling thread under SCHED_FIFO at `priority`; what happened, for the metrics."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"priority {priority}"
    except (OSError, AttributeError) as e:
        return f"refused ({e})"
