"""The float plant: the arm's rigid-body dynamics, its environment and a stated integrator.

Integrator: classical 4th-order Runge–Kutta with a fixed step, the joint torques held constant
(zero-order hold) over each control period, as a DAC holds them. Environment forces enter through
Jᵀ F_env: a rigid wall modelled as a stiff one-sided spring-damper, and soft joint end-stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import spherical
from .params import DEFAULT_ARM, GRAVITY, ArmParams

Array = np.ndarray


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
        """ẏ for y = (q, q̇): the dynamics in matrix form (the reference for ``_rate``)."""
        q, qd = y[:3], y[3:]
        jac = spherical.jacobian(q, self.arm)
        total = tau + jac.T @ self.external_force(q, qd) + self._end_stops(q, qd)
        return np.concatenate([qd, spherical.forward_dynamics(q, qd, total, self.arm)])

    def _rate(self, y: tuple[float, ...], tau: tuple[float, float, float]) -> tuple[float, ...]:
        """``derivative`` in scalar closed form (M is diagonal; C q̇ and g written out), for the
        integrator's speed; tests hold the two together."""
        return self._rate_fn(*y, *tau)

    def advance(self, tau: Array, duration: float) -> None:
        """Integrate over ``duration`` s with ``tau`` held, in RK4 steps of at most ``step_s``
        (unrolled for speed: the rig integrates every slice of every period;
        ``advance_reference`` is the plain loop it is tested against, bit for bit)."""
        n = max(1, math.ceil(duration / self.step_s - 1e-9))
        dt = duration / n
        q, qd = self.q, self.qd
        y0, y1, y2, y3, y4, y5 = (float(q[0]), float(q[1]), float(q[2]),
                                  float(qd[0]), float(qd[1]), float(qd[2]))
        t0, t1, t2 = float(tau[0]), float(tau[1]), float(tau[2])
        f = self._rate_fn
        h = 0.5 * dt
        s6 = dt / 6.0
        for _ in range(n):
            a0, a1, a2, a3, a4, a5 = f(y0, y1, y2, y3, y4, y5, t0, t1, t2)
            b0, b1, b2, b3, b4, b5 = f(y0 + h * a0, y1 + h * a1, y2 + h * a2, y3 + h * a3,
                                       y4 + h * a4, y5 + h * a5, t0, t1, t2)
            c0, c1, c2, c3, c4, c5 = f(y0 + h * b0, y1 + h * b1, y2 + h * b2, y3 + h * b3,
                                       y4 + h * b4, y5 + h * b5, t0, t1, t2)
            d0, d1, d2, d3, d4, d5 = f(y0 + dt * c0, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3,
                                       y4 + dt * c4, y5 + dt * c5, t0, t1, t2)
            y0 = y0 + s6 * (a0 + 2 * b0 + 2 * c0 + d0)
            y1 = y1 + s6 * (a1 + 2 * b1 + 2 * c1 + d1)
            y2 = y2 + s6 * (a2 + 2 * b2 + 2 * c2 + d2)
            y3 = y3 + s6 * (a3 + 2 * b3 + 2 * c3 + d3)
            y4 = y4 + s6 * (a4 + 2 * b4 + 2 * c4 + d4)
            y5 = y5 + s6 * (a5 + 2 * b5 + 2 * c5 + d5)
        self.q, self.qd = np.array((y0, y1, y2)), np.array((y3, y4, y5))

    def advance_reference(self, tau: Array, duration: float) -> None:
        """``advance`` as the plain RK4 loop over ``_rate`` (the reference it must equal)."""
        n = max(1, math.ceil(duration / self.step_s - 1e-9))
        dt = duration / n
        y = (*map(float, self.q), *map(float, self.qd))
        tau = tuple(float(v) for v in tau)
        f = self._rate
        for _ in range(n):
            k1 = f(y, tau)
            k2 = f(tuple(v + 0.5 * dt * k for v, k in zip(y, k1, strict=True)), tau)
            k3 = f(tuple(v + 0.5 * dt * k for v, k in zip(y, k2, strict=True)), tau)
            k4 = f(tuple(v + dt * k for v, k in zip(y, k3, strict=True)), tau)
            y = tuple(v + dt / 6.0 * (a + 2 * b + 2 * c + d)
                      for v, a, b, c, d in zip(y, k1, k2, k3, k4, strict=True))
        self.q, self.qd = np.array(y[:3]), np.array(y[3:])

    def _make_rate_fn(self):
        """The rate ẏ(θ, φ, r, θ̇, φ̇, ṙ, τ₀, τ₁, τ₂) with every parameter bound to a local
        (``_rate`` calls it): the wall's force through Jᵀ, the end stops, the mass matrix's
        diagonal, C q̇, gravity and friction."""
        a = self.arm
        tube, m_p, ms = a.tube, a.payload_mass, a.sliding_mass
        mass, ta, tb = tube.mass, tube.a, tube.b
        s_boom, p_boom = self._s_boom, self._p_boom
        inertia, base_height = a.turret_inertia, a.base_height
        f0, f1, f2 = a.joint_friction
        (lo0, hi0), (lo1, hi1), (lo2, hi2) = self._limits
        k0, k1, k2 = self.stop_stiffness
        wall = self.wall is not None
        if wall:
            nx, ny, nz = self._normal
            px, py, pz = self._point
            wk, wb = self.wall.stiffness, self.wall.damping
        cos, sin = math.cos, math.sin

        def rate(th, ph, r, dth, dph, dr, t0, t1, t2):
            cp, sp = cos(ph), sin(ph)
            if wall:
                ct, st = cos(th), sin(th)
                x = (r * cp * ct - px, r * cp * st - py, base_height + r * sp - pz)
                jn = (-r * cp * st * nx + r * cp * ct * ny,
                      -r * sp * ct * nx - r * sp * st * ny + r * cp * nz,
                      cp * ct * nx + cp * st * ny + sp * nz)
                depth = -(x[0] * nx + x[1] * ny + x[2] * nz)
                if depth > 0.0:
                    rate = -(jn[0] * dth + jn[1] * dph + jn[2] * dr)
                    mag = max(0.0, wk * depth + wb * rate)
                    t0, t1, t2 = t0 + mag * jn[0], t1 + mag * jn[1], t2 + mag * jn[2]
            if th < lo0:
                t0 += k0 * (lo0 - th) - 0.05 * k0 * min(dth, 0.0)
            elif th > hi0:
                t0 += -k0 * (th - hi0) - 0.05 * k0 * max(dth, 0.0)
            if ph < lo1:
                t1 += k1 * (lo1 - ph) - 0.05 * k1 * min(dph, 0.0)
            elif ph > hi1:
                t1 += -k1 * (ph - hi1) - 0.05 * k1 * max(dph, 0.0)
            if r < lo2:
                t2 += k2 * (lo2 - r) - 0.05 * k2 * min(dr, 0.0)
            elif r > hi2:
                t2 += -k2 * (r - hi2) - 0.05 * k2 * max(dr, 0.0)
            ra, rb = ta + r, tb + r
            s = s_boom + mass * (ra * ra + ra * rb + rb * rb) / 3.0 + m_p * r * r
            ds = mass * (ta + tb + 2.0 * r) + 2.0 * m_p * r
            p = p_boom + mass * (ta + tb + 2.0 * r) / 2.0 + m_p * r
            dm_phi = -2.0 * cp * sp * s
            dm_r = cp * cp * ds
            h0 = dth * (dm_phi * dph + dm_r * dr)
            h1 = ds * dph * dr - 0.5 * dm_phi * dth * dth
            h2 = -0.5 * (dm_r * dth * dth + ds * dph * dph)
            return (dth, dph, dr,
                    (t0 - h0 - f0 * dth) / (inertia + cp * cp * s),
                    (t1 - h1 - GRAVITY * cp * p - f1 * dph) / s,
                    (t2 - h2 - GRAVITY * sp * ms - f2 * dr) / ms)

        return rate

    def __post_init__(self) -> None:
        self._bind()

    def __setattr__(self, name: str, value: object) -> None:
        super().__setattr__(name, value)
        # the rate function is built from the arm, the wall and the stops (all frozen):
        # a new one of them is bound at once, never left stale
        if name in ("arm", "wall", "stop_stiffness") and "_rate_fn" in self.__dict__:
            self._bind()

    def _bind(self) -> None:
        """The constants the unrolled rate function reads, and the function itself."""
        a = self.arm
        self._s_boom = a.boom.second_moment()
        self._p_boom = a.boom.first_moment()
        self._limits = (a.azimuth_limits, a.elevation_limits, a.extension_limits)
        if self.wall is not None:
            self._normal = tuple(float(v) for v in self.wall.normal)
            self._point = tuple(float(v) for v in self.wall.point)
        self._rate_fn = self._make_rate_fn()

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
    # the elevation by atan2, not asin(dz / r): near the vertical axis asin loses the
    # horizontal offset (√ε of it), and forward(joints_for(x)) strayed from x by 3 nm
    return np.array([np.arctan2(dy, dx), np.arctan2(dz, np.hypot(dx, dy)), r])
