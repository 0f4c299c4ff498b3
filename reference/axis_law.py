"""The float law one axis computes, for the accuracy report: τ_i = ĵ_i·s_i·F − b s_i² q̇_i + g_i.

Inputs are physical (rad, m, N, …); the accuracy report feeds it the same quantized inputs the
firmware gets, converted with the one format table, so the difference it measures is the
firmware's arithmetic alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import spherical
from .params import DEFAULT_ARM, ArmParams

Array = np.ndarray


@dataclass(frozen=True)
class HillSpec:
    """An obstacle hill as the firmware parameterises it: F = gain (1 − |d|²ι)² d for |d|²ι < 1."""

    centre: Array
    iota: float  # 1/R², 1/m²
    gain: float  # N/m


def axis_torque(
    axis: int, q: Array, qdot_own: float, x0: Array, k: Array, elim: float, b: float,
    force: Array, hills: list[HillSpec], gravity: bool, arm: ArmParams = DEFAULT_ARM,
) -> float:
    """Joint torque (N·m; N for axis 3) of the firmware's law, in floating point."""
    x = spherical.forward(q, arm)
    e = np.clip(x0 - x, -elim, elim)
    f = k @ e + force
    for h in hills:
        d = x - h.centre
        u = float(d @ d) * h.iota
        if u < 1.0:
            f = f + h.gain * (1.0 - u) ** 2 * d
    col = spherical.jacobian(q, arm)[:, axis - 1]
    tau = float(col @ f) - b * float(col @ col) * qdot_own
    if gravity:
        tau += float(spherical.gravity(q, arm)[axis - 1])
    return tau
