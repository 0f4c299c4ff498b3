"""A first-order bound on |golden − float| in DAC LSB, derived from the formats.

Each quantity's worst absolute error is propagated through the law's operations, using the
LSBs of the formats (impctl.firmware.formats) and the largest magnitudes the operating domain
(impctl.firmware.domain) allows. Products add |a|·ε_b + |b|·ε_a; every rounding adds half an
LSB of its result. Saturation does not occur inside the domain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from impctl.reference.params import DEFAULT_ARM, GRAVITY

from . import domain, golden
from .build import DEFAULT_RATE_HZ
from .formats import FORMATS

R_MAX = 1.1  # m: the longest extension of the arm (zero extension is sampled too)
F_MAX = min(domain.K_DRAW_MAX * domain.ELIM_MAX, domain.KE_MAX) + domain.F_MAX \
    + 2 * domain.HILL_PEAK_MAX  # N (the sampled domain's stiffness: domain.draw)
OMEGA_MAX = 300 * 2 * math.pi / 65536 * 300  # rad/s at 300 counts/tick, 300 Hz
EPS_SIN = 2.0**-15 + (math.pi / 2 / golden.SIN_STEPS) ** 2 / 8
"""sin/cos: table and interpolation rounding (2 × ½ LSB; the +1 clamp is 1 LSB) and the
linear-interpolation error h²/8 · max|sin″|."""
EPS_CC = 2 * EPS_SIN + 2.0**-16
"""A product of two sin/cos (cosφ·cosθ, …), rounded to Q1.15; the product-to-sum forms
golden.geometry uses are within it."""
EPS_X = R_MAX * EPS_CC
"""m: the worst error of each component of X = L(q) (r ≤ R_MAX exact, times EPS_CC)."""
EPS_E = EPS_X + 2.0**-18
"""m: the worst error of the clamped error e (X's, and e's rounding to 2^-17 m): also how far
from the clamp's edge the firmware's decision that a component is clamped
(golden.linear_mask) can differ from the float law's."""


@dataclass(frozen=True)
class Magnitudes:
    """The magnitudes the first-order bound takes the errors of the law's operands at: the
    operating domain's largest (:func:`bound_lsb`) or one sample's own
    (:func:`sample_bound_lsb`)."""

    r: float  # m: the extension (X's error scales with it)
    k_row: float  # N/m: the largest row sum of |K|
    force: float  # N: the largest |F| of the valley, the commanded force and the hills
    hills: tuple[tuple[float, float], ...]  # (ι in 1/m², gain in N/m) of each hill in use
    b: float  # N·s/m
    omega: float  # rad/s (m/s on the extension): the fastest joint
    lever: float  # m: the own column's length (1 on the extension)
    lever_cos: bool  # the lever is r·cos φ (axis 1): its own rounding enters


def _hill_error(eps_x: float, iota: float, gain: float) -> float:
    """Worst error (N, per component) of one hill's force (ι in 1/m², gain in N/m)."""
    radius = 1.0 / math.sqrt(iota)
    eps_d = eps_x + 2.0**-17
    eps_u = iota * (2 * math.sqrt(3) * radius * eps_d + 2.0**-18) + 2.0**-16
    eps_w = 2 * eps_u + 2.0**-15 * 2 + 2.0**-16
    # F = s d with s = gain·w rounded to 2^-3 N/m (½ LSB) and |d| < R
    return gain * (eps_w * radius + eps_d) + 2.0**-4 * radius


def _domain_hills(gain_max: float | None = None) -> tuple[tuple[float, float], ...]:
    """The domain's worst hill (the largest error over the allowed radii at the peak force,
    its gain at most ``gain_max`` N/m if given), twice."""
    worst, at = -1.0, (0.0, 0.0)
    for i in range(200):
        radius = domain.HILL_R[0] + (domain.HILL_R[1] - domain.HILL_R[0]) * i / 199
        iota, gain_q = domain.hill_counts(radius, domain.HILL_PEAK_MAX)
        gain = gain_q / 4.0 if gain_max is None else min(gain_q / 4.0, gain_max)
        e = _hill_error(EPS_X, iota / 64.0, gain)
        if e > worst:
            worst, at = e, (iota / 64.0, gain)
    return (at, at)


def domain_magnitudes(axis: int, k_max: float | None = None) -> Magnitudes:
    """The operating domain's largest magnitudes: domain.draw's (K_DRAW_MAX, HILL_PEAK_MAX),
    or with ``k_max`` (``impctl accuracy --k-max``) its row sums and hill gains up to k_max."""
    k = domain.K_DRAW_MAX if k_max is None else k_max
    force = min(k * domain.ELIM_MAX, domain.KE_MAX) + domain.F_MAX + 2 * domain.HILL_PEAK_MAX
    return Magnitudes(R_MAX, k, force, _domain_hills(k_max), domain.B_MAX, OMEGA_MAX,
                      {1: R_MAX, 2: R_MAX, 3: 1.0}[axis], axis == 1)


def sample_magnitudes(axis: int, s: domain.Sample, rate_hz: int) -> Magnitudes:
    """One sample's own magnitudes: its extension, K, forces, hills, damping and speed."""
    p, q = s.params, s.q
    kq = FORMATS["k"].scale
    k_row = max(sum(abs(v) for v in row) for row in p.k_matrix()) * kq
    elim = max(0, p.elim) * FORMATS["elim"].scale
    hills = tuple((p.obs_iota[o] * FORMATS["iota"].scale, p.obs_gain[o] * FORMATS["gain"].scale)
                  for o in range(2) if p.flags & (golden.FLAG_OBS0 << o) and p.obs_iota[o] > 0)
    force = min(k_row * elim, domain.KE_MAX) \
        + math.sqrt(3) * max(abs(v) for v in p.force) * FORMATS["f"].scale \
        + sum(g / math.sqrt(i) for i, g in hills)  # a hill pushes at most gain · R
    per_count = max(FORMATS[n].scale for n in ("theta", "phi"))
    omega = abs(s.inp.dq) * per_count * rate_hz  # the fastest joint at the sampled speed
    r = max(0.0, float(q[2]))
    lever = {1: r * abs(math.cos(q[1])), 2: r, 3: 1.0}[axis]
    return Magnitudes(r, k_row, force, hills, p.b * FORMATS["b"].scale, omega, lever, axis == 1)


def bound_at(axis: int, m: Magnitudes, rate_hz: int = DEFAULT_RATE_HZ) -> float:
    """The first-order bound of |golden − float| (DAC LSB) of axis ``axis`` at magnitudes
    ``m``."""
    c = golden.AxisConstants(rate_hz=rate_hz)
    eps_s = EPS_SIN
    eps_rc = m.r * eps_s + 2.0**-15
    eps_x = m.r * EPS_CC
    eps_e = eps_x + 2.0**-18
    # F: the three partial forces, each rounded to 2^-7 N (the force and weight add exactly)
    eps_f = m.k_row * eps_e + sum(_hill_error(eps_x, i, g) for i, g in m.hills) + 3 * 2.0**-8
    eps_lever = eps_rc if m.lever_cos else 0.0
    eps_dir = {1: eps_s, 2: EPS_CC, 3: EPS_CC}[axis]
    eps_p = 3 * eps_dir * m.force + math.sqrt(3) * eps_f + 2.0**-8
    eps_v = m.lever * 2.0**-13 + m.omega * eps_lever + 2.0**-14
    eps_p += m.b * eps_v + 2.0**-21  # damping force and its rounding
    eps_tau = m.lever * eps_p + m.force * math.sqrt(3) * eps_lever
    if axis != 1:  # gravity constants are quantized, and multiply approximate sin/cos
        gms = GRAVITY * DEFAULT_ARM.sliding_mass
        eps_tau += m.lever * (abs(gms - c.gms_q / 128) + gms * eps_s)
        if axis == 2:
            gp0 = GRAVITY * c.p0
            eps_tau += abs(gp0 - c.gp0_q / 64) + abs(gp0) * eps_s
    tmax = DEFAULT_ARM.torque_limits[axis - 1]
    lsb = tmax / 2048
    unit = 2.0 ** (c.tau_shift(axis) - (22 if axis == 3 else 21))
    dk_exact = 2048 / tmax * unit * 2**16
    eps_counts = (eps_tau + unit / 2) / lsb  # τ16 rounding
    eps_counts += 2047 * abs(c.dac_k(axis) - dk_exact) / dk_exact + 0.5  # DAC scale, rounding
    return eps_counts


def bound_lsb(axis: int, rate_hz: int = DEFAULT_RATE_HZ, k_max: float | None = None) -> float:
    """The bound over the whole operating domain (its largest magnitudes; ``k_max``: the
    domain ``impctl accuracy --k-max`` draws from)."""
    return bound_at(axis, domain_magnitudes(axis, k_max), rate_hz)


def sample_bound_lsb(axis: int, s: domain.Sample, rate_hz: int = DEFAULT_RATE_HZ) -> float:
    """The bound at one sample's own magnitudes (:func:`sample_magnitudes`)."""
    return bound_at(axis, sample_magnitudes(axis, s, rate_hz), rate_hz)
