"""The inner node's whole callback per tick, serialized bytes in to serialized bytes out.

`tdcqp bench --sections inner` times InnerLoop alone (on_imu + step); in the graph a tick
also pays for the IMU's decoding, the checks at the node's boundary, the command's encoding
and publish, and what follows it (odometry, inner/status, the per-tick metrics), and every
100 Hz horizon and 200 Hz mocap sample is decoded and checked.  `bench_callbacks` flies an
InnerNode (its own rclpy context, no executor: the callbacks are called the way the
executor calls them, with the bytes a subscription takes, deserialized first for a typed
subscription, as rclpy would) in tdcqp_inner.synthetic's closed loop, and times each
callback.  What the DDS layer costs (rmw take, the wait set) is not in it.  The node is built
with ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: its publishers match nobody, whatever runs on the
machine (a graph on the same ROS_DOMAIN_ID would otherwise take its commands).

    tools/run python bench/bench_tick.py          (prints; the flights of tdcqp bench)
"""
from __future__ import annotations

import os
import time

import numpy as np


def bench_callbacks(mode: str = "tdcqp", chirp=(0.2, 0.6, 20.0), mismatch=None, seconds: float = 6.0,
                    seed: int = 0, **parameters) -> dict:
    """InnerNode of `mode` flying the repeated chirp (19) `chirp` = (amplitude m, peak frequency
    Hz, duration s) (tdcqp_bench.bench.INNER_FLIGHTS) on a TruthPlant perturbed by `mismatch`,
    `seconds` at 1 kHz; `parameters`: node parameter overrides ('.' in names as '__').

    Returns us per call {p50, p99, mean} (wall) of the IMU callback (one tick: IMU bytes in,
    command published, then odometry, status, metrics), of the horizon and mocap callbacks,
    `per_tick_us` (every callback's wall time / ticks: the node's work per ms of flight) and
    `per_tick_cpu_us` (the same in this thread's CPU time, time.thread_time: what a loaded
    machine's preemption does not inflate; each reading costs ~1 us, counted in); the first
    0.2 s (idle until the first horizon, filter start) dropped."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from tdcqp_core.ros import cdr, rosio
    from tdcqp_core.ros.node_util import init_undiscoverable
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_inner.inner_node import InnerNode
    from tdcqp_inner.synthetic import Chirp, Sensors, TruthPlant, feedforward_horizon
    from tdcqp_msgs.msg import MpcHorizon

    veh = load_vehicle()
    ctx = Context()
    init_undiscoverable([], ctx)
    overrides = [Parameter("inner_mode", value=mode)]
    overrides += [Parameter(k.replace("__", "."), value=v) for k, v in parameters.items()]
    node = InnerNode(context=ctx, parameter_overrides=overrides)
    try:
        subs = {s.topic_name.lstrip("/"): s for s in node.subscriptions}

        def feeder(topic):
            s = subs[topic]
            cb = s.callback
            if s.raw:
                return cb
            return lambda raw: cb(deserialize_message(raw, s.msg_type))
        on_imu, on_mocap, on_horizon = feeder("imu"), feeder("mocap/pose"), feeder("mpc/horizon")
        imu_enc = cdr.ImuEncoder("imu_link")
        pose_enc = cdr.PoseStampedEncoder(node.p["frame_id.world"])
        plant = TruthPlant(veh.perturbed(mismatch))
        sensors = Sensors(plant, np.random.default_rng(seed))
        desired = Chirp(*chirp, repeat=True)
        n = max(300, int(seconds * 1000))
        t_imu, t_mocap, t_horizon = np.zeros(n), [], []
        cpu = np.zeros(n)               # CPU time of the tick's callbacks (this thread): robust to preemption
        clock, cpu_clock = time.perf_counter, time.thread_time
        dt = node.dt
        for k in range(n):
            t = k * dt
            sec, nanosec = rosio.sec_nanosec(t)
            for tm, p, q in sensors.mocap(t):
                raw = pose_enc.encode(*rosio.sec_nanosec(tm), *rosio.pose_fields(p, q))
                p0, c0 = cpu_clock(), clock()
                on_mocap(raw)
                t_mocap.append((k, clock() - c0))
                cpu[k] += cpu_clock() - p0
            f, w = sensors.imu()
            raw = imu_enc.encode(sec, nanosec, tuple(plant.x[[4, 5, 6, 3]].tolist()), w.tolist(), f.tolist())
            p0, c0 = cpu_clock(), clock()
            on_imu(raw)
            t_imu[k] = clock() - c0
            cpu[k] += cpu_clock() - p0
            if k % 10 == 0:                 # the NMPC answers the odometry of this tick
                raw = serialize_message(rosio.horizon_to_msg(feedforward_horizon(veh, t, desired), MpcHorizon()))
                p0, c0 = cpu_clock(), clock()
                on_horizon(raw)
                t_horizon.append((k, clock() - c0))
                cpu[k] += cpu_clock() - p0
            _, _, speeds = cdr.decode_rotor_speeds(node._cmd_msg)
            plant.step(np.array(speeds))
            if not np.all(np.isfinite(plant.x)) or abs(plant.x[2]) > 50:
                raise RuntimeError(f"bench flight crashed at t = {t:.3f} s")
        warm = 200
        mo = np.array([s for k, s in t_mocap if k >= warm])
        ho = np.array([s for k, s in t_horizon if k >= warm])
        im = t_imu[warm:]
        ticks = n - warm

        def pct(x):
            x = np.asarray(x) * 1e6
            return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)),
                    "mean": float(x.mean())} if x.size else {}
        summary = node.summary()
        node.destroy_node()
        return {"mode": mode, "ticks": ticks, "imu": pct(im), "horizon": pct(ho), "mocap": pct(mo),
                "per_tick_us": float((im.sum() + mo.sum() + ho.sum()) / ticks * 1e6),
                "per_tick_cpu_us": float(cpu[warm:].mean() * 1e6),
                "loop_us_p50": summary["metrics"].get("inner_compute_us_p50"),
                "rejected": summary["rejected"], "qp_failures": summary["qp_failures"]}
    finally:
        rclpy.shutdown(context=ctx)


__all__ = ["bench_callbacks"]
