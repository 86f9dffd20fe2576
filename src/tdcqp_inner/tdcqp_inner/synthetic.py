"""A small closed loop for tests and the benchmark (no MuJoCo, no NMPC, no ROS).

`TruthPlant`: the rigid body (1) of a (perturbed) vehicle, RK4 at 1 kHz, first-order
rotor-speed lag with speed limits; `Sensors`: IMU (specific force, gyro) and mocap
(200 Hz, latency) with white noise; `Chirp`: the desired motion, the chirp (19) of
tdcqp_core.trajectories; `feedforward_horizon`: a stand-in for the NMPC's horizon (nodes on
a desired trajectory, inputs by inverting the nominal model and clipping to the bounds);
`fly`: the closed loop, tick by tick (the tests' and `tdcqp bench`'s).  Not the project's
simulator (hexa_sim) nor its NMPC.
"""
from __future__ import annotations

import math
import time

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core import units
from tdcqp_core.horizon import Horizon
from tdcqp_core.model import NominalModel, hover_state
from tdcqp_core.trajectories import chirp_trajectory
from tdcqp_core.vehicle import Vehicle


class TruthPlant:
    def __init__(self, vehicle: Vehicle, x0=None, dt: float = 1e-3):
        self.vehicle = vehicle
        self.model = NominalModel(vehicle)
        self.dt = dt
        self.x = hover_state((0.0, 0.0, 1.0)) if x0 is None else np.array(x0, float)
        self.w = units.u_to_rad_s(vehicle.hover_input())      # rotor speeds, rad/s
        self._a = 1.0 - math.exp(-dt / vehicle.time_constant)
        self.accel = np.zeros(6)

    @property
    def u(self) -> np.ndarray:
        return units.rad_s_to_u(self.w)

    def step(self, command_rad_s: np.ndarray) -> None:
        v = self.vehicle
        cmd = np.clip(command_rad_s, v.speed_min, v.speed_max)
        self.w = self.w + self._a * (cmd - self.w)
        u = self.u
        self.accel = self.model.acceleration(self.x[3:7], self.x[10:13], u)
        self.x = self.model.rk4_step(self.x, u, self.dt)


class Sensors:
    def __init__(self, plant: TruthPlant, rng: np.random.Generator, accel_noise=0.05, gyro_noise=0.003,
                 position_noise=0.0005, attitude_noise=0.002, mocap_latency=0.005, mocap_period=0.005):
        self.plant, self.rng = plant, rng
        self.accel_noise, self.gyro_noise = accel_noise, gyro_noise
        self.position_noise, self.attitude_noise = position_noise, attitude_noise
        self.mocap_latency, self.mocap_period = mocap_latency, mocap_period
        self._queue = []          # (t_deliver, t_measured, p, q)
        self._next_mocap = 0.0

    def imu(self):
        x = self.plant.x
        R = quat.to_rotation_matrix(x[3:7])
        a = self.plant.accel[:3] + np.array([0.0, 0.0, self.plant.vehicle.gravity])
        f = R.T @ a + self.accel_noise * self.rng.standard_normal(3)
        g = x[10:13] + self.gyro_noise * self.rng.standard_normal(3)
        return f, g

    def mocap(self, t: float):
        """Mocap samples delivered at t: list of (t_measured, p, q)."""
        if t + 1e-9 >= self._next_mocap:
            self._next_mocap += self.mocap_period
            x = self.plant.x
            p = x[0:3] + self.position_noise * self.rng.standard_normal(3)
            dq = quat.from_axis_angle([1, 0, 0], 0.0)
            r = self.attitude_noise * self.rng.standard_normal(3)
            ang = float(np.linalg.norm(r))
            if ang > 0:
                dq = quat.from_axis_angle(r / ang, ang)
            q = quat.multiply(x[3:7], dq)
            self._queue.append((t + self.mocap_latency, t, p, q))
        out = [m[1:] for m in self._queue if m[0] <= t + 1e-9]
        self._queue = [m for m in self._queue if m[0] > t + 1e-9]
        return out


class Chirp:
    """desired(t) -> (p_d, v_d, a_d): the double symmetric chirp (19) along y at height z
    (tdcqp_core.trajectories.chirp_trajectory: frequency 0 -> peak_frequency -> 0 Hz over
    `duration`, at rest at both ends), started again every `duration` s if `repeat` (smooth
    where the chirp makes a whole number of cycles, peak_frequency * duration / 2)."""

    def __init__(self, amplitude: float, peak_frequency: float, duration: float, z: float = 1.0,
                 repeat: bool = False):
        self.trajectory = chirp_trajectory(amplitude, peak_frequency, duration, height=z)
        self.duration, self.repeat = float(duration), bool(repeat)

    def sample_array(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts = np.asarray(ts, float)
        return self.trajectory.sample_array(np.mod(ts, self.duration) if self.repeat else ts)

    def __call__(self, t: float):
        P, V, A = self.sample_array([t])
        return P[0], V[0], A[0]


def feedforward_horizon(vehicle: Vehicle, t0: float, desired, dt: float = 0.05, n_nodes: int = 20) -> Horizon:
    """Horizon whose nodes follow `desired(t) -> (p, v, a)` level (or `desired.sample_array(ts)
    -> (P, V, A)`, all nodes at once), inputs by inverting (2), clipped."""
    G = vehicle.allocation_matrix()
    Gp = np.linalg.pinv(G)
    cf = vehicle.thrust_coefficient_u
    states = np.zeros((n_nodes + 1, 13))
    inputs = np.zeros((n_nodes, vehicle.n_rotors))
    ts = t0 + dt * np.arange(n_nodes + 1)
    nodes = zip(*desired.sample_array(ts)) if hasattr(desired, "sample_array") else map(desired, ts)
    for k, (p, v, a) in enumerate(nodes):
        states[k, 0:3], states[k, 3], states[k, 7:10] = p, 1.0, v
        if k < n_nodes:
            f = vehicle.mass * (a + np.array([0.0, 0.0, vehicle.gravity]))
            inputs[k] = np.clip(Gp @ np.concatenate((f, np.zeros(3))) / cf, vehicle.u_min, vehicle.u_max)
    return Horizon(t0=t0, dt=dt, states=states, inputs=inputs)


def fly(loop, vehicle: Vehicle, plant: "TruthPlant", sensors: "Sensors", desired, ticks: int,
        dt: float = 1e-3, nmpc_every: int = 10, on_tick=None, clock=time.perf_counter):
    """The closed loop, tick by tick: IMU and due mocap samples into `loop` (an InnerLoop), a
    feed-forward horizon every `nmpc_every` ticks, the loop's step, the plant's step.
    Yields (k, t, out) after each tick; set loop attributes before the next one as needed.
    on_tick(k, t, out, step_s), if given, is called first, with the wall time of the loop's
    step alone (`clock`) [s]: the hook `tdcqp bench` takes its timings from."""
    for k in range(ticks):
        t = k * dt
        loop.on_imu(t, *sensors.imu())
        for m in sensors.mocap(t):
            loop.on_mocap(*m)
        if k % nmpc_every == 0:
            loop.on_horizon(feedforward_horizon(vehicle, t, desired))
        t0 = clock()
        out = loop.step(t)
        step_s = clock() - t0
        plant.step(out.command_rad_s)
        if on_tick is not None:
            on_tick(k, t, out, step_s)
        yield k, t, out


__all__ = ["TruthPlant", "Sensors", "Chirp", "feedforward_horizon", "fly"]
