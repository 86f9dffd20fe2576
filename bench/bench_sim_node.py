#!/usr/bin/env python3
"""Benchmark of sim_node's realtime tick without its wait: per tick the command of the awaited
IMU sample goes through `SimNode.on_cmd` (CDR decode, stamp checks) and `step_and_publish`
(HexaSim.step_imu, IMU encode + publish, finish_step, the other topics), what the realtime
clock thread does after it wakes.  Publishers have no reader; no executor spins.

    export ROS_DOMAIN_ID=<a domain no running graph uses>
    tools/run python bench/bench_sim_node.py [--scenario S1] [--ticks 8000] [--sleep]

The commands are the inner loop's (TDC) in `tdcqp_inner.synthetic.fly` flying HexaSim with the
scenario's simulator parameters from hover at 2 m (tdcqp_bench.bench._SimPlant), replayed
into the node's simulator from the same start.  --sleep: a 1 ms sleep before each tick, as in
the graph (cold caches).  Prints figures; it is not a test.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
import rclpy

from hexa_sim.params import sim_params_from_dict
from hexa_sim.sim import HexaSim
from hexa_sim.sim_node import STATE_RUNNING, SimNode
from tdcqp_bench.bench import _SimPlant
from tdcqp_bringup.scenario import scenario_path
from tdcqp_core.config import ros_parameters
from tdcqp_core.ros import cdr
from tdcqp_core.rtclock import set_timer_slack, wait_until
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import default_inner_params
from tdcqp_inner.synthetic import Chirp, fly


def commands(scenario_file, ticks: int) -> np.ndarray:
    """The inner loop's rotor-speed commands over `ticks` ticks of a 0.2 m chirp from hover."""
    vehicle = load_vehicle()
    params = sim_params_from_dict(ros_parameters(scenario_file, "sim_node"), allow_unknown=True)
    plant = _SimPlant(HexaSim(vehicle, params, seed=0))
    loop = InnerLoop(vehicle, dataclasses.replace(default_inner_params(), inner_mode="tdc"))
    for _ in fly(loop, vehicle, plant, plant, Chirp(0.2, 0.3, 20.0, z=_SimPlant.START[2], repeat=True), ticks + 1):
        pass
    return np.array(plant.commands)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="S1")
    ap.add_argument("--ticks", type=int, default=8000)
    ap.add_argument("--sleep", action="store_true", help="a 1 ms sleep before each tick")
    a = ap.parse_args()
    path = scenario_path(a.scenario)
    cmds = commands(path, a.ticks)
    rclpy.init(args=["--ros-args", "--params-file", str(path), "-p", "clock_mode:=realtime"])
    node = SimNode()
    sim = node.sim
    sim.reset(position=_SimPlant.START, rotor_speeds=sim.hover_rotor_speeds(), seed=0)
    node.state = STATE_RUNNING
    node.wall_start = node.clock_driver.tick_due = time.monotonic()
    node.cmd = cmds[0].copy()
    node.step_and_publish()                 # tick 1: its IMU sample is the first one awaited
    enc = cdr.RotorSpeedsEncoder(node.p["frame_id.body"], node.n_rotors)
    set_timer_slack(1000)
    per = np.empty(a.ticks)
    clock, t_next = time.perf_counter, time.monotonic()
    for k in range(a.ticks):
        raw = enc.encode(*divmod(round(node.gate.awaited * node.dt * 1e9), 1_000_000_000), cmds[k + 1].tolist())
        if a.sleep:
            t_next += node.dt
            wait_until(t_next)
        t0 = clock()
        node.clock_driver.tick_due = time.monotonic()
        node.on_cmd(raw, time.time_ns())
        node.step_and_publish()
        per[k] = clock() - t0
        if node.state != STATE_RUNNING:
            per = per[:k + 1]
            break
    us = per[min(1000, per.size // 2):] * 1e6
    print(f"sim_node tick, {a.scenario}, {'1 ms sleeps' if a.sleep else 'back to back'}, {us.size} ticks: "
          f"p50 {np.percentile(us, 50):.1f} / mean {us.mean():.1f} / p99 {np.percentile(us, 99):.1f} us "
          f"(HexaSim p50 {node.summary()['step_us_p50']:.1f} us); crashed {sim.crashed}; "
          f"load average {os.getloadavg()[0]:.2f}")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
