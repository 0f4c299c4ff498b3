"""Planar n-link arm of uniform rods (the linkage of the paper's Figure 1).

Joint angles are relative: q[0] from the x axis, q[i] from link i−1. Links are rods of
uniform linear density ρ (kg/m); link i of length l has mass ρl and a centroidal inertia ml²/12.
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def link_angles(q: Array) -> Array:
    """Absolute angle of each link from the x axis, rad."""
    return np.cumsum(q)


def joints(lengths: Array, q: Array) -> Array:
    """Positions of the base, every joint and the end point, shape (n+1, 2), m."""
    a = link_angles(q)
    steps = np.stack([lengths * np.cos(a), lengths * np.sin(a)], axis=1)
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def forward(lengths: Array, q: Array) -> Array:
    """End-point position, m."""
    return joints(lengths, q)[-1]


def _point_jacobian(lengths: Array, q: Array, link: int, s: float) -> Array:
    """Jacobian (2×n) of the point at distance s along link ``link``."""
    a = link_angles(q)
    n = len(q)
    jac = np.zeros((2, n))
    # The point depends on every joint up to and including ``link``.
    for j in range(link + 1):
        # Contribution of rotating joint j: sum of the lever arms of links j..link.
        for k in range(j, link + 1):
            length = s if k == link else lengths[k]
            jac[0, j] -= length * np.sin(a[k])
            jac[1, j] += length * np.cos(a[k])
    return jac


def jacobian(lengths: Array, q: Array) -> Array:
    """End-point Jacobian, 2×n, m/rad."""
    n = len(q)
    return _point_jacobian(lengths, q, n - 1, lengths[n - 1])


def mass_matrix(lengths: Array, density: float, q: Array) -> Array:
    """Joint-space inertia M(q), n×n, kg·m²."""
    n = len(q)
    m = np.zeros((n, n))
    for i in range(n):
        mass = density * lengths[i]
        jv = _point_jacobian(lengths, q, i, lengths[i] / 2.0)
        jw = np.zeros(n)
        jw[: i + 1] = 1.0
        m += mass * jv.T @ jv + mass * lengths[i] ** 2 / 12.0 * np.outer(jw, jw)
    return m


def kinetic_energy_by_links(
    lengths: Array, density: float, q: Array, qd: Array, samples: int = 400
) -> float:
    """Kinetic energy summed link by link by integrating ½v²dm along each rod (a check on M)."""
    total = 0.0
    for i in range(len(q)):
        s = (np.arange(samples) + 0.5) / samples * lengths[i]
        dm = density * lengths[i] / samples
        for si in s:
            v = _point_jacobian(lengths, q, i, si) @ qd
            total += 0.5 * dm * float(v @ v)
    return total
