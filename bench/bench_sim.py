#!/usr/bin/env python3
"""Benchmark of HexaSim: wall time of one 1 ms tick (motor model + mj_step + sensors +
crash check), i.e. what `HexaSim.step` costs, median and p99, for a few configurations.

    tools/run python bench/bench_sim.py [--ticks 20000]      (the installed packages)

Prints figures; it is not a test (target: median under 30 us on the dev machine).  The
default configuration alone is `tdcqp bench --sections sim`; the others are here only.
"""
from __future__ import annotations

import argparse
import dataclasses
import platform

import mujoco
import numpy as np

from hexa_sim.params import Payload, default_sim_params
from tdcqp_bench.bench import sim_step_times
from tdcqp_core.vehicle import load_vehicle


def bench(name: str, vehicle, params, ticks: int) -> None:
    """One configuration, timed by tdcqp bench's loop (tdcqp_bench.bench.sim_step_times)."""
    us, bare, crashed = sim_step_times(vehicle, params, ticks)
    print(f"{name:<44s} median {np.median(us):6.1f} us   p99 {np.percentile(us, 99):6.1f} us   "
          f"max {us.max():7.1f} us   (bare mj_step {bare:5.1f} us){'  CRASHED' if crashed else ''}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    args = ap.parse_args()
    vehicle = load_vehicle()
    p = default_sim_params()
    print(f"HexaSim tick benchmark: {args.ticks} ticks each; mujoco {mujoco.__version__}, numpy {np.__version__}, "
          f"python {platform.python_version()}, {platform.processor() or platform.machine()}")
    bench("default (euler, all sensors, noise on)", vehicle, p, args.ticks)
    bench("noise off", vehicle, p.without_noise(), args.ticks)
    scen4 = dataclasses.replace(p, payloads=(Payload(0.30, 0.20, (0.0, 0.0, -0.06)),
                                             Payload(0.22, 0.25, (0.20, 0.0, -0.02))))
    bench("scenario-4 payloads (2 ropes)", vehicle, scen4, args.ticks)
    gusty = dataclasses.replace(p, wind=dataclasses.replace(p.wind, turbulence_std=0.5, torque_std=0.02),
                                imu=dataclasses.replace(p.imu, vibration_accel_amplitude=2.0,
                                                        vibration_gyro_amplitude=0.05))
    bench("turbulence + IMU vibration", vehicle, gusty, args.ticks)
    bench("rk4 integrator", vehicle, dataclasses.replace(p, physics=dataclasses.replace(p.physics, integrator="rk4")),
          args.ticks)


if __name__ == "__main__":
    main()
