"""The OCP (3a)-(3d) of the paper, declared in one place: model, cost, constraints.

    min  sum_{k=0}^{N-1} ||x_k - x_{k,d}||^2_Q + ||u_k - u_{k,d}||^2_U + ||x_N - x_{N,d}||^2_{Q_N}
    s.t. x_{k+1} = F(x_k, u_k)      (3b)  RK4 of the nominal model (2) + (1a) over dt
         x_0 = x_hat                (3c)
         u_min <= u_k <= u_max      (3d)

With input_share rho < 1 (the option `reach.input_share`, beyond the paper) the bounds (3d) are
those of the range about hover shrunk by rho, u_hover + rho (u_min|max - u_hover): the plan
leaves the rest of each rotor's range to the inner loop.

Each rotor's effectiveness k (n_p; ones: (2) exactly) is a parameter of F with the option
`reach.rotor_effectiveness`: the plan is made for the vehicle the inner loop measures
(tdcqp_inner.effectiveness.RotorEffectiveness: a weakened rotor gives k_i < 1 of its thrust).
Without it k = 1 is folded into the expressions, which are then those of (2) term for term.

State x = [p, q (wxyz), v, omega] (13); input u = w^2 in Hz^2 (tdcqp_core.units).
||x - x_d||^2_Q = (p-p_d)' Q_p (p-p_d) + e_q' Q_q e_q + (v-v_d)' Q_v (v-v_d) + (w-w_d)' Q_w (w-w_d)
with e_q = (q (x) q_d^-1)_{x,y,z} the attitude error (4), its sign chosen so that the
scalar part is non-negative (q and -q are one attitude).  u_{k,d} = u_hover (Sec. V-B),
Q_N = terminal_scale * Q (paper: Q_N = Q).

Scaling.  The solvers see s = (u - u_hover) / u_scale, u_scale = (u_max - u_min) / 2,
so s is O(1) like the states (u itself is ~5e3 Hz^2 while positions are ~1 m); U
becomes U u_scale^2 on s.  Everything reported is in Hz^2.

Everything is least squares: the stage cost is r' W r with the residual
r = [p - p_d, e_q, v - v_d, w - w_d, s - s_d] and W = diag(Q, U u_scale^2), which is
what the Gauss-Newton Hessian 2 J' W J of the RTI solver uses.
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from tdcqp_core.model import NX, NominalModel
from tdcqp_core.vehicle import Vehicle

NR = 12  # residual size of the state part: 3 + 3 (attitude error) + 3 + 3


def attitude_error(q, q_d):
    """casadi twin of tdcqp_core.quaternion.error_vector: (q (x) q_d^-1)_{xyz}, sign of w >= 0."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    dw, dx, dy, dz = q_d[0], -q_d[1], -q_d[2], -q_d[3]
    ew = qw * dw - qx * dx - qy * dy - qz * dz
    ex = qw * dx + qx * dw + qy * dz - qz * dy
    ey = qw * dy - qx * dz + qy * dw + qz * dx
    ez = qw * dz + qx * dy - qy * dx + qz * dw
    sign = ca.if_else(ew >= 0, 1.0, -1.0)
    return sign * ca.vertcat(ex, ey, ez)


@dataclasses.dataclass
class Ocp:
    """Symbolic pieces of (3) for one nominal vehicle, horizon N and step dt.

    Functions (casadi SX, all in the scaled input s):
      F(x, s, k) -> x_next              RK4 step of (2) over dt (3b), rotor effectiveness k (n_p)
      residual(x, s, x_d, s_d) -> r     stage residual (12 + n_p)
      residual_N(x, x_d) -> r_N         terminal residual (12)
    """

    vehicle: Vehicle
    N: int
    dt: float
    input_share: float = 1.0     # rho of the module docstring: 1 = the vehicle's bounds (3d)
    rotor_effectiveness: bool = False   # k a parameter of F; False: k = 1 folded in ((2) as it was, to the bit)

    def __post_init__(self):
        v = self.vehicle
        self.model = NominalModel(v)
        self.nx = NX
        self.nu = v.n_rotors
        self.u_min = v.u_min
        self.u_max = v.u_max
        self.u_hover = v.hover_input()
        if np.any(self.u_hover < self.u_min) or np.any(self.u_hover > self.u_max):
            raise ValueError(f"the nominal vehicle cannot hover within its bounds: u_hover = {self.u_hover} Hz^2, "
                             f"bounds [{self.u_min}, {self.u_max}] Hz^2")
        if not 0.0 < self.input_share <= 1.0:
            raise ValueError(f"input_share = {self.input_share}; allowed: (0, 1]")
        self.u_scale = 0.5 * (self.u_max - self.u_min)
        self.s_min = (self.u_min - self.u_hover) / self.u_scale
        self.s_max = (self.u_max - self.u_hover) / self.u_scale
        if self.input_share < 1.0:     # the planned bounds: the range about hover shrunk by rho
            self.s_min = self.input_share * self.s_min
            self.s_max = self.input_share * self.s_max
            self.u_min = self.u_of_s(self.s_min)
            self.u_max = self.u_of_s(self.s_max)
        self._build()

    # --- scaling ---------------------------------------------------------------------
    def u_of_s(self, s: np.ndarray) -> np.ndarray:
        """Scaled input -> Hz^2."""
        return self.u_hover + self.u_scale * np.asarray(s)

    def s_of_u(self, u: np.ndarray) -> np.ndarray:
        """Hz^2 -> scaled input."""
        return (np.asarray(u) - self.u_hover) / self.u_scale

    def weights(self, Q_diag: np.ndarray, U_diag: np.ndarray) -> np.ndarray:
        """W = diag(Q, U u_scale^2): the residual weights in the scaled input (12 + n_p)."""
        return np.concatenate([np.asarray(Q_diag, float), np.asarray(U_diag, float) * self.u_scale ** 2])

    # --- model, cost -----------------------------------------------------------------
    def _build(self):
        nx, nu, dt = self.nx, self.nu, self.dt
        f = self.model.casadi_dynamics()
        x = ca.SX.sym("x", nx)
        s = ca.SX.sym("s", nu)
        k = ca.SX.sym("k", nu)
        u = ca.DM(self.u_hover) + self.u_scale * s
        kk = k if self.rotor_effectiveness else ca.DM.ones(nu)   # F then takes k and ignores it
        k1 = f(x, u, kk)
        k2 = f(x + 0.5 * dt * k1, u, kk)
        k3 = f(x + 0.5 * dt * k2, u, kk)
        k4 = f(x + dt * k3, u, kk)
        x_next = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.F = ca.Function("F", [x, s, k], [x_next], ["x", "s", "k"], ["x_next"])

        xd = ca.SX.sym("x_d", nx)
        sd = ca.SX.sym("s_d", nu)
        r_x = ca.vertcat(x[0:3] - xd[0:3], attitude_error(x[3:7], xd[3:7]),
                         x[7:10] - xd[7:10], x[10:13] - xd[10:13])
        self.residual = ca.Function("r", [x, s, xd, sd], [ca.vertcat(r_x, s - sd)],
                                    ["x", "s", "x_d", "s_d"], ["r"])
        self.residual_N = ca.Function("r_N", [x, xd], [r_x], ["x", "x_d"], ["r"])

    def description(self) -> dict:
        """What the generated code depends on (for the cache key)."""
        v = self.vehicle
        return {
            "N": self.N, "dt": self.dt, "mass": v.mass, "inertia": np.asarray(v.inertia).tolist(),
            "G": self.model.G.tolist(), "cf": self.model.cf, "g": v.gravity,
            "u_min": self.u_min, "u_max": self.u_max, "u_hover": self.u_hover.tolist(),
        }


__all__ = ["Ocp", "attitude_error", "NR"]
