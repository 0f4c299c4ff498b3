"""Kinematics and rigid-body dynamics of the spherical-coordinate arm.

Joint vector q = (θ azimuth rad, φ elevation rad, r extension m). End point
X = (r cosφ cosθ, r cosφ sinθ, h + r sinφ) with the shoulder at height h above the base.
Every function takes and returns SI units.
"""

from __future__ import annotations

import numpy as np

from .params import DEFAULT_ARM, GRAVITY, ArmParams

Array = np.ndarray


def forward(q: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """End-point position X = L(q), m."""
    th, ph, r = q
    c = np.cos(ph)
    return np.array([r * c * np.cos(th), r * c * np.sin(th), arm.base_height + r * np.sin(ph)])


def jacobian(q: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """J(q) = ∂L/∂q, with columns for θ, φ and r (m/rad, m/rad, 1)."""
    th, ph, r = q
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    return np.array(
        [
            [-r * cp * st, -r * sp * ct, cp * ct],
            [r * cp * ct, -r * sp * st, cp * st],
            [0.0, r * cp, sp],
        ]
    )


def _boom_moments(r: float, arm: ArmParams) -> tuple[float, float, float, float]:
    """Second moment S(r), dS/dr, first moment P(r) and dP/dr of all bodies about the shoulder."""
    s = arm.boom.second_moment() + arm.tube.second_moment(r) + arm.payload_mass * r * r
    ds = arm.tube.mass * (arm.tube.a + arm.tube.b + 2 * r) + 2 * arm.payload_mass * r
    p = arm.boom.first_moment() + arm.tube.first_moment(r) + arm.payload_mass * r
    dp = arm.sliding_mass
    return s, ds, p, dp


def mass_matrix(q: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """M(q), kg·m² / kg·m / kg. Diagonal for this arm: the joint axes are mutually orthogonal."""
    _, ph, r = q
    s, _, _, _ = _boom_moments(r, arm)
    cp = np.cos(ph)
    return np.diag([arm.turret_inertia + cp * cp * s, s, arm.sliding_mass])


def mass_matrix_derivatives(q: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """∂M/∂q_k stacked as dM[k] (3×3×3)."""
    _, ph, r = q
    s, ds, _, _ = _boom_moments(r, arm)
    cp, sp = np.cos(ph), np.sin(ph)
    dm = np.zeros((3, 3, 3))
    dm[1, 0, 0] = -2.0 * cp * sp * s
    dm[2, 0, 0] = cp * cp * ds
    dm[2, 1, 1] = ds
    return dm


def coriolis_matrix(q: Array, qd: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """C(q, q̇) from the Christoffel symbols of M, so that Ṁ − 2C is skew-symmetric."""
    dm = mass_matrix_derivatives(q, arm)
    # c_ijk = ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i); C_ij = Σ_k c_ijk q̇_k
    c = 0.5 * (
        np.einsum("kij->ijk", dm) + np.einsum("jik->ijk", dm) - np.einsum("ijk->ijk", dm)
    )
    return np.einsum("ijk,k->ij", c, qd)


def gravity(q: Array, arm: ArmParams = DEFAULT_ARM) -> Array:
    """g(q) = ∂V/∂q, the joint torques gravity exerts against (N·m, N·m, N)."""
    _, ph, r = q
    _, _, p, dp = _boom_moments(r, arm)
    return GRAVITY * np.array([0.0, np.cos(ph) * p, np.sin(ph) * dp])


def potential_energy(q: Array, arm: ArmParams = DEFAULT_ARM) -> float:
    """Gravitational potential energy relative to the shoulder height, J."""
    _, ph, r = q
    _, _, p, _ = _boom_moments(r, arm)
    return GRAVITY * np.sin(ph) * p


def kinetic_energy(q: Array, qd: Array, arm: ArmParams = DEFAULT_ARM) -> float:
    """½ q̇ᵀ M(q) q̇, J."""
    return 0.5 * float(qd @ mass_matrix(q, arm) @ qd)


def forward_dynamics(
    q: Array, qd: Array, tau: Array, arm: ArmParams = DEFAULT_ARM
) -> Array:
    """q̈ = M⁻¹ (τ − C q̇ − g − friction q̇)."""
    m = mass_matrix(q, arm)
    rhs = tau - coriolis_matrix(q, qd, arm) @ qd - gravity(q, arm)
    rhs = rhs - np.asarray(arm.joint_friction) * qd
    return np.linalg.solve(m, rhs)
