"""The closed loop: the three nodes and the monitor spun in one process (the way the
project's users test), lockstep clock; plus one run with every node as its own process."""
import json
import os

import numpy as np
import pytest

pytest.importorskip("rclpy")

from tdcqp_bringup.runner import run  # noqa: E402
from tdcqp_bringup.scenario import RunConfig  # noqa: E402
from domains import domain

os.environ.setdefault("ROS_DOMAIN_ID", domain(2))


def hover_error(out_dir, cfg):
    """Max position error [m] against the desired trajectory over the hover (tracking) phase."""
    ts = np.load(out_dir / "timeseries.npz")
    traj = cfg.trajectory()
    t0, t1 = traj.tracking_interval
    keep = (ts["truth_t"] >= t0) & (ts["truth_t"] < t1)
    P, _, _ = traj.sample_array(ts["truth_t"][keep])
    return float(np.max(np.linalg.norm(ts["truth_p"][keep] - P, axis=1))), int(keep.sum())


@pytest.mark.parametrize("inner", ["none", "tdc", "tdcqp", "indi"])
def test_takes_off_and_hovers_within_2cm(inner, tmp_path):
    cfg = RunConfig("hover", inner=inner, seed=1)
    m = run(cfg, tmp_path, in_process=True)
    assert m["end_state"] == "finished" and not m["crashed"], m
    err, n = hover_error(tmp_path, cfg)
    assert n >= 900  # 5 s of hover at 200 Hz
    assert err < 0.02, f"{inner}: max hover error {err:.4f} m"
    if inner in ("none", "tdcqp"):  # the NMPC's input and the QP's answer are bounded by construction
        assert m["input_bound_violations"] == 0
    assert m["command_bound_violations"] == 0  # what reaches the motors is always within their limits
    # the graph ran at its rates: 1 kHz commands, 100 Hz horizons
    assert m["messages"]["rotor_speed_cmd"] == pytest.approx(1000 * m["duration_s"], rel=0.01)
    assert m["messages"]["mpc/horizon"] == pytest.approx(100 * m["duration_s"], rel=0.02)


def test_scenario1_chirp_with_tdcqp_is_stable_and_bounded(tmp_path):
    cfg = RunConfig("S1", inner="tdcqp", duration=13.0)   # take-off, then 6 s of the chirp
    m = run(cfg, tmp_path, in_process=True)
    assert m["end_state"] == "finished" and not m["crashed"]
    assert m["input_bound_violations"] == 0
    assert max(m["rms_position_m"]) < 0.05
    assert max(m["rms_attitude_deg"][1:]) < 2.0   # pitch, yaw; roll follows the lateral motion


def test_same_seed_same_metrics(tmp_path):
    a = run(RunConfig("hover", inner="tdcqp", seed=7, duration=8.5), tmp_path / "a", in_process=True)
    b = run(RunConfig("hover", inner="tdcqp", seed=7, duration=8.5), tmp_path / "b", in_process=True)
    c = run(RunConfig("hover", inner="tdcqp", seed=8, duration=8.5), tmp_path / "c", in_process=True)
    ta, tb = np.load(tmp_path / "a" / "timeseries.npz"), np.load(tmp_path / "b" / "timeseries.npz")
    np.testing.assert_array_equal(ta["truth_p"], tb["truth_p"])
    np.testing.assert_array_equal(ta["cmd_speeds"], tb["cmd_speeds"])
    for key in ("rms_position_m", "rms_attitude_deg", "saturated_fraction", "duration_s"):
        assert a[key] == b[key], key
    # every topic on sim time is identical; /diagnostics runs on the wall clock (1 Hz)
    drop = lambda d: {k: v for k, v in d.items() if k != "/diagnostics"}  # noqa: E731
    assert drop(a["messages"]) == drop(b["messages"])
    assert a["rms_position_m"] != c["rms_position_m"]  # the seed matters (sensor noise)


def test_graph_under_a_namespace(tmp_path):
    m = run(RunConfig("hover", inner="tdcqp", duration=3.0, namespace="/hexa"), tmp_path, in_process=True)
    assert m["end_state"] == "finished"
    assert m["messages"]["rotor_speed_cmd"] > 2900 and m["messages"]["ground_truth"] > 500


def test_recorded_bag_reads_back_with_the_mcap_reader(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    m = run(RunConfig("hover", inner="tdcqp", duration=3.0), tmp_path, in_process=True, record=True)
    bag = tmp_path / "bag"
    assert (bag / "metadata.yaml").exists()
    files = list(bag.glob("*.mcap"))
    assert len(files) == 1
    counts = {}
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/rotor_speed_cmd":
                assert len(decoded.speeds) == 6
            if channel.topic == "/mpc/horizon":
                assert len(decoded.states) == 21 * 13 and decoded.nx == 13
    published = m["published"]
    for topic in ("imu", "mocap/pose", "ground_truth", "rotor_speeds", "rotor_speed_cmd",
                  "inner/status", "mpc/horizon", "reference", "odometry"):
        assert counts.get("/" + topic) == published[topic], topic
    assert counts["/clock"] == published["/clock"]
    meta = json.loads(__import__("yaml").safe_load((bag / "metadata.yaml").read_text())
                      ["rosbag2_bagfile_information"]["custom_data"]["tdcqp.run"])
    assert meta["scenario"] == "hover"

    # `tdcqp report BAG`: the same metrics and a figure from the bag alone
    from tdcqp_bringup.report import report_bag
    r = report_bag(bag, tmp_path / "report")
    for key in ("rms_position_m", "rms_attitude_deg", "input_bound_violations", "saturated_fraction", "crashed"):
        assert r[key] == m[key], key
    assert r["messages"]["imu"] == m["messages"]["imu"]
    assert (tmp_path / "report" / "hover_tdcqp.png").stat().st_size > 10_000


def test_separate_processes(tmp_path):
    import os
    from tdcqp_core.rtclock import CPU_DMA_LATENCY_DEVICE
    with pytest.raises(ValueError, match="cpu_dma_latency -2"):
        RunConfig("hover", cpu_dma_latency=-2)
    # the 1 kHz pair's PM QoS request (tdcqp run --cpu-dma-latency) reaches both nodes, and what
    # the kernel did is in the metrics (granted to root, else refused and the run goes on)
    m = run(RunConfig("hover", inner="tdcqp", duration=3.0, cpu_dma_latency=0), tmp_path, in_process=False)
    assert m["end_state"] == "finished" and not m["failed_nodes"], m
    granted = os.geteuid() == 0 and os.path.exists(CPU_DMA_LATENCY_DEVICE)
    for node in ("sim_node", "inner_node"):
        status = m["cpu_dma_latency"][node]
        assert status == "0 us" if granted else status.startswith("refused"), m["cpu_dma_latency"]
    # one command per tick; a tick whose IMU sample the watchdog re-sent is answered twice
    assert m["messages"]["rotor_speed_cmd"] >= 3000
    # not recording: the monitor took only what the metrics need (imu and the other
    # topics have their consumer as their only reader); every message it took of them
    # reached it (the nodes' last /diagnostics, sent at SIGINT, say how many they published)
    from tdcqp_bringup.monitor import GRAPH_TOPICS, METRIC_TOPICS
    published = m["published"]
    assert set(published) == set(GRAPH_TOPICS) - {"/diagnostics"}, published
    assert set(m["messages"]) == set(METRIC_TOPICS) and "imu" not in m["messages"]
    for topic in set(METRIC_TOPICS) - {"/diagnostics"}:
        assert m["messages"][topic] == published[topic], topic
    for node in ("sim_node", "nmpc_node", "inner_node"):
        assert "ready" in (tmp_path / f"{node}.log").read_text()


def test_recorder_writes_the_bag_rosbags_would(tmp_path):
    """BagRecorder writes MCAP message records itself (rosbags' writer is ~3x slower per
    message): the bag is rosbags' own to the byte, but for its file name in the metadata."""
    import random
    from tdcqp_bringup.monitor import GRAPH_TOPICS, BagRecorder
    topics = {"/" + n.lstrip("/"): GRAPH_TOPICS[n][1] for n in GRAPH_TOPICS}
    fast, slow = BagRecorder(tmp_path / "a", topics, {"k": "v"}), BagRecorder(tmp_path / "b", topics, {"k": "v"})
    assert fast._mcap is not None          # the pinned rosbags (requirements-extras.txt) takes the fast path
    slow._mcap = None                      # Writer.write
    rng = random.Random(1)
    for i in range(5000):                  # > 1 MiB: several chunks; stamps out of order within a chunk
        t, name = 1000 * i + rng.randint(0, 5000), rng.choice(list(topics))
        data = rng.randbytes(rng.randint(10, 400))
        fast.write(name, t, data)
        slow.write(name, t, data)
    fast.close()
    slow.close()
    assert (tmp_path / "a" / "a.mcap").read_bytes().replace(b"a.mcap", b"b.mcap") == \
        (tmp_path / "b" / "b.mcap").read_bytes()
    assert (tmp_path / "a" / "metadata.yaml").read_text().replace("a.mcap", "b.mcap") == \
        (tmp_path / "b" / "metadata.yaml").read_text()


def test_the_vehicle_process_flies_the_in_process_flight_pinned(tmp_path):
    """sim_node and inner_node composed in one process (`vehicle`), the NMPC in its own, every
    node pinned (--pin): lockstep flies the very flight of one process, message for message,
    and every message a node published reached the monitor; the command never left the
    vehicle process (the monitor does not take it there) and its bound check is the loop's."""
    a = run(RunConfig("hover", inner="tdcqp", seed=3, duration=3.0), tmp_path / "one", in_process=True)
    cfg = RunConfig("hover", inner="tdcqp", seed=3, duration=3.0, pin=True)
    b = run(cfg, tmp_path / "vehicle", vehicle_process=True)
    assert b["end_state"] == "finished" and not b["failed_nodes"], b
    ta, tb = np.load(tmp_path / "one" / "timeseries.npz"), np.load(tmp_path / "vehicle" / "timeseries.npz")
    np.testing.assert_array_equal(ta["truth_p"], tb["truth_p"])
    np.testing.assert_array_equal(ta["truth_q"], tb["truth_q"])
    assert a["rms_position_m"] == b["rms_position_m"] and a["rms_attitude_deg"] == b["rms_attitude_deg"]
    for topic in set(b["messages"]) - {"/diagnostics"}:
        assert b["messages"][topic] == b["published"][topic], topic
    assert "rotor_speed_cmd" not in b["messages"] and tb["cmd_speeds"].size == 0
    assert b["published"]["rotor_speed_cmd"] == a["messages"]["rotor_speed_cmd"]
    assert b["command_bound_violations"] == a["command_bound_violations"] == 0   # the loop's count, the stream's
    assert set(b["cpu_s"]) == {"vehicle", "nmpc_node", "monitor"}
    log = (tmp_path / "vehicle" / "vehicle.log").read_text()
    assert "inner_node ready" in log and "sim_node ready" in log
    p = cfg.placement
    assert b["cpu_affinity"] == {"sim_node": f"cpu {p['sim_node']}", "inner_node": f"cpu {p['inner_node']}",
                                 "nmpc_node": f"cpu {p['nmpc_node']}"}


def test_pin_places_the_1khz_pair_apart_from_the_nmpc():
    from tdcqp_bringup.scenario import cpu_placement
    assert cpu_placement({0, 1}) == {"sim_node": 1, "inner_node": 1, "nmpc_node": 0, "launcher": {0}}
    assert cpu_placement([4, 2, 7, 3]) == {"sim_node": 7, "inner_node": 7, "nmpc_node": 4, "launcher": {2, 3, 4}}
    with pytest.raises(ValueError, match="at least 2 CPUs"):
        cpu_placement({0})
    with pytest.raises(ValueError, match="not with in_process"):
        run(RunConfig("hover", duration=1.0, pin=True), "/nonexistent", in_process=True)
