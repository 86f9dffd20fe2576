"""tdcqp bench: the harness and the shape of bench.json, never its timings."""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tdcqp_bench import bench

STATS = {"p50", "p99", "max"}


def _keys(d: dict, keys) -> None:
    missing = set(keys) - set(d)
    assert not missing, f"missing {missing} in {sorted(d)}"


def check_schema(b: dict, sections) -> None:
    _keys(b, {"machine", "date", "load", "wall_s"})
    _keys(b["machine"], {"cores", "python"})
    if "nmpc" in sections:
        for mode in ("rti", "converged"):
            _keys(b["nmpc"][mode], STATS | {"by_N"})
            assert set(b["nmpc"][mode]["by_N"]) == {"10", "20", "40"}
            for r in b["nmpc"][mode]["by_N"].values():
                _keys(r, STATS)
                assert 0 < r["p50"] <= r["p99"] <= r["max"]
    if "inner" in sections:
        for key in ("inner", "inner_saturated"):
            assert set(b[key]) == {"tdc", "tdcqp", "indi"}
            for mode, r in b[key].items():
                _keys(r, STATS)
                assert 0 < r["p50"] <= r["p99"] <= r["max"]
            _keys(b[key]["tdcqp"]["qp_iterations"], {"mean", "max"})
    if "sim" in sections:
        _keys(b["sim"]["step_us"], {"p50", "p99"})
    if "graph" in sections:
        fl = b["graph"]["floor"]                     # graph.floor: the bare ping-pong of the same run
        assert fl["lockstep_in_process_round_trips_per_s"] > 0 and fl["lockstep_processes_round_trips_per_s"] > 0
        for key in ("realtime_processes", "realtime_processes_sched_fifo"):
            assert 0.0 <= fl[key]["late_fraction"] <= 1.0 and fl[key]["ticks"] > 0
            _keys(fl[key]["latency_us"], {"p50", "p99"})
        for key in ("in_process_lockstep", "in_process_lockstep_record", "processes_lockstep",
                    "processes_lockstep_tuned", "vehicle_lockstep"):
            _keys(b["graph"][key], {"wall_s", "realtime_factor"})
            assert b["graph"][key]["realtime_factor"] > 0
        for key in ("realtime", "realtime_sched_fifo", "realtime_tuned", "realtime_vehicle", "realtime_vehicle_tuned"):
            rt = b["graph"][key]
            _keys(rt, {"deadline_miss_fraction_1khz", "deadline_miss_fraction_100hz", "cpu_percent_total",
                       "latency_us", "sched_fifo"})
            _keys(rt["latency_us"], {"p50", "p99"})
            assert 0.0 <= rt["deadline_miss_fraction_1khz"] <= 1.0
        assert b["graph"]["realtime"]["sched_fifo"] == "off"
        from capabilities import may_sched_fifo
        assert b["graph"]["realtime_sched_fifo"]["sched_fifo"].startswith("priority" if may_sched_fifo() else "refused")
        assert b["graph"]["realtime"]["cpu_dma_latency"] == {"sim_node": "off", "inner_node": "off"}
        for key in ("realtime_tuned", "realtime_vehicle_tuned", "processes_lockstep_tuned"):
            assert "off" not in b["graph"][key]["cpu_dma_latency"].values(), key
    if "cold" in sections:
        _keys(b["cold_start_s"], {"cold", "warm"})


def test_bench_json_of_the_ros_free_sections(tmp_path):
    sections = ("nmpc", "inner", "sim")
    b = bench.run_bench(tmp_path, bench.Sizes.quick(), sections, quick=True, log=lambda *a: None)
    on_disk = json.loads((tmp_path / "bench.json").read_text())
    check_schema(on_disk, sections)
    assert on_disk["nmpc"]["rti"]["p50"] == b["nmpc"]["rti"]["p50"]
    md = (tmp_path / "bench.md").read_text()
    assert "NMPC RTI solve" in md and "inner tick tdcqp, saturated" in md
    assert md.count("**met**") + md.count("**missed**") >= 7       # a verdict on every target row


def test_bench_json_of_the_graph_sections(tmp_path):
    """The graph runs (lockstep in one process and in processes, realtime with the probe) and
    the cold starts, at tiny durations: every key is there and the probe heard the graph."""
    sections = ("graph", "cold")
    b = bench.run_bench(tmp_path, bench.Sizes.quick(), sections, quick=True, log=lambda *a: None)
    check_schema(json.loads((tmp_path / "bench.json").read_text()), sections)
    probe = b["graph"]["realtime"]["probe"]      # best effort: a late match may lose a topic's first samples
    assert probe["imu_seen"] + probe["cmd_seen"] + probe["horizons_seen"] > 0
    assert b["cold_start_s"]["cold"] is not None and b["cold_start_s"]["warm"] is not None


def test_add_parser_registers_bench():
    ap = argparse.ArgumentParser(prog="tdcqp")
    sub = ap.add_subparsers(dest="cmd")
    bench.add_parser(sub)
    a = ap.parse_args(["bench", "--out", "x", "--quick", "--sections", "sim"])
    assert a.func is bench.cmd_bench and a.quick and a.sections == "sim"
    assert bench.cmd_bench(argparse.Namespace(out="x", quick=True, sections="nope")) == 2


def test_probe_analysis_on_a_made_up_run():
    """1 kHz ticks, commands 300 us after their IMU sample except every 10th (1.5 ms: late),
    a horizon in every 10 ms period but the third."""
    ms = 1_000_000
    wall0 = 5_000_000_000
    stamps = np.arange(0, 100) * ms
    imu = np.stack([stamps, wall0 + stamps, wall0 + stamps + 10_000], axis=1)
    delay = np.where(np.arange(100) % 10 == 5, 1_500_000, 300_000)
    cmd = np.stack([stamps, wall0 + stamps + delay, wall0 + stamps + delay + 10_000], axis=1)
    periods = [k for k in range(10) if k != 2]
    hor = np.array([[k * 10 * ms, wall0 + k * 10 * ms + 700_000, 0] for k in periods])
    a = bench.analyse_probe({"imu": imu, "rotor_speed_cmd": cmd, "mpc/horizon": hor})
    assert a["latency_us"]["p50"] == pytest.approx(300.0)
    assert a["latency_us"]["max"] == pytest.approx(1500.0)
    assert a["late_fraction_1khz_probe"] == pytest.approx(10 / 99)    # the last tick has no successor
    assert a["nmpc_periods"] == 9 and a["deadline_miss_fraction_100hz"] == pytest.approx(1 / 9)
    assert a["horizon_age_at_publish_us"]["p50"] == pytest.approx(700.0)


def test_a_failing_section_is_reported_and_the_others_still_run(tmp_path, monkeypatch):
    def broken(sizes, log=print):
        raise RuntimeError("simulated failure")
    monkeypatch.setattr(bench, "bench_nmpc", broken)
    sizes = dataclasses.replace(bench.Sizes.quick(), sim_ticks=200)
    b = bench.run_bench(tmp_path, sizes, ("nmpc", "sim"), quick=True, log=lambda *a: None)
    assert "simulated failure" in b["errors"]["nmpc"] and "nmpc" not in b
    on_disk = json.loads((tmp_path / "bench.json").read_text())
    check_schema(on_disk, ("sim",))
    assert "FAILED" in (tmp_path / "bench.md").read_text()


def test_probe_analysis_ignores_what_a_late_match_missed():
    """The probe matched the NMPC and the inner loop late: nothing before their first message counts."""
    ms = 1_000_000
    wall0 = 5_000_000_000
    stamps = np.arange(0, 100) * ms
    imu = np.stack([stamps, wall0 + stamps, wall0 + stamps], axis=1)
    cmd = np.stack([stamps, wall0 + stamps + 200_000, wall0 + stamps], axis=1)[30:]
    hor = np.array([[k * 10 * ms, wall0 + k * 10 * ms + 500_000, 0] for k in range(3, 10)])
    a = bench.analyse_probe({"imu": imu, "rotor_speed_cmd": cmd, "mpc/horizon": hor})
    assert a["late_fraction_1khz_probe"] == 0.0
    assert a["nmpc_periods"] == 6 and a["deadline_miss_fraction_100hz"] == 0.0


# --------------------------------------------------------------------------- the inner-loop flights
@pytest.mark.parametrize("flight", sorted(bench.INNER_FLIGHTS))
def test_the_inner_flights_are_the_chirp_19_repeated_smoothly(flight):
    """tdcqp bench flies the chirp (19) of tdcqp_core.trajectories (frequency 0 -> f_m -> 0);
    each makes a whole number of cycles, so repeated it starts again at rest on the axis."""
    import math
    from tdcqp_core.trajectories import ChirpMotion
    from tdcqp_inner.synthetic import Chirp
    amp, f_m, dur, _ = bench.INNER_FLIGHTS[flight]
    assert f_m * dur / 2 == pytest.approx(round(f_m * dur / 2))
    des = Chirp(amp, f_m, dur, repeat=True)
    motion = ChirpMotion([0.0, 0.0, 1.0], amp, f_m, dur)
    ts = np.linspace(0.0, dur, 801)
    P, V, A = des.sample_array(ts[:-1])
    P19, V19, A19 = motion.evaluate(ts[:-1])
    assert np.array_equal(P, P19) and np.array_equal(V, V19) and np.array_equal(A, A19)
    assert motion.frequency(dur / 2) == pytest.approx(f_m)
    for t in (dur, 2 * dur):                 # the restarts: position and velocity continuous
        before, after = des(t - 1e-6), des(t + 1e-6)
        assert np.allclose(before[0], after[0], atol=1e-6) and np.allclose(before[1], after[1], atol=1e-4)
    # the first half: the literal reading of (19) with half the peak (the bench's chirp before)
    t = ts[ts < dur / 2]
    literal = amp * np.sin(2 * math.pi * (f_m / 2) / (dur / 2) * t * t)
    assert np.allclose(des.sample_array(t)[0][:, 1], literal, atol=1e-9)


def test_the_bench_times_the_step_of_the_one_flight_loop():
    """fly_inner_raw is synthetic.fly with its per-tick hook: one step time per tick, and the
    flights are what they are named (no rotor at a bound / most ticks at one)."""
    un = bench.fly_inner_raw("tdcqp", "unsaturated", 1.0)
    sat = bench.fly_inner_raw("tdcqp", "saturated", 3.0)
    for r in (un, sat):
        assert not r["crashed"] and np.all(r["step"] > 0) and np.all(r["total"] > 0)
        assert r["step"].size == r["total"].size == r["sat"].size == r["its"].size
    assert not un["sat"].any() and sat["sat"].mean() > 0.5


def test_the_simulator_is_timed_on_the_flight_the_inner_loop_flew():
    """The sim section has no controller of its own: the inner loop flies HexaSim in
    synthetic.fly (on its chirp, not crashed), and the timed replay of its commands on the
    simulator reset to the same seed is the same flight, to the bit."""
    from hexa_sim.params import default_sim_params
    from hexa_sim.sim import HexaSim
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_inner.inner_loop import InnerLoop
    from tdcqp_inner.params import default_inner_params
    from tdcqp_inner.synthetic import Chirp, fly
    us, bare, crashed = bench.sim_step_times(load_vehicle(), default_sim_params(), 300)
    assert us.shape == (300,) and np.all(us > 0) and bare > 0 and not crashed
    veh = load_vehicle()
    sim = HexaSim(veh, default_sim_params(), seed=0)
    plant = bench._SimPlant(sim)
    loop = InnerLoop(veh, dataclasses.replace(default_inner_params(), inner_mode="tdc"))
    des = Chirp(0.2, 0.3, 20.0, z=2.0)
    err = [np.linalg.norm(sim.state()[0] - des(t + 1e-3)[0]) for _, t, _ in fly(loop, veh, plant, plant, des, 3000)]
    assert len(plant.commands) == 3000 and not sim.crashed
    err = np.asarray(err[500:])                 # it follows the chirp (cm: noisy sensors, mocap latency, the
    assert err.max() < 0.1 and np.sqrt(np.mean(err ** 2)) < 0.03    # true vehicle's mismatch); 7 / 1.4 cm here
    flown = [a.copy() for a in sim.state()]
    sim.reset(position=plant.START, rotor_speeds=sim.hover_rotor_speeds(), seed=0)
    for cmd in plant.commands:
        sim.step(cmd)
    assert all(np.array_equal(a, b) for a, b in zip(sim.state(), flown))


def test_the_docs_table_is_replaced_not_appended(tmp_path):
    page = tmp_path / "benchmarks.md"
    page.write_text(f"# B\n\nbefore\n{bench.DOCS_BEGIN}\nold table\n{bench.DOCS_END}\nafter\n")
    bench.write_docs_table(page, "| new | table |\n")
    bench.write_docs_table(page, "| newer | table |\n")
    assert page.read_text() == f"# B\n\nbefore\n{bench.DOCS_BEGIN}\n| newer | table |\n{bench.DOCS_END}\nafter\n"
    (tmp_path / "none.md").write_text("# no markers\n")
    with pytest.raises(ValueError, match="no block"):
        bench.write_docs_table(tmp_path / "none.md", "| t |")
    docs = Path(__file__).resolve().parents[3] / "docs" / "benchmarks.md"
    text = docs.read_text()
    assert text.count(bench.DOCS_BEGIN) == 1 and text.index(bench.DOCS_BEGIN) < text.index(bench.DOCS_END)
