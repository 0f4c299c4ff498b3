"""The operating domain of the fixed-point law: a sampler of whole-tick inputs over it (edges
included) for the accuracy report and tests, and the fitting of a sample into what a build
rate accepts. The limits themselves are part of the wire contract: ``protocol/limits.py``
(re-exported here)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from impctl.protocol.codec import B_LSB, ELIM_LSB, F_LSB, K_LSB
from impctl.protocol.limits import (  # noqa: F401  (the operating domain, re-exported)
    B_MAX,
    DEFAULT_RATE_HZ,
    ELIM_MAX,
    F_MAX,
    HILL_PEAK_MAX,
    HILL_R,
    K_DRAW_MAX,
    K_MAX,
    KE_MAX,
    RENDER_LIMITS_PATH,
    RENDER_MARGIN,
    RenderLimits,
    hill_counts,
    render_limits,
)
from impctl.reference import spherical
from impctl.reference.impedance import OBSTACLE_PEAK_RATIO

from . import golden
from .formats import FORMATS


def fit_to(p: golden.ParamSet, lim: RenderLimits) -> golden.ParamSet:
    """``p`` with its damping clamped into ``lim``'s band and its stiffness scaled down, row
    sums and all, to at most what ``lim`` accepts at that damping (its staircase), and its
    error clamp to what that stiffness may pull (KE_MAX): a set the firmware built for that
    rate accepts (what a sample of the arithmetic domain may exceed)."""
    p.b = max(math.ceil(lim.b_min / B_LSB), min(math.floor(lim.b_max / B_LSB), p.b))
    top = math.floor((lim.k_max_at(p.b * B_LSB) or 0.0) / K_LSB)
    if max(_row_sums(p)) > top:
        f = top / max(_row_sums(p))
        p.k_diag = tuple(int(v * f) for v in p.k_diag)
        p.k_off = tuple(int(v * f) for v in p.k_off)
    row = max(_row_sums(p))
    if row * p.elim * K_LSB * ELIM_LSB > KE_MAX:
        p.elim = max(1, math.floor(KE_MAX / (row * K_LSB * ELIM_LSB)))
    return p


GAIN_LSB = FORMATS["gain"].scale
"""N/m: a hill's gain count."""


def hill_peak_for(radius: float, gain: float) -> float:
    """The peak force (N) of a hill of ``radius`` (m, as ι's counts keep it) whose gain, its
    steepest gradient, is ``gain`` N/m: the inverse of hill_counts' gain = 6A/R²."""
    iota_lsb = FORMATS["iota"].scale
    r_eff = 1.0 / math.sqrt(round(1.0 / radius**2 / iota_lsb) * iota_lsb)
    return gain * r_eff**2 / 6.0 * OBSTACLE_PEAK_RATIO / r_eff


def _row_sums(p: golden.ParamSet) -> tuple[int, int, int]:
    """Σ|k_ij| of each row of the set's K, counts."""
    return tuple(sum(abs(k) for k in row) for row in p.k_matrix())


@dataclass
class Sample:
    inp: golden.TickInputs
    params: golden.ParamSet

    @property
    def q(self) -> np.ndarray:
        return np.array([
            self.inp.th * 2 * math.pi / 65536,
            golden.s16(self.inp.ph) * 2 * math.pi / 65536,
            self.inp.rho * 2.0**-14,
        ])


def q14(v: float) -> int:
    """metres → Q2.14 counts, saturated like the codec does."""
    return max(-32768, min(32767, int(round(v * 2**14))))


def draw(rng: np.random.Generator, edge: bool = False, k_max: float = K_DRAW_MAX,
         hill_k_max: float | None = None) -> Sample:
    """One whole-tick input over the domain; ``edge`` picks boundary values more often;
    stiffness row sums up to ``k_max`` (N/m; the arithmetic domain reaches K_MAX), the error
    clamp within what that stiffness may pull (KE_MAX); each hill's steepest gradient (its
    gain, 6A/R² at the centre) up to ``hill_k_max`` N/m (None: any its peak force up to
    HILL_PEAK_MAX gives). The same draws from ``rng`` for any of them."""
    ph_lo, ph_hi = int(-60 / 360 * 65536), int(75 / 360 * 65536)
    th = int(rng.integers(0, 65536))
    ph = int(rng.integers(ph_lo, ph_hi + 1))
    rho = int(rng.integers(q14(0.35), q14(1.10) + 1))
    if edge:
        th = int(rng.choice([0, 0x3FFF, 0x4000, 0x8000, 0xC000, 0xFFFF, th]))
        ph = int(rng.choice([ph_lo, 0, 0x4000 - 1, ph_hi, ph]))
        rho = int(rng.choice([0, 1, rho, q14(1.1)]))
    dq = int(rng.integers(-300, 301))
    q = np.array([th * 2 * math.pi / 65536, ph * 2 * math.pi / 65536, rho * 2.0**-14])
    x = spherical.forward(q)
    p = golden.ParamSet()
    p.x0 = tuple(q14(v) for v in x + rng.uniform(-0.2, 0.2, 3))
    row = rng.uniform(0.0, 1.0, (3, 3))
    row = (row + row.T) / 2
    sign = rng.choice([-1.0, 1.0], (3, 3))
    sign = np.triu(sign) + np.triu(sign, 1).T
    kmat = row * sign
    kmat[np.diag_indices(3)] = np.abs(kmat[np.diag_indices(3)])
    kmat *= k_max / np.max(np.sum(np.abs(kmat), axis=1)) * (1.0 if edge else rng.uniform(0, 1))
    kc = np.floor(np.abs(kmat) / K_LSB) * np.sign(kmat)  # toward zero: row sums stay ≤ k_max
    p.k_diag = tuple(int(kc[i, i]) for i in range(3))
    p.k_off = (int(kc[0, 1]), int(kc[0, 2]), int(kc[1, 2]))
    p.b = int(rng.uniform(0, B_MAX) / B_LSB)
    p.elim = int(rng.uniform(0.005, min(ELIM_MAX, KE_MAX / max(k_max, 1.0))) / ELIM_LSB)
    p.force = tuple(int(v) for v in rng.integers(-int(F_MAX / F_LSB), int(F_MAX / F_LSB) + 1, 3))
    cs, iotas, gains = [], [], []
    for _ in range(2):
        radius = rng.uniform(*HILL_R)
        near = rng.uniform(0, 1) < 0.7
        off = rng.normal(size=3)
        scale = rng.uniform(0, 1.0) if near else rng.uniform(1.0, 1.5)
        if edge and rng.uniform() < 0.3:
            scale = 1.0  # the end point on the hill's rim
        off *= scale * radius / np.linalg.norm(off)
        cs.append(tuple(q14(v) for v in x - off))
        peak = HILL_PEAK_MAX if hill_k_max is None else \
            min(HILL_PEAK_MAX, hill_peak_for(radius, hill_k_max))
        iota, gain = hill_counts(radius, rng.uniform(0, peak))
        if hill_k_max is not None:  # hill_counts rounds: the gain never above the bound
            gain = min(gain, math.floor(hill_k_max / GAIN_LSB))
        iotas.append(iota)
        gains.append(gain)
    p.obs_c = (cs[0], cs[1])
    p.obs_iota = (iotas[0], iotas[1])
    p.obs_gain = (gains[0], gains[1])
    p.flags = int(rng.integers(0, 8)) if edge else golden.FLAG_GRAVITY | 6
    p.rate_limit = 4095
    p.torque_limit = 2047
    return Sample(golden.TickInputs(th, ph & 0xFFFF, rho, dq, 0), p)
