"""The float plant: the arm's rigid-body dynamics, its environment and a stated integrator.

Integrator: classical 4th-order Runge–Kutta with a fixed step, the joint torques held constant
(zero-order hold) over each control period, as a DAC holds them. Environment forces enter through
Jᵀ F_env: a rigid wall modelled as a stiff one-sided spring-damper, and soft joint end-stops.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import spherical
from .params import DEFAULT_ARM, ArmParams

Array = np.ndarray


def rk4_step(f: Callable[[Array], Array], y: Array, dt: float) -> Array:
    """One classical Runge–Kutta step of ẏ = f(y)."""
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass(frozen=True)
class Wall:
    """A rigid plane: points with (X − point)·normal < 0 are inside it.

    Contact force = (k·δ − b·δ̇)·n for penetration δ > 0, never pulling (clipped at zero).
    """

    point: Array
    normal: Array
    stiffness: float = 5.0e4
    damping: float = 150.0

    def penetration(self, x: Array) -> float:
        n = np.asarray(self.normal, float)
        return float(-(x - np.asarray(self.point, float)) @ n)

    def force(self, x: Array, v: Array) -> Array:
        n = np.asarray(self.normal, float)
        depth = self.penetration(x)
        if depth <= 0.0:
            return np.zeros(3)
        rate = float(-(v @ n))
        return max(0.0, self.stiffness * depth + self.damping * rate) * n


@dataclass
class Plant:
    """The simulated arm: state (q, q̇), actuators, environment."""

    arm: ArmParams = DEFAULT_ARM
    wall: Wall | None = None
    step_s: float = 0.5e-3
    q: Array = field(default_factory=lambda: np.array([0.0, 0.0, 0.6]))
    qd: Array = field(default_factory=lambda: np.zeros(3))
    stop_stiffness: tuple[float, float, float] = (2.0e3, 2.0e3, 2.0e4)

    def external_force(self, q: Array, qd: Array) -> Array:
        """Environment force on the end point, N."""
        if self.wall is None:
            return np.zeros(3)
        x = spherical.forward(q, self.arm)
        v = spherical.jacobian(q, self.arm) @ qd
        return self.wall.force(x, v)

    def _end_stops(self, q: Array, qd: Array) -> Array:
        lims = (self.arm.azimuth_limits, self.arm.elevation_limits, self.arm.extension_limits)
        tau = np.zeros(3)
        for i, (lo, hi) in enumerate(lims):
            k = self.stop_stiffness[i]
            if q[i] < lo:
                tau[i] = k * (lo - q[i]) - 0.05 * k * min(qd[i], 0.0)
            elif q[i] > hi:
                tau[i] = -k * (q[i] - hi) - 0.05 * k * max(qd[i], 0.0)
        return tau

    def derivative(self, y: Array, tau: Array) -> Array:
        q, qd = y[:3], y[3:]
        jac = spherical.jacobian(q, self.arm)
        total = tau + jac.T @ self.external_force(q, qd) + self._end_stops(q, qd)
        return np.concatenate([qd, spherical.forward_dynamics(q, qd, total, self.arm)])

    def advance(self, tau: Array, duration: float) -> None:
        """Integrate over ``duration`` s with ``tau`` held, in steps of at most ``step_s``."""
        n = max(1, int(np.ceil(duration / self.step_s - 1e-9)))
        dt = duration / n
        y = np.concatenate([self.q, self.qd])
        tau = np.asarray(tau, float)
        for _ in range(n):
            y = rk4_step(lambda s: self.derivative(s, tau), y, dt)
        self.q, self.qd = y[:3].copy(), y[3:].copy()

    @property
    def x(self) -> Array:
        return spherical.forward(self.q, self.arm)

    @property
    def v(self) -> Array:
        return spherical.jacobian(self.q, self.arm) @ self.qd


def joints_for(x: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """The joint vector that places the end point at ``x`` (for setting up initial states only)."""
    dx, dy, dz = x[0], x[1], x[2] - arm.base_height
    r = float(np.sqrt(dx * dx + dy * dy + dz * dz))
    return np.array([np.arctan2(dy, dx), np.arcsin(dz / r), r])
