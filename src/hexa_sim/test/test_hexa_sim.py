"""Physics tests of HexaSim (ROS-free).  Each compares the simulator with an independent
number: the vehicle description, a closed-form law, or a configured parameter."""
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import load_vehicle
from hexa_sim.params import (Payload, SimParams, default_sim_params, parameter_names, sim_params_from_dict,
                             sim_params_to_dict)
from hexa_sim.sim import HexaSim

G = 9.81


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def params():
    return default_sim_params()


def quiet(p: SimParams, **kw) -> SimParams:
    """p without noise and without air drag (exact open-loop physics)."""
    return dataclasses.replace(p, noise_enabled=False, wind=dataclasses.replace(p.wind, drag_coefficient=0.0), **kw)


def run(sim, cmd, seconds):
    outs = []
    for _ in range(int(round(seconds / sim.dt))):
        outs.append(sim.step(cmd))
    return outs


# ----------------------------------------------------------------------------- parameters
def test_default_params_file_is_flat_and_valid(params):
    from tdcqp_core.config import ros_parameters
    from hexa_sim.params import default_params_file
    from tdcqp_core.param_spec import GRAPH
    raw = ros_parameters(default_params_file(), "sim_node")
    # every parameter is in the file, but those of the graph (tdcqp_core config/graph.yaml:
    # tests/integration/test_param_spec.py)
    assert set(raw) == set(parameter_names()) - set(GRAPH.names())
    for name, value in raw.items():                     # ROS rule: scalars or homogeneous lists
        assert not isinstance(value, dict), name
        if isinstance(value, list):
            assert len({type(x) for x in value}) <= 1, name     # [] = none (fault windows)
    assert params.physics.dt == 0.001 and params.imu.rate == 1000.0 and params.mocap.rate == 200.0
    assert sim_params_from_dict(sim_params_to_dict(params)) == params


@pytest.mark.parametrize("name,value,needle", [
    ("imu.accel_noise_std", -1.0, "imu.accel_noise_std"),
    ("mocap.rate", 300.0, "mocap.rate"),                 # 1/(rate dt) not an integer
    ("physics.integrator", "leapfrog", "physics.integrator"),
    ("imu.accel_bias", [0.0, 0.0], "imu.accel_bias"),
    ("mismatch.mass_scale", 50.0, "mismatch.mass_scale"),
    ("crash.max_tilt_deg", "high", "crash.max_tilt_deg"),
    ("imu.rate_typo", 1.0, "imu.rate_typo"),
])
def test_invalid_params_name_the_parameter(name, value, needle):
    with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
        sim_params_from_dict({name: value})


def test_payload_lists(params):
    d = sim_params_to_dict(params)
    d.update({"payload.count": 2, "payload.mass": [0.3, 0.22], "payload.rope_length": [0.2, 0.25],
              "payload.anchor_x": [0.0, 0.2], "payload.anchor_y": [0.0, 0.0], "payload.anchor_z": [-0.06, -0.02],
              "payload.radius": [0.03, 0.03]})
    p = sim_params_from_dict(d)
    assert p.payloads[1] == Payload(0.22, 0.25, (0.2, 0.0, -0.02), 0.03)
    d["payload.mass"] = [0.3]
    with pytest.raises(ValueError, match=r"payload\.mass"):
        sim_params_from_dict(d)


# ----------------------------------------------------------------------------- the model
def test_mjcf_matches_vehicle(vehicle, params):
    mismatch = {"mass_scale": 1.1, "com_offset": [0.01, -0.005, -0.02], "tilt_deg": 1.0,
                "inertia_scale": [1.2, 0.9, 1.1]}
    sim = HexaSim(vehicle, dataclasses.replace(params, mismatch=mismatch), seed=1)
    vt, m, d = sim.vehicle_true, sim.model, sim.data
    assert vt.mass == pytest.approx(3.05 * 1.1)
    b = m.body("hexa")
    assert m.body_mass[b.id] == pytest.approx(vt.mass, rel=1e-12)
    np.testing.assert_allclose(m.body_ipos[b.id], vt.com_offset, atol=1e-12)
    Rb = quat.to_rotation_matrix(m.body_iquat[b.id])
    np.testing.assert_allclose(Rb @ np.diag(m.body_inertia[b.id]) @ Rb.T, vt.inertia, atol=1e-10)
    sim.reset(position=(0, 0, 2.0))
    z_axes, hubs = vt.thrust_axes(), vt.rotor_positions()
    for i in range(6):
        s = m.site(f"rotor{i + 1}").id
        np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3)[:, 2], z_axes[i], atol=1e-12)
        np.testing.assert_allclose(d.site_xpos[s] - d.xipos[b.id], hubs[i], atol=1e-12)


def test_wrench_identity(vehicle, params):
    """MuJoCo's resulting rotor wrench about the CoM equals c_f G w^2 (G from tdcqp_core)."""
    mismatch = {"com_offset": [0.012, -0.007, -0.03], "tilt_deg": [1.0, -2.0, 0.5, 0.0, 1.5, -1.0],
                "thrust_coefficient_scale": 1.05, "drag_coefficient_scale": 0.9}
    sim = HexaSim(vehicle, quiet(params, mismatch=mismatch), seed=2)
    vt = sim.vehicle_true
    G_core = vt.allocation_matrix()
    rng = np.random.default_rng(0)
    for trial in range(5):
        q = quat.normalize(rng.standard_normal(4))
        w = rng.uniform(vt.speed_min, vt.speed_max, 6)
        sim.reset(position=(0, 0, 3.0), rotor_speeds=w)
        sim.data.qpos[3:7] = q
        expected = vt.thrust_coefficient * G_core @ (w * w)
        got = sim.mujoco_rotor_wrench_body()
        assert np.linalg.norm(got - expected) <= 1e-9 * np.linalg.norm(expected)
        assert np.linalg.norm(sim.wrench_body() - expected) <= 1e-12 * np.linalg.norm(expected)
        # Independent of the free-joint bookkeeping: the same wrench applied as a plain
        # world-frame force/torque at the CoM gives the same accelerations.
        qacc_rotors = sim.data.qacc.copy()
        R = quat.to_rotation_matrix(q)
        sim.data.ctrl[:] = 0.0
        sim.data.xfrc_applied[sim._body] = np.concatenate((R @ expected[:3], R @ expected[3:]))
        mujoco.mj_forward(sim.model, sim.data)
        np.testing.assert_allclose(sim.data.qacc[:6], qacc_rotors[:6], rtol=0, atol=1e-9 * np.abs(qacc_rotors).max())


# ----------------------------------------------------------------------------- physics
def test_imu_reads_plus_g_at_rest_on_ground(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    sim.reset()
    outs = run(sim, np.zeros(6), 1.0)            # command 0 -> rotors cut to idle
    f = np.array([o.imu[1] for o in outs[-100:]])
    omega = np.array([o.imu[2] for o in outs[-100:]])
    idle_thrust = 6 * vehicle.thrust_coefficient * vehicle.speed_min ** 2 * math.cos(math.radians(20))
    # at rest on the ground the specific force is +g on body z (the idle thrust is carried by the
    # ground too, so it does not show); the body does not move
    np.testing.assert_allclose(f.mean(axis=0), [0.0, 0.0, G], atol=1e-6)
    np.testing.assert_allclose(omega, 0.0, atol=1e-9)
    assert idle_thrust < vehicle.mass * G
    assert not sim.crashed
    assert abs(sim.state()[0][2] - sim.ground_height) < 1e-3


def test_open_loop_hover_drift_below_1mm(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    w_hover = sim.hover_rotor_speeds()
    thrust_fraction = (w_hover / vehicle.speed_max) ** 2
    assert 0.4 < thrust_fraction.mean() < 0.6           # "hover needs roughly half of max thrust"
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=w_hover)
    outs = run(sim, w_hover, 1.0)
    p = sim.state()[0]
    assert np.linalg.norm(p - [0.0, 0.0, 2.0]) < 1e-3
    # hovering, the IMU reads +g along body z
    np.testing.assert_allclose(outs[-1].imu[1], [0.0, 0.0, G], atol=1e-6)


def test_hover_with_com_offset_mismatch(vehicle, params):
    """The true hover speeds account for the true (offset) CoM and the hanging payloads."""
    p = quiet(params, mismatch={"com_offset": [0.01, 0.0, -0.02]},
              payloads=(Payload(0.05, 0.3, (0.1, 0.0, -0.05)),))
    sim = HexaSim(vehicle, p, seed=0)
    w = sim.hover_rotor_speeds()
    sim.reset(position=(0.0, 0.0, 2.0), rotor_speeds=w)
    run(sim, w, 0.5)
    assert np.linalg.norm(sim.state()[0] - [0, 0, 2.0]) < 2e-3
    assert abs(quat.to_euler_rpy(sim.state()[1])).max() < 2e-3


def test_motor_time_constant_and_limits(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    tau = sim.vehicle_true.time_constant
    w0, w1 = vehicle.speed_min, 0.9 * vehicle.speed_max
    sim.reset(position=(0.0, 0.0, 50.0), rotor_speeds=w0)
    speeds = [sim.rotor_speeds[0]]
    for _ in range(200):
        sim.step(np.full(6, w1))
        speeds.append(sim.rotor_speeds[0])
    s = (np.array(speeds) - w0) / (w1 - w0)
    t = np.arange(len(s)) * sim.dt
    t63 = np.interp(1.0 - math.exp(-1.0), s, t)
    assert t63 == pytest.approx(tau, rel=0.05)
    # commands outside [w_min, w_max] are cut by the motor (600 ticks: > 14 tau_down)
    for _ in range(600):
        sim.step(np.array([1e4, 0.0, 1e4, -5.0, 2e3, 0.0]))
    np.testing.assert_allclose(sim.rotor_speeds, [vehicle.speed_max, vehicle.speed_min] * 3, rtol=1e-4)
    assert sim.rotor_speeds.max() <= vehicle.speed_max and sim.rotor_speeds.min() >= vehicle.speed_min


def test_motor_spin_down_uses_its_own_time_constant(vehicle, params):
    """Spin-down (mostly drag, little active braking) is slower: tau_down, not tau_up."""
    p = quiet(params, mismatch={"time_constant_scale": 1.2})       # the scenarios' mismatch
    sim = HexaSim(vehicle, p, seed=0)
    tau_up, tau_down = sim.vehicle_true.time_constant, sim.vehicle_true.time_constant_down
    assert tau_up == pytest.approx(0.030) and tau_down == pytest.approx(1.2 * vehicle.time_constant_down)
    assert tau_down > tau_up
    w0, w1 = 0.9 * vehicle.speed_max, vehicle.speed_min
    sim.reset(position=(0.0, 0.0, 50.0), rotor_speeds=w0)
    speeds = [sim.rotor_speeds.copy()]
    for _ in range(300):
        sim.step(np.full(6, w1))
        speeds.append(sim.rotor_speeds.copy())
    speeds = np.array(speeds)
    np.testing.assert_allclose(speeds, speeds[:, :1].repeat(6, axis=1), rtol=0, atol=1e-12)
    s = (w0 - speeds[:, 0]) / (w0 - w1)                          # fraction of the way down
    assert np.all(np.diff(s) > 0.0) and s[-1] < 1.0
    t = np.arange(len(s)) * sim.dt
    t63 = np.interp(1.0 - math.exp(-1.0), s, t)
    assert t63 == pytest.approx(tau_down, rel=0.05)
    # mixed command: each rotor picks its own branch in the same tick
    sim.reset(position=(0.0, 0.0, 50.0), rotor_speeds=300.0)
    sim.step(np.array([400.0, 200.0, 400.0, 200.0, 300.0, 400.0]))
    a_up, a_down = 1.0 - math.exp(-sim.dt / tau_up), 1.0 - math.exp(-sim.dt / tau_down)
    np.testing.assert_allclose(sim.rotor_speeds, 300.0 + np.array([100 * a_up, -100 * a_down, 100 * a_up,
                                                                    -100 * a_down, 0.0, 100 * a_up]),
                               rtol=1e-12)


def test_pendulum_period_matches_rope_length(vehicle, params):
    L = 0.5
    p = quiet(params, payloads=(Payload(mass=0.01, rope_length=L, anchor=(0.0, 0.0, -0.05), radius=0.01),))
    sim = HexaSim(vehicle, p, seed=0)
    w = sim.hover_rotor_speeds()
    sim.reset(position=(0.0, 0.0, 3.0), rotor_speeds=w)
    # swing the mass out by 5 deg about the anchor, rope taut
    adr = sim._payload_qadr[0]
    anchor = sim.data.site_xpos[sim.model.site("anchor1").id].copy()
    th = math.radians(5.0)
    sim.data.qpos[adr:adr + 3] = anchor + L * np.array([math.sin(th), 0.0, -math.cos(th)])
    mujoco.mj_forward(sim.model, sim.data)
    xs, ts = [], []
    for _ in range(int(6.0 / sim.dt)):
        o = sim.step(w)
        a = sim.data.site_xpos[sim.model.site("anchor1").id]
        xs.append(sim.payload_positions()[0][0] - a[0])
        ts.append(o.time)
    xs, ts = np.array(xs), np.array(ts)
    idx = np.nonzero((xs[:-1] > 0) & (xs[1:] <= 0))[0]      # downward zero crossings
    crossings = ts[idx] + (ts[idx + 1] - ts[idx]) * xs[idx] / (xs[idx] - xs[idx + 1])
    period = np.diff(crossings).mean()
    assert len(crossings) >= 3
    assert period == pytest.approx(2 * math.pi * math.sqrt(L / G), rel=0.02)
    assert not sim.crashed


def test_payload_rope_is_slack_on_the_ground_and_pulls_in_the_air(vehicle, params):
    p = quiet(params, payloads=(Payload(mass=0.35, rope_length=0.4, anchor=(0.0, 0.0, -0.05)),))
    sim = HexaSim(vehicle, p, seed=0)
    sim.reset()                                      # standing: the mass lies on the ground
    run(sim, np.zeros(6), 0.3)
    anchor = sim.data.site_xpos[sim.model.site("anchor1").id]
    assert np.linalg.norm(sim.payload_positions()[0] - anchor) < 0.4 - 0.05
    # in the air at the vehicle-only hover speeds the payload's weight pulls it down
    w_alone = sim.hover_rotor_speeds(include_payloads=False)
    sim.reset(position=(0, 0, 3.0), rotor_speeds=w_alone)
    run(sim, w_alone, 0.5)
    z_drop = 3.0 - sim.state()[0][2]
    expected = 0.5 * (0.35 * G / (vehicle.mass + 0.35)) * 0.5 ** 2
    assert z_drop == pytest.approx(expected, rel=0.05)


def test_noise_statistics_match_parameters(vehicle, params):
    imu = dataclasses.replace(params.imu, accel_noise_std=0.08, gyro_noise_std=0.004,
                              accel_bias_random_walk=0.0, gyro_bias_random_walk=0.0)
    p_noisy = dataclasses.replace(params, imu=imu, mocap=dataclasses.replace(params.mocap, latency=0.0))
    p_exact = p_noisy.without_noise()
    sims = [HexaSim(vehicle, p, seed=7) for p in (p_noisy, p_exact)]
    w = sims[0].hover_rotor_speeds()
    for s in sims:
        s.reset(position=(0, 0, 3.0), rotor_speeds=w)
    rec = {k: ([], []) for k in ("f", "g", "p", "q", "w")}
    for _ in range(10000):
        for j, s in enumerate(sims):
            o = s.step(w)
            rec["f"][j].append(o.imu[1])
            rec["g"][j].append(o.imu[2])
            if o.mocap:
                rec["p"][j].append(o.mocap[1])
                rec["q"][j].append(o.mocap[2])
            if o.rotor_speeds:
                rec["w"][j].append(o.rotor_speeds[1])
    std = {k: np.std(np.array(a) - np.array(b), axis=0) for k, (a, b) in rec.items() if k != "q"}
    dq = [quat.multiply(quat.conjugate(qe), qn) for qn, qe in zip(*rec["q"])]
    std["q"] = np.std(2.0 * np.array(dq)[:, 1:], axis=0)
    assert len(rec["p"][0]) == 2000 and len(rec["w"][0]) == 1000           # 200 Hz, 100 Hz over 10 s
    np.testing.assert_allclose(std["f"], 0.08, rtol=0.1)
    np.testing.assert_allclose(std["g"], 0.004, rtol=0.1)
    np.testing.assert_allclose(std["p"], params.mocap.position_noise_std, rtol=0.1)
    np.testing.assert_allclose(std["q"], params.mocap.attitude_noise_std, rtol=0.1)
    np.testing.assert_allclose(std["w"], params.rotor_sensor.noise_std, rtol=0.1)


def test_imu_bias_random_walk(vehicle, params):
    imu = dataclasses.replace(params.imu, accel_noise_std=0.0, gyro_noise_std=0.0,
                              accel_bias_random_walk=0.02, gyro_bias_random_walk=0.001)
    sims = [HexaSim(vehicle, p, seed=3) for p in (dataclasses.replace(params, imu=imu),
                                                   dataclasses.replace(params, imu=imu).without_noise())]
    w = sims[0].hover_rotor_speeds()
    b = []
    for s in sims:
        s.reset(position=(0, 0, 3.0), rotor_speeds=w)
        b.append(np.array([np.concatenate(s.step(w).imu[1:]) for _ in range(10000)]))
    increments = np.diff(b[0] - b[1], axis=0)
    np.testing.assert_allclose(increments.std(axis=0)[:3], 0.02 * math.sqrt(0.001), rtol=0.1)
    np.testing.assert_allclose(increments.std(axis=0)[3:], 0.001 * math.sqrt(0.001), rtol=0.1)


def test_sensor_rates_stamps_and_latency(vehicle, params):
    p = dataclasses.replace(params, noise_enabled=False,
                            mocap=dataclasses.replace(params.mocap, latency=0.012),
                            rotor_sensor=dataclasses.replace(params.rotor_sensor, latency=0.004))
    sim = HexaSim(vehicle, p, seed=0)
    w = sim.hover_rotor_speeds()
    sim.reset(position=(0, 0, 2.0), rotor_speeds=w)
    truth, mocap, imu, rotor = {}, [], [], []
    cmd = w.copy()
    cmd[0] *= 1.02                                   # make the state change
    for _ in range(1000):
        o = sim.step(cmd)
        if o.ground_truth:
            truth[round(o.ground_truth[0], 6)] = o.ground_truth
        if o.mocap:
            mocap.append((o.time, o.mocap))
        if o.imu:
            imu.append((o.time, o.imu[0]))
        if o.rotor_speeds:
            rotor.append((o.time, o.rotor_speeds[0]))
    assert len(imu) == 1000 and all(abs(t - s - sim.dt) < 1e-12 for t, s in imu)
    assert all(abs(t - s - 0.012) < 1e-9 for t, (s, *_r) in mocap)          # 12 ms after the sample
    assert abs(len(mocap) - (1000 - 12) / 5) <= 1
    assert all(abs(t - s - 0.004) < 1e-9 for t, s in rotor)
    for _t, (s, pos, q) in mocap:                                            # the pose at t_measured
        if round(s, 6) in truth:
            np.testing.assert_allclose(pos, truth[round(s, 6)][1], atol=1e-12)
            np.testing.assert_allclose(q, truth[round(s, 6)][2], atol=1e-12)


def test_runs_are_repeatable(vehicle, params):
    p = dataclasses.replace(params, wind=dataclasses.replace(params.wind, turbulence_std=0.5, torque_std=0.01))

    def trace(seed):
        sim = HexaSim(vehicle, p, seed=seed)
        w = sim.hover_rotor_speeds()
        sim.reset(position=(0, 0, 2.0), rotor_speeds=w)
        outs = run(sim, w, 0.2)
        return np.concatenate([np.concatenate(o.imu[1:]) for o in outs] + [sim.state()[0]])

    np.testing.assert_array_equal(trace(5), trace(5))
    assert np.abs(trace(5) - trace(6)).max() > 1e-3


def test_wind_pushes_with_drag(vehicle, params):
    wind = dataclasses.replace(params.wind, velocity=(2.0, 0.0, 0.0), drag_coefficient=0.3)
    sim = HexaSim(vehicle, dataclasses.replace(params, wind=wind, noise_enabled=False), seed=0)
    w = sim.hover_rotor_speeds()
    sim.reset(position=(0, 0, 2.0), rotor_speeds=w)
    run(sim, w, 0.2)
    v = sim.state()[2]
    assert v[0] == pytest.approx(0.3 * 2.0 / vehicle.mass * 0.2, rel=0.05)


# ----------------------------------------------------------------------------- crashes
def test_flip_is_a_crash(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    sim.reset(position=(0, 0, 5.0), rotor_speeds=sim.hover_rotor_speeds())
    cmd = np.array([vehicle.speed_max] * 3 + [vehicle.speed_min] * 3)     # rotors 1-3 full, 4-6 idle
    for _ in range(3000):
        o = sim.step(cmd)
        if sim.crashed:
            break
    assert sim.crashed and o.crashed
    assert "tilt" in sim.crash_reason
    assert 0.05 < sim.crash_time < 2.0
    # the run has ended: the physics is frozen, time goes on
    p_crash = sim.state()[0]
    o = sim.step(cmd)
    assert o.crashed and o.imu is None and np.array_equal(sim.state()[0], p_crash)


def test_ground_hit_after_takeoff_is_a_crash_but_standing_is_not(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    sim.reset()
    run(sim, np.zeros(6), 1.0)
    assert not sim.crashed
    sim.reset(position=(0, 0, 1.5))                          # rotors at idle: it falls
    run(sim, np.zeros(6), 1.0)
    assert sim.crashed and "ground hit" in sim.crash_reason
    assert sim.crash_time == pytest.approx(math.sqrt(2 * (1.5 - 0.2) / G), abs=0.05)


def test_gentle_landing_is_not_a_crash(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    w = sim.hover_rotor_speeds()
    sim.reset(position=(0, 0, 0.5), rotor_speeds=w * 0.98)   # sinks slowly onto its feet
    run(sim, w * 0.98, 3.0)
    assert not sim.crashed
    assert abs(sim.state()[0][2] - sim.ground_height) < 1e-2


def test_nan_command_is_a_crash(vehicle, params):
    sim = HexaSim(vehicle, quiet(params), seed=0)
    sim.reset(position=(0, 0, 2.0), rotor_speeds=sim.hover_rotor_speeds())
    cmd = sim.hover_rotor_speeds()
    cmd[2] = np.nan
    sim.step(cmd)
    assert sim.crashed and "non-finite" in sim.crash_reason
