"""The operating domain of the fixed-point law: the limits commands are held to, and a
sampler of whole-tick inputs over it (edges included) for the accuracy report and tests."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from impctl.reference import spherical
from impctl.reference.impedance import OBSTACLE_PEAK_RATIO

from . import golden
from .build import DEFAULT_RATE_HZ

K_MAX = 1000.0
"""N/m: the stiffest K the fixed-point law represents within its error bound, as a bound on
each row's sum of |k_ij| (the arithmetic domain; what a rate holds stably may be less:
:func:`render_limits`)."""
B_MAX = 100.0  # N·s/m
F_MAX = 40.0  # N per component of the commanded force
ELIM_MAX = 0.12  # m
HILL_PEAK_MAX = 45.0  # N per hill
HILL_R = (0.06, 0.5)  # m


RENDER_LIMITS_PATH = Path(__file__).with_name("render_limits.json")
RENDER_MARGIN = 0.0
"""The fraction of the held box's stiffness the firmware gives up. 0: the box's corners are
grid points measured held, and the margin is the grid's step to the first stiffness not held
throughout the band (``k_fail`` in the table)."""
"""The impedance region the rig held at each measured rate (``impctl zwidth --write-limits``)."""


@dataclass(frozen=True)
class RenderLimits:
    """What a firmware built for ``rate_hz`` accepts: each row of |K| summing to at most
    ``k_max`` (N/m), damping from ``b_min`` to ``b_max`` (N·s/m) — the largest box the rig held
    at ``measured_rate_hz`` in free space and on the wall, its stiffness reduced by ``margin``,
    and within the arithmetic domain (:data:`K_MAX`, :data:`B_MAX`)."""

    rate_hz: int
    k_max: float
    b_min: float
    b_max: float
    measured_rate_hz: int
    margin: float
    source: str
    k_fail: float | None = None
    """The first stiffness of the measured grid not held throughout the damping band."""


@cache
def _render_table() -> dict:
    return json.loads(RENDER_LIMITS_PATH.read_text())


def render_limits(rate_hz: int = DEFAULT_RATE_HZ) -> RenderLimits:
    """The acceptance region for a firmware built for ``rate_hz``: from the highest measured
    rate at or below it (a faster rate holds at least as much), or the lowest measured one."""
    table = _render_table()
    rates = sorted(int(r) for r in table["rates"])
    below = [r for r in rates if r <= rate_hz]
    src = max(below) if below else rates[0]
    box = table["rates"][str(src)]
    margin = float(table["margin"])
    return RenderLimits(int(rate_hz), min(K_MAX, box["k_max"] * (1 - margin)),
                        max(0.0, box["b_min"]), min(B_MAX, box["b_max"]), src, margin,
                        table["command"], box.get("k_fail"))


def fit_to(p: golden.ParamSet, lim: RenderLimits) -> golden.ParamSet:
    """``p`` with its stiffness scaled down, row sums and all, to at most ``lim.k_max`` and
    its damping clamped into ``lim``'s band: a set the firmware built for that rate accepts
    (what a sample of the arithmetic domain may exceed)."""
    (k11, k22, k33), (k12, k13, k23) = p.k_diag, p.k_off
    rows = (abs(k11) + abs(k12) + abs(k13), abs(k12) + abs(k22) + abs(k23),
            abs(k13) + abs(k23) + abs(k33))
    top = math.floor(lim.k_max * 16)
    if max(rows) > top:
        f = top / max(rows)
        p.k_diag = tuple(int(v * f) for v in p.k_diag)
        p.k_off = tuple(int(v * f) for v in p.k_off)
    p.b = max(math.ceil(lim.b_min * 128), min(math.floor(lim.b_max * 128), p.b))
    return p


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


def _q14(v: float) -> int:
    """metres → Q2.14 counts, saturated like the codec does."""
    return max(-32768, min(32767, int(round(v * 2**14))))


def hill_counts(radius: float, peak: float) -> tuple[int, int]:
    """(ι, gain) counts for a hill of radius R (m) and peak force (N): gain = 6A/R²."""
    iota = int(round(64.0 / radius**2))
    r_eff = 1.0 / math.sqrt(iota / 64.0)
    height = peak * r_eff / OBSTACLE_PEAK_RATIO
    return iota, int(round(6.0 * height / r_eff**2 * 4))


def draw(rng: np.random.Generator, edge: bool = False) -> Sample:
    """One whole-tick input over the domain; ``edge`` picks boundary values more often."""
    ph_lo, ph_hi = int(-60 / 360 * 65536), int(75 / 360 * 65536)
    th = int(rng.integers(0, 65536))
    ph = int(rng.integers(ph_lo, ph_hi + 1))
    rho = int(rng.integers(_q14(0.35), _q14(1.10) + 1))
    if edge:
        th = int(rng.choice([0, 0x3FFF, 0x4000, 0x8000, 0xC000, 0xFFFF, th]))
        ph = int(rng.choice([ph_lo, 0, 0x4000 - 1, ph_hi, ph]))
        rho = int(rng.choice([0, 1, rho, _q14(1.1)]))
    dq = int(rng.integers(-300, 301))
    q = np.array([th * 2 * math.pi / 65536, ph * 2 * math.pi / 65536, rho * 2.0**-14])
    x = spherical.forward(q)
    p = golden.ParamSet()
    p.x0 = tuple(_q14(v) for v in x + rng.uniform(-0.2, 0.2, 3))
    row = rng.uniform(0.0, 1.0, (3, 3))
    row = (row + row.T) / 2
    sign = rng.choice([-1.0, 1.0], (3, 3))
    sign = np.triu(sign) + np.triu(sign, 1).T
    kmat = row * sign
    kmat[np.diag_indices(3)] = np.abs(kmat[np.diag_indices(3)])
    kmat *= K_MAX / np.max(np.sum(np.abs(kmat), axis=1)) * (1.0 if edge else rng.uniform(0, 1))
    kc = np.floor(np.abs(kmat) * 16) * np.sign(kmat)  # round toward zero: row sums stay ≤ K_MAX
    p.k_diag = tuple(int(kc[i, i]) for i in range(3))
    p.k_off = (int(kc[0, 1]), int(kc[0, 2]), int(kc[1, 2]))
    p.b = int(rng.uniform(0, B_MAX) * 128)
    p.elim = int(rng.uniform(0.005, ELIM_MAX) * 2**14)
    p.force = tuple(int(v) for v in rng.integers(-int(F_MAX * 128), int(F_MAX * 128) + 1, 3))
    cs, iotas, gains = [], [], []
    for _ in range(2):
        radius = rng.uniform(*HILL_R)
        near = rng.uniform(0, 1) < 0.7
        off = rng.normal(size=3)
        scale = rng.uniform(0, 1.0) if near else rng.uniform(1.0, 1.5)
        if edge and rng.uniform() < 0.3:
            scale = 1.0  # the end point on the hill's rim
        off *= scale * radius / np.linalg.norm(off)
        cs.append(tuple(_q14(v) for v in x - off))
        iota, gain = hill_counts(radius, rng.uniform(0, HILL_PEAK_MAX))
        iotas.append(iota)
        gains.append(gain)
    p.obs_c = (cs[0], cs[1])
    p.obs_iota = (iotas[0], iotas[1])
    p.obs_gain = (gains[0], gains[1])
    p.flags = int(rng.integers(0, 8)) if edge else golden.FLAG_GRAVITY | 6
    p.rate_limit = 4095
    p.torque_limit = 2047
    return Sample(golden.TickInputs(th, ph & 0xFFFF, rho, dq, 0), p)
