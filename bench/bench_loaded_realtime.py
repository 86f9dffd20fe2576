#!/usr/bin/env python3
"""Realtime flights on a loaded machine: does the vehicle survive a starved computer?

    tools/run python bench/bench_loaded_realtime.py [--runs 10] [--load normal|fifo|none ...]
                                                    [--sched-fifo 80] [--duration 20]

Each run flies S1 TDC-QP in realtime (separate processes, `tdcqp run --clock realtime`)
while a load runs beside it: `normal`, one busy process per core at normal priority;
`fifo`, one busy process under SCHED_FIFO at the inner loop's priority (the kernel's RT
throttling, sched_rt_runtime_us, leaves the rest of each second to others); `none`.  The
loads take turns run by run (interleaved: the host's speed drifts).  Prints one line per
run (end state, late ticks, the run's starvation verdict, e_p RMS) and a summary per load.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUSY = "import os, sys\nif len(sys.argv) > 1:\n    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[1])))\nwhile True:\n    pass\n"


def start_load(kind: str, priority: int) -> list:
    if kind == "none":
        return []
    if kind == "normal":
        return [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 1)]
    if kind == "fifo":
        return [subprocess.Popen([sys.executable, "-c", BUSY, str(priority)])]
    raise ValueError(kind)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10, help="flights per load")
    ap.add_argument("--load", action="append", choices=("none", "normal", "fifo"))
    ap.add_argument("--sched-fifo", type=int, default=80, help="the 1 kHz pair's priority (0: plain realtime)")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    loads = a.load or ["normal", "fifo"]
    out = Path(a.out or tempfile.mkdtemp(prefix="tdcqp-loaded-"))
    rows = []
    for i in range(a.runs):
        for kind in loads:
            d = out / f"{kind}-{i}"
            procs = start_load(kind, a.sched_fifo or 80)
            try:
                cmd = ["tdcqp", "run", "--scenario", "S1", "--inner", "tdcqp", "--clock", "realtime",
                       "--duration", str(a.duration), "--out", str(d)]
                if a.sched_fifo:
                    cmd += ["--sched-fifo", str(a.sched_fifo)]
                t0 = time.monotonic()
                subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            finally:
                for p in procs:
                    p.kill()
                    p.wait()
            m = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").exists() else None
            if m is None:
                row = {"load": kind, "run": i, "end": "no metrics"}
            else:
                row = {"load": kind, "run": i, "end": "CRASH %.1f s" % m["crash_time_s"] if m["crashed"] else m["end_state"],
                       "late_pct": 100 * (m["deadline_miss_fraction"] or 0.0),
                       "e_p_y_mm": None if m["rms_position_m"] is None else 1e3 * m["rms_position_m"][1],
                       "starved": m.get("starved") or [], "wall_s": time.monotonic() - t0}
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    for kind in loads:
        r = [x for x in rows if x["load"] == kind]
        crashes = sum(1 for x in r if x["end"].startswith("CRASH") or x["end"] == "no metrics")
        late = sorted(x.get("late_pct", 0.0) for x in r)
        print(f"load {kind}: {len(r) - crashes} of {len(r)} flew to the end; late ticks median "
              f"{late[len(late) // 2]:.1f} %, max {late[-1]:.1f} %; starved {sum(1 for x in r if x.get('starved'))}")
    (out / "loaded.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"runs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
