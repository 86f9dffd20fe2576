"""The machine a measurement ran on, and how busy it was meanwhile (the bench and the sweep).

    meter = LoadMeter().start(); ...; meter.stop()  -> own and others' CPU %, load average
    machine_info()                                  -> host, cores, CPU, memory, versions
"""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path


class LoadMeter:
    """CPU used on the whole machine, by this process (+ its waited-for children) and by
    everything else, between start() and stop(): the 'machine load' of a measurement."""

    def __init__(self):
        self.ncpu = os.cpu_count() or 1
        self._t0 = None

    @staticmethod
    def _stat():
        try:
            f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
            v = [int(x) for x in f]
            idle = v[3] + (v[4] if len(v) > 4 else 0)
            return sum(v[:8]), idle
        except (OSError, ValueError, IndexError):
            return None

    def _own(self):
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    def start(self) -> "LoadMeter":
        self._t0 = (time.monotonic(), self._stat(), self._own())
        return self

    def stop(self) -> dict:
        """Our processes count once they have been waited for (runner.run waits for the nodes)."""
        w0, s0, o0 = self._t0
        wall = time.monotonic() - w0
        s1, own = self._stat(), self._own() - o0
        out = {"wall_s": round(wall, 2), "own_cpu_percent": round(100.0 * own / wall, 1) if wall > 0 else None}
        if s0 and s1 and s1[0] > s0[0]:
            busy = 1.0 - (s1[1] - s0[1]) / (s1[0] - s0[0])
            machine = 100.0 * self.ncpu * busy
            out["machine_cpu_percent"] = round(machine, 1)
            out["others_cpu_percent"] = round(max(0.0, machine - out["own_cpu_percent"]), 1)
        out["loadavg_1min"] = os.getloadavg()[0]
        return out


def machine_info() -> dict:
    info = {"hostname": platform.node(), "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory_gib"] = round(int(line.split()[1]) / 2**20, 1)
        for line in Path("/etc/os-release").read_text().splitlines():
            if line.startswith("PRETTY_NAME="):
                info["os"] = line.split("=", 1)[1].strip('"')
    except OSError:
        pass
    versions = {}
    for mod in ("numpy", "casadi", "proxsuite", "mujoco", "scipy"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:   # noqa: BLE001  (a missing module is reported, not fatal)
            versions[mod] = None
    info["versions"] = versions
    info["rmw"] = os.environ.get("RMW_IMPLEMENTATION", "default (rmw_fastrtps_cpp)")
    info["executor"] = os.environ.get("TDCQP_EXECUTOR", "events")
    return info
