"""Reliability: every injected fault and every kind of bad input is a tested
behaviour.  ROS-free unit tests of the pieces first (fault specs, interpolation along the
horizon, the inner loop's stall / dropout / QP-failure handling), then the nodes'
parameter checks, then whole graphs: one S1 flight with TDC-QP through every runtime
fault, an NMPC process killed mid-flight, and SIGTERM to the launcher while recording."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import laws
from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_core.time_windows import in_windows, time_windows as fault_windows
from tdcqp_inner.params import default_inner_params
from tdcqp_inner.reference import HorizonInterpolator
from tdcqp_inner.synthetic import Chirp, Sensors, TruthPlant, feedforward_horizon, fly
from domains import domain
import oracles

VEH = load_vehicle()
P = default_inner_params()
INSTALL = Path(__file__).resolve().parents[2] / "ros_ws" / "install"


# =========================================================================== fault specs (ROS-free)
def test_fault_specs_parse_and_bad_ones_say_what_is_allowed():
    from tdcqp_bringup.faults import Fault, parse_fault
    assert parse_fault("nmpc_stall@12:0.5") == Fault("nmpc_stall", 12.0, 0.5)
    assert parse_fault("imu_nan@3") == Fault("imu_nan", 3.0, 0.001)           # one sample
    assert parse_fault("horizon_nan@3") == Fault("horizon_nan", 3.0, 0.01)    # one horizon
    assert parse_fault("nmpc_kill@7.5") == Fault("nmpc_kill", 7.5, 0.0)
    for spec, words in (("nmpc_hang@1:1", ["unknown", "nmpc_stall"]), ("nmpc_stall", ["NAME@T"]),
                        ("nmpc_stall@-1:0.5", [">= 0"]), ("nmpc_stall@1:0", ["> 0"]),
                        ("nmpc_kill@1:2", ["no DURATION"]), ("imu_nan@soon", ["not a number"])):
        with pytest.raises(ValueError) as e:
            parse_fault(spec)
        for w in words:
            assert w in str(e.value), (spec, str(e.value))


def test_faults_become_node_parameters_and_impossible_runs_are_refused():
    from tdcqp_bringup.faults import check_faults
    from tdcqp_bringup.scenario import RunConfig
    cfg = RunConfig("hover", duration=10.0, faults=("nmpc_stall@4:0.5", "nmpc_stall@6:1", "nmpc_kill@8",
                                                    "mocap_dropout@3:0.5", "cmd_nan@2:0.02"))
    o = cfg.overrides()
    sim, nmpc, inner = (o[f"/**/{n}"]["ros__parameters"] for n in ("sim_node", "nmpc_node", "inner_node"))
    assert nmpc["fault.stall"] == [4.0, 4.5, 6.0, 7.0] and nmpc["fault.kill_at"] == 8.0
    # lockstep: the simulator does not wait for horizons while the NMPC is stalled, nor after the kill
    assert sim["lockstep.horizon_gaps"] == [4.0, 4.5, 6.0, 7.0, 8.0, 11.0]
    assert sim["fault.mocap_dropout"] == [3.0, 3.5] and inner["fault.cmd_nan"] == [2.0, 2.02]
    assert "fault.stall" not in RunConfig("hover").overrides()["/**/nmpc_node"]["ros__parameters"]
    with pytest.raises(ValueError, match="separate processes"):
        check_faults(cfg.faults, 10.0, in_process=True)
    with pytest.raises(ValueError, match="end of the run"):
        check_faults(RunConfig("hover", duration=3.0, faults=("imu_nan@5",)).faults, 3.0, False)
    with pytest.raises(ValueError, match="tdcqp"):
        check_faults(RunConfig("hover", faults=("qp_fail@5",)).faults, 18.0, False, inner="tdc")
    assert fault_windows("fault.x", []) == () and fault_windows("fault.x", [1, 2.5]) == ((1.0, 2.5),)
    for bad in ([1.0], [2.0, 1.0], [-1.0, 1.0], [0.0, float("nan")]):
        with pytest.raises(ValueError, match=r"'fault\.x'.*0 <= start < end"):
            fault_windows("fault.x", bad)
    assert in_windows(1.0, ((1.0, 2.0),)) and in_windows(1.999, ((1.0, 2.0),)) and not in_windows(2.0, ((1.0, 2.0),))


# =========================================================================== the inner loop (ROS-free)
def test_interpolation_follows_the_later_nodes_of_the_horizon():
    des = Chirp(1.0, 0.8, 10.0)
    h = feedforward_horizon(VEH, 2.0, des)
    it = HorizonInterpolator(h)
    assert it.n_segments == 20 and it.t_end == pytest.approx(3.0)
    for k in (0, 1, 7, 19):
        for s in (0.0, 0.3, 1.0):
            t = h.t0 + (k + s) * h.dt
            p, q, v, w, u = it.sample(t)
            kk, ss = (k, s) if s < 1.0 else (k + 1, 0.0)
            x_a, x_b = h.states[kk], h.states[min(kk + 1, 20)]
            assert np.allclose(p, (1 - ss) * x_a[0:3] + ss * x_b[0:3], atol=1e-12), (k, s)
            assert np.allclose(v, (1 - ss) * x_a[7:10] + ss * x_b[7:10], atol=1e-12)
            u_a, u_b = h.inputs[min(kk, 19)], h.inputs[min(kk + 1, 19)]
            assert np.allclose(u, (1 - ss) * u_a + ss * u_b if kk < 19 else u_a, rtol=1e-12)
    assert np.allclose(it.sample(h.t0 + 5.0)[0], h.states[20, 0:3])          # past the end: node N
    assert it.covers(2.999) and not it.covers(3.001)
    p0 = it.sample(h.t0 + 0.02)[0]                                            # back to segment 0
    assert np.allclose(p0, 0.6 * h.states[0, 0:3] + 0.4 * h.states[1, 0:3], atol=1e-12)


def _fly(seconds, horizon_off=(), mocap_off=(), qp_fail=(), mode="tdcqp", amp=0.0, f_m=0.6, dur=10.0,
         mismatch=None, seed=0, **over):
    """The synthetic closed loop (tdcqp_inner.synthetic) with horizons / mocap withheld and QP
    failures injected in windows [(start, end)]; every command checked finite and bounded."""
    loop = InnerLoop(VEH, dataclasses.replace(P, inner_mode=mode, **over))
    plant = TruthPlant(VEH.perturbed(mismatch))
    sens = Sensors(plant, np.random.default_rng(seed))
    des = Chirp(amp, f_m, dur)
    outs, errs, est_err = [], [], []
    for k in range(int(round(seconds * 1000))):
        t = k * 1e-3
        loop.on_imu(t, *sens.imu())
        for m in sens.mocap(t):
            if not in_windows(m[0], mocap_off):
                loop.on_mocap(*m)
        if k % 10 == 0 and not in_windows(t, horizon_off):
            loop.on_horizon(feedforward_horizon(VEH, t, des))
        loop.inject_qp_failure = in_windows(t, qp_fail)
        out = loop.step(t)
        assert np.all(np.isfinite(out.command_rad_s))
        assert np.all(out.command_rad_s >= VEH.speed_min - 1e-6) and np.all(out.command_rad_s <= VEH.speed_max + 1e-6)
        plant.step(out.command_rad_s)
        outs.append(out)
        errs.append(np.linalg.norm(plant.x[0:3] - des(t)[0]))
        est_err.append(np.linalg.norm(loop.estimate().p - plant.x[0:3]))
    return loop, outs, np.array(errs), np.array(est_err)


def test_stall_covered_by_the_horizon_keeps_tracking_it():
    """A 0.5 s stall during a chirp: the last horizon (1 s) covers it, so the loop follows its
    later nodes (said and counted; failsafe_follow_time = 1 s: the whole horizon), never brakes,
    and tracks as well as without the stall."""
    kw = dict(amp=0.2, f_m=0.4, dur=4.0, mismatch={"mass_scale": 1.05})
    _, _, e_ref, _ = _fly(3.0, **kw)
    loop, outs, e, _ = _fly(3.0, horizon_off=((1.0, 1.5),), **kw)
    late = [o for o in outs[1000:1500] if "following the last one" in o.status_message]
    assert len(late) == 1499 - 1091 + 1        # t > t0 + dt + horizon_timeout = 1.09 s (t0 = 0.99 s)
    assert not any(o.holding_hover for o in outs[100:])
    assert loop.counters["late_horizon_ticks"] == len(late) and loop.counters["brakes"] == 0
    assert np.max(e[1000:2000]) < np.max(e_ref[1000:2000]) + 0.005


def test_stall_beyond_the_horizon_brakes_holds_then_resumes():
    """A 1.5 s stall in hover: the last horizon is followed while it covers t, then the failsafe
    (a braking reference from the estimate, here from rest: a hold where the vehicle is); the
    returning horizons plan no tilt, so after failsafe_handback_wait the NMPC has it again."""
    loop, outs, e, _ = _fly(3.5, horizon_off=((1.0, 2.5),))
    hold = [k for k, o in enumerate(outs) if o.holding_hover and k > 100]
    # the last horizon (t0 = 0.99 s) covers t <= 1.99 s; the failsafe from 1.991 s
    back = round((2.5 + P.failsafe_handback_wait) * 1000)
    assert hold[0] == 1991 and hold[-1] == back - 1 and len(hold) == back - 1991
    assert "braking from" in outs[1991].status_message
    assert "holding hover at the stop point" in outs[2600].status_message
    assert "NMPC back: its horizons within failsafe_handback_tilt" in outs[2600].status_message
    assert loop.counters["brakes"] == 1 and loop.counters["handbacks"] == 1
    assert not outs[back].holding_hover and outs[back].horizon_age == 0.0       # handed back
    assert np.max(e[1000:3100]) < 0.03                                          # hover at 1 m, held


def test_mocap_dropout_estimates_on_the_imu_and_says_so():
    loop, outs, e, est = _fly(3.0, mocap_off=((1.0, 1.5),))
    lost = [k for k, o in enumerate(outs) if "estimating on the IMU alone" in o.status_message]
    # last sample fused: measured at 0.995 s; lost once 50 ms (mocap_timeout) have passed
    assert lost[0] == 1046 and 1490 <= lost[-1] <= 1520 and len(lost) == lost[-1] - lost[0] + 1
    assert any("motion capture back" in outs[k].status_message for k in range(lost[-1] + 1, lost[-1] + 3))
    assert loop.counters["mocap_dropouts"] == 1 and loop.counters["mocap_lost_ticks"] == len(lost)
    assert np.max(est[1000:1550]) < 0.05 and np.max(est[2000:]) < 0.005       # drifts, then corrected
    assert np.max(e[1000:2000]) < 0.05                                        # the vehicle holds on


def test_injected_qp_failure_falls_back_to_clipped_tdc():
    """qp_fail: no usable QP answer -> u = clip(u0 + G~^+ (nu - x2dot_0), u_min, u_max), (11)
    with the TDC-QP gains (7), on every failed tick (counted); a saturating flight, so it clips."""
    from tdcqp_core import quaternion as quat
    mismatch = {"mass_scale": 1.15}
    _, _, e_ref, _ = _fly(2.0, amp=1.0, f_m=2.4, dur=4.0, mismatch=mismatch)
    loop, outs, e, _ = _fly(2.0, qp_fail=((1.0, 1.2),), amp=1.0, f_m=2.4, dur=4.0, mismatch=mismatch)
    failed = outs[1000:1200]
    assert all(o.qp_status == laws.QP_FAILED and o.qp_method == "fallback_tdc" for o in failed)
    assert all("TDC (11) clipped" in o.status_message for o in failed)
    assert loop.counters["qp_fallbacks"] == loop.counters["qp_failures_injected"] == 200
    assert all(o.qp_status != laws.QP_FAILED for o in outs[300:1000] + outs[1200:])
    # an infeasible chirp (the error is large anyway): the failure makes it no worse
    assert np.max(e) < np.max(e_ref) + 0.05
    # each fallback equals the pure law (11) recomputed from the tick's estimate, u0, x2dot_0
    gbar, G = np.array(P.effective_gbar()), VEH.allocation_matrix()
    loop = InnerLoop(VEH, P)
    plant = TruthPlant(VEH.perturbed(mismatch))
    sens = Sensors(plant, np.random.default_rng(0))
    des = Chirp(1.0, 2.4, 4.0)
    clipped = 0
    for k, t, out in fly(loop, VEH, plant, sens, des, 1200):
        loop.inject_qp_failure = k + 1 >= 1000     # for the next tick
        if k >= 1000:
            R = quat.to_rotation_matrix(loop.estimate().q)
            u = oracles.law_incremental(out.u0, out.acceleration, out.nu, oracles.tdc_gain_matrix(gbar, R, G))
            assert np.allclose(out.u, np.clip(u, VEH.u_min, VEH.u_max), rtol=1e-9, atol=1e-6)
            clipped += bool(np.any((u < VEH.u_min) | (u > VEH.u_max)))
    assert clipped > 20                                   # the bounds did cut the law's answer


def test_qp_out_of_iterations_falls_back_and_is_counted():
    """A real ProxQP that runs out of iterations (max_iter 1, no polish, no shortcuts)."""
    kw = dict(amp=1.0, f_m=2.4, dur=4.0, mismatch={"mass_scale": 1.15})
    _, _, e_ref, _ = _fly(1.5, **kw)
    loop, outs, e, _ = _fly(1.5, qp_max_iter=1, qp_polish=False, qp_skip_unconstrained=False,
                          qp_warm_active_set=False, **kw)
    c = loop.counters
    bad = [o for o in outs if o.qp_status in (laws.QP_MAX_ITER, laws.QP_FAILED)]
    assert c["qp_max_iter"] > 100 and c["qp_fallbacks"] == c["qp_max_iter"] + c["qp_failed"] == len(bad)
    assert all(o.qp_method == "fallback_tdc" and np.all(o.u >= VEH.u_min) and np.all(o.u <= VEH.u_max)
               for o in bad)
    assert np.max(e) < np.max(e_ref) + 0.05


# =========================================================================== parameters (nodes)
def _construct(node_class, overrides: dict):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    try:
        node = node_class(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def _inner():
    from tdcqp_inner.inner_node import InnerNode
    return InnerNode


def _nmpc():
    from tdcqp_nmpc.nmpc_node import NmpcNode
    return NmpcNode


def _sim():
    from hexa_sim.sim_node import SimNode
    return SimNode


@pytest.mark.parametrize("node, overrides, words", [
    (_inner, {"k_p": [-1.0, 9.0, 9.0]}, ["'k_p'", "allowed: [0.0, 10000.0]"]),             # negative gain
    (_inner, {"q2": [1.0] * 5}, ["'q2'", "exactly 6 entries"]),                            # wrong size
    (_inner, {"u_min": 9000.0, "u_max": 500.0}, ["'u_min'", "'u_max'", "u_min < u_max"]),
    (_inner, {"k_pp": [1.0, 1.0, 1.0]}, ["unknown", "k_pp"]),
    (_inner, {"mocap_timeout": -0.1}, ["'mocap_timeout'", "[0.0, 10.0]"]),
    (_inner, {"fault.qp_fail": [3.0]}, ["'fault.qp_fail'", "0 <= start < end"]),
    (_nmpc, {"weights.position": [-250.0, 250.0, 250.0]}, ["weights.position", "[0.0, inf)"]),
    (_nmpc, {"horizon.nodes": 1}, ["horizon.nodes", "[2, 200]"]),
    (_nmpc, {"fault.stall": [5.0, 4.0]}, ["'fault.stall'", "0 <= start < end"]),
    (_sim, {"mismatch.mass_scale": -1.0}, ["mismatch.mass_scale"]),
    (_sim, {"imu.accel_bias": [0.0, 0.0]}, ["imu.accel_bias"]),
    (_sim, {"lockstep.horizon_gaps": [1.0, 2.0, 3.0]}, ["'lockstep.horizon_gaps'", "0 <= start < end"]),
])
def test_bad_parameter_stops_the_node_naming_it_and_the_allowed_range(node, overrides, words):
    with pytest.raises(ValueError) as e:
        _construct(node(), overrides)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_bad_parameter_exits_the_executable_with_status_2(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=domain(9))
    exe = INSTALL / "tdcqp_inner" / "lib" / "tdcqp_inner" / "inner_node"
    r = subprocess.run([str(exe), "--ros-args", "-p", "k_v:=[4.2, -1.0, 4.2]"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "inner_node: parameter 'k_v' = -1.0 out of range; allowed: [0.0, 10000.0]" in r.stderr


# =========================================================================== whole graphs
os.environ.setdefault("ROS_DOMAIN_ID", domain(3))

#: one S1 flight (TDC-QP) through every runtime fault: a 1.5 s stall while it hovers before the
#: chirp (beyond the horizon: hover hold), a 0.5 s stall in the chirp's fastest part (covered),
#: a 0.5 s mocap dropout, and malformed input of each kind
S1_FAULTS = ("nmpc_stall@5:1.5", "nmpc_stall@16:0.5", "mocap_dropout@12:0.5", "horizon_nan@10:0.05",
             "horizon_bad_size@10.5:0.03", "imu_nan@11:0.02", "cmd_nan@11.5:0.02", "qp_fail@13.5:0.1")


@pytest.fixture(scope="module")
def s1(tmp_path_factory):
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    out = tmp_path_factory.mktemp("s1_faults")
    m = run(RunConfig("S1", inner="tdcqp", duration=19.0, faults=S1_FAULTS), out, in_process=True, record=True)
    return m, {f["spec"]: f for f in m["faults"]}


def test_report_from_the_bag_alone_lists_the_same_faults(s1, tmp_path):
    from tdcqp_bringup.report import report_bag
    m, _ = s1
    r = report_bag(Path(m["bag"]), tmp_path)
    assert [f["spec"] for f in r["faults"]] == list(S1_FAULTS)
    for live, again in zip(m["faults"], r["faults"]):
        assert again["survived"] == live["survived"], live["spec"]
        # what the topics show in the fault's window (the nodes' own _in_run counters come, in the
        # bag, from their last periodic /diagnostics and may lag the end of the run)
        measured = {k: v for k, v in live["triggered"].items() if not k.endswith("_in_run")}
        assert {k: again["triggered"].get(k) for k in measured} == measured, live["spec"]


def test_s1_with_tdcqp_survives_every_fault(s1):
    m, faults = s1
    assert m["end_state"] == "finished" and not m["crashed"], m
    assert [f["spec"] for f in m["faults"]] == list(S1_FAULTS) and all(f["survived"] for f in m["faults"])
    assert m["input_bound_violations"] == 0 and m["command_bound_violations"] == 0
    assert max(m["rms_position_m"]) < 0.02, m["rms_position_m"]
    for f in m["faults"]:
        assert f["triggered"]["nonfinite_motor_speeds"] == 0, f
        assert f["triggered"].get("nonfinite_commands", 0) == 0, f   # nothing malformed reached the motors


def test_s1_stall_inside_the_horizon_follows_it_and_one_beyond_holds_hover(s1):
    _, faults = s1
    short, long_ = faults["nmpc_stall@16:0.5"]["triggered"], faults["nmpc_stall@5:1.5"]["triggered"]
    for trig, end in ((short, 16.5), (long_, 6.5)):
        assert trig["horizons_in_window"] == 0
        assert trig["resumed_at_s"] == pytest.approx(end + 0.003, abs=1e-6)    # fresh horizon after the NMPC latency (S1.yaml horizon_latency 3 ms)
    # lockstep: the horizon of tick k reaches the inner loop after its tick k, so tick 16.500 s
    # still uses the last horizon before the stall (t0 = 15.99 s): late on 16.091 .. 16.500 s
    # (with S1's NMPC latency of 3 ms the fresh horizon stamped 16.500 s applies from 16.503 s: 412)
    assert short["hover_hold_ticks"] == 0 and short["late_horizon_ticks"] == 412
    assert short["max_position_error_m"] < 0.1     # at the chirp's peak frequency (no stall: 0.032 m)
    # the last horizon (t0 = 4.99 s) covers t <= 5.99 s: the failsafe (from rest: a hold) from 5.991 s
    # to the window's end + 50 ms (the hand-back comes failsafe_handback_wait after the NMPC's return)
    assert long_["late_horizon_ticks"] == 900 and long_["hover_hold_ticks"] == 6549 - 5991 + 1
    assert long_["max_position_error_m"] < 0.05


def test_s4_after_a_short_stall_at_the_turn_the_nmpc_rejoins_instead_of_a_steep_catch_up(tmp_path):
    """S4 (two masses the controllers do not know, ~20 % of the ticks at a rotor bound), the NMPC
    stalled for 0.5 s at 15.9 s: the inner loop follows the last horizon through the gap and is
    back 8 cm behind the chirp at its turn, where the NMPC's catch-up plan tilts 36 deg.  With
    rejoin.tilt (30 deg) the NMPC starts a rejoin that follows the mission instead, and the
    vehicle tilts at most 40 deg after the gap (47 deg with rejoin.tilt 0, 31 without a stall;
    docs/two-machines.md "Measured": in realtime across two hosts that catch-up once lost the yaw)."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    m = run(RunConfig("S4", inner="tdcqp", duration=17.5, faults=("nmpc_stall@15.9:0.5",)), tmp_path, in_process=True)
    assert m["end_state"] == "finished" and m["faults"][0]["survived"], m
    assert m["nmpc_rejoins"] == 1
    d = np.load(tmp_path / "timeseries.npz")
    q = d["truth_q"][d["truth_t"] >= 16.4]
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))
    assert tilt.max() < 40.0, tilt.max()


def test_s1_malformed_messages_are_rejected_at_the_boundary(s1):
    m, faults = s1
    nan, size = faults["horizon_nan@10:0.05"]["triggered"], faults["horizon_bad_size@10.5:0.03"]["triggered"]
    assert nan["injected_in_run"] == nan["malformed_on_wire"] == 5
    assert size["injected_in_run"] == size["malformed_on_wire"] == 3
    assert nan["rejected_in_run"] == size["rejected_in_run"] == 5 + 3      # the inner loop's mpc/horizon counter
    imu = faults["imu_nan@11:0.02"]["triggered"]
    assert imu["injected_in_run"] == imu["rejected_in_run"] == 20
    cmd = faults["cmd_nan@11.5:0.02"]["triggered"]
    assert cmd["injected_in_run"] == cmd["nonfinite_on_wire"] == cmd["rejected_in_run"] == 20   # the simulator's


def test_s1_qp_failure_and_mocap_dropout_are_handled_and_counted(s1):
    _, faults = s1
    qp = faults["qp_fail@13.5:0.1"]["triggered"]
    assert qp["injected_in_run"] == qp["qp_failed_ticks"] == qp["fallbacks_in_run"] == 100
    mo = faults["mocap_dropout@12:0.5"]["triggered"]
    assert mo["withheld_in_run"] == 100 and mo["mocap_gap_s"] == pytest.approx(0.505, abs=1e-6)
    assert mo["dropouts_detected_in_run"] == 1 and mo["imu_only_ticks"] > 400
    assert mo["estimate_error_max_m"] < 0.05


def test_s1_nmpc_lost_at_the_chirps_fastest_part_brakes_holds_and_hands_back(tmp_path):
    """S1 with a 1.5 s stall at 15.9 s, where the chirp runs at 2 m/s and 4.7 m/s^2.
    Without the failsafe the loop follows the last horizon to its end, latches a hover reference
    level and at rest while the vehicle moves at 2.5 m/s (rotors saturated, yaw running away),
    and the returning NMPC's plan (77 deg of tilt) takes it over at once: tilt beyond 75 deg at
    17.66 s, CRASH.  With it: 250 ticks on the last horizon (failsafe_follow_time), a braking
    reference to rest, hover at the stop point, and the hand-back only once the NMPC's horizons
    plan no more than failsafe_handback_tilt; no crash, tilt within the braking's limit."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    m = run(RunConfig("S1", inner="tdcqp", duration=19.0, faults=("nmpc_stall@15.9:1.5",)), tmp_path,
            in_process=True)
    assert m["end_state"] == "finished" and not m["crashed"] and m["faults"][0]["survived"], m
    trig = m["faults"][0]["triggered"]
    assert trig["horizons_in_window"] == 0 and trig["resumed_at_s"] == pytest.approx(17.403, abs=1e-6)  # S1 NMPC latency 3 ms
    # the last horizon (t0 = 15.89 s) is late from 15.991 s and followed to its end, 16.89 s; then the failsafe
    assert trig["late_horizon_ticks"] == 900
    assert trig["hover_hold_ticks"] == 17450 - 16891                              # to the window's end + 50 ms
    ts = np.load(tmp_path / "timeseries.npz")
    t, p, q = ts["truth_t"], ts["truth_p"], ts["truth_q"]
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1)))
    assert np.max(tilt[t >= 15.9]) < 30.0
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    assert speed[np.searchsorted(t, 16.89)] > 2.0                                 # braking from speed


def test_nmpc_process_killed_inner_holds_hover_launcher_reports_it(tmp_path):
    from tdcqp_bringup.cli import unexpected_failures
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    m = run(RunConfig("hover", inner="tdcqp", duration=9.0, faults=("nmpc_kill@7.5",)), tmp_path)
    assert m["end_state"] == "finished" and not m["crashed"], m
    assert m["failed_nodes"] == ["nmpc_node (exit -9)"] and unexpected_failures(m) == []
    trig = m["faults"][0]["triggered"]
    assert trig["horizons_after"] == 0
    assert trig["hover_hold_from_s"] == pytest.approx(8.491, abs=1e-6)    # the last horizon (7.49 s) ran out
    assert trig["hover_hold_ticks"] == 509 and trig["hover_drift_m"] < 0.02     # 8.491 .. 8.999 s: brake from rest
    assert m["messages"]["inner/status"] == 9000                         # the inner loop flew on, every tick
    assert "killing this process" in (tmp_path / "nmpc_node.log").read_text()


def test_sigterm_to_the_launcher_stops_every_node_and_the_bag_holds_every_message(tmp_path):
    from mcap.reader import make_reader
    env = dict(os.environ, ROS_DOMAIN_ID=domain(4), PYTHONUNBUFFERED="1")
    out = tmp_path / "run"
    log = tmp_path / "launcher.log"
    with open(log, "w") as f:
        p = subprocess.Popen([sys.executable, "-m", "tdcqp_bringup.cli", "run", "--scenario", "hover",
                              "--record", "--out", str(out)], stdout=f, stderr=subprocess.STDOUT, env=env)
    try:
        t_end = time.monotonic() + 180
        while "run: started" not in log.read_text():
            assert p.poll() is None and time.monotonic() < t_end, log.read_text()
            time.sleep(0.2)
        time.sleep(2.0)                                   # mid-run
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    text = log.read_text()
    assert code == 130 and "SIGTERM: stopping every node" in text, text   # 130: stopped by a signal
    m = json.loads((out / "metrics.json").read_text())
    assert m["end_state"] == "interrupted" and not m["failed_nodes"], m
    assert 0 < m["duration_s"] < 17.0                       # stopped before the end (18 s)
    # no node of the run is left
    left = [d for d in Path("/proc").iterdir() if d.name.isdigit() and str(out) in _cmdline(d)]
    assert not left, left
    # the bag is closed and readable and holds every message published up to the stop
    counts = {}
    files = list((out / "bag").glob("*.mcap"))
    assert (out / "bag" / "metadata.yaml").exists() and len(files) == 1
    with open(files[0], "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    published = m["published"]
    assert set(published) == set(m["messages"]) - {"/diagnostics"}
    for topic, n in published.items():
        name = topic if topic.startswith("/") else "/" + topic
        assert counts.get(name, 0) == n == m["messages"][topic], topic
    assert published["imu"] > 100


def _cmdline(d: Path) -> str:
    try:
        return (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""
