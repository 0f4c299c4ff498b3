"""Impedance components and their superposition by simple addition.

Each component maps the arm state to an end-point force (N) — or, for gravity compensation, to
joint torques directly — and the controller's command is their plain sum, τ = Jᵀ Σ F_i + Σ τ_j.
No inverse kinematics and no Jacobian inverse appear anywhere: the paper's point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import spherical
from .params import DEFAULT_ARM, ArmParams

Array = np.ndarray

OBSTACLE_PEAK_RATIO = 6.0 * 16.0 / (25.0 * math.sqrt(5.0))
"""Peak |F| of a hill A(1 − d²/R²)³ is this × A/R, reached at d = R/√5."""


@dataclass(frozen=True)
class Stiffness:
    """F = K (X0 − X) with a full symmetric K (N/m).

    ``error_limit`` (m) clamps each component of X0 − X before K multiplies it: a saturating
    spring whose force stays bounded far from X0. With a diagonal K this is a "valley" with a
    quadratic bottom at X0 and straight walls (a Huber potential), as in the paper's Figure 2a.
    """

    k: Array
    x0: Array
    error_limit: float | None = None

    def error(self, x: Array) -> Array:
        e = np.asarray(self.x0, float) - x
        if self.error_limit is not None:
            e = np.clip(e, -self.error_limit, self.error_limit)
        return e

    def force(self, x: Array, v: Array) -> Array:
        return np.asarray(self.k, float) @ self.error(x)

    def unclamped(self, x: Array) -> Array:
        """1.0 for each component of X0 − X inside the clamp, 0.0 for a clamped one (flat)."""
        e = np.asarray(self.x0, float) - x
        if self.error_limit is None:
            return np.ones(3)
        return (np.abs(e) < self.error_limit).astype(float)

    def gradient(self, x: Array, mask: Array | None = None) -> Array:
        """∂F/∂X = −K M, N/m: M masks the clamped components of the error (a clamped
        component's force does not change with X): :meth:`unclamped` at ``x``, or ``mask``
        (1 inside the clamp, 0 clamped) where it is given."""
        m = self.unclamped(x) if mask is None else np.asarray(mask, float)
        return -np.asarray(self.k, float) * m

    def potential(self, x: Array) -> float:
        """Potential energy, J (defined for linear K, or a clamped K that is diagonal)."""
        k = np.asarray(self.k, float)
        e = np.asarray(self.x0, float) - x
        if self.error_limit is None:
            return 0.5 * float(e @ k @ e)
        if np.any(k - np.diag(np.diag(k))):
            raise ValueError("a clamped spring has a potential only for a diagonal K")
        c = self.error_limit
        a = np.abs(e)
        huber = np.where(a <= c, 0.5 * a * a, c * a - 0.5 * c * c)
        return float(np.diag(k) @ huber)


@dataclass(frozen=True)
class Damping:
    """F = B (V0 − V), B symmetric positive semi-definite (N·s/m)."""

    b: Array
    v0: Array = field(default_factory=lambda: np.zeros(3))

    def force(self, x: Array, v: Array) -> Array:
        return np.asarray(self.b, float) @ (np.asarray(self.v0, float) - v)


@dataclass(frozen=True)
class Obstacle:
    """A "hill" U = A (1 − d²/R²)³ over ``centre``; zero, with zero slope, for d ≥ R.

    The repulsive force −∇U = 6A/R² (1 − d²/R²)² (X − c) has finite support and is C¹ at the
    rim. The strength is given as the peak repulsive force (N) the hill can exert.
    """

    centre: Array
    radius: float
    peak_force: float

    @property
    def height(self) -> float:
        """A, the potential at the centre, J."""
        return self.peak_force * self.radius / OBSTACLE_PEAK_RATIO

    @property
    def gain(self) -> float:
        """6A/R², N/m: the force per metre of offset near the centre."""
        return 6.0 * self.height / self.radius**2

    def potential(self, x: Array) -> float:
        u = float(np.sum((x - self.centre) ** 2)) / self.radius**2
        return self.height * (1.0 - u) ** 3 if u < 1.0 else 0.0

    def force(self, x: Array, v: Array) -> Array:
        d = x - np.asarray(self.centre, float)
        u = float(d @ d) / self.radius**2
        if u >= 1.0:
            return np.zeros(3)
        return self.gain * (1.0 - u) ** 2 * d

    def gradient(self, x: Array) -> Array:
        """∂F/∂X = gain·((1 − u)² I − 4ι(1 − u) d dᵀ), N/m (ι = 1/R², zero outside): positive
        near the centre, where the hill pushes harder the further out."""
        d = x - np.asarray(self.centre, float)
        iota = 1.0 / self.radius**2
        u = float(d @ d) * iota
        if u >= 1.0:
            return np.zeros((3, 3))
        return self.gain * ((1.0 - u) ** 2 * np.eye(3) - 4.0 * iota * (1.0 - u) * np.outer(d, d))


@dataclass(frozen=True)
class ConstantForce:
    """A constant commanded end-point force, N."""

    f: Array

    def force(self, x: Array, v: Array) -> Array:
        return np.asarray(self.f, float).copy()


@dataclass(frozen=True)
class GravityCompensation:
    """Joint torques that cancel the arm's own weight, g(q) (a joint-space component)."""

    arm: ArmParams = DEFAULT_ARM

    def torque(self, q: Array, qd: Array) -> Array:
        return spherical.gravity(q, self.arm)


EndPointComponent = Stiffness | Damping | Obstacle | ConstantForce


@dataclass(frozen=True)
class Impedance:
    """A commanded impedance: the sum of its components."""

    components: Sequence[EndPointComponent | GravityCompensation]
    arm: ArmParams = DEFAULT_ARM

    def endpoint_force(self, q: Array, qd: Array) -> Array:
        """Σ F_i at the end point, N."""
        x = spherical.forward(q, self.arm)
        v = spherical.jacobian(q, self.arm) @ qd
        total = np.zeros(3)
        for c in self.components:
            if not isinstance(c, GravityCompensation):
                total = total + c.force(x, v)
        return total

    def torque(self, q: Array, qd: Array) -> Array:
        """τ = Jᵀ Σ F_i + Σ τ_j (N·m, N·m, N)."""
        tau = spherical.jacobian(q, self.arm).T @ self.endpoint_force(q, qd)
        for c in self.components:
            if isinstance(c, GravityCompensation):
                tau = tau + c.torque(q, qd)
        return tau


def saturate_torque(tau: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """Clamp each joint torque to the actuator limit."""
    lim = np.asarray(arm.torque_limits)
    return np.clip(tau, -lim, lim)
