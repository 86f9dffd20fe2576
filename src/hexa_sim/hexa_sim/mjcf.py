"""The MJCF of the hexarotor, generated from the Vehicle (the one truth).

Model layout (names are part of the interface; tests and the viewer use them):

* body ``hexa`` with free joint ``root``; its frame is the *geometric* frame of the
  vehicle (rotor-plane centre, FLU).  ``<inertial>`` puts the mass at
  ``vehicle.com_offset`` with the full inertia ``vehicle.inertia`` about the CoM.
  Geoms carry no mass (an explicit inertial overrides them).
* site ``rotor<i>`` (i = 1..n) at the rotor hub ``[l cos a_i, l sin a_i, 0]``, oriented
  ``R_i = Rz(a_i) Rx(t_i)`` so its z axis is the thrust axis z_i of Vehicle.thrust_axes.
* actuator ``thrust<i>``: a site transmission with gear ``[0 0 1  0 0 -s_i c_tau/c_f]``;
  with ctrl = gamma_i = c_f w_i^2 it applies at the hub the force gamma_i z_i and the
  drag reaction torque -s_i c_tau w_i^2 z_i.  About the CoM this is exactly column i
  of Vehicle.allocation_matrix times gamma_i, so the wrench is c_f G w^2 (tested).
* site ``imu`` at the geometric origin with sensors ``accelerometer`` (specific force,
  reads +g on body z at rest) and ``gyro``.
* four landing-gear feet ``foot<k>`` and a ``core`` box collide with ``ground``.
* payload ``k`` (k = 1..): free body ``payload<k>`` (point mass as a small sphere) hung
  by spatial tendon ``rope<k>`` from site ``anchor<k>`` on the frame to site
  ``payload<k>_attach`` at the mass's centre, length-limited to [0, L] (a rope: it pulls,
  it never pushes, it can go slack).

Collision bits: ground (1,1); vehicle (2,1); payloads (4,1): vehicle and payloads touch
the ground only, never each other.
"""
from __future__ import annotations

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import Vehicle

_INTEGRATORS = {"rk4": "RK4", "implicitfast": "implicitfast", "euler": "Euler"}


def _f(x: float) -> str:
    return repr(float(x))


def _v(a) -> str:
    return " ".join(_f(x) for x in np.ravel(a))


def rotor_site_quaternions(vehicle: Vehicle) -> np.ndarray:
    """(n, 4) [w,x,y,z] of R_i = Rz(azimuth_i) Rx(tilt_i): site z axis = thrust axis."""
    return np.array([quat.multiply(quat.from_axis_angle([0, 0, 1], a), quat.from_axis_angle([1, 0, 0], t))
                     for a, t in zip(vehicle.azimuth, vehicle.tilt)])


def rotor_hub_positions(vehicle: Vehicle) -> np.ndarray:
    """(n, 3) hub positions in the geometric frame (Vehicle.rotor_positions is relative to the CoM)."""
    return vehicle.rotor_positions() + vehicle.com_offset


def build_mjcf(vehicle: Vehicle, frame, payloads=(), dt: float = 0.001, integrator: str = "rk4",
               gravity: float | None = None) -> str:
    """MJCF text of the vehicle (true parameters), its landing gear, ground and payloads.

    frame: hexa_sim.params.FrameParams (gear_height, gear_radius, propeller_radius).
    payloads: iterable of hexa_sim.params.Payload.
    """
    g = vehicle.gravity if not gravity else gravity
    J = vehicle.inertia
    ratio = vehicle.drag_coefficient / vehicle.thrust_coefficient
    hubs = rotor_hub_positions(vehicle)
    quats = rotor_site_quaternions(vehicle)
    L = vehicle.arm_length
    h, rg, rp = frame.gear_height, frame.gear_radius, frame.propeller_radius
    foot_r = 0.015
    lines = [
        f'<mujoco model="{vehicle.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(dt)}" integrator="{_INTEGRATORS[integrator]}" gravity="0 0 {_f(-g)}"/>',
        '  <default>',
        '    <default class="visual"><geom contype="0" conaffinity="0" group="1" density="0"/></default>',
        '    <default class="collision"><geom contype="2" conaffinity="1" group="3" density="0"'
        ' solref="0.005 1" friction="0.8 0.005 0.0001"/></default>',
        '    <default class="payload"><geom contype="4" conaffinity="1" density="0" solref="0.005 1"'
        ' rgba="0.9 0.5 0.1 1"/></default>',
        '  </default>',
        '  <worldbody>',
        '    <light pos="0 0 6" dir="0 0 -1" directional="true"/>',
        '    <geom name="ground" type="plane" size="0 0 0.05" contype="1" conaffinity="1" rgba="0.5 0.55 0.6 1"'
        ' solref="0.005 1"/>',
        '    <body name="hexa" pos="0 0 1">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_v(vehicle.com_offset)}" mass="{_f(vehicle.mass)}"'
        f' fullinertia="{_f(J[0, 0])} {_f(J[1, 1])} {_f(J[2, 2])} {_f(J[0, 1])} {_f(J[0, 2])} {_f(J[1, 2])}"/>',
        '      <site name="imu" pos="0 0 0" size="0.01"/>',
        '      <geom name="core" class="collision" type="box" size="0.09 0.09 0.04" rgba="0.2 0.2 0.2 1"/>',
    ]
    for i in range(vehicle.n_rotors):
        a = vehicle.azimuth[i]
        mid = 0.5 * hubs[i]
        q_arm = quat.multiply(quat.from_axis_angle([0, 0, 1], a), quat.from_axis_angle([0, 1, 0], np.pi / 2))
        lines += [
            f'      <geom name="arm{i + 1}" class="visual" type="capsule" size="0.012 {_f(0.5 * L)}"'
            f' pos="{_v(mid)}" quat="{_v(q_arm)}" rgba="0.3 0.3 0.3 1"/>',
            f'      <site name="rotor{i + 1}" pos="{_v(hubs[i])}" quat="{_v(quats[i])}" size="0.01"/>',
            f'      <geom name="prop{i + 1}" class="visual" type="cylinder" size="{_f(rp)} 0.003"'
            f' pos="{_v(hubs[i])}" quat="{_v(quats[i])}"'
            f' rgba="{"0.8 0.2 0.2 0.4" if i == 0 else "0.6 0.6 0.7 0.4"}"/>',
        ]
    for k in range(4):
        phi = np.pi / 4 + k * np.pi / 2
        foot = np.array([rg * np.cos(phi), rg * np.sin(phi), -h + foot_r])
        leg_top = np.array([0.5 * rg * np.cos(phi), 0.5 * rg * np.sin(phi), -0.04])
        lines += [
            f'      <geom name="foot{k + 1}" class="collision" type="sphere" size="{_f(foot_r)}" pos="{_v(foot)}"/>',
            f'      <geom name="leg{k + 1}" class="visual" type="capsule" size="0.006"'
            f' fromto="{_v(leg_top)} {_v(foot)}" rgba="0.3 0.3 0.3 1"/>',
        ]
    for k, p in enumerate(payloads, start=1):
        lines.append(f'      <site name="anchor{k}" pos="{_v(p.anchor)}" size="0.008"/>')
    lines.append('    </body>')
    for k, p in enumerate(payloads, start=1):
        r = p.radius
        I = 0.4 * p.mass * r * r
        lines += [
            f'    <body name="payload{k}" pos="{_v(np.asarray(p.anchor) + [0, 0, 1 - p.rope_length])}">',
            f'      <freejoint name="payload{k}_free"/>',
            f'      <inertial pos="0 0 0" mass="{_f(p.mass)}" diaginertia="{_f(I)} {_f(I)} {_f(I)}"/>',
            f'      <geom name="payload{k}" class="payload" type="sphere" size="{_f(r)}"/>',
            f'      <site name="payload{k}_attach" pos="0 0 0" size="0.005"/>',
            '    </body>',
        ]
    lines.append('  </worldbody>')
    if payloads:
        lines.append('  <tendon>')
        for k, p in enumerate(payloads, start=1):
            lines += [
                f'    <spatial name="rope{k}" limited="true" range="0 {_f(p.rope_length)}" width="0.002"'
                ' solreflimit="0.002 1" solimplimit="0.95 0.99 0.001" rgba="0.9 0.9 0.9 1">',
                f'      <site site="anchor{k}"/>',
                f'      <site site="payload{k}_attach"/>',
                '    </spatial>',
            ]
        lines.append('  </tendon>')
    lines.append('  <actuator>')
    per_rotor = vehicle.rotor_thrust_scale is not None or vehicle.rotor_drag_scale is not None
    t_scale, d_scale = vehicle.rotor_scales()
    for i in range(vehicle.n_rotors):
        # with per-rotor scales the actuator's control is t_i c_f w^2: the torque arm d_i/t_i c_tau/c_f
        r_i = ratio * float(d_scale[i]) / float(t_scale[i]) if per_rotor else ratio
        gear = [0.0, 0.0, 1.0, 0.0, 0.0, -vehicle.spin[i] * r_i]
        lines.append(f'    <general name="thrust{i + 1}" site="rotor{i + 1}" gear="{_v(gear)}"/>')
    lines += [
        '  </actuator>',
        '  <sensor>',
        '    <accelerometer name="accelerometer" site="imu"/>',
        '    <gyro name="gyro" site="imu"/>',
        '  </sensor>',
        '</mujoco>',
    ]
    return "\n".join(lines) + "\n"


__all__ = ["build_mjcf", "rotor_site_quaternions", "rotor_hub_positions"]
