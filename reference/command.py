"""An impedance command in physical units: what the supervisor sends, what the axes obey."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .impedance import (
    ConstantForce,
    Damping,
    GravityCompensation,
    Impedance,
    Obstacle,
    Stiffness,
)
from .params import DEFAULT_ARM, ArmParams

Array = np.ndarray


@dataclass(frozen=True)
class ImpedanceCommand:
    """One impedance command: equilibrium, stiffness, damping, obstacle fields, force.

    x0 (m), v0 (m/s), k (N/m, symmetric 3×3), b (N·s/m, symmetric 3×3), error_limit (m, the
    spring's clamp), obstacles (at most ``MAX_OBSTACLES``), force (N), gravity_compensation.
    """

    x0: Array
    k: Array
    b: Array
    v0: Array = field(default_factory=lambda: np.zeros(3))
    error_limit: float | None = 0.10
    obstacles: tuple[Obstacle, ...] = ()
    force: Array = field(default_factory=lambda: np.zeros(3))
    gravity_compensation: bool = True

    def impedance(self, arm: ArmParams = DEFAULT_ARM) -> Impedance:
        comps: list = [
            Stiffness(np.asarray(self.k, float), np.asarray(self.x0, float), self.error_limit),
            Damping(np.asarray(self.b, float), np.asarray(self.v0, float)),
            *self.obstacles,
            ConstantForce(np.asarray(self.force, float)),
        ]
        if self.gravity_compensation:
            comps.append(GravityCompensation(arm))
        return Impedance(comps, arm)

    def with_obstacles(self, obstacles: tuple[Obstacle, ...]) -> ImpedanceCommand:
        return replace(self, obstacles=tuple(obstacles))


MAX_OBSTACLES = 2


def isotropic(value: float) -> Array:
    """value · I₃."""
    return value * np.eye(3)
