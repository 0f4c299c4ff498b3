"""The one place that holds the simulated spherical arm's physical parameters.

The numbers describe a plausible early-1980s laboratory arm of the kind Hogan's group used: a
turret turning about the vertical (azimuth θ), a boom pitching about a horizontal shoulder axis
(elevation φ) and a telescoping tube sliding along the boom (radial extension r). Every body is a
thin uniform rod along the boom or a point mass, so that the kinetic energy can be checked link by
link against the closed-form mass matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

GRAVITY = 9.81
"""Gravitational acceleration, m/s²."""


@dataclass(frozen=True)
class Rod:
    """A thin uniform rod lying along the boom between distances ``a`` and ``b`` (m)."""

    mass: float
    a: float
    b: float

    def second_moment(self, shift: float = 0.0) -> float:
        """∫ s² dm over the rod after sliding it ``shift`` m outwards (kg·m²)."""
        a, b = self.a + shift, self.b + shift
        return self.mass * (a * a + a * b + b * b) / 3.0

    def first_moment(self, shift: float = 0.0) -> float:
        """∫ s dm over the rod after sliding it ``shift`` m outwards (kg·m)."""
        return self.mass * (self.a + self.b + 2.0 * shift) / 2.0


@dataclass(frozen=True)
class ArmParams:
    """Masses (kg), lengths (m), inertias (kg·m²), joint and actuator limits of the arm.

    ``r`` is the distance from the shoulder axis to the end point; the tube and payload slide with
    it. The moving tube is given at ``r = 0`` (its span shifts by ``r``).
    """

    base_height: float = 0.60
    turret_inertia: float = 0.35
    boom: Rod = field(default_factory=lambda: Rod(mass=4.0, a=-0.25, b=0.55))
    tube: Rod = field(default_factory=lambda: Rod(mass=1.5, a=-0.50, b=0.0))
    payload_mass: float = 0.8
    azimuth_limits: tuple[float, float] = (-math.radians(170.0), math.radians(170.0))
    elevation_limits: tuple[float, float] = (-math.radians(60.0), math.radians(75.0))
    extension_limits: tuple[float, float] = (0.35, 1.10)
    torque_limits: tuple[float, float, float] = (40.0, 80.0, 120.0)
    """Actuator limits: azimuth and elevation in N·m, radial force in N."""
    joint_friction: tuple[float, float, float] = (0.05, 0.05, 0.5)
    """Viscous friction at each joint: N·m·s/rad, N·m·s/rad, N·s/m."""

    @property
    def sliding_mass(self) -> float:
        """Mass that moves with the radial extension (tube + payload), kg."""
        return self.tube.mass + self.payload_mass


DEFAULT_ARM = ArmParams()
