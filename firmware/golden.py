"""The golden integer model: the axis firmware's arithmetic, operation by operation.

Every function here mirrors one routine (or one step of ``law.asm``) with the same formats,
the same rounding (round half up: add 2^(n−1), arithmetic shift right n) and the same
saturation (to the signed range of the result's storage). Python integers are exact, so any
difference from the Z-80 is a firmware bug or a golden-model bug, never noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from impctl.protocol.dbc import AXES
from impctl.protocol.limits import local_n_for
from impctl.protocol.paramset import (  # noqa: F401  (the record contract, re-exported)
    FLAG_GRAVITY,
    FLAG_OBS0,
    FLAG_OBS1,
    PARAM_RECORDS,
    ParamSet,
    s16,
)
from impctl.reference.params import DEFAULT_ARM, GRAVITY, ArmParams

from .formats import FORMATS
from .hardware import CLOCK_HZ, DAC_ZERO

S16 = (-(1 << 15), (1 << 15) - 1)
S32 = (-(1 << 31), (1 << 31) - 1)


def sat16(x: int) -> int:
    return max(S16[0], min(S16[1], x))


def sat32(x: int) -> int:
    return max(S32[0], min(S32[1], x))


def rnd(x: int, n: int) -> int:
    """Round half up and shift right by n (n ≥ 1)."""
    return (x + (1 << (n - 1))) >> n


def rnd16s(x: int, n: int) -> int:
    """rnd then saturate to s16."""
    return sat16(rnd(x, n))


def mul16s_hi(a: int, b: int) -> int:
    """a · b less the product of their unsigned low bytes (math.asm mul16s_hi: the product
    without its first byte product, for sums that keep only bits 15 and up)."""
    return a * b - (a & 0xFF) * (b & 0xFF)


# ---- sin/cos ------------------------------------------------------------------------------
SIN_STEPS = 4096
"""Steps of the quarter-wave table: 2 angle bits are interpolated (16-bit binary angles)."""
SIN_TABLE = [min(32767, round(32768 * math.sin(i * math.pi / 2 / SIN_STEPS)))
             for i in range(SIN_STEPS + 1)]
SIN_TABLE.append(SIN_TABLE[SIN_STEPS])


def _sin_parts(a: int) -> tuple[int, int, int, bool]:
    """(T[i], d = T[i+1] − T[i], f, negative): the table entry below the angle within its
    quadrant, the step to the next, the 2 interpolated bits and the sign."""
    a &= 0xFFFF
    quad, w = a >> 14, a & 0x3FFF
    if quad & 1:
        w = 0x4000 - w
    i, f = w >> 2, w & 3
    return SIN_TABLE[i], SIN_TABLE[i + 1] - SIN_TABLE[i], f, bool(quad & 2)


def sin16(a: int) -> int:
    """sin of a 16-bit binary angle, Q1.15: quarter-wave table of 4096 steps, linear
    interpolation on the 2 low bits (rounded), sign by quadrant."""
    t, d, f, neg = _sin_parts(a)
    s = t + ((d * f + 2) >> 2)
    return -s if neg else s


def cos16(a: int) -> int:
    return sin16((a + 0x4000) & 0xFFFF)


def sin17(a: int) -> int:
    """sin16 before its final rounding: the interpolation kept in Q1.17 (T[i]·4 + d·f)."""
    t, d, f, neg = _sin_parts(a)
    v = t * 4 + d * f
    return -v if neg else v


def cos17(a: int) -> int:
    return sin17((a + 0x4000) & 0xFFFF)


def half_sum15(a: int, b: int) -> int:
    """(a + b) / 2 of two Q1.17 values, rounded (half up) to Q1.15 and saturated."""
    return sat16((a + b + 4) >> 3)


def half_dif15(a: int, b: int) -> int:
    """(a − b) / 2 of two Q1.17 values, rounded (half up) to Q1.15 and saturated."""
    return sat16((a - b + 4) >> 3)


# ---- constants the firmware is built with ----------------------------------------------------
# Their LSBs, from the one format table (formats.FORMATS): a build constant is the physical
# value in the units of the product it enters, before that product's rounding.
X32_LSB = FORMATS["x"].scale  # base height, added to X = r·(…) in 2^-29 m
F_LSB = FORMATS["f"].scale  # the sliding mass's weight, a force in 2^-7 N
TAU_LSB = {1: FORMATS["tau32"].scale, 2: FORMATS["tau32"].scale,
           3: FORMATS["tau32"].scale / 2}  # τ32 (axis 3's a force, in 2^-22 N)
GP0_LSB = TAU_LSB[2] / FORMATS["sincos"].scale  # cosφ·GP0_Q is axis 2's τ32
CW_LSB = FORMATS["omega"].scale / 2**8  # ω = rnd8(dq·CW_Q)
CR_LSB = FORMATS["v"].scale / 2**8  # the extension's v = rnd8(dq·CR_Q)
KQ_LSB = FORMATS["k"].scale * FORMATS["lever"].scale * 2**15  # kq = rnd15(qf · lever²)
BQ_LSB = FORMATS["b"].scale * FORMATS["lever"].scale * 2**15  # b · lever² / 2^15
LOCAL_FRAC = 10
"""kc and bc in 2^-LOCAL_FRAC DAC counts per encoder count (per count/tick), the correction
rounded by as many bits (isr_local: rnd10): at 2^-8, bc's rounding times a velocity
difference of 1 500 counts/tick put corrections 4.5 LSB from the float law."""
@dataclass(frozen=True)
class AxisConstants:
    """Per-build constants (generated into impctl.inc)."""

    rate_hz: int
    arm: ArmParams = DEFAULT_ARM
    deadline_period_t: int | None = None
    """The period the partial deadline is placed in (None: the rate's): a longer one only for
    measuring a tick's full work at a rate it does not fit (``impctl cycles``)."""
    local_n: int | None = None
    """Corrections per tick of the fast local loop (local.asm): its samples fall every
    1/local_n of the period, the first at the timer's edge; 0: none (the compare channel
    still samples the encoder at the edge, for the full law); None: the rate's default
    design (protocol.limits.local_n_for)."""

    def __post_init__(self) -> None:
        if self.local_n is None:
            object.__setattr__(self, "local_n", local_n_for(self.rate_hz))

    @property
    def h_q29(self) -> int:
        return round(self.arm.base_height / X32_LSB)

    @property
    def cw_q(self) -> int:
        """rad/s per count/tick of a rotary axis, in 2^-20 units (CW_LSB)."""
        return round(FORMATS["theta"].scale * self.rate_hz / CW_LSB)

    @property
    def cr_q(self) -> int:
        """m/s per count/tick of the extension axis (2^-14 m counts), in 2^-21 units (CR_LSB)."""
        return round(FORMATS["r"].scale * self.rate_hz / CR_LSB)

    @property
    def p0(self) -> float:
        a = self.arm
        return a.boom.first_moment() + a.tube.first_moment(0.0)

    @property
    def gms_q(self) -> int:
        """g · sliding mass, N in 2^-7."""
        return round(GRAVITY * self.arm.sliding_mass / F_LSB)

    @property
    def gp0_q(self) -> int:
        """g · first moment at r = 0, N·m in 2^-6."""
        return round(GRAVITY * self.p0 / GP0_LSB)

    def dac_k(self, axis: int) -> int:
        """DAC counts per unit of the rounded torque τ16 (2^-9 N·m, or 2^-8 N on axis 3),
        in 2^-16."""
        tmax = self.arm.torque_limits[axis - 1]
        unit = TAU_LSB[axis] * 2 ** self.tau_shift(axis)
        return round(DAC_ZERO / tmax * unit * 2**16)

    @property
    def budget_t(self) -> int:
        """T-states per control tick."""
        return round(CLOCK_HZ / self.rate_hz)

    @property
    def part_deadline_16t(self) -> int:
        """The tick time (PORT_TICK_TIME, 16 T units) after which an armed axis stops waiting
        for the other axes' partials and finishes the tick on the safe set: the budget less
        what the rest of the tick needs (safety.PART_RESERVE_T)."""
        return max(1, ((self.deadline_period_t or self.budget_t) - self.part_reserve_t) // 16)

    @property
    def part_reserve_t(self) -> int:
        """What the rest of a tick may take after the partial deadline: the output stage
        (safety.PART_RESERVE_T) and, with the local loop, its coefficients and every
        correction that can fall in that time."""
        from .safety import LOCAL_COEF_T, LOCAL_ISR_T, PART_RESERVE_T

        if not self.local_n:
            return PART_RESERVE_T
        step = 16 * self.local_step_16t
        reserve = PART_RESERVE_T + LOCAL_COEF_T
        while True:
            need = PART_RESERVE_T + LOCAL_COEF_T + -(-reserve // step) * LOCAL_ISR_T
            if need <= reserve:
                return reserve
            reserve = need

    @property
    def local_step_16t(self) -> int:
        """Tick time between two samples of the local loop, 16 T units (one sample a tick, at
        the edge, without the loop)."""
        return self.budget_t // 16 // max(1, self.local_n)

    @property
    def local_shift(self) -> int:
        """The rounding shift of the local coefficients' scaling products: 15 where every
        constant fits 15 bits, from 15 down to 10 (the higher the rate, the larger bc's)."""
        for sh in (15, 14, 13, 12, 11, 10):
            if all(max(self.local_kc_k(a, sh), self.local_bc_k(a, sh)) < 1 << 15
                   for a in AXES):
                return sh
        raise ValueError(f"control rate {self.rate_hz} Hz is out of the local loop's range")

    def _dac_per_unit(self, axis: int) -> float:
        """DAC counts per N·m (per N on axis 3) times one encoder count's angle (length)."""
        enc = FORMATS[("theta", "phi", "r")[axis - 1]].scale
        return DAC_ZERO / self.arm.torque_limits[axis - 1] * enc

    def local_kc_k(self, axis: int, sh: int | None = None) -> int:
        """kc = rnd_sh(kq · this): kq (2^-3 N·m/rad, or N/m on axis 3) to 2^-LOCAL_FRAC DAC
        counts per encoder count."""
        sh = self.local_shift if sh is None else sh
        return round(KQ_LSB * self._dac_per_unit(axis) * 2**LOCAL_FRAC * 2**sh)

    def local_bc_k(self, axis: int, sh: int | None = None) -> int:
        """bc = rnd_sh(b · rnd15(lever² · this)): b · lever² (in BQ_LSB, 2^-6 N·m·s/rad or N·s/m
        on axis 3) to 2^-LOCAL_FRAC DAC counts per count/tick of velocity difference D (one
        count a tick is rate · the count)."""
        sh = self.local_shift if sh is None else sh
        return round(BQ_LSB * self._dac_per_unit(axis) * self.rate_hz * 2**LOCAL_FRAC * 2**sh)

    @staticmethod
    def tau_shift(axis: int) -> int:
        """τ32 → τ16 shift: τ16 must reach past the DAC's full scale (±40 N·m needs 2^-9,
        ±80 N·m 2^-8, ±120 N 2^-8)."""
        return {1: 12, 2: 13, 3: 14}[axis]


LOCAL_N_CHOICES = (0, 1, 2, 4, 8)
"""Corrections per tick the local loop can make: N dw must be a shift of dw."""


def constants_for_include(c: AxisConstants) -> dict[str, int]:
    if not 0 < c.cw_q < 32768 or not 0 < c.cr_q < 32768:
        raise ValueError(f"control rate {c.rate_hz} Hz is out of the firmware's range")
    if c.local_n not in LOCAL_N_CHOICES:
        raise ValueError(f"{c.local_n} local corrections a tick: choose from {LOCAL_N_CHOICES}")
    return {
        "RATE_HZ": c.rate_hz, "H_Q29_LO": c.h_q29 & 0xFFFF, "H_Q29_HI": c.h_q29 >> 16,
        "CW_Q": c.cw_q, "CR_Q": c.cr_q, "GMS_Q": c.gms_q, "GP0_Q": c.gp0_q,
        "DAC_K1": c.dac_k(1), "DAC_K2": c.dac_k(2), "DAC_K3": c.dac_k(3),
        "PART_DEADLINE": c.part_deadline_16t, "STIFF_AXIS": STIFF_AXIS,
        "TICK_16T": c.budget_t // 16,
        "HILL0_AXIS": HILL0_AXIS, "HILL1_AXIS": HILL1_AXIS,
        "LOCAL_N": c.local_n, "LOCAL_NS": max(1, c.local_n),
        "LOCAL_LOG2N": max(1, c.local_n).bit_length() - 1, "LOCAL_STEP": c.local_step_16t,
        "LOCAL_STALE": LOCAL_STALE * max(1, c.local_n), "LOCAL_DW_MAX": LOCAL_DW_MAX,
        "LOCAL_SH": c.local_shift, "LOCAL_FRAC": LOCAL_FRAC,
        **{f"LOCAL_KC{a}": c.local_kc_k(a) for a in AXES},
        **{f"LOCAL_BC{a}": c.local_bc_k(a) for a in AXES},
    }


# ---- one tick ------------------------------------------------------------------------------
@dataclass
class TickInputs:
    th: int  # u16 azimuth count
    ph: int  # u16 elevation count (binary angle)
    rho: int  # u16 extension count (2^-14 m)
    dq: int  # s16 own count change over the last tick
    prev: int = 0  # s16 previous torque command (DAC counts − 2048)


@dataclass
class TickTrace:
    """Every intermediate, named as in the firmware's RAM, for routine-level comparison."""

    s_th: int = 0
    c_th: int = 0
    s_ph: int = 0
    c_ph: int = 0
    cc: int = 0
    cs: int = 0
    sc: int = 0
    ss: int = 0
    rc: int = 0
    x: list[int] = field(default_factory=list)
    e: list[int] = field(default_factory=list)
    part: list[int] = field(default_factory=list)
    f: list[int] = field(default_factory=list)
    p: int = 0
    tau32: int = 0
    tau16: int = 0
    counts: int = 0
    dac: int = 0
    base: int = 0
    """The torque command before the rate and torque limits (DAC counts − 2048, ±4096): the
    local loop's base."""
    kc: int = 0
    bc: int = 0
    """The local loop's coefficients this tick left (:func:`local_coefficients`)."""


def obstacle_force(x: list[int], c: tuple[int, int, int], iota: int, gain: int) -> list[int]:
    """Contribution of one hill to the force accumulators (2^-22 N), or zeros outside it.

    Hills reach at most 0.5 m (ι ≥ 4 m⁻²): offsets are kept to 2^-16 m.
    """
    d32 = [sat32(x[j] - (c[j] << 15)) for j in range(3)]
    if any(not -(1 << 28) <= v < 1 << 28 for v in d32):
        return [0, 0, 0]
    d = [rnd16s(v, 13) for v in d32]
    d2 = sat32(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if d2 >= 1 << 30:
        return [0, 0, 0]
    if d2 < 1 << 28:  # |d| < 0.25 m: keep two more bits of |d|² (small hills need them)
        d2_16 = rnd16s(d2, 13)
        u32 = d2_16 * iota
        if not 0 <= u32 < 1 << 25:  # a non-positive ι (refused at acceptance): outside
            return [0, 0, 0]
        u = rnd(u32, 10)
    else:
        d2_16 = rnd16s(d2, 15)
        u32 = d2_16 * iota
        if not 0 <= u32 < 1 << 23:
            return [0, 0, 0]
        u = rnd(u32, 8)
    if u >= 32767:
        return [0, 0, 0]
    om = 32767 - u
    w = rnd16s(om * om, 15)
    s = rnd16s(gain * w, 14)  # the hill's scalar, 2^-3 N/m
    return [sat32((s * d[j]) << 3) for j in range(3)]


STIFF_SHIFT = round(math.log2(FORMATS["part"].scale / (FORMATS["k"].scale
                                                     * FORMATS["e"].scale)))
"""K·e's products (k times e) rounded to the share's LSB: 2^-19 N to 2^-7 N."""


def stiffness_force(e: list[int], p: ParamSet) -> list[int]:
    """K·e in 2^-19 N by six products (K symmetric: F_i = a_i e_i + Σ_{j≠i} k_ij (e_i + e_j)
    with a_i = k_ii − Σ_{j≠i} k_ij; |a_i| is at most row i's |K| sum, and with |e_j| ≤ elim
    < 0.125 m the pair sums fit s16 in 2^-17 m)."""
    (k11, k22, k33), (k12, k13, k23) = p.k_diag, p.k_off
    a = (sat16(sat16(k11 - k12) - k13), sat16(sat16(k22 - k12) - k23),
         sat16(sat16(k33 - k13) - k23))
    t12, t13, t23 = (k12 * sat16(e[0] + e[1]), k13 * sat16(e[0] + e[2]),
                     k23 * sat16(e[1] + e[2]))
    return [sat32(sat32(a[0] * e[0] + t12) + t13), sat32(sat32(a[1] * e[1] + t12) + t23),
            sat32(sat32(a[2] * e[2] + t13) + t23)]


def stiffness_partial(e: list[int], p: ParamSet, c: AxisConstants) -> tuple[int, int, int]:
    """The stiffness axis's share of F (STIFF_AXIS), 2^-7 N: K·e rounded, the commanded force
    and, with FLAG_GRAVITY, the sliding mass's weight as a vertical force (its projection onto
    axes 2 and 3 is their share of gravity compensation: r·cosφ·m·g and sinφ·m·g)."""
    f = [sat16(rnd16s(v, STIFF_SHIFT) + p.force[j])
         for j, v in enumerate(stiffness_force(e, p))]
    if p.flags & FLAG_GRAVITY:
        f[2] = sat16(f[2] + c.gms_q)
    return (f[0], f[1], f[2])


def clamped_error(x: list[int], p: ParamSet) -> list[int]:
    """e = rnd12(clamp(X0 − X, ±elim)), 2^-17 m."""
    lim = max(0, p.elim) << 15
    e32 = [max(-lim, min(lim, sat32((p.x0[j] << 15) - x[j]))) for j in range(3)]
    return [rnd16s(v, 12) for v in e32]


STIFF_AXIS, HILL0_AXIS, HILL1_AXIS = 3, 1, 2
"""Who computes which share of F. The stiffness (the longest share) goes to the extension axis,
whose own output needs the least work after the exchange; the hill axes form their damping
while the stiffness share is on its way."""


def partial(axis: int, x: list[int], p: ParamSet, c: AxisConstants) -> tuple[int, int, int]:
    """The share of F that axis ``axis`` computes and broadcasts (PARTIAL_n), 2^-7 N:
    STIFF_AXIS the stiffness, commanded force and gravity; HILL0_AXIS hill 0; HILL1_AXIS
    hill 1."""
    if axis == STIFF_AXIS:
        return stiffness_partial(clamped_error(x, p), p, c)
    o = 0 if axis == HILL0_AXIS else 1
    f32 = [0, 0, 0]
    if p.flags & (FLAG_OBS0 << o):
        f32 = obstacle_force(x, p.obs_c[o], p.obs_iota[o], p.obs_gain[o])
    return (rnd16s(f32[0], 15), rnd16s(f32[1], 15), rnd16s(f32[2], 15))


def geometry(inp: TickInputs, c: AxisConstants, t: TickTrace) -> int:
    """sin/cos of both angles, cosφ·cosθ, cosφ·sinθ, sinφ·cosθ, sinφ·sinθ, r·cosφ and X = L(q)
    into ``t``; returns
    r (the extension count, saturated to 2 m)."""
    r = inp.rho & 0xFFFF
    if r > 32767:
        r = 32767
    t.s_th, t.c_th = sin16(inp.th), cos16(inp.th)
    t.s_ph, t.c_ph = sin16(inp.ph), cos16(inp.ph)
    # cosφ·cosθ and cosφ·sinθ by the product-to-sum identities, from the unrounded
    # interpolations: one rounding each instead of three (X is the error that hills amplify)
    th, ph = inp.th & 0xFFFF, inp.ph & 0xFFFF
    dif, tot = (th - ph) & 0xFFFF, (th + ph) & 0xFFFF
    t.cc = half_sum15(cos17(dif), cos17(tot))
    t.cs = half_sum15(sin17(tot), sin17(dif))
    # and for axis 2's column, sinφ·cosθ and sinφ·sinθ from the same four
    t.sc = half_dif15(sin17(tot), sin17(dif))
    t.ss = half_dif15(cos17(dif), cos17(tot))
    t.rc = rnd16s(r * t.c_ph, 15)
    t.x = [r * t.cc, r * t.cs, c.h_q29 + r * t.s_ph]
    return r


def tick(axis: int, inp: TickInputs, p: ParamSet, c: AxisConstants,
         partials: dict[int, tuple[int, int, int]] | None = None) -> TickTrace:
    """One control tick of axis 1 (θ), 2 (φ) or 3 (r): returns the DAC value and every
    intermediate.

    F is the sum of the three axes' partials (:func:`partial`); every axis computes the same
    X from the same joint counts, so by default the other axes' partials are computed here
    too. ``partials`` (axis -> partial) overrides them, as the frames on the bus would.
    """
    t = TickTrace()
    r = geometry(inp, c, t)
    t.e = clamped_error(t.x, p)
    parts = {n: partial(n, t.x, p, c) for n in AXES}
    if partials:
        parts.update({n: v for n, v in partials.items() if n != axis})
    t.part = list(parts[axis])
    f = [sat16(sat16(parts[1][j] + parts[2][j]) + parts[3][j]) for j in range(3)]
    return output(axis, inp, p, c, t, r, f)


def safe_force(c: AxisConstants) -> list[int]:
    """F of the safe impedance (no stiffness, no hills, gravity on): the sliding mass's weight,
    which an axis can form without the other axes' partials."""
    return [0, 0, c.gms_q]


def output(axis: int, inp: TickInputs, p: ParamSet, c: AxisConstants, t: TickTrace, r: int,
           f: list[int]) -> TickTrace:
    """The projection of F (2^-7 N) onto this axis's column, damping, the boom's gravity
    torque, DAC scaling, rate and torque limits."""
    t.f = list(f)
    # this axis's column: unit direction ĵ, lever |j|, speed along it, torque
    if axis == 1:
        p32 = sat32(t.c_th * f[1] - t.s_th * f[0])
        omega = rnd16s(inp.dq * c.cw_q, 8)
        v = rnd16s(t.rc * omega, 13)
    elif axis == 2:
        p32 = sat32(t.c_ph * f[2] - sat32(t.sc * f[0] + t.ss * f[1]))
        omega = rnd16s(inp.dq * c.cw_q, 8)
        v = rnd16s(r * omega, 13)
    else:
        p32 = sat32(sat32(t.cc * f[0] + t.cs * f[1]) + t.s_ph * f[2])
        v = rnd16s(inp.dq * c.cr_q, 8)
    p32 = sat32(p32 - sat32((p.b * v) << 2))
    if axis == 3:
        tau32 = p32
    else:
        t.p = rnd16s(p32, 15)
        lever = t.rc if axis == 1 else r
        tau32 = lever * t.p
        if axis == 2 and p.flags & FLAG_GRAVITY:
            tau32 = sat32(tau32 + t.c_ph * c.gp0_q)
    t.tau32 = tau32
    t.tau16 = rnd16s(tau32, c.tau_shift(axis))
    counts = rnd16s(t.tau16 * c.dac_k(axis), 16)
    t.base = max(-4096, min(4096, counts))
    if c.local_n:
        t.kc, t.bc = local_coefficients(axis, t, p, c, r)
    t.counts = limit_write(t.base, inp.prev, p)
    t.dac = DAC_ZERO + t.counts
    return t


def limit_write(counts: int, prev: int, p: ParamSet) -> int:
    """One DAC write's limits (every write, the full law's and each correction's): the rate
    limit against the previous write first, then the torque limit, so the output never
    exceeds the torque limit. ``counts`` any s16 (the firmware saturates the change from
    ``prev``: with |prev| and the torque limit ≤ 2047 the output is the same)."""
    rl = max(0, min(4095, p.rate_limit))
    counts = max(prev - rl, min(prev + rl, counts))
    tl = max(0, min(2047, p.torque_limit))
    return max(-tl, min(tl, counts))


# ---- the fast local loop (local.asm) ---------------------------------------------------------
LOCAL_STALE = 2
"""Periods after which the local loop takes its base as stale (the full law stalled): it then
corrects by damping alone, never by a stiffness about a state that old."""
LOCAL_DW_MAX = 4095
"""The window's encoder difference is clamped to ±this (counts per window) before it is
scaled by the corrections per tick: far beyond any motion the arm makes."""


def column(axis: int, t: TickTrace) -> tuple[int, int, int]:
    """The unit direction ĵ of this axis's Jacobian column, Q1.15 (law_x's products)."""
    if axis == 1:
        return (s16(-t.s_th & 0xFFFF), t.c_th, 0)  # (neg16 wraps, as s16 does)
    if axis == 2:
        return (s16(-t.sc & 0xFFFF), s16(-t.ss & 0xFFFF), t.c_ph)
    return (t.cc, t.cs, t.s_ph)


def linear_mask(x: list[int], p: ParamSet) -> tuple[int, int, int]:
    """1 for each component of the error X0 − X inside its clamp (the valley's force changes
    with X there), 0 where it is clamped (flat): its e is ±E8."""
    e8 = max(0, p.elim) * 8
    return tuple(0 if abs(e) == e8 else 1 for e in clamped_error(x, p))


def local_coefficients(axis: int, t: TickTrace, p: ParamSet, c: AxisConstants,
                       r: int) -> tuple[int, int]:
    """(kc, bc): the own diagonal of the law's derivative, for the local loop. kc
    (2^-LOCAL_FRAC DAC counts per encoder count) from the valley's ĵᵀ K M ĵ (M the linear
    mask) times lever²; bc (2^-LOCAL_FRAC DAC counts per count/tick of velocity difference)
    from b · lever².

    qf = rnd15(Σ_a m_a hi(k_aa, jj_aa) + Σ_{a<b} (m_a + m_b) hi(k_ab, jj_ab)), jj_aa =
    rnd15(j_a²), jj_ab = rnd15(hi(j_a, j_b)) with hi the product less its low bytes' one
    (:func:`mul16s_hi`), each term added with saturation in that order (axis 1's column has
    no z: its terms are skipped); lev2 = rnd14(lever²) (2^14 on axis 3); kq = rnd15(qf lev2),
    kc = rnd_sh(kq KC), bc = rnd_sh(b rnd15(lev2 BC)) with the build's constants (the
    rounding of lever² BC, not of b lever², so that bc keeps b's resolution)."""
    j = column(axis, t)
    m = linear_mask(t.x, p)
    (k11, k22, k33), (k12, k13, k23) = p.k_diag, p.k_off
    kd, ko = (k11, k22, k33), {(0, 1): k12, (0, 2): k13, (1, 2): k23}
    comps = (0, 1) if axis == 1 else (0, 1, 2)
    acc = 0
    for a in comps:
        if m[a]:
            acc = sat32(acc + mul16s_hi(kd[a], rnd16s(j[a] * j[a], 15)))
    for (a, b), k in ko.items():
        if a in comps and b in comps:
            term = mul16s_hi(k, rnd16s(mul16s_hi(j[a], j[b]), 15))
            for _ in range(m[a] + m[b]):
                acc = sat32(acc + term)
    qf = rnd16s(acc, 15)
    lev2 = 1 << 14 if axis == 3 else rnd16s((t.rc if axis == 1 else r) ** 2, 14)
    kq, lb = rnd16s(qf * lev2, 15), rnd16s(lev2 * c.local_bc_k(axis), 15)
    sh = c.local_shift
    return rnd16s(kq * c.local_kc_k(axis), sh), rnd16s(p.b * lb, sh)


@dataclass
class LocalBase:
    """What the last full-law tick left the local loop (installed with its DAC write)."""

    base: int = 0  # the full law's command before the limits (±4096)
    q: int = 0  # u16: the encoder sample it was formed from
    dq: int = 0  # s16: its own encoder difference over its tick
    kc: int = 0
    bc: int = 0
    age: int = 0  # samples since it was installed


def correction(b: LocalBase, q: int, q_prev: int, prev: int, p: ParamSet,
               c: AxisConstants) -> int:
    """One correction of the local loop (isr_local), DAC counts − 2048: the base less
    rnd10(kc (q − q_base) + bc (N dw − dq_base)) (LOCAL_FRAC), dw = q − q_prev the window's
    (clamped to ±LOCAL_DW_MAX), kc taken as 0 on a stale base, then the write's limits
    against the previous write ``prev``."""
    dq_s = s16((q - b.q) & 0xFFFF)
    dw = max(-LOCAL_DW_MAX, min(LOCAL_DW_MAX, s16((q - q_prev) & 0xFFFF)))
    d = sat16(dw * max(1, c.local_n) - b.dq)
    kc = 0 if b.age >= LOCAL_STALE * max(1, c.local_n) else b.kc
    corr = rnd16s(sat32(kc * dq_s + b.bc * d), LOCAL_FRAC)
    return limit_write(sat16(b.base - corr), prev, p)
