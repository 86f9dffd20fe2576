"""The NMPC horizon as the core sees it (ROS message: tdcqp_msgs/MpcHorizon)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tdcqp_core.model import NX

STATUS_OK = 0
STATUS_MAX_ITERATIONS = 1
STATUS_FAILED = 2
STATUS_INVALID_INPUT = 3


def max_tilt(states: np.ndarray) -> float:
    """The largest tilt of the attitudes in rows of `states` ([p, q(wxyz), ...]), rad:
    cos(tilt) = 1 - 2 (q_x^2 + q_y^2) for a unit q (the angle between body z and world z)."""
    X = np.asarray(states, float)
    qxy = X[:, 4] ** 2 + X[:, 5] ** 2
    return float(np.arccos(np.clip(1.0 - 2.0 * np.max(qxy / np.sum(X[:, 3:7] ** 2, axis=1)), -1.0, 1.0)))


@dataclasses.dataclass
class Horizon:
    """Optimal states and inputs of one NMPC solve (3).

    t0: time of shooting node 0 [s]; dt: node spacing [s];
    states: (N+1, 13) in the core's order [p, q(wxyz), v, omega];
    inputs: (N, n_p) squared rotor speeds in the controllers' unit, Hz^2.
    """

    t0: float
    dt: float
    states: np.ndarray
    inputs: np.ndarray
    status: int = STATUS_OK
    status_message: str = ""
    cost: float = 0.0
    solve_time: float = 0.0
    iterations: int = 1

    @property
    def n_nodes(self) -> int:
        return int(self.inputs.shape[0])

    def validate(self, n_rotors: int) -> None:
        """Raise ValueError if the horizon cannot be used by a controller."""
        # (method forms of the reductions, math.isfinite on the scalars: this runs on every horizon, twice
        # in the inner node, and numpy's wrappers cost more than the checks)
        if not (math.isfinite(self.t0) and math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"horizon t0/dt invalid: t0={self.t0}, dt={self.dt}")
        if self.states.ndim != 2 or self.states.shape[1] != NX or self.states.shape[0] < 2:
            raise ValueError(f"horizon states shape {self.states.shape}, need (N+1>=2, {NX})")
        if self.inputs.shape != (self.states.shape[0] - 1, n_rotors):
            raise ValueError(f"horizon inputs shape {self.inputs.shape}, need ({self.states.shape[0] - 1}, {n_rotors})")
        if not (np.isfinite(self.states).all() and np.isfinite(self.inputs).all()):
            raise ValueError("horizon contains NaN or Inf")
        q = self.states[:, 3:7]
        qn = np.sqrt((q * q).sum(axis=1))          # np.linalg.norm(q, axis=1)'s arithmetic, without its wrapper
        if (np.abs(qn - 1.0) > 1e-3).any():
            raise ValueError("horizon quaternions are not unit")
