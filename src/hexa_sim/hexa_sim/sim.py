"""HexaSim: the ROS-free MuJoCo simulator of the fully-actuated tilted hexarotor.

    sim = HexaSim(nominal_vehicle, params, seed)   # true vehicle = nominal.perturbed(params.mismatch)
    out = sim.reset()                              # standing on the ground (params.start)
    out = sim.step(rotor_speed_cmd_rad_s)          # exactly one physics tick (params.physics.dt)
    out = sim.step_imu(cmd); ...; sim.finish_step(out)   # the same tick in two parts (steps 1-4 IMU, 4-5)

One tick k -> k+1 (t_k = k dt):
  1. motors: the command is cut to [w_min, w_max] (the ESC's hard limits: saturation
     happens here), then the exact discretisation of a direction-dependent first-order lag
         w_{k+1} = w_k + (1 - exp(-dt / tau_i)) (clip(cmd_k) - w_k),
         tau_i = tau_up (time_constant) where clip(cmd_k) > w_k (actively driven spin-up),
         tau_i = tau_down (time_constant_down) where below (spin-down, mostly by drag),
     chosen per rotor and tick (each branch is an exact first-order step).
  2. rotor i pushes gamma_i = c_f w_{k+1,i}^2 along its thrust axis with drag torque
     -s_i c_tau w_{k+1,i}^2 z_i (MuJoCo site actuators, see mjcf.py): about the CoM the
     body wrench is exactly [f; tau] = c_f G w^{o2} of (1b);  wind / drag (disturbances.py)
     acts on the CoM;  payloads hang on ropes (MuJoCo tendons) and pull on their anchors.
  3. one mj_step (semi-implicit Euler by default; RK4 / implicitfast selectable).
  4. sensors (sensors.py): the IMU sample k is the specific force f = R^T (a + g e_z) and
     rate at t_k under the command of tick k (what MuJoCo's accelerometer computes in the
     step), stamped t_k and handed out at t_{k+1} (or later with imu.latency): an IMU
     latency of max(imu.latency, dt).  Mocap, rotor speeds and ground truth sample the
     state at t_{k+1} and are handed out after their latency.
  5. crash detection (crash.py).

Realism (each off at 0.0, see src/hexa_sim/README.md "Realism"): `esc.command_delay` holds each
command back ceil(delay / dt) ticks before the motors see it; `esc.battery_sag_per_minute`
lowers the top speed linearly over the flight, w_max(t) = w_max (1 - s t / 60 s);
`esc.max_acceleration` caps |w_{k+1} - w_k| at a_max dt after the lag;
`aero.rotor_drag_coefficient` k adds per rotor the rotor drag F_i = -k w_i (v_i - (v_i . z_i) z_i)
at the hub (v_i the hub's velocity relative to the air, z_i its thrust axis; body frame), the
main unmodelled aerodynamic force of multirotors at these speeds.  After a crash the physics is frozen: further steps only
     advance time and report the (frozen) ground truth.

The tick's arithmetic on 3- and 6-vectors runs on Python floats in the order of the
equations (the same IEEE roundings numpy's element-wise calls make, so the same bits); the
matrix products stay numpy's (their rounding is the BLAS kernel's).  A numpy call on six
numbers costs ~1 us hot, several times that in the running graph (docs/benchmarks.md).

Poses are of the body's geometric frame (rotor-plane centre, where the mocap markers
and the IMU are); with the nominal com_offset = 0 it is the CoM the controllers assume.
Velocities: v in the world frame (of that point), omega in the body frame.
"""
from __future__ import annotations

import collections
import math

import mujoco
import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import Vehicle
from hexa_sim.crash import CrashDetector
from hexa_sim.disturbances import Wind
from hexa_sim.mjcf import build_mjcf
from hexa_sim.params import SimParams, default_sim_params
from hexa_sim.sensors import Imu, Mocap, RotorSpeedSensor


class SimOutputs:
    """What one tick produced.  Each sensor field is None or a tuple (see HexaSim docs); the
    sensors' vectors are sequences of floats, ground truth's are arrays:

    imu:          (t, specific_force_body[3] m/s^2, angular_velocity_body[3] rad/s)
    mocap:        (t_measured, position_world[3] m, quaternion_wxyz[4])
    rotor_speeds: (t_measured, speeds[n] rad/s)
    ground_truth: (t, p[3], q[4] wxyz, v_world[3], omega_body[3])
    """

    __slots__ = ("time", "imu", "mocap", "rotor_speeds", "ground_truth", "crashed")

    def __init__(self, time, imu=None, mocap=None, rotor_speeds=None, ground_truth=None, crashed=False):
        self.time = time
        self.imu = imu
        self.mocap = mocap
        self.rotor_speeds = rotor_speeds
        self.ground_truth = ground_truth
        self.crashed = crashed

    def __repr__(self) -> str:
        have = [n for n in ("imu", "mocap", "rotor_speeds", "ground_truth") if getattr(self, n) is not None]
        return f"SimOutputs(time={self.time:.3f}, has={have}, crashed={self.crashed})"



def _rotor_drag_maps(hubs: np.ndarray, hubs_about_com: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Per rotor i the 6 x 6 map of [u; omega] (u = R^T v_air, body frame) to its drag wrench
    over -k w_i: the in-plane air velocity P_i (u - [h_i]x omega), P_i = I - z_i z_i^T, and its
    torque arm [c_i]x; flattened to (n, 36) so that sum_i w_i T_i is one product per tick
    (np.cross on the (n, 3) hubs cost ~2/3 of a realistic step)."""
    maps = []
    for h, c, z in zip(hubs, hubs_about_com, axes):
        P = np.eye(3) - np.outer(z, z)
        PH = -P @ quat.skew(h)
        C = quat.skew(c)
        maps.append(np.block([[P, PH], [C @ P, C @ PH]]).reshape(36))
    return np.array(maps)

class HexaSim:
    """MuJoCo hexarotor with motors, sensors, payloads, wind and crash detection (no ROS)."""

    def __init__(self, vehicle: Vehicle, params: SimParams | None = None, seed: int | None = None):
        """vehicle: the NOMINAL vehicle; the simulated one is vehicle.perturbed(params.mismatch).

        seed: overrides params.seed (noise, turbulence, vibration phases).
        """
        self.params = params if params is not None else default_sim_params()
        self.seed = int(self.params.seed if seed is None else seed)
        self.vehicle_nominal = vehicle
        self.vehicle_true = vt = vehicle.perturbed(self.params.mismatch or None)
        ph = self.params.physics
        self.dt = ph.dt
        self.gravity = ph.gravity if ph.gravity > 0.0 else vt.gravity
        self.mjcf_xml = build_mjcf(vt, self.params.frame, self.params.payloads, ph.dt, ph.integrator,
                                   self.gravity)
        self.model = m = mujoco.MjModel.from_xml_string(self.mjcf_xml)
        self.data = d = mujoco.MjData(m)

        self.n_rotors = vt.n_rotors
        self.G_true = vt.allocation_matrix()
        self.cf = vt.thrust_coefficient
        # per-rotor thrust coefficients t_i c_f (a per-rotor mismatch or a damaged rotor); None: c_f for all
        self._cf_rotor0 = None if vt.rotor_thrust_scale is None else [self.cf * float(t) for t in vt.rotor_thrust_scale]
        self._cf_rotor = self._cf_rotor0
        self._G_base = self.G_true.copy()       # G of the undamaged true vehicle
        self._damage = np.ones(self.n_rotors)   # fraction of thrust and drag each rotor keeps (damage_rotor)
        self._losses: list = []                 # scheduled rotor losses (t, index, fraction), sorted by t
        self._losses_due: list = []             # of them, the ones not applied yet in this run
        self.speed_min, self.speed_max = vt.speed_min, vt.speed_max
        # per-tick gains of the two first-order branches (spin-up / spin-down)
        self.motor_alpha_up = 1.0 - math.exp(-self.dt / vt.time_constant)
        self.motor_alpha_down = 1.0 - math.exp(-self.dt / vt.time_constant_down)
        self.ground_height = self.params.frame.gear_height   # body-origin z when standing

        # ids and persistent numpy views into MjData (no per-tick attribute lookups)
        self._body = m.body("hexa").id
        jnt = m.joint("root")
        self._qadr, self._vadr = int(jnt.qposadr[0]), int(jnt.dofadr[0])
        self._qpos = d.qpos[self._qadr:self._qadr + 7]
        self._qvel = d.qvel[self._vadr:self._vadr + 6]
        self._ctrl = d.ctrl
        self._xfrc = d.xfrc_applied[self._body]
        acc_adr = int(m.sensor("accelerometer").adr[0])
        gyro_adr = int(m.sensor("gyro").adr[0])
        if gyro_adr != acc_adr + 3:
            raise AssertionError("accelerometer and gyro must be adjacent in sensordata")
        self._imu_true = d.sensordata[acc_adr:acc_adr + 6]
        self._payload_qadr = [int(m.joint(f"payload{k}_free").qposadr[0]) for k in
                              range(1, len(self.params.payloads) + 1)]
        geom_body = m.geom_bodyid
        vehicle_geoms = [g for g in range(m.ngeom) if geom_body[g] == self._body]
        feet = [m.geom(f"foot{k}").id for k in range(1, 5)]
        self._crash_detector = CrashDetector(self.params.crash, self.ground_height, vehicle_geoms, feet,
                                             m.geom("ground").id)

        self.w = np.zeros(self.n_rotors)          # true rotor speeds, rad/s
        # realism: ESC slew limit, command transport delay, battery sag, rotor drag
        esc = self.params.esc
        self._slew = esc.max_acceleration * self.dt if esc.max_acceleration > 0.0 else 0.0
        self._cmd_delay_ticks = int(math.ceil(esc.command_delay / self.dt - 1e-9)) if esc.command_delay > 0 else 0
        self._sag_per_s = esc.battery_sag_per_minute / 60.0
        self._w_max_now = self.speed_max
        self._rotor_drag = self.params.aero.rotor_drag_coefficient
        self._drag_maps = _rotor_drag_maps(vt.rotor_positions() + vt.com_offset, vt.rotor_positions(),
                                           vt.thrust_axes())
        # rotor-drag scratch: arrays and views made once, so that the tick's matrix products
        # (numpy's, for their BLAS rounding) allocate and slice nothing
        self._R = np.empty((3, 3))
        self._R_flat, self._RT = self._R.reshape(9), self._R.T
        self._omega = self._qvel[3:]
        self._K = np.empty((6, 6))
        self._K_flat, self._K_v, self._K_omega = self._K.reshape(36), self._K[:, :3], self._K[:, 3:]
        self._v_air, self._u, self._RF, self._Rtau = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        self._Ku, self._Komega, self._drag = np.empty(6), np.empty(6), np.empty(6)
        self._drag_F, self._drag_tau = self._drag[:3], self._drag[3:]
        self.reset()

    # ------------------------------------------------------------------ setup
    def hover_rotor_speeds(self, include_payloads: bool = True) -> np.ndarray:
        """True rotor speeds [rad/s] that hold the true vehicle level and still.

        Minimum-norm solution of c_f G w^{o2} = [0, 0, m_tot g, tau_p], with the hanging
        payloads' weight m_k g acting at their anchors a_k: tau_p = sum_k (a_k - c) x m_k g e_z.
        """
        vt = self.vehicle_true
        g = self.gravity
        wrench = np.array([0.0, 0.0, vt.mass * g, 0.0, 0.0, 0.0])
        if include_payloads:
            for pl in self.params.payloads:
                wrench[2] += pl.mass * g
                wrench[3:] += np.cross(np.asarray(pl.anchor) - vt.com_offset, [0.0, 0.0, pl.mass * g])
        u = np.linalg.lstsq(self.G_true, wrench / self.cf, rcond=None)[0]
        if np.any(u < 0.0):
            raise ValueError(f"no hover with non-negative thrusts: w^2 = {u}")
        return np.sqrt(u)

    def reset(self, position=None, yaw: float | None = None, rotor_speeds=None,
              seed: int | None = None) -> SimOutputs:
        """Put the vehicle at `position` (body origin; default params.start: standing on the
        ground, z = landing-gear height), level, yaw [rad], still; payloads hanging below
        their anchors (or lying on the ground under them).  Rotors at `rotor_speeds`
        (default: idle w_min, or the hover speeds if params.start.rotors_at_hover).
        Re-seeds every random process (same seed -> same run).  Returns the t = 0 outputs.
        """
        p = self.params
        m, d = self.model, self.data
        if seed is not None:
            self.seed = int(seed)
        self._losses_due = list(self._losses)
        if self._damage.min() < 1.0:          # undamaged again (damage_rotor)
            self._damage = np.ones(self.n_rotors)
            self._cf_rotor = None if self._cf_rotor0 is None else list(self._cf_rotor0)
            self.G_true = self._G_base.copy()
        mujoco.mj_resetData(m, d)
        st = p.start
        if position is None:
            position = (st.x, st.y, self.ground_height + st.height)
        if yaw is None:
            yaw = math.radians(st.yaw_deg)
        pos = np.asarray(position, float)
        q0 = quat.from_euler_rpy(0.0, 0.0, yaw)
        self._qpos[:3] = pos
        self._qpos[3:] = q0
        R = quat.to_rotation_matrix(q0)
        for adr, pl in zip(self._payload_qadr, p.payloads):
            a = pos + R @ np.asarray(pl.anchor)
            z = max(a[2] - pl.rope_length, pl.radius)
            d.qpos[adr:adr + 3] = (a[0], a[1], z)
            d.qpos[adr + 3:adr + 7] = quat.IDENTITY
        if rotor_speeds is None:
            rotor_speeds = self.hover_rotor_speeds() if st.rotors_at_hover else np.full(self.n_rotors,
                                                                                         self.speed_min)
        self.w[:] = np.clip(np.broadcast_to(np.asarray(rotor_speeds, float), (self.n_rotors,)),
                            self.speed_min, self.speed_max)
        np.multiply(self.w, self.w, out=self._ctrl)
        if self._cf_rotor is None:
            self._ctrl *= self.cf
        else:
            self._ctrl *= self._cf_rotor

        ss = np.random.SeedSequence(self.seed)
        r_imu, r_mocap, r_rotor, r_wind = (np.random.default_rng(s) for s in ss.spawn(4))
        on, dt = p.noise_enabled, self.dt
        self.imu = Imu(p.imu, dt, r_imu, on, self.n_rotors, self.speed_max)
        self.mocap = Mocap(p.mocap, dt, r_mocap, on)
        self.rotor_sensor = RotorSpeedSensor(p.rotor_sensor, dt, r_rotor, on, self.n_rotors)
        self.wind = Wind(p.wind, dt, r_wind) if on else Wind(_no_turbulence(p.wind), dt, r_wind)
        self._gt_period = int(round(1.0 / (p.ground_truth.rate * dt)))
        self._xfrc[:] = 0.0
        if self.wind.active:
            self.wind.apply(self._qvel[:3].tolist(), self._xfrc)
        self._cmd_queue = collections.deque([self.w.tolist() for _ in range(self._cmd_delay_ticks)])
        self._w_max_now = self.speed_max

        self._crash_detector.reset(float(pos[2]))
        self.crashed = False
        self.crash_reason = ""
        self.crash_time: float | None = None
        self._tick = 0
        self._unfinished = None            # the outputs of a tick step_imu began and finish_step has not ended
        mujoco.mj_forward(m, d)
        return self._sample_state(0, SimOutputs(0.0))

    # ------------------------------------------------------------------ the tick
    def step(self, rotor_speed_cmd_rad_s) -> SimOutputs:
        """Advance exactly one physics tick under the given rotor-speed command [rad/s]."""
        return self.finish_step(self.step_imu(rotor_speed_cmd_rad_s))

    def step_imu(self, rotor_speed_cmd_rad_s) -> SimOutputs:
        """The first part of `step`: motors, physics and the IMU sample (steps 1-4 of the module
        docstring); `finish_step` must end the tick before the next one (mocap, rotor speeds,
        ground truth, crash detection).  In between a realtime caller hands the IMU sample out:
        the same outputs as `step`, the IMU sooner."""
        if self._unfinished is not None:
            raise RuntimeError("HexaSim.step_imu: the last tick was not ended by finish_step")
        k = self._tick
        k1 = k + 1
        self._tick = k1
        out = SimOutputs(k1 * self.dt)
        if self.crashed:
            out.crashed = True
            if k1 % self._gt_period == 0:
                out.ground_truth = self._ground_truth(out.time)
            return out
        while self._losses_due and self._losses_due[0][0] <= k * self.dt + 1e-9:   # a rotor damaged from t_k on
            _, i, frac = self._losses_due.pop(0)
            self.damage_rotor(i, frac)
        cmd = rotor_speed_cmd_rad_s
        if type(cmd) is not np.ndarray or cmd.dtype != np.float64:
            cmd = np.asarray(cmd, dtype=float)
        if cmd.shape != self.w.shape:
            raise ValueError(f"rotor command needs shape {self.w.shape}, got {cmd.shape}")
        cmd = cmd.tolist()

        if not math.isfinite(sum(cmd)):       # a NaN/Inf command never reaches MuJoCo
            self.crashed, self.crash_reason, self.crash_time = True, "non-finite rotor command", out.time
            out.crashed = True
            return out
        # 1. motors: hard limits, then first-order lag (exact discretisation), with the
        #    spin-up gain where the command is above the speed and spin-down gain below
        if self._cmd_delay_ticks:               # transport delay: the motors see the command of tick k - n
            self._cmd_queue.append(cmd)
            cmd = self._cmd_queue.popleft()
        if self._sag_per_s:
            self._w_max_now = self.speed_max * max(0.0, 1.0 - self._sag_per_s * k * self.dt)
        lo, hi, slew = self.speed_min, self._w_max_now, self._slew
        up, down = self.motor_alpha_up, self.motor_alpha_down
        w = []
        for c, wi in zip(cmd, self.w.tolist()):
            c = c if c >= lo else lo            # clip(cmd) to [w_min, w_max]: max first, then min
            c = c if c <= hi else hi
            dw = c - wi
            dw *= down if dw < 0.0 else up
            if slew:                            # ESC slew limit |w_{k+1} - w_k| <= a_max dt
                dw = -slew if dw < -slew else slew if dw > slew else dw
            w.append(wi + dw)
        self.w[:] = w
        # 2. rotor thrusts gamma = c_f w^2 -> site actuators; wind/drag on the CoM
        cfr = self._cf_rotor
        if cfr is None:
            cf = self.cf
            self._ctrl[:] = [wi * wi * cf for wi in w]
        else:
            self._ctrl[:] = [wi * wi * c for wi, c in zip(w, cfr)]
        imu = self.imu
        if imu.vibration:
            imu.advance_rotors(self.w)
        if self.wind.active or self._rotor_drag:
            v = self._qvel[:3].tolist()
            wrench = self.wind.advance(v) if self.wind.active else [0.0] * 6
            if self._rotor_drag:
                wrench = self._add_rotor_drag(wrench, v)
            self._xfrc[:] = wrench
        # 3. physics
        mujoco.mj_step(self.model, self.data)
        # 4. sensors: IMU of tick k (computed inside mj_step at t_k)
        if k % imu.period_ticks == 0:
            meas = imu.measure(self._imu_true.tolist(), self.w)
            sample = (k * self.dt, meas[:3], meas[3:])
            if imu.delay.delay_ticks <= 1:      # measured at t_k, due by t_{k+1}: now
                out.imu = sample
            else:
                imu.delay.push(k, sample)
                out.imu = imu.delay.pop(k1)
        elif imu.delay.delay_ticks > 1:
            out.imu = imu.delay.pop(k1)
        self._unfinished = out
        return out

    def finish_step(self, out: SimOutputs) -> SimOutputs:
        """The rest of the tick `step_imu` began (out: what it returned): the state's samples at
        t_{k+1} and crash detection (a tick that did not step the physics has none)."""
        if out is not self._unfinished:
            return out
        self._unfinished = None
        k1 = self._tick
        qpos = self._qpos.tolist()
        self._sample_state(k1, out, qpos)
        # 5. crash detection
        reason = self._crash_detector.check(qpos, self._qvel.tolist(), self.data)
        if reason is None and self.data.time < 0.5 * out.time:
            reason = "MuJoCo instability (state reset)"
        if reason is not None:
            self.crashed = True
            self.crash_reason = reason
            self.crash_time = out.time
            out.crashed = True
        return out

    def rotor_drag_body(self, R: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Rotor drag now: total force and torque about the CoM, body frame, of the per-rotor
        F_i = -k w_i (v_i - (v_i . z_i) z_i), v_i = R^T (v - v_wind) + omega x p_i, as one
        linear map of [R^T v_air; omega] weighted by the rotor speeds (`_rotor_drag_maps`)."""
        if R is None:
            self._R_flat[:] = quat.rotation_matrix_floats(*self._qpos[3:].tolist())
        else:
            self._R[:] = R
        v, wv = self._qvel[:3].tolist(), self.wind.velocity()
        self._rotor_drag_now([v[0] - wv[0], v[1] - wv[1], v[2] - wv[2]])
        return self._drag_F.copy(), self._drag_tau.copy()

    def _rotor_drag_now(self, v_air: list) -> None:
        """self._drag = [F; tau] of `rotor_drag_body` at R = self._R and v_air (3 floats):
        -k (K_v (R^T v_air) + K_omega omega), [K_v K_omega] = sum_i w_i T_i."""
        mm = np.matmul
        self._v_air[:] = v_air
        mm(self.w, self._drag_maps, out=self._K_flat)
        mm(self._RT, self._v_air, out=self._u)
        mm(self._K_v, self._u, out=self._Ku)
        mm(self._K_omega, self._omega, out=self._Komega)
        np.add(self._Ku, self._Komega, out=self._drag)
        self._drag *= -self._rotor_drag

    def _add_rotor_drag(self, wrench: list, v: list) -> list:
        """wrench (world [F; tau], 6 floats) plus the rotor drag, rotated into the world frame
        (v: the body's world velocity, 3 floats)."""
        self._R_flat[:] = quat.rotation_matrix_floats(*self._qpos[3:].tolist())
        wv = self.wind.velocity()
        self._rotor_drag_now([v[0] - wv[0], v[1] - wv[1], v[2] - wv[2]])
        np.matmul(self._R, self._drag_F, out=self._RF)
        np.matmul(self._R, self._drag_tau, out=self._Rtau)
        f, t = self._RF.tolist(), self._Rtau.tolist()
        return [wrench[0] + f[0], wrench[1] + f[1], wrench[2] + f[2],
                wrench[3] + t[0], wrench[4] + t[1], wrench[5] + t[2]]

    def _sample_state(self, k1: int, out: SimOutputs, qpos: list | None = None) -> SimOutputs:
        """Mocap, rotor-speed and ground-truth samples of the state at tick k1 (qpos: the
        vehicle's 7 position floats, if the caller has them)."""
        t = k1 * self.dt
        mc = self.mocap
        if k1 % mc.period_ticks == 0:
            if qpos is None:
                qpos = self._qpos.tolist()
            pos, q = mc.measure(qpos[:3], qpos[3:])
            ready = mc.delay.push(k1, (t, pos, q))
            out.mocap = ready if ready is not None else mc.delay.pop(k1)
        elif mc.delay.delay_ticks:
            out.mocap = mc.delay.pop(k1)
        rs = self.rotor_sensor
        if k1 % rs.period_ticks == 0:
            ready = rs.delay.push(k1, (t, rs.measure(self.w.tolist())))
            out.rotor_speeds = ready if ready is not None else rs.delay.pop(k1)
        elif rs.delay.delay_ticks:
            out.rotor_speeds = rs.delay.pop(k1)
        if k1 % self._gt_period == 0:
            out.ground_truth = self._ground_truth(t)
        return out

    def _ground_truth(self, t: float):
        qp, qv = self._qpos, self._qvel
        return (t, qp[:3].copy(), qp[3:].copy(), qv[:3].copy(), qv[3:].copy())

    # ------------------------------------------------------------------ inspection
    @property
    def time(self) -> float:
        return self._tick * self.dt

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def rotor_speeds(self) -> np.ndarray:
        """True current rotor speeds [rad/s] (a copy)."""
        return self.w.copy()

    def state(self):
        """True (p[3], q[4] wxyz, v_world[3], omega_body[3]) of the body frame now."""
        return self._ground_truth(self.time)[1:]

    def com_position(self) -> np.ndarray:
        """World position of the true CoM (differs from the body origin by R com_offset)."""
        return self.data.xipos[self._body].copy()

    def payload_positions(self) -> np.ndarray:
        """(n_payloads, 3) world positions of the payload masses."""
        return np.array([self.data.qpos[a:a + 3] for a in self._payload_qadr]).reshape(-1, 3)

    def schedule_rotor_loss(self, t: float, index: int, fraction: float) -> None:
        """From sim time t on (the first tick k with t_k >= t), rotor `index` (0-based) loses
        `fraction` of its thrust and drag (damage_rotor); kept over reset(), applied again in each run."""
        if not 0 <= index < self.n_rotors:
            raise ValueError(f"rotor loss: rotor {index + 1}; allowed: 1 .. {self.n_rotors}")
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"rotor loss: fraction {fraction}; allowed: [0, 1]")
        self._losses = sorted(self._losses + [(float(t), int(index), float(fraction))])
        self._losses_due = [x for x in self._losses if x[0] > self._tick * self.dt - 1e-9]

    def damage_rotor(self, index: int, fraction: float) -> None:
        """Rotor `index` (0-based) loses `fraction` of its thrust and drag from now on (a chipped
        propeller: c_f and c_tau of that rotor times 1 - fraction, on top of earlier damage).  The
        drag-to-thrust ratio of the rotor is unchanged, so its MuJoCo gear is; its control and
        its column of G_true scale by the fraction kept."""
        if not 0 <= index < self.n_rotors:
            raise ValueError(f"damage_rotor: rotor index {index}; allowed: 0 .. {self.n_rotors - 1}")
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"damage_rotor: fraction {fraction}; allowed: [0, 1]")
        self._cf_rotor = [self.cf] * self.n_rotors if self._cf_rotor is None else list(self._cf_rotor)
        keep = 1.0 - float(fraction)
        self._cf_rotor[index] *= keep
        self._damage[index] *= keep
        self.G_true = self._G_base * self._damage[None, :]

    def wrench_body(self) -> np.ndarray:
        """Total rotor wrench [f(3); tau(3)] about the true CoM, body frame: c_f G_true w^{o2}."""
        return self.cf * (self.G_true @ (self.w * self.w))

    def mujoco_rotor_wrench_body(self) -> np.ndarray:
        """The rotor wrench as MuJoCo applies it, recovered from its generalised actuator forces.

        For the free joint, qfrc[0:3] is the world force and qfrc[3:6] the body-frame torque
        about the body origin, so about the CoM c (body frame):
            f_b = R^T qfrc[0:3],   tau_c = qfrc[3:6] - c x f_b.
        Runs mj_forward (derived quantities only; the state is unchanged).
        """
        mujoco.mj_forward(self.model, self.data)
        qf = self.data.qfrc_actuator[self._vadr:self._vadr + 6]
        R = self.data.xmat[self._body].reshape(3, 3)
        f_b = R.T @ qf[:3]
        tau_c = qf[3:] - np.cross(self.vehicle_true.com_offset, f_b)
        return np.concatenate((f_b, tau_c))


def _no_turbulence(wp):
    """Wind parameters with the random parts off (noise_enabled = False): mean wind and drag stay."""
    import dataclasses
    return dataclasses.replace(wp, turbulence_std=0.0, torque_std=0.0)


__all__ = ["HexaSim", "SimOutputs"]
