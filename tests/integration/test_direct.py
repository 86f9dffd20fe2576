"""The direct engine is the graph without DDS: the same flight, bit for bit.

Each case is flown by the ROS 2 graph in one process and by the direct engine
(tdcqp_bringup.direct); every figure of metrics.json that does not measure the machine
(wall and CPU time, solve and compute times, DDS latency, the 1 Hz /diagnostics count) and
every array of timeseries.npz must be equal, not close."""
import json
import os

import numpy as np
import pytest

pytest.importorskip("rclpy")

from tdcqp_bringup.direct import DirectError, check_direct  # noqa: E402
from tdcqp_bringup.runner import run  # noqa: E402
from tdcqp_bringup.scenario import RunConfig  # noqa: E402
from domains import domain

os.environ.setdefault("ROS_DOMAIN_ID", domain(9))

#: metrics.json keys that measure the machine or the transport, not the flight
MACHINE_KEYS = {"nmpc_solve_ms", "inner_compute_us", "horizon_latency_ms", "wall_s", "realtime_factor",
                "cpu_s", "cpu_percent_total", "engine", "cpu_affinity", "cpu_dma_latency"}

CASES = {
    # the four scenarios: take-off and 3 s of each trajectory
    "S1": dict(scenario="S1", duration=10.0),
    "S2": dict(scenario="S2", duration=10.0, seed=1),
    "S3": dict(scenario="S3", duration=10.0, inner="tdc"),
    "S4": dict(scenario="S4", duration=10.0),
    # an NMPC stall long enough to brake and hold, then the hand-back
    "stall": dict(scenario="S1", duration=11.0, faults=("nmpc_stall@7.9:1.5",)),
    # what the sensors and the QP can do wrong, in one flight
    "sensors_qp": dict(scenario="S1", duration=9.5,
                       faults=("mocap_dropout@7.5:0.4", "qp_fail@8.2:0.05", "imu_nan@8.6:0.01")),
}


def flight_figures(m: dict) -> dict:
    out = {k: v for k, v in m.items() if k not in MACHINE_KEYS}
    out["messages"] = {k: v for k, v in m["messages"].items() if k != "/diagnostics"}
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_direct_flight_is_the_graphs_bit_for_bit(case, tmp_path):
    cfg = RunConfig(**CASES[case])
    graph = run(cfg, tmp_path / "graph", in_process=True)
    direct = run(cfg, tmp_path / "direct", engine="direct")
    assert graph["end_state"] == "finished" and not graph["crashed"], graph
    assert direct["engine"] == "direct" and graph["engine"] == "graph"
    assert flight_figures(direct) == flight_figures(graph)
    if cfg.faults:
        assert all(f["survived"] for f in direct["faults"]), direct["faults"]
    a, b = np.load(tmp_path / "graph" / "timeseries.npz"), np.load(tmp_path / "direct" / "timeseries.npz")
    assert sorted(a.files) == sorted(b.files)
    for key in a.files:
        assert a[key].size > 0, key
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    written = json.loads((tmp_path / "direct" / "metrics.json").read_text())
    assert written["rms_position_m"] == direct["rms_position_m"]


@pytest.mark.parametrize("what, cfg", [
    ("realtime", RunConfig("hover", clock="realtime")),
    ("nmpc_kill", RunConfig("S1", faults=("nmpc_kill@9",))),
    ("sched_fifo", RunConfig("S1", sched_fifo=80)),
])
def test_what_only_the_graph_has_is_refused_by_the_direct_engine(what, cfg):
    with pytest.raises(ValueError, match="--engine graph"):
        check_direct(cfg)


def test_a_lockstep_that_would_wait_forever_is_an_error_not_a_hang():
    from tdcqp_bringup.direct import Bus
    bus = Bus()
    seen = []
    bus.route("/a", seen.append)
    bus.attach_publishers(type("N", (), {"publishers": []})())
    bus.queue.append(("/a", b"x"))
    with pytest.raises(DirectError, match="stalled"):
        bus.run_until(lambda: False)
    assert seen == [b"x"]
