"""A first-order bound on |golden − float| in DAC LSB, derived from the formats.

Each quantity's worst absolute error is propagated through the law's operations, using the
LSBs of the formats (impctl.firmware.formats) and the largest magnitudes the operating domain
(impctl.firmware.domain) allows. Products add |a|·ε_b + |b|·ε_a; every rounding adds half an
LSB of its result. Saturation does not occur inside the domain.
"""

from __future__ import annotations

import math

from impctl.reference.params import DEFAULT_ARM, GRAVITY

from . import domain, golden
from .build import DEFAULT_RATE_HZ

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


def _hill_error(eps_x: float) -> float:
    """Worst error (N, per component) of one hill's force over the allowed radii."""
    worst = 0.0
    for i in range(200):
        radius = domain.HILL_R[0] + (domain.HILL_R[1] - domain.HILL_R[0]) * i / 199
        iota, gain_q = domain.hill_counts(radius, domain.HILL_PEAK_MAX)
        iota_f, gain = iota / 64.0, gain_q / 4.0
        eps_d = eps_x + 2.0**-17
        eps_u = iota_f * (2 * math.sqrt(3) * radius * eps_d + 2.0**-18) + 2.0**-16
        eps_w = 2 * eps_u + 2.0**-15 * 2 + 2.0**-16
        # F = s d with s = gain·w rounded to 2^-3 N/m (½ LSB) and |d| < R
        worst = max(worst, gain * (eps_w * radius + eps_d) + 2.0**-4 * radius)
    return worst


def bound_lsb(axis: int, rate_hz: int = DEFAULT_RATE_HZ) -> float:
    c = golden.AxisConstants(rate_hz=rate_hz)
    eps_s = EPS_SIN
    eps_rc = R_MAX * eps_s + 2.0**-15
    eps_cc, eps_x, eps_e = EPS_CC, EPS_X, EPS_E
    # F: the three partial forces, each rounded to 2^-7 N (the force and weight add exactly)
    eps_f = domain.K_DRAW_MAX * eps_e + 2 * _hill_error(eps_x) + 3 * 2.0**-8
    lever = {1: R_MAX, 2: R_MAX, 3: 1.0}[axis]
    eps_lever = {1: eps_rc, 2: 0.0, 3: 0.0}[axis]
    eps_dir = {1: eps_s, 2: eps_cc, 3: eps_cc}[axis]
    eps_p = 3 * eps_dir * F_MAX + math.sqrt(3) * eps_f + 2.0**-8
    eps_v = lever * 2.0**-13 + OMEGA_MAX * eps_lever + 2.0**-14
    eps_p += domain.B_MAX * eps_v + 2.0**-21  # damping force and its rounding
    eps_tau = lever * eps_p + F_MAX * math.sqrt(3) * eps_lever
    if axis != 1:  # gravity constants are quantized, and multiply approximate sin/cos
        gms = GRAVITY * DEFAULT_ARM.sliding_mass
        eps_tau += lever * (abs(gms - c.gms_q / 128) + gms * eps_s)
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
