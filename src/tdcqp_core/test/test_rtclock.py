"""tdcqp_core.rtclock: the realtime clock's wait.  Nothing here checks a timing
against a budget (the machine may be loaded): what is checked is that the wait sleeps, never
spins, and what the scheduling functions report."""
import os
import threading
import time

import struct

import pytest
from capabilities import may_sched_fifo

from tdcqp_core.rtclock import (CPU_DMA_LATENCY_DEVICE, CpuDmaLatency, set_sched_fifo, set_sched_fifo_threads,
                                 set_timer_slack, wait_until)


def test_wait_until_sleeps_once_to_the_deadline_and_never_polls(monkeypatch):
    """One sleep per wait, for the whole rest (a wait that slept to 0.3 ms before the deadline
    and then polled with sleep(0) kept the GIL from the process's other threads, and under
    SCHED_FIFO would keep a core from every other process); never early."""
    import tdcqp_core.rtclock as rtclock
    calls = []
    real_sleep = time.sleep

    def sleep(s):
        calls.append(s)
        real_sleep(s)

    monkeypatch.setattr(rtclock.time, "sleep", sleep)
    set_timer_slack(1000)
    t = time.monotonic()
    for i in range(20):
        t += 2e-3
        n = len(calls)
        late = wait_until(t)
        assert time.monotonic() >= t and late >= 0.0
        assert len(calls) - n <= 1, calls[n:]
        assert all(s > 0.0 for s in calls[n:]), calls[n:]


def test_wait_until_a_past_deadline_returns_at_once_with_its_lateness():
    late = wait_until(time.monotonic() - 0.01)
    assert 0.01 <= late < 1.0


def test_timer_slack_is_set_for_the_calling_thread():
    got = {}

    def worker():
        got["slack"] = set_timer_slack(1000)

    th = threading.Thread(target=worker)
    th.start()
    th.join()
    assert got["slack"] in (1000, -1)     # -1: no prctl on this system


@pytest.mark.skipif(not may_sched_fifo(), reason="SCHED_FIFO not permitted here (needs CAP_SYS_NICE)")
def test_sched_fifo_is_granted_and_reported_and_put_back():
    """Where SCHED_FIFO may be had, set_sched_fifo takes it and says so; a thread it moved is put
    back to normal scheduling (never leave a test process under SCHED_FIFO)."""
    out = {}

    def worker():
        out["fifo"] = set_sched_fifo(1)
        out["policy"] = os.sched_getscheduler(0)
        out["off"] = set_sched_fifo(0)
        out["policy_after"] = os.sched_getscheduler(0)

    th = threading.Thread(target=worker)
    th.start()
    th.join()
    assert out["fifo"] == "priority 1" and out["policy"] == os.SCHED_FIFO
    assert out["off"] == "off" and out["policy_after"] == os.SCHED_OTHER


def test_sched_fifo_threads_moves_only_the_named_threads():
    assert set_sched_fifo_threads(1, prefixes=("no-such-thread.",)) == []
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_cpu_dma_latency_writes_one_native_s32_and_holds_it_until_closed(tmp_path):
    """The PM QoS request's binary form (a native s32, as cyclictest writes it), held on an
    open file; off writes nothing; a device it may not open is said, not raised."""
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    req = CpuDmaLatency(0, str(dev))
    assert req.status == "0 us" and req._fd is not None
    os.fstat(req._fd)                                # open while held
    req.close()
    req.close()                                      # twice: harmless
    assert dev.read_bytes() == struct.pack("i", 0)
    assert CpuDmaLatency(-1, str(dev)).status == "off"
    assert CpuDmaLatency(20, str(tmp_path / "no-such-dir" / "dev")).status.startswith("refused")


@pytest.mark.skipif(not (os.geteuid() == 0 and os.path.exists(CPU_DMA_LATENCY_DEVICE)),
                    reason="needs root and /dev/cpu_dma_latency")
def test_the_kernel_takes_the_cpu_dma_latency_request_while_held_and_drops_it_on_close():
    """Reading the device gives the machine's current target (the least request held): at most
    ours while held."""
    def target() -> int:
        fd = os.open(CPU_DMA_LATENCY_DEVICE, os.O_RDONLY)
        try:
            return struct.unpack("i", os.read(fd, 4))[0]
        finally:
            os.close(fd)
    before = target()
    req = CpuDmaLatency(7)
    try:
        assert req.status == "7 us" and target() <= 7
    finally:
        req.close()
    if before > 7:                                   # nobody else asked for less: ours is gone
        assert target() > 7
