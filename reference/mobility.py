"""End-point mobility W = J M⁻¹ Jᵀ (the paper's appendix) and the ellipse of gyration.

For a redundant planar linkage the self-motion family — all configurations with one end point —
lets the configuration be chosen to shape W, e.g. to maximise mobility normal to a surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import planar

Array = np.ndarray


def mobility(jac: Array, mass: Array) -> Array:
    """W = J M⁻¹ Jᵀ (1/kg for translational end-point coordinates)."""
    w = jac @ np.linalg.solve(mass, jac.T)
    return 0.5 * (w + w.T)


@dataclass(frozen=True)
class Gyration:
    """Eigen-decomposition of W and the ellipse(oid) of gyration it defines."""

    eigenvalues: Array
    eigenvectors: Array
    """Columns are unit eigenvectors, in ascending eigenvalue order."""

    @property
    def semi_axes(self) -> Array:
        """Semi-axis lengths ∝ 1/√λ (∝ √ apparent mass); infinite where λ = 0."""
        with np.errstate(divide="ignore"):
            return 1.0 / np.sqrt(np.maximum(self.eigenvalues, 0.0))


def gyration(w: Array) -> Gyration:
    vals, vecs = np.linalg.eigh(w)
    # Fix each eigenvector's sign so that its largest component is positive (stable output).
    for i in range(vecs.shape[1]):
        if vecs[np.argmax(np.abs(vecs[:, i])), i] < 0:
            vecs[:, i] = -vecs[:, i]
    return Gyration(vals, vecs)


def planar_mobility(lengths: Array, density: float, q: Array) -> Array:
    """W of the planar arm of uniform rods at q, 2×2, 1/kg."""
    lengths = np.asarray(lengths, float)
    q = np.asarray(q, float)
    return mobility(planar.jacobian(lengths, q), planar.mass_matrix(lengths, density, q))


def self_motion(lengths: Array, target: Array, q1: Array, elbow: int = 1) -> Array:
    """Configurations of a planar 3-link arm with end point ``target`` for each first angle q1.

    For each q1 the last two links solve the two-link problem to ``target``; ``elbow`` (±1)
    picks the branch. Rows with no solution are NaN. Returns shape (len(q1), 3).
    """
    l1, l2, l3 = np.asarray(lengths, float)
    q1 = np.atleast_1d(np.asarray(q1, float))
    out = np.full((len(q1), 3), np.nan)
    for i, a in enumerate(q1):
        p = np.asarray(target, float) - l1 * np.array([np.cos(a), np.sin(a)])
        d2 = float(p @ p)
        c3 = (d2 - l2 * l2 - l3 * l3) / (2 * l2 * l3)
        if abs(c3) > 1.0:
            continue
        q3 = elbow * np.arccos(c3)
        q2abs = np.arctan2(p[1], p[0]) - np.arctan2(l3 * np.sin(q3), l2 + l3 * np.cos(q3))
        out[i] = [a, _wrap(q2abs - a), q3]
    return out


def best_configuration(
    lengths: Array, density: float, target: Array, direction: Array, samples: int = 3601
) -> tuple[Array, float]:
    """The self-motion configuration maximising mobility nᵀ W n along ``direction``.

    A dense scan of q1 on both elbow branches, refined by golden-section search around the best.
    Returns (q, nᵀ W n).
    """
    n = np.asarray(direction, float)
    n = n / np.linalg.norm(n)

    def score(a: float, elbow: int) -> float:
        q = self_motion(lengths, target, [a], elbow)[0]
        if np.isnan(q[0]):
            return -np.inf
        return float(n @ planar_mobility(lengths, density, q) @ n)

    grid = np.linspace(-np.pi, np.pi, samples)
    best = (-np.inf, 0.0, 1)
    for elbow in (1, -1):
        for a in grid:
            s = score(a, elbow)
            if s > best[0]:
                best = (s, a, elbow)
    _, a, elbow = best
    h = grid[1] - grid[0]
    lo, hi = a - h, a + h
    g = (np.sqrt(5) - 1) / 2
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if score(m1, elbow) > score(m2, elbow):
            hi = m2
        else:
            lo = m1
    a = 0.5 * (lo + hi)
    q = self_motion(lengths, target, [a], elbow)[0]
    return q, score(a, elbow)


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)
