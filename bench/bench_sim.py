#!/usr/bin/env python3
"""Benchmark of HexaSim: wall time of one 1 ms tick (motor model + mj_step + sensors +
crash check), i.e. what `HexaSim.step` costs, median and p99, for a few configurations.

    python bench/bench_sim.py [--ticks 20000]

Prints figures; it is not a test (target: median under 30 us on the dev machine).
"""
from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
for pkg in ("tdcqp_core", "hexa_sim"):
    sys.path.insert(0, str(SRC / pkg))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from tdcqp_core import quaternion as quat  # noqa: E402
from tdcqp_core.vehicle import load_vehicle  # noqa: E402
from hexa_sim.params import Payload, default_sim_params  # noqa: E402
from hexa_sim.sim import HexaSim  # noqa: E402


class HoverPD:
    """A minimal PD hover controller on the true state (outside the timed region), so the
    vehicle flies (and the payloads swing) for the whole benchmark instead of crashing."""

    def __init__(self, sim: HexaSim, target=(0.0, 0.0, 2.0)):
        vt = sim.vehicle_true
        self.G_pinv = np.linalg.pinv(vt.thrust_coefficient * vt.allocation_matrix())
        self.m = vt.mass + sum(pl.mass for pl in sim.params.payloads)
        self.J = vt.inertia
        self.g = sim.gravity
        self.target = np.asarray(target, float)
        self.lo, self.hi = vt.speed_min, vt.speed_max
        w_h = sim.hover_rotor_speeds()          # feed-forward of the payloads' static torque
        self.tau_ff = (vt.thrust_coefficient * vt.allocation_matrix() @ (w_h * w_h))[3:]

    def __call__(self, state, t: float) -> np.ndarray:
        p, q, v, omega = state
        R = quat.to_rotation_matrix(q)
        p_d = self.target + np.array([0.0, 0.3 * np.sin(2.0 * t), 0.0])
        a = 4.0 * (p_d - p) - 4.0 * v + np.array([0.0, 0.0, self.g])
        e = quat.error_vector(q, quat.IDENTITY)
        alpha = -60.0 * e - 15.0 * omega
        wrench = np.concatenate((R.T @ (self.m * a), self.J @ alpha + self.tau_ff))
        return np.sqrt(np.clip(self.G_pinv @ wrench, self.lo ** 2, self.hi ** 2))


def bench(name: str, vehicle, params, ticks: int) -> None:
    sim = HexaSim(vehicle, params, seed=0)
    w = sim.hover_rotor_speeds()
    ctrl = HoverPD(sim)
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=w)
    for k in range(500):                                     # warm up
        sim.step(ctrl(sim.state(), sim.time))
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=w)
    dt = np.empty(ticks)
    clock = time.perf_counter
    for k in range(ticks):
        cmd = ctrl(sim.state(), sim.time)
        t0 = clock()
        sim.step(cmd)
        dt[k] = clock() - t0
    us = dt * 1e6
    # the bare physics for comparison (2000 open-loop steps from hover)
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=w)
    m, d = sim.model, sim.data
    t0 = clock()
    for _ in range(2000):
        mujoco.mj_step(m, d)
    bare = (clock() - t0) / 2000 * 1e6
    print(f"{name:<44s} median {np.median(us):6.1f} us   p99 {np.percentile(us, 99):6.1f} us   "
          f"max {us.max():7.1f} us   (bare mj_step {bare:5.1f} us){'  CRASHED' if sim.crashed else ''}")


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
