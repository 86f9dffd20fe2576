"""The options beyond the paper (profile robust) and the per-rotor plant: the actuator model of u0
against the rotor physics, the slew bound in the box (17), the profile parameter's rules, the
paper profile against the law (11)/(14)-(18), the NMPC's plan bounds (3d) shrunk about hover
(reach.input_share), per-rotor mismatch and the rotor_loss fault in the simulator, and
heavy-mismatch flights flown under both profiles."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.actuator import ActuatorModel
from tdcqp_core.filters import FeedbackFilter, butterworth2_coefficients
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import laws
from tdcqp_inner.inner_loop import InnerLoop
from tdcqp_inner.params import (PROFILES, default_inner_params, inner_params_from_dict, inner_params_to_dict,
                                profile_defaults)
from tdcqp_inner.synthetic import Chirp, Sensors, TruthPlant, fly

import oracles

VEH = load_vehicle()
TWO_PI = 2.0 * math.pi
ROBUST = inner_params_from_dict({"profile": "robust"})
# every option beyond the paper at once (the robust profile and the two it does not select)
ALL_OPTIONS = inner_params_from_dict({"profile": "robust", "u0_model": "actuator", "qp_slew_box": True})


def u_of(w):
    return (np.asarray(w, float) / TWO_PI) ** 2


# =========================================================================== the actuator model
def test_actuator_model_is_the_first_order_lag_with_the_nominal_constant():
    """Equal time constants, no delay, no slew, commands inside the limits: the rotor speed is the
    exact (ZOH) first-order lag w_k = w_c + (w_0 - w_c) exp(-k dt / tau) with the nominal tau."""
    veh = dataclasses.replace(VEH, time_constant_down=VEH.time_constant, command_delay=0.0, max_acceleration=0.0)
    m = ActuatorModel(veh, 1e-3)
    w0, wc = 200.0, 400.0
    m.reset([u_of(w0)] * 6)
    for k in range(1, 101):
        u_a = m.step([u_of(wc)] * 6)
        w = wc + (w0 - wc) * math.exp(-k * 1e-3 / VEH.time_constant)
        assert math.isclose(m.w[0], w, rel_tol=1e-11)
        assert math.isclose(u_a[0], u_of(w), rel_tol=1e-10)
    # spin-down with the other constant; a command beyond the speed limit is cut to it
    veh2 = dataclasses.replace(VEH, command_delay=0.0, max_acceleration=0.0)
    m2 = ActuatorModel(veh2, 1e-3)
    m2.reset([u_of(400.0)] * 6)
    for k in range(1, 51):
        m2.step([u_of(10.0)] * 6)                 # below speed_min: the ESC holds speed_min
        w = VEH.speed_min + (400.0 - VEH.speed_min) * math.exp(-k * 1e-3 / VEH.time_constant_down)
        assert math.isclose(m2.w[3], w, rel_tol=1e-11)


def test_actuator_model_delay_and_slew():
    """The command reaches the model command_delay later; the speed never changes by more than
    max_acceleration dt a tick; a step larger than a_max tau is slew-limited."""
    m = ActuatorModel(VEH, 1e-3)
    assert m.delay_ticks == 2 and m.slew == pytest.approx(4.0)
    m.reset([u_of(200.0)] * 6)
    w_seen = []
    for k in range(40):
        m.step([u_of(450.0)] * 6)
        w_seen.append(m.w[0])
    assert w_seen[0] == 200.0 and w_seen[1] == 200.0 and w_seen[2] > 200.0     # two ticks of delay
    steps = np.diff([200.0] + w_seen)
    assert np.max(steps) <= 4.0 + 1e-12 and steps[2] == pytest.approx(4.0)    # slew-limited start
    lo, hi = m.reachable()
    w = m.w[0]
    assert hi[0] == pytest.approx(u_of(min(VEH.speed_max, w + 4.0 / m.alpha_up)))
    assert lo[0] == pytest.approx(u_of(max(VEH.speed_min, w - 4.0 / m.alpha_down)))


def test_actuator_model_equals_the_simulated_rotors_with_the_same_constants():
    """The simulator's motors (hexa_sim, its ESC set to the nominal vehicle's delay and slew, no
    mismatch) driven by random commands: the model's speeds are the simulated ones, bit for bit."""
    from hexa_sim.params import sim_params_from_dict
    from hexa_sim.sim import HexaSim
    p = sim_params_from_dict({"esc.command_delay": VEH.command_delay, "esc.max_acceleration": VEH.max_acceleration,
                              "noise_enabled": False})
    sim = HexaSim(VEH, p, seed=0)
    m = ActuatorModel(VEH, sim.dt)
    rng = np.random.default_rng(3)
    u_cmd = [VEH.u_min] * 6
    m.reset(u_cmd)
    for k in range(600):
        cmd_rad_s = np.array([TWO_PI * math.sqrt(c) for c in u_cmd])
        sim.step(cmd_rad_s)
        m.step(u_cmd)
        assert m.w == sim.w.tolist()
        u_cmd = list(rng.uniform(0.5 * VEH.u_min, 1.1 * VEH.u_max, 6)) if k % 37 == 0 else u_cmd


# =========================================================================== the profile parameter
def test_profile_paper_is_table_one_and_robust_sets_its_options():
    p = default_inner_params()
    assert p.profile == "paper" and p.u0_model == "lag" and not p.qp_slew_box and p.lpf_cutoff == 5.0
    assert p == inner_params_from_dict({"profile": "paper"})
    assert ROBUST.profile == "robust"
    for k, v in PROFILES["robust"].items():
        assert getattr(ROBUST, k) == v
    # an option given explicitly wins over the profile's value
    assert inner_params_from_dict({"profile": "robust", "lpf_cutoff": 5.0}).lpf_cutoff == 5.0
    assert inner_params_from_dict(inner_params_to_dict(ROBUST)) == ROBUST
    assert profile_defaults("robust")["gbar_adapt"] is True and profile_defaults("paper")["gbar_adapt"] is False


@pytest.mark.parametrize("d, words", [
    ({"profile": "fast"}, ["'profile'", "paper, robust"]),
    ({"profile": 1}, ["'profile'", "string"]),
    ({"u0_model": "model"}, ["'u0_model'", "lag, actuator"]),
    ({"gbar_adapt_bounds": [1.1, 1.5]}, ["gbar_adapt_bounds", "lo <= 1"]),
    ({"gbar_adapt_window": 0.0001}, ["gbar_adapt_window", "one tick"]),
])
def test_profile_and_options_refused_with_what_is_allowed(d, words):
    with pytest.raises(ValueError) as e:
        inner_params_from_dict(d)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_slew_box_needs_a_vehicle_that_states_its_slew():
    with pytest.raises(ValueError, match="max_acceleration"):
        InnerLoop(dataclasses.replace(VEH, max_acceleration=0.0), ALL_OPTIONS)


def test_nmpc_profile_declared_and_checked():
    from tdcqp_nmpc.params import PROFILES as NMPC_PROFILES, nmpc_params_from_dict, node_values
    assert node_values({})["profile"] == "paper" and node_values({"profile": "robust"})["profile"] == "robust"
    paper, robust = nmpc_params_from_dict({}), nmpc_params_from_dict({"profile": "robust"})
    assert paper.input_share == 1.0 and robust.input_share == NMPC_PROFILES["robust"]["reach.input_share"] < 1.0
    assert not paper.rotor_effectiveness and robust.rotor_effectiveness
    assert robust.replace(input_share=1.0, rotor_effectiveness=False) == paper   # nothing else of the OCP
    assert nmpc_params_from_dict({"profile": "robust", "reach.input_share": 1.0}).input_share == 1.0
    with pytest.raises(ValueError, match="paper, robust"):
        nmpc_params_from_dict({"profile": "other"})
    for bad in (0.0, 1.2):
        with pytest.raises(ValueError, match="reach.input_share"):
            nmpc_params_from_dict({"reach.input_share": bad})


# =========================================================================== the plan within the inner loop's reach
def test_input_share_shrinks_the_plans_bounds_about_hover():
    """reach.input_share rho: the bounds (3d) of the plan are u_hover + rho (u_min|max - u_hover), per
    rotor, the scaled bounds rho s_min|max with the same scaling u_scale; rho = 1 is the vehicle's
    bounds to the bit."""
    from tdcqp_nmpc.ocp import Ocp
    full, shrunk = Ocp(VEH, 20, 0.05), Ocp(VEH, 20, 0.05, 0.8)
    u_h = VEH.hover_input()
    assert full.u_min == VEH.u_min and full.u_max == VEH.u_max
    assert shrunk.u_scale == full.u_scale
    assert np.allclose(shrunk.s_min, 0.8 * full.s_min, rtol=1e-15) and np.allclose(shrunk.s_max, 0.8 * full.s_max,
                                                                                      rtol=1e-15)
    assert np.allclose(shrunk.u_max, u_h + 0.8 * (VEH.u_max - u_h), rtol=1e-12)
    assert np.allclose(shrunk.u_min, u_h + 0.8 * (VEH.u_min - u_h), rtol=1e-12)
    assert np.all(shrunk.u_min > VEH.u_min) and np.all(shrunk.u_max < VEH.u_max)
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="input_share"):
            Ocp(VEH, 20, 0.05, bad)


def test_input_share_keeps_a_saturating_plan_inside_the_shrunk_bounds(tmp_path):
    """A chirp the nominal vehicle cannot follow (f_m 0.8 Hz), the nominal model as plant: with
    rho = 0.8 every planned input stays inside the shrunk bounds (QP tolerance) and reaches them;
    the same flight with rho = 1 plans beyond them."""
    from tdcqp_core.model import NominalModel, hover_state
    from tdcqp_core.trajectories import chirp_trajectory
    from tdcqp_nmpc.params import default_nmpc_params
    from tdcqp_nmpc.solver import Nmpc
    params = default_nmpc_params().replace(cache_dir=str(tmp_path))
    model = NominalModel(VEH)
    shrunk = Nmpc(VEH, params.replace(input_share=0.8))
    lo, hi = shrunk.u_min, shrunk.u_max

    def plans(nmpc):
        nmpc.set_trajectory(chirp_trajectory(amplitude=1.0, peak_frequency=0.8, duration=8.0))
        x, out = hover_state((0.0, 0.0, 1.0)), []
        for i in range(300):
            h = nmpc.solve(0.01 * i, x)
            out.append(h.inputs)
            x = model.rk4_step(model.rk4_step(x, h.inputs[0], 0.005), h.inputs[0], 0.005)
        return np.array(out)
    U = plans(shrunk)
    assert np.all(U >= lo - 1e-3) and np.all(U <= hi + 1e-3)
    assert np.any(np.isclose(U, hi, atol=1.0)) or np.any(np.isclose(U, lo, atol=1.0))
    U1 = plans(Nmpc(VEH, params))
    assert np.any(U1 > hi + 1.0) or np.any(U1 < lo - 1.0)


def test_run_config_sets_both_nodes_profile():
    from tdcqp_bringup.scenario import RunConfig, split_controller
    cfg = RunConfig("S1", profile="robust")
    assert cfg.overrides()["/**"]["ros__parameters"] == {"profile": "robust"}    # once, for every node
    assert cfg.node_parameters("inner_node")["profile"] == cfg.node_parameters("nmpc_node")["profile"] == "robust"
    assert "profile" not in cfg.node_parameters("sim_node")
    assert "/**" not in RunConfig("S1").overrides() and RunConfig("S1").node_parameters("inner_node")["profile"] == "paper"
    assert split_controller("tdcqp:robust") == ("tdcqp", "robust") and split_controller("tdc") == ("tdc", None)
    for bad in ("tdcqp:fast", "pid", "pid:robust"):
        with pytest.raises(ValueError):
            split_controller(bad)
    with pytest.raises(ValueError):
        RunConfig("S1", profile="fast")


# =========================================================================== the loop under both profiles
def _saturated_flight(params, ticks=2000, seed=5):
    loop = InnerLoop(VEH, params)
    plant = TruthPlant(VEH.perturbed({"mass_scale": 1.15}))
    sens = Sensors(plant, np.random.default_rng(seed))
    return loop, list(fly(loop, VEH, plant, sens, Chirp(1.0, 2.4, 4.0), ticks))


def test_paper_profile_tick_is_the_law_14_18_with_the_lag_filter():
    """profile paper: every tick's u0 is A(z) (tau_1) then the 5 Hz Butterworth of the computed
    inputs (oracle), and u is (14)-(18) of the oracle from that tick's estimate."""
    params = inner_params_from_dict({"profile": "paper"})
    loop, ticks = _saturated_flight(params, 1200)
    G, gbar = VEH.allocation_matrix(), np.array(params.effective_gbar())
    qp = laws.BoxQp(6, VEH.u_max - VEH.u_min, laws.qp_scale(gbar, G, params.q2, params.u2))
    u_in = np.array([o.u for _, _, o in ticks])
    u_prev = np.vstack([np.full(6, VEH.u_min), np.clip(u_in[:-1], VEH.u_min, VEH.u_max)])
    _, u0_ref = oracles.feedback_filter(np.zeros((len(ticks), 3)), np.zeros((len(ticks), 3)), u_prev, 5.0, 0.02,
                                        1000.0)
    n_sat = 0
    for (k, t, out), u0r in zip(ticks, u0_ref):
        assert np.allclose(out.u0, u0r, rtol=1e-9, atol=1e-6)
        n_sat += bool(out.at_limit.any()) and not out.holding_hover
    # (14)-(18) on the last tick, from its own estimate
    R = quat.to_rotation_matrix(loop.estimate().q)
    u, _ = oracles.law_tdcqp(qp, oracles.tdc_gain_matrix(gbar, R, G), loop.q2, loop.u2, out.u0, out.acceleration,
                             out.nu, VEH.u_min, VEH.u_max)
    assert np.max(np.abs(out.u - u)) < 1e-6 * VEH.u_max
    assert n_sat > 100


def test_robust_profile_never_leaves_the_bounds():
    loop, ticks = _saturated_flight(ROBUST, 2000)
    assert sum(o.at_limit.any() for _, _, o in ticks) > 100
    for _, _, o in ticks:
        assert np.all(o.u >= VEH.u_min - 1e-9) and np.all(o.u <= VEH.u_max + 1e-9)
        assert o.qp_status in (laws.QP_SOLVED, laws.QP_NOT_USED)


def test_all_options_never_leave_the_bounds_nor_the_slew_box():
    """Every option at once (u0 from the actuator model, the slew box, Gbar adapted, each rotor's
    column adapted) in a saturated flight: u inside [u_min, u_max] on every tick, inside the slew
    bound around the modelled rotor speeds, and (14)-(18) of the oracle with that box, the tick's Gbar
    and G diag(k); u0 is the actuator model's input through the 15 Hz low-pass."""
    ROBUST_ = ALL_OPTIONS
    loop = InnerLoop(VEH, ROBUST_)
    plant = TruthPlant(VEH.perturbed({"mass_scale": 1.15}))
    sens = Sensors(plant, np.random.default_rng(5))
    G, gbar = VEH.allocation_matrix(), np.array(ROBUST_.effective_gbar())
    qp = laws.BoxQp(6, VEH.u_max - VEH.u_min, laws.qp_scale(gbar, G, ROBUST_.q2, ROBUST_.u2))
    n_sat = n_slew = 0
    model = ActuatorModel(VEH, 1e-3)
    filt = FeedbackFilter(ROBUST_.lpf_cutoff, None, 1000.0, 6)
    last_cmd = [VEH.u_min] * 6
    boxes = []
    orig = loop._tick_qp

    class Spy:                      # the law, with the box of each call kept
        def __call__(self, R, x2dot0, nu, u0, lo=None, hi=None):
            boxes.append((lo, hi))
            return orig(R, x2dot0, nu, u0, lo, hi)

        def set_gbar(self, g):
            orig.set_gbar(g)

        def set_allocation(self, G_k):
            orig.set_allocation(G_k)
    loop._tick_qp = Spy()
    for k, t, out in fly(loop, VEH, plant, sens, Chirp(1.0, 2.4, 4.0), 2000):
        _, u0_ref, _ = filt.step([0.0] * 3, [0.0] * 3, model.step(last_cmd))
        last_cmd = np.clip(out.u, VEH.u_min, VEH.u_max).tolist()
        assert np.all(out.u >= VEH.u_min - 1e-9) and np.all(out.u <= VEH.u_max + 1e-9)
        assert np.allclose(out.u0, u0_ref, rtol=1e-9, atol=1e-6)
        if out.holding_hover or out.qp_status == laws.QP_NOT_USED:
            continue
        lo, hi = boxes[-1]
        assert np.all(out.u >= np.array(lo) - 1e-6) and np.all(out.u <= np.array(hi) + 1e-6)
        n_slew += bool(np.any(np.array(lo) > VEH.u_min + 1.0) or np.any(np.array(hi) < VEH.u_max - 1.0))
        n_sat += bool(out.at_limit.any())
        if k % 97 == 0:
            R = quat.to_rotation_matrix(loop.estimate().q)
            H, g = oracles.qp_matrices(oracles.tdc_gain_matrix(loop.gbar, R, loop.G_hat), loop.q2, loop.u2,
                                       out.acceleration, out.nu)     # G diag(k) of rotor_adapt
            r = qp.solve(H, g, np.array(lo) - out.u0, np.array(hi) - out.u0)
            assert np.max(np.abs(out.u - (out.u0 + r.du))) < 1e-6 * VEH.u_max
    assert n_sat > 100 and n_slew > 100


def test_lag_free_filter_is_the_butterworth_of_its_input():
    """FeedbackFilter with tau None: the input channels are the Butterworth of the input itself."""
    import scipy.signal
    rng = np.random.default_rng(2)
    u = 3000.0 + 1000.0 * rng.standard_normal((300, 6))
    f = FeedbackFilter(15.0, None, 1000.0, 6)
    out = np.array([f.step([0.0] * 3, [0.0] * 3, u[k])[1] for k in range(300)])
    b, a = butterworth2_coefficients(15.0, 1e-3)
    zi = scipy.signal.lfilter_zi(b, a)
    ref = np.column_stack([scipy.signal.lfilter(b, a, u[:, i], zi=zi * u[0, i])[0] for i in range(6)])
    assert np.allclose(out, ref, rtol=1e-12, atol=1e-8)


# =========================================================================== per-rotor plant
def test_per_rotor_scales_scale_the_columns_of_g():
    t = np.array([1.0, 0.7, 1.0, 1.0, 1.1, 1.0])
    d = np.array([1.0, 0.7, 1.0, 0.9, 1.0, 1.0])
    v = VEH.perturbed({"thrust_coefficient_scale": t.tolist(), "drag_coefficient_scale": d.tolist()})
    assert v.thrust_coefficient == VEH.thrust_coefficient and v.drag_coefficient == VEH.drag_coefficient
    G0, G = VEH.allocation_matrix(), v.allocation_matrix()
    z = VEH.thrust_axes()
    p = VEH.rotor_positions()
    ratio = VEH.drag_coefficient / VEH.thrust_coefficient
    for i in range(6):
        col = np.r_[t[i] * z[i], t[i] * np.cross(p[i], z[i]) - VEH.spin[i] * ratio * d[i] * z[i]]
        assert np.allclose(G[:, i], col, rtol=1e-12, atol=1e-15)
    # one value: the scalar coefficient, exactly as before per-rotor scales existed
    s = VEH.perturbed({"thrust_coefficient_scale": 0.97, "drag_coefficient_scale": [1.1]})
    assert s.thrust_coefficient == VEH.thrust_coefficient * 0.97 and s.rotor_thrust_scale is None
    assert s.drag_coefficient == VEH.drag_coefficient * 1.1 and s.rotor_drag_scale is None
    assert np.array_equal(VEH.perturbed({"thrust_coefficient_scale": [1.0] * 6}).allocation_matrix(), G0)
    with pytest.raises(ValueError, match="one per rotor"):
        VEH.perturbed({"thrust_coefficient_scale": [1.0, 0.9]})


def test_simulator_applies_per_rotor_scales_and_rotor_loss():
    """MuJoCo's rotor wrench (recovered from its actuator forces) equals c_f G_true w^2 with
    per-rotor scales, and after a scheduled rotor loss of 30 % of rotor 3's thrust and drag;
    reset() undoes the damage, and the next run applies it again at its time."""
    from hexa_sim.params import sim_params_from_dict
    from hexa_sim.sim import HexaSim
    p = sim_params_from_dict({"mismatch.thrust_coefficient_scale": [1.0, 0.8, 1.0, 1.0, 1.0, 1.0],
                              "mismatch.drag_coefficient_scale": 1.1, "noise_enabled": False})
    sim = HexaSim(VEH, p, seed=0)
    sim.schedule_rotor_loss(0.05, 2, 0.3)
    w = np.array([300.0, 320.0, 340.0, 360.0, 380.0, 400.0])
    sim.reset(rotor_speeds=w)
    G_before = sim.G_true.copy()
    for _ in range(40):
        sim.step(w)
    assert np.allclose(sim.mujoco_rotor_wrench_body(), sim.wrench_body(), rtol=1e-9, atol=1e-9)
    assert np.array_equal(sim.G_true, G_before)
    for _ in range(20):
        sim.step(w)
    assert np.allclose(sim.G_true[:, 2], 0.7 * G_before[:, 2], rtol=1e-15)
    assert np.array_equal(np.delete(sim.G_true, 2, axis=1), np.delete(G_before, 2, axis=1))
    assert np.allclose(sim.mujoco_rotor_wrench_body(), sim.wrench_body(), rtol=1e-9, atol=1e-9)
    sim.reset(rotor_speeds=w)
    assert np.array_equal(sim.G_true, G_before)
    for _ in range(60):
        sim.step(w)
    assert np.allclose(sim.G_true[:, 2], 0.7 * G_before[:, 2], rtol=1e-15)


def test_sim_params_take_one_value_or_one_per_rotor():
    from hexa_sim.params import rotor_losses, sim_params_from_dict, sim_params_to_dict
    p = sim_params_from_dict({"mismatch.thrust_coefficient_scale": 0.97})
    assert p.mismatch["thrust_coefficient_scale"] == 0.97
    assert sim_params_from_dict(sim_params_to_dict(p)).mismatch == p.mismatch
    q = sim_params_from_dict({"mismatch.thrust_coefficient_scale": [1.0, 0.7, 1.0, 1.0, 1.0, 1.0]})
    assert q.mismatch["thrust_coefficient_scale"] == [1.0, 0.7, 1.0, 1.0, 1.0, 1.0]
    assert "thrust_coefficient_scale" not in sim_params_from_dict({"mismatch.thrust_coefficient_scale": [1.0]}).mismatch
    with pytest.raises(ValueError, match="thrust_coefficient_scale"):
        sim_params_from_dict({"mismatch.thrust_coefficient_scale": [1.0, 0.1]})
    assert rotor_losses([12.0, 3.0, 0.3]) == ((12.0, 3, 0.3),)
    for bad in ([12.0, 3.0], [12.0, 0.0, 0.3], [12.0, 2.5, 0.3], [12.0, 3.0, 1.5], [-1.0, 3.0, 0.3]):
        with pytest.raises(ValueError, match="fault.rotor_loss"):
            rotor_losses(bad)


def test_rotor_loss_fault_spec():
    from tdcqp_bringup.faults import node_overrides, parse_fault
    f = parse_fault("rotor_loss@12:3:0.3")
    assert (f.t, f.rotor, f.fraction, f.duration) == (12.0, 3, 0.3, 0.0) and f.spec == "rotor_loss@12:3:0.3"
    assert node_overrides([f], 20.0)["sim_node"]["fault.rotor_loss"] == [12.0, 3.0, 0.3]
    for bad in ("rotor_loss@12", "rotor_loss@12:3", "rotor_loss@12:0:0.3", "rotor_loss@12:3:1.5",
                "rotor_loss@12:x:0.3", "rotor_loss@12:3:0.3:1"):
        with pytest.raises(ValueError, match="rotor_loss"):
            parse_fault(bad)


# =========================================================================== flights
HEAVY = {
    "nmpc_node": {"trajectory.takeoff_duration": 2.0, "trajectory.takeoff_hold": 1.0, "trajectory.landing_hold": 0.0,
                  "trajectory.landing_duration": 0.0, "trajectory.duration": 10.0, "trajectory.peak_frequency": 0.40},
    "sim_node": {"payload.count": 2, "payload.mass": [0.300, 0.220], "payload.rope_length": [0.25, 0.20],
                 "payload.anchor_x": [0.0, 0.20], "payload.anchor_y": [0.0, 0.0], "payload.anchor_z": [-0.06, -0.02],
                 "payload.radius": [0.03, 0.03], "mismatch.inertia_scale": [1.50, 1.50, 1.56],
                 "mismatch.thrust_coefficient_scale": 0.89},
}


def _heavy_scenario(tmp_path):
    from tdcqp_bringup import sweep
    return sweep.write_scenario({"id": "heavy", "base": "S1", "params": HEAVY, "cell": {}, "sample": 0, "draws": {}},
                                tmp_path / "heavy.yaml")


def test_heavy_mismatch_flight_crashes_under_paper_and_flies_under_robust(tmp_path):
    """Payloads, inertia x1.3 on the minimal mismatch, 8 % less thrust, f_m 0.40 Hz (the sweep's
    'heavy' cell): TDC-QP with the paper's law loses the vehicle, with the robust profile it flies
    the whole chirp inside the input bounds and tracks better than it crashed."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    scen = _heavy_scenario(tmp_path)
    paper = run(RunConfig(str(scen), inner="tdcqp", seed=0), tmp_path / "paper", engine="direct", log=lambda s: None)
    robust = run(RunConfig(str(scen), inner="tdcqp", seed=0, profile="robust"), tmp_path / "robust",
                 engine="direct", log=lambda s: None)
    assert paper["crashed"] and paper["profile"] == "paper"
    assert not robust["crashed"] and robust["profile"] == "robust"
    assert robust["input_bound_violations"] == 0
    assert float(np.linalg.norm(robust["rms_position_m"])) < 0.05
    assert json.loads((tmp_path / "robust" / "metrics.json").read_text())["profile"] == "robust"


# =========================================================================== a weakened rotor
def test_a_rotor_weakened_in_flight_is_flown_closer_with_rotor_adapt_than_without(tmp_path):
    """S1's chirp, rotor 1 losing 30 % of its thrust and drag at 5 s (a chipped propeller): with the
    robust profile (rotor_adapt: the inner loop's estimate of each rotor, the NMPC planning with it)
    the position error is smaller than with the same profile without it, inside the input bounds."""
    from tdcqp_bringup import sweep
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    short = {"nmpc_node": dict(HEAVY["nmpc_node"])}
    off = {"nmpc_node": dict(short["nmpc_node"], **{"reach.rotor_effectiveness": False}),
           "inner_node": {"rotor_adapt": False}}
    res = {}
    for name, params in (("adapt", short), ("off", off)):
        scen = sweep.write_scenario({"id": name, "base": "S1", "params": params, "cell": {}, "sample": 0,
                                     "draws": {}}, tmp_path / f"{name}.yaml")
        res[name] = run(RunConfig(str(scen), inner="tdcqp", seed=0, profile="robust", faults=("rotor_loss@5:1:0.3",)),
                        tmp_path / name, engine="direct", log=lambda s: None)
    for m in res.values():
        assert not m["crashed"] and m["input_bound_violations"] == 0
    e = {k: float(np.linalg.norm(m["rms_position_m"])) for k, m in res.items()}
    assert e["adapt"] < 0.8 * e["off"], e


# =========================================================================== altitude first at a bound
def test_robust_q2_changes_nothing_inside_the_bounds_and_keeps_altitude_at_a_bound():
    """Inside the bounds the QP's answer is law (11) whatever Q2 (G~ is square and invertible: the
    residual of (14a) is zero; U2 -> 0), so the robust profile's Q2 changes nothing there. When the bounds
    cut the demand (nu asks for more climb, sideways push and roll than the rotors have), the robust
    Q2 gives up less than half the vertical acceleration Q2 = I gives up, and more of the sideways."""
    P = default_inner_params()
    gbar = np.array(P.effective_gbar())
    G = VEH.allocation_matrix()
    R = quat.rotation_matrix_floats(*quat.from_euler_rpy(0.3, -0.1, 0.2))
    Rm = np.array(R).reshape(3, 3)
    Gt = oracles.tdc_gain_matrix(gbar, Rm, G)
    paper = laws.TdcQp(gbar, G, P.q2, P.u2, VEH.u_min, VEH.u_max)
    robust = laws.TdcQp(gbar, G, ROBUST.q2, ROBUST.u2, VEH.u_min, VEH.u_max)
    assert ROBUST.q2[2] > ROBUST.q2[0] == ROBUST.q2[3] == 1.0
    u0 = VEH.hover_input()
    x2 = [0.0] * 6
    small = [0.3, -0.2, 0.5, 2.0, -1.0, 0.5]
    u11 = oracles.law_incremental(u0, np.array(x2), np.array(small), Gt)
    for q2 in (P.q2, ROBUST.q2):
        u = np.array(laws.TdcQp(gbar, G, q2, np.full(6, 1e-16), VEH.u_min, VEH.u_max)(R, x2, small, u0.tolist())[0])
        assert np.all(u > VEH.u_min) and np.all(u < VEH.u_max)
        assert np.max(np.abs(u - u11)) < 1e-6 * VEH.u_max
    big = [0.0, 5.0, 8.0, 30.0, 0.0, 0.0]        # 5 m/s^2 sideways, 8 up, 30 rad/s^2 of roll: beyond the rotors
    res = {}
    for name, law in (("paper", paper), ("robust", robust)):
        u = np.array(law(R, x2, big, u0.tolist())[0])
        assert np.all(u >= VEH.u_min - 1e-9) and np.all(u <= VEH.u_max + 1e-9)
        assert np.any(np.isclose(u, VEH.u_min)) or np.any(np.isclose(u, VEH.u_max))
        res[name] = np.array(big) - Gt @ (u - u0)        # the acceleration (14a) gives up
    assert abs(res["robust"][2]) < 0.5 * abs(res["paper"][2])
    assert np.linalg.norm(res["robust"][:2]) > np.linalg.norm(res["paper"][:2])


# =========================================================================== Gbar kept near the plant
def test_effectiveness_estimate_finds_the_plant_gain_and_stays_bounded():
    """A plant 17 % heavier with 11 % less thrust (force effectiveness 0.76 of nominal), a chirp
    along y that does not saturate: the least-squares estimate of the y axis comes within 5 % of
    0.76, every ratio in use stays in the bounds, Gbar in use is Table I's times the ratio, and
    nothing moves while frozen."""
    params = inner_params_from_dict({"profile": "robust", "gbar_adapt_excitation": 0.3})
    loop = InnerLoop(VEH, params)
    plant = TruthPlant(VEH.perturbed({"mass_scale": 1.17, "thrust_coefficient_scale": 0.89}))
    sens = Sensors(plant, np.random.default_rng(1))
    g0 = np.array(params.effective_gbar())
    for k, t, out in fly(loop, VEH, plant, sens, Chirp(0.5, 0.5, 8.0), 8000):
        r = loop._adapt.ratio
        assert np.all(r >= 0.5) and np.all(r <= 1.5)
        if loop.counters["ticks"] % 10 == 0:       # Gbar follows the estimate every 10 ticks
            assert np.array_equal(loop.gbar, g0 * r)
    est = loop._adapt
    assert abs(est.S_yv[1] / est.S_vv[1] / est.b_nom[1] / (0.89 / 1.17) - 1.0) < 0.05
    s_before, n_before = est.S_vv.copy(), est.updates
    est.step(np.ones(6), np.ones(6), update=False)
    assert np.array_equal(est.S_vv, s_before) and est.updates == n_before
    # the paper's profile never changes Gbar
    loop_p = InnerLoop(VEH, default_inner_params())
    plant_p = TruthPlant(VEH)
    for _ in fly(loop_p, VEH, plant_p, Sensors(plant_p, np.random.default_rng(1)), Chirp(0.5, 0.4, 4.0), 300):
        pass
    assert np.array_equal(loop_p.gbar, np.array(default_inner_params().effective_gbar()))


def test_robustness_spec():
    """config/sweeps/robustness.yaml: 4 mismatch levels x 3 f_m x 5 seeds x 5 controllers, the robust
    TDC-QP among them, every controller on the same plants, rotor 1 30 % weaker in 'rotor30'."""
    from pathlib import Path
    from tdcqp_bringup import sweep
    spec = sweep.load_spec(Path(__file__).resolve().parents[2] / "src/tdcqp_bringup/config/sweeps/robustness.yaml")
    fl = sweep.flights(spec)
    assert len(fl) == 4 * 3 * 5 * 5 and spec["samples"] >= 5
    assert set(spec["controllers"]) == {"none", "tdc", "tdcqp", "tdcqp:robust", "indi"}
    for k in range(0, len(fl), 5):
        group = fl[k:k + 5]
        assert len({json.dumps(f["params"], sort_keys=True) for f in group}) == 1
        assert len({f["seed"] for f in group}) == 1
    r30 = next(f for f in fl if f["cell"]["mismatch"] == "rotor30")
    t = r30["params"]["sim_node"]["mismatch.thrust_coefficient_scale"]
    assert t[0] == pytest.approx(0.7 * 0.97) and t[1:] == [0.97] * 5


def test_record_internals_puts_every_ticks_loop_signals_in_the_timeseries(tmp_path):
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    cfg = RunConfig("hover", inner="tdcqp", duration=1.0, record_internals=True)
    assert cfg.overrides()["/**/inner_node"]["ros__parameters"]["status_rate"] == 1000.0
    run(cfg, tmp_path, engine="direct", log=lambda s: None)
    ts = np.load(tmp_path / "timeseries.npz")
    n = len(ts["status_t"])
    assert n >= 990 and np.all(np.diff(ts["status_t"]) > 0)
    assert ts["status_nu"].shape == (n, 6) and ts["status_acceleration"].shape == (n, 6)
    assert ts["status_u0"].shape == (n, 6) and ts["status_du"].shape == (n, 6)
    assert "status_nu" not in np.load(_plain_run(tmp_path))


def test_the_internals_figure_measures_the_time_delay_estimates_lag(tmp_path):
    """--record-internals on S1's chirp writes internals.png and the lag of x2dot_0 behind the true
    acceleration: about the 2nd-order Butterworth's low-frequency delay sqrt(2) / (2 pi f) plus the
    loop's own few ms, 45 ms at the paper's 5 Hz and 15 ms at the robust profile's 15 Hz."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    lag = {}
    for profile in ("paper", "robust"):
        m = run(RunConfig("S1", inner="tdcqp", duration=12.0, record_internals=True, profile=profile),
                tmp_path / profile, engine="direct", log=lambda s: None)
        assert (tmp_path / profile / "internals.png").stat().st_size > 10000
        lag[profile] = m["tde_lag_ms"]
        assert json.loads((tmp_path / profile / "metrics.json").read_text())["tde_lag_ms"] == lag[profile]
    for axis in ("y", "roll"):
        assert 40.0 <= lag["paper"][axis] <= 70.0, lag
        assert 12.0 <= lag["robust"][axis] <= 35.0, lag


def _plain_run(tmp_path):
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    run(RunConfig("hover", inner="tdcqp", duration=0.3), tmp_path / "plain", engine="direct", log=lambda s: None)
    return tmp_path / "plain" / "timeseries.npz"
