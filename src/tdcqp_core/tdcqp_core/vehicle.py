"""The vehicle description and the allocation matrix G of (1b).

A vehicle is a parameter set (RotorPy style) loaded from one YAML file.  The
simulator and the controllers both build it from that file; the simulator's
copy may be perturbed by an explicit mismatch (`perturbed`), which is the
model mismatch of the paper, never an accident.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from tdcqp_core import units


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Rigid-body and rotor parameters of a multirotor with fixed, tilted rotors (SI)."""

    name: str
    mass: float
    inertia: np.ndarray            # 3x3, kg m^2
    com_offset: np.ndarray         # CoM in the geometric frame, m
    gravity: float
    arm_length: float
    azimuth: np.ndarray            # rad
    tilt: np.ndarray               # rad, about the arm axis
    spin: np.ndarray               # +-1
    thrust_coefficient: float      # c_f, N/(rad/s)^2
    drag_coefficient: float        # c_tau, Nm/(rad/s)^2
    speed_min: float               # rad/s
    speed_max: float               # rad/s
    time_constant: float           # s, rotor-speed spin-up (actively driven by the ESC)
    time_constant_down: float      # s, rotor-speed spin-down (mostly aerodynamic drag: slower)
    command_delay: float = 0.0     # s, command transport to the motors (bus + ESC loop); 0: not stated
    max_acceleration: float = 0.0  # rad/s^2, the ESC's slew limit |dw/dt|; 0: not stated
    # per-rotor multipliers of c_f and c_tau (a damaged or mismatched propeller); None: all 1
    rotor_thrust_scale: np.ndarray | None = None
    rotor_drag_scale: np.ndarray | None = None

    @property
    def n_rotors(self) -> int:
        return int(self.azimuth.size)

    # --- geometry -------------------------------------------------------
    def rotor_positions(self) -> np.ndarray:
        """Rotor hub positions relative to the CoM, body frame, (n, 3)."""
        p = np.stack([self.arm_length * np.cos(self.azimuth),
                      self.arm_length * np.sin(self.azimuth),
                      np.zeros_like(self.azimuth)], axis=1)
        return p - self.com_offset

    def thrust_axes(self) -> np.ndarray:
        """Unit thrust directions z_i = Rz(azimuth_i) Rx(tilt_i) e_z, body frame, (n, 3)."""
        ca, sa = np.cos(self.azimuth), np.sin(self.azimuth)
        ct, st = np.cos(self.tilt), np.sin(self.tilt)
        # Rx(t) e_z = [0, -sin t, cos t]; then rotate about z by the azimuth.
        return np.stack([sa * st, -ca * st, ct], axis=1)

    def allocation_matrix(self) -> np.ndarray:
        """G in R^{6 x n} of (1b): [f; tau] = c_f G w^2 about the CoM.

        Column i is [z_i; p_i x z_i - s_i (c_tau / c_f) z_i]: thrust along the
        tilted axis and its moment, plus the drag reaction torque opposing the
        rotor's spin s_i.  With per-rotor scales t_i, d_i of c_f and c_tau (a true
        vehicle only, `perturbed`) column i is [t_i z_i; t_i p_i x z_i - s_i d_i (c_tau / c_f) z_i].
        """
        z = self.thrust_axes()
        p = self.rotor_positions()
        ratio = self.drag_coefficient / self.thrust_coefficient
        if self.rotor_thrust_scale is None and self.rotor_drag_scale is None:
            torque = np.cross(p, z) - (self.spin * ratio)[:, None] * z
            return np.vstack([z.T, torque.T])
        t, d = self.rotor_scales()
        torque = t[:, None] * np.cross(p, z) - (self.spin * ratio * d)[:, None] * z
        return np.vstack([(t[:, None] * z).T, torque.T])

    def rotor_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, d): the per-rotor multipliers of c_f and c_tau (ones where none are set)."""
        one = np.ones(self.n_rotors)
        t = one if self.rotor_thrust_scale is None else np.asarray(self.rotor_thrust_scale, float)
        d = one if self.rotor_drag_scale is None else np.asarray(self.rotor_drag_scale, float)
        return t, d

    # --- controller units (Hz^2, see tdcqp_core.units) --------------------
    @property
    def thrust_coefficient_u(self) -> float:
        """c_f in N/Hz^2: wrench = c_f_u G u with u in Hz^2."""
        return units.coefficient_si_to_u(self.thrust_coefficient)

    @property
    def u_min(self) -> float:
        return float(units.rad_s_to_u(self.speed_min))

    @property
    def u_max(self) -> float:
        return float(units.rad_s_to_u(self.speed_max))

    def generalized_inertia(self) -> np.ndarray:
        """M = diag(m I3, J) of (1b)."""
        M = np.zeros((6, 6))
        M[:3, :3] = self.mass * np.eye(3)
        M[3:, 3:] = self.inertia
        return M

    def hover_input(self) -> np.ndarray:
        """u [Hz^2] of the minimum-norm rotor input that balances gravity at level attitude."""
        wrench = np.array([0.0, 0.0, self.mass * self.gravity, 0.0, 0.0, 0.0])
        G = self.allocation_matrix()
        return np.linalg.lstsq(G, wrench, rcond=None)[0] / self.thrust_coefficient_u

    # --- mismatch ---------------------------------------------------------
    def perturbed(self, mismatch: dict | None) -> "Vehicle":
        """This vehicle with an explicit mismatch applied (the true vehicle of a scenario).

        Keys (all optional): mass_scale, inertia_scale (scalar or 3), com_offset
        (m, added), thrust_coefficient_scale, drag_coefficient_scale (each one value, which
        scales c_f / c_tau, or n values, one per rotor: rotor_thrust_scale / rotor_drag_scale),
        tilt_deg (added to every rotor's tilt, scalar or n), time_constant_scale (scales
        both time_constant and time_constant_down).
        """
        if not mismatch:
            return self
        known = {"mass_scale", "inertia_scale", "com_offset", "thrust_coefficient_scale",
                 "drag_coefficient_scale", "tilt_deg", "time_constant_scale"}
        unknown = set(mismatch) - known
        if unknown:
            raise ValueError(f"unknown mismatch keys {sorted(unknown)}; allowed: {sorted(known)}")
        inertia_scale = np.broadcast_to(np.asarray(mismatch.get("inertia_scale", 1.0), float), (3,))
        s = np.sqrt(inertia_scale)
        per_rotor = {}
        scalar = {}
        for key, field in (("thrust_coefficient_scale", "rotor_thrust_scale"),
                           ("drag_coefficient_scale", "rotor_drag_scale")):
            x = np.asarray(mismatch.get(key, 1.0), float)
            if x.ndim == 0 or x.size == 1:
                scalar[key] = float(x.reshape(-1)[0])
            elif x.shape == (self.n_rotors,):
                scalar[key] = 1.0
                per_rotor[field] = x.copy()
            else:
                raise ValueError(f"mismatch {key}: one value or {self.n_rotors} (one per rotor), got {x.size}")
        return dataclasses.replace(
            self,
            mass=self.mass * float(mismatch.get("mass_scale", 1.0)),
            inertia=(s[:, None] * self.inertia * s[None, :]),
            com_offset=self.com_offset + np.asarray(mismatch.get("com_offset", [0, 0, 0]), float),
            thrust_coefficient=self.thrust_coefficient * scalar["thrust_coefficient_scale"],
            drag_coefficient=self.drag_coefficient * scalar["drag_coefficient_scale"],
            tilt=self.tilt + np.deg2rad(np.broadcast_to(np.asarray(mismatch.get("tilt_deg", 0.0), float),
                                                         self.tilt.shape)),
            time_constant=self.time_constant * float(mismatch.get("time_constant_scale", 1.0)),
            time_constant_down=self.time_constant_down * float(mismatch.get("time_constant_scale", 1.0)),
            **per_rotor,
        )


def _require(d: dict, key: str, where: str):
    if key not in d:
        raise ValueError(f"vehicle description {where}: missing key '{key}'")
    return d[key]


def vehicle_from_dict(d: dict, where: str = "<dict>") -> Vehicle:
    """Build and validate a Vehicle from the YAML schema of config/tilthex.yaml."""
    r = _require(d, "rotors", where)
    az = np.deg2rad(np.asarray(_require(r, "azimuth_deg", where), float))
    n = az.size
    tilt = np.deg2rad(np.asarray(_require(r, "tilt_deg", where), float))
    spin = np.asarray(_require(r, "spin", where), float)
    if tilt.shape != (n,) or spin.shape != (n,):
        raise ValueError(f"vehicle description {where}: azimuth_deg, tilt_deg and spin need {n} entries each")
    if not np.all(np.abs(spin) == 1.0):
        raise ValueError(f"vehicle description {where}: rotors.spin entries must be +1 or -1")
    J = np.asarray(_require(d, "inertia", where), float)
    if J.shape != (3, 3) or not np.allclose(J, J.T) or np.any(np.linalg.eigvalsh(J) <= 0):
        raise ValueError(f"vehicle description {where}: inertia must be a symmetric positive-definite 3x3")
    v = Vehicle(
        name=str(d.get("name", "vehicle")),
        mass=float(_require(d, "mass", where)),
        inertia=J,
        com_offset=np.asarray(d.get("com_offset", [0.0, 0.0, 0.0]), float),
        gravity=float(d.get("gravity", 9.81)),
        arm_length=float(_require(r, "arm_length", where)),
        azimuth=az, tilt=tilt, spin=spin,
        thrust_coefficient=float(_require(r, "thrust_coefficient", where)),
        drag_coefficient=float(_require(r, "drag_coefficient", where)),
        speed_min=float(_require(r, "speed_min", where)),
        speed_max=float(_require(r, "speed_max", where)),
        time_constant=float(_require(r, "time_constant", where)),
        # optional (older files have one time constant): default symmetric dynamics
        time_constant_down=float(r.get("time_constant_down", _require(r, "time_constant", where))),
        # optional: the ESC as the controllers' actuator model knows it (0 = not stated)
        command_delay=float(r.get("command_delay", 0.0)),
        max_acceleration=float(r.get("max_acceleration", 0.0)),
    )
    for name in ("mass", "arm_length", "thrust_coefficient", "drag_coefficient", "time_constant",
                 "time_constant_down", "gravity"):
        if not getattr(v, name) > 0.0:
            raise ValueError(f"vehicle description {where}: {name} must be > 0, got {getattr(v, name)}")
    if not (0.0 <= v.command_delay <= 0.1 and 0.0 <= v.max_acceleration <= 1e6):
        raise ValueError(f"vehicle description {where}: need rotors.command_delay in [0, 0.1] s and "
                         f"rotors.max_acceleration in [0, 1e6] rad/s^2")
    if not 0.0 <= v.speed_min < v.speed_max:
        raise ValueError(f"vehicle description {where}: need 0 <= speed_min < speed_max")
    if np.linalg.matrix_rank(v.allocation_matrix()) < 6:
        raise ValueError(f"vehicle description {where}: allocation matrix is not full rank (not fully actuated)")
    return v


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load a vehicle YAML (default: the package's tilthex.yaml)."""
    from tdcqp_core.config import load_yaml, share_file
    p = Path(path) if path else share_file("tdcqp_core", "config/tilthex.yaml")
    return vehicle_from_dict(load_yaml(p), str(p))


__all__ = ["Vehicle", "vehicle_from_dict", "load_vehicle"]
