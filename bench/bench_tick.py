#!/usr/bin/env python3
"""The inner node's Python work per 1 kHz tick, IMU bytes in -> command bytes published and what
follows (tdcqp_bench.tick_bench.bench_callbacks), on the flights of `tdcqp bench --sections inner`.

    tools/run python bench/bench_tick.py [--seconds 6] [--repeat 3] [--modes tdc,tdcqp,indi]

Prints us per call (median, p99, mean) of each callback and the total per tick (wall, and the
CPU time of the callbacks' thread), the run with the lowest median (CPU: the lowest) of `repeat`
interleaved runs, with the load (1-minute load average, cores) it ran under.
"""
from __future__ import annotations

import argparse
import os

from tdcqp_bench.bench import INNER_FLIGHTS
from tdcqp_bench.tick_bench import bench_callbacks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--modes", default="tdc,tdcqp,indi")
    ap.add_argument("--flights", default="unsaturated,saturated")
    a = ap.parse_args()
    load0 = os.getloadavg()[0]
    runs = {}
    for _ in range(a.repeat):               # interleaved: a burst of load hits every mode alike
        for flight in a.flights.split(","):
            amp, f_m, dur, mismatch = INNER_FLIGHTS[flight]
            for mode in a.modes.split(","):
                # the node's horizon_max_offset (1 m) would reject the saturated flight's feed-forward
                # horizons (node 0 up to ~1 m off the estimate); tdcqp bench's loop takes them all
                runs.setdefault((flight, mode), []).append(bench_callbacks(mode, (amp, f_m, dur), mismatch, a.seconds,
                                                                           horizon_max_offset=5.0))
    print(f"inner_node callbacks, {a.seconds:g} s flights, best of {a.repeat}; load average "
          f"{load0:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for (flight, mode), rs in runs.items():
        r = min(rs, key=lambda r: r["imu"]["p50"])
        medians = ", ".join(f"{x['imu']['p50']:.1f}" for x in rs)
        r["per_tick_cpu_us"] = min(x["per_tick_cpu_us"] for x in rs)      # the least disturbed run
        print(f"  {mode:6s} {flight:11s} imu tick p50 {r['imu']['p50']:6.1f} p99 {r['imu']['p99']:6.1f} "
              f"mean {r['imu']['mean']:6.1f} | horizon mean {r['horizon']['mean']:6.1f} | mocap mean "
              f"{r['mocap']['mean']:5.1f} | per tick {r['per_tick_us']:6.1f} us, CPU {r['per_tick_cpu_us']:6.1f} us (loop alone p50 "
              f"{r['loop_us_p50']:.1f}) [imu p50 of runs: {medians}]"
              f"{' rejected ' + str(r['rejected']) if r['rejected'] else ''}")


if __name__ == "__main__":
    main()
