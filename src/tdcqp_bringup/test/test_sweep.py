"""tdcqp sweep: the spec's flights, the statistics, and tiny sweeps (2 flights of 1 s) in local
worker processes, on a Dask LocalCluster, and resumed after the sweep process was SIGKILLed."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from domains import domain

from tdcqp_bringup import sweep

#: two ROS domain ids for the sweep workers of these tests (offsets 5, 6 of tests/support/domains.py)
DOMAINS = (int(domain(5)), int(domain(6)))

TINY = {"name": "tiny", "base": "hover", "controllers": ["tdcqp"], "duration": 1.0,
        "axes": {"mass": {"param": "sim_node.mismatch.mass_scale", "values": [1.0, 1.1]},
                 "twist": {"param": "sim_node.mismatch.tilt_deg", "op": "add", "uniform": [0.0, 2.0]}},
        "map": ["mass", "mass"]}


def test_flights_of_a_spec():
    spec = sweep.check_spec({**TINY, "controllers": ["none", "tdcqp"], "samples": 2,
                             "axes": {**TINY["axes"],
                                      "inertia": {"param": "sim_node.mismatch.inertia_scale", "op": "scale",
                                                  "values": [1.0, 2.0]}}})
    fl = sweep.flights(spec)
    assert len(fl) == 2 * 2 * 2 * 2                    # mass x inertia x samples x controllers
    assert len({f["id"] for f in fl}) == len(fl)
    assert [f["id"] for f in sweep.flights(spec)] == [f["id"] for f in fl]   # stable: what resume relies on
    base = sweep.base_parameters(spec)["sim_node"]
    for a, b in zip(fl[::2], fl[1::2]):                # one plant, both controllers
        assert (a["controller"], b["controller"]) == ("none", "tdcqp")
        assert a["params"] == b["params"] and a["seed"] == b["seed"]
    f = next(f for f in fl if f["cell"]["inertia"] == 2.0)
    assert f["params"]["sim_node"]["mismatch.inertia_scale"] == [2 * x for x in base["mismatch.inertia_scale"]]
    twist = f["draws"]["twist"]
    assert 0.0 <= twist <= 2.0
    assert f["params"]["sim_node"]["mismatch.tilt_deg"] == pytest.approx([x + twist for x in base["mismatch.tilt_deg"]])
    assert len({f["draws"]["twist"] for f in fl}) == len(fl) // 2   # a fresh draw per (cell, sample)


@pytest.mark.parametrize("bad", [{"controllers": ["pid"]}, {"axes": {"x": {"param": "sim.x", "values": [1]}}},
                                 {"axes": {"x": {"param": "sim_node.seed", "values": [1], "uniform": [0, 1]}}},
                                 {"map": ["mass", "nope"]}, {"samples": 0}])
def test_bad_spec_is_named(bad):
    with pytest.raises(ValueError):
        sweep.check_spec({**TINY, **bad})


def test_wilson_interval():
    lo, hi = sweep.wilson(0, 10)
    assert lo == pytest.approx(0.0) and hi == pytest.approx(0.2775, abs=1e-4)      # textbook value
    lo, hi = sweep.wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    lo, hi = sweep.wilson(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-4) and hi == pytest.approx(1.0)


def test_summary_against_nmpc_alone():
    spec = sweep.check_spec({**TINY, "controllers": ["none", "tdcqp"]})
    rows = []
    for s, (e_none, e_qp, crash) in enumerate([(0.010, 0.005, False), (0.020, 0.005, False), (0.010, None, True)]):
        for c, e in (("none", e_none), ("tdcqp", e_qp)):
            rows.append({"controller": c, "cell.mass": 1.0, "sample": s, "crashed": c == "tdcqp" and crash,
                         "e_p_m": e, "e_q_yaw_deg": 1.0, "input_bound_violations": 1 if c == "none" else 0})
    summ = {e["controller"]: e for e in sweep.summarize(spec, rows)}
    assert summ["tdcqp"]["n"] == 3 and summ["tdcqp"]["crashes"] == 1
    assert summ["tdcqp"]["e_p_vs_nmpc_median"] == pytest.approx(0.375)   # median of 0.5 and 0.25
    assert summ["none"]["violation_rate"] == 1.0 and summ["tdcqp"]["violation_rate"] == 0.0


def _check_outputs(out, n):
    rows = [json.loads(line) for line in (out / "flights.jsonl").read_text().splitlines()]
    assert len(rows) == n and len({r["id"] for r in rows}) == n
    for r in rows:
        assert r["end_state"] == "finished" and r["duration_s"] == pytest.approx(1.0, abs=0.002)
        assert (out / "flights" / r["id"] / "metrics.json").exists()   # the runner's own metrics.json
    assert len((out / "flights.csv").read_text().splitlines()) == n + 1
    assert (out / "crash_map.png").stat().st_size > 0 and (out / "rms_box.png").exists()
    s = json.loads((out / "sweep.json").read_text())
    assert s["finished"] == s["flights"] == n
    return rows


def test_tiny_sweep_local_workers_and_resume(tmp_path):
    r = sweep.run_sweep(sweep.check_spec(TINY), tmp_path, jobs=2, domains=DOMAINS, log=lambda s: None)
    assert r["flown_now"] == 2
    rows = _check_outputs(tmp_path, 2)
    assert {row["domain"] for row in rows} <= set(range(DOMAINS[0], DOMAINS[1] + 1))
    r = sweep.run_sweep(sweep.check_spec(TINY), tmp_path, jobs=2, domains=DOMAINS, log=lambda s: None)
    assert r["flown_now"] == 0 and r["finished"] == 2                # nothing flown twice


def test_tiny_sweep_on_a_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        r = sweep.run_sweep(sweep.check_spec(TINY), tmp_path, scheduler=cluster.scheduler_address,
                            domains=DOMAINS, log=lambda s: None)
    assert r["flown_now"] == 2
    _check_outputs(tmp_path, 2)


def test_resume_after_the_sweep_process_is_killed(tmp_path):
    spec = {**TINY, "samples": 2}                                      # 4 flights of 1 s, one worker
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "tdcqp_bringup.cli", "sweep", str(spec_file), "--out", str(out), "--jobs", "1",
           "--domains", f"{DOMAINS[0]}-{DOMAINS[1]}"]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    log = out / "flights.jsonl"
    t_end = time.monotonic() + 300
    while time.monotonic() < t_end and p.poll() is None:
        if log.exists() and log.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    assert p.poll() is None, "the sweep ended before it could be killed"
    p.send_signal(signal.SIGKILL)
    p.wait()
    done_before = log.read_text().count("\n")
    assert 1 <= done_before < 4
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{done_before} already done, {4 - done_before} to fly" in r.stdout
    _check_outputs(out, 4)
    assert "| 1.0 | tdcqp | 2 |" in (out / "summary.md").read_text()


@pytest.mark.parametrize("name", ["default", "calibration"])
def test_shipped_specs_load_and_name_existing_files(name):
    from pathlib import Path
    spec = sweep.load_spec(sweep.spec_path(name))
    fl = sweep.flights(spec)
    assert len({f["id"] for f in fl}) == len(fl) > 0
    for f in fl:
        for node, params in f["params"].items():
            for k, v in params.items():
                if k.endswith(("vehicle_file", "vehicle.description")):
                    assert Path(v).is_file(), v
    if name == "default":
        assert len(fl) == 54                                   # the <= 10 min budget of docs/sweeps.md "The default sweep"
