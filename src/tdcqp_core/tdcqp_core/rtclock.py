"""A realtime clock for Python threads: a precise wait and optional SCHED_FIFO (ROS-free).

The wait sleeps to the deadline and never spins: a thread that polls with
`time.sleep(0)` keeps the GIL (CPython hands it over only when its holder blocks, or after
the 5 ms switch interval), so the process's other threads starve, and under SCHED_FIFO it
would starve the whole machine.  `time.sleep` is clock_nanosleep on CLOCK_MONOTONIC, whose
wake-up the kernel may defer by the thread's timer slack (50 µs by default): `set_timer_slack`
lowers it (SCHED_FIFO threads have none).  Measured on this 2-core VM, loaded by other jobs
(load average ~4), wake-up after 1 ms sleeps, p50 / p99: default slack 97 / 952 µs, slack 1 µs
45 / 192 µs, SCHED_FIFO 50 / 183 µs (the VM's timer floor, not the slack).

`CpuDmaLatency` holds a PM QoS request on /dev/cpu_dma_latency (as cyclictest does): while any
process holds one of N µs, no CPU of the machine enters an idle state that takes longer than
N µs to leave (0: idle CPUs poll instead of halting).  On this KVM guest a halted vCPU is slow
to wake and comes back with cold caches (docs/realtime.md "cpu_dma_latency").  It is machine-wide
and costs the host a busy vCPU while held, so it is a parameter, default off.
"""
from __future__ import annotations

import ctypes
import os
import struct
import time

_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30
_libc = None


def _prctl(option: int, arg: int = 0) -> int:
    global _libc
    if _libc is None:
        _libc = ctypes.CDLL(None, use_errno=True)
    return _libc.prctl(option, ctypes.c_ulong(arg), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))


def set_timer_slack(ns: int = 1000) -> int:
    """The calling thread's timer slack (prctl PR_SET_TIMERSLACK), ns; returns the slack in
    effect afterwards (-1 where prctl is not available)."""
    try:
        _prctl(_PR_SET_TIMERSLACK, max(1, int(ns)))
        return _prctl(_PR_GET_TIMERSLACK)
    except (OSError, AttributeError):
        return -1


def wait_until(deadline: float) -> float:
    """Sleep until `deadline` (time.monotonic), never spinning; returns how late it woke (s,
    >= 0).  Call `set_timer_slack` once in the thread for a wake-up within a few µs of the
    kernel's timer."""
    rest = deadline - time.monotonic()
    if rest > 0.0:
        time.sleep(rest)
    return max(0.0, time.monotonic() - deadline)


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


def set_sched_fifo(priority: int, tid: int = 0) -> str:
    """Thread `tid` (0: the calling thread) under SCHED_FIFO at `priority` (0: back to normal
    scheduling, "off"); what happened, for the metrics.  Only for threads that block between
    their bursts of work: a SCHED_FIFO thread that spins takes its core from everything else."""
    try:
        if priority <= 0:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            return "off"
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return f"priority {priority}"
    except (OSError, AttributeError) as e:
        return f"refused ({e})"


def set_sched_fifo_threads(priority: int, prefixes=("dds.shm.",), pid: int | str = "self") -> list[str]:
    """Every thread of process `pid` (this one by default) named one of `prefixes` and a number under
    SCHED_FIFO at `priority` (Fast DDS's shared-memory receive threads, `dds.shm.PORT`,
    which hand an arriving message to the reader: on a loaded machine they are the hop
    the 1 kHz path waits for); the names of the threads moved."""
    moved = []
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return moved
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue
        port = next((name[len(p):] for p in prefixes if name.startswith(p)), "")
        if port.isdigit() and not set_sched_fifo(priority, int(tid)).startswith("refused"):
            moved.append(name)
    return moved


CPU_DMA_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class CpuDmaLatency:
    """A PM QoS request on `path` (/dev/cpu_dma_latency) for `us` µs, held until `close()`
    or the process ends (the kernel drops it with the file); `us` < 0: none.  `status` says
    what happened, for the metrics: "off", "N us", or "refused (...)" (the device is root's)."""

    def __init__(self, us: int, path: str = CPU_DMA_LATENCY_DEVICE):
        self._fd = None
        if us < 0:
            self.status = "off"
            return
        try:
            fd = os.open(path, os.O_WRONLY)
        except OSError as e:
            self.status = f"refused ({e})"
            return
        try:
            os.write(fd, struct.pack("i", int(us)))   # the binary form: a native s32
        except OSError as e:
            os.close(fd)
            self.status = f"refused ({e})"
            return
        self._fd = fd
        self.status = f"{int(us)} us"

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
