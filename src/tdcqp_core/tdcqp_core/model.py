"""The rigid-body model (1)/(2) of a fully-actuated multirotor.

State x = [p (3), q (4, [w,x,y,z]), v (3), omega (3)] (13), input u = w^2 in
Hz^2 (n_p), see tdcqp_core.units.  `NominalModel` is (2): the same equations
with the nominal (hat) parameters the controllers believe in.
"""
from __future__ import annotations

import numpy as np

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import Vehicle

NX = 13
P, Q, V, W = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)


class NominalModel:
    """Model (2) evaluated with numpy; `casadi_dynamics` gives the same symbolically."""

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        self.G = vehicle.allocation_matrix()
        self.cf = vehicle.thrust_coefficient_u
        self.mass = vehicle.mass
        self.J = vehicle.inertia
        self.J_inv = np.linalg.inv(vehicle.inertia)
        self.g = vehicle.gravity
        self.nu = vehicle.n_rotors

    def wrench(self, u: np.ndarray, k=None) -> np.ndarray:
        """Body wrench [f; tau] = c_f G diag(k) u (k: each rotor's effectiveness; None: ones)."""
        return self.cf * (self.G @ (u if k is None else np.asarray(k, float) * u))

    def acceleration(self, q: np.ndarray, omega: np.ndarray, u: np.ndarray, k=None) -> np.ndarray:
        """x2_dot = [v_dot (world); omega_dot (body)] from (2), rotor effectiveness k (None: ones)."""
        w = self.wrench(u, k)
        R = quat.to_rotation_matrix(q)
        v_dot = R @ w[:3] / self.mass - np.array([0.0, 0.0, self.g])
        omega_dot = self.J_inv @ (w[3:] - np.cross(omega, self.J @ omega))
        return np.concatenate((v_dot, omega_dot))

    def f(self, x: np.ndarray, u: np.ndarray, k=None) -> np.ndarray:
        """Continuous dynamics x_dot = f(x, u) of (1a)+(2), rotor effectiveness k (None: ones)."""
        q, omega = x[Q], x[W]
        return np.concatenate((x[V], quat.kinematics(q, omega), self.acceleration(q, omega, u, k)))

    def casadi_dynamics(self):
        """casadi.Function f(x, u, k) -> x_dot, the symbolic twin of `f`, with each rotor's thrust and
        drag scaled by k (n_p; ones: (2) exactly): a model of a vehicle whose rotor i gives k_i of its
        nominal thrust (tdcqp_inner.effectiveness.RotorEffectiveness)."""
        import casadi as ca
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", self.nu)
        k = ca.SX.sym("k", self.nu)
        q, v, omega = x[3:7], x[7:10], x[10:13]
        qw, qx, qy, qz = q[0], q[1], q[2], q[3]
        R = ca.vertcat(
            ca.horzcat(1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
            ca.horzcat(2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
            ca.horzcat(2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)),
        )
        wrench = self.cf * ca.mtimes(ca.DM(self.G), k * u)
        v_dot = ca.mtimes(R, wrench[:3]) / self.mass - ca.DM([0.0, 0.0, self.g])
        J = ca.DM(self.J)
        omega_dot = ca.mtimes(ca.DM(self.J_inv), wrench[3:] - ca.cross(omega, ca.mtimes(J, omega)))
        wx, wy, wz = omega[0], omega[1], omega[2]
        q_dot = 0.5 * ca.vertcat(
            -qx * wx - qy * wy - qz * wz,
            qw * wx + qy * wz - qz * wy,
            qw * wy - qx * wz + qz * wx,
            qw * wz + qx * wy - qy * wx,
        )
        return ca.Function("f", [x, u, k], [ca.vertcat(v, q_dot, v_dot, omega_dot)], ["x", "u", "k"], ["x_dot"])

    def rk4_step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """One RK4 step of `f` with zero-order-hold input; quaternion renormalised."""
        k1 = self.f(x, u)
        k2 = self.f(x + 0.5 * dt * k1, u)
        k3 = self.f(x + 0.5 * dt * k2, u)
        k4 = self.f(x + dt * k3, u)
        xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xn[Q] = quat.normalize(xn[Q])
        return xn


def hover_state(position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    x = np.zeros(NX)
    x[P] = position
    x[Q] = quat.from_euler_rpy(0.0, 0.0, yaw)
    return x
