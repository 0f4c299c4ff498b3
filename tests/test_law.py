"""The axis firmware's law: Z-80 ≡ golden model, routine by routine and whole tick; golden vs
float within the derived bound; atomic parameter updates."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from impctl.emulator.harness import AxisHarness
from impctl.firmware import domain, golden
from impctl.firmware.build import cached
from impctl.firmware.error_bound import bound_lsb, sample_bound_lsb
from impctl.firmware.safety import FLAG_ARM
from impctl.host.campaigns.fixedpoint import float_counts
from impctl.protocol.codec import Encoder

FW = cached("axis", 25, local_n=0)  # the full law alone (tests/test_local.py: with the loop,
C = golden.AxisConstants(rate_hz=25, local_n=0)  # whose corrections move the rate limit's prev)
s16 = st.integers(-32768, 32767)
s32 = st.integers(-(2**31), 2**31 - 1)


@pytest.fixture(scope="module")
def h():
    return {n: AxisHarness(FW, n) for n in (1, 2, 3)}


EDGES16 = [-32768, -32767, -256, -255, -129, -128, -1, 0, 1, 127, 128, 255, 256, 0x7F80, 0x7FFF,
           golden.s16(0xFF00), 0x00FF, 0x7F7F, -0x7F80]
edge16 = st.sampled_from(EDGES16)


@settings(max_examples=150, deadline=None)
@given(st.one_of(s16, edge16), st.one_of(s16, edge16))
def test_mul16s_and_shift_variant_are_exact(h, a, b):
    for routine in ("mul16s", "mul16s_shift"):
        assert h[1].call(routine, a, b).dehl == a * b
    assert h[1].call("sq16", a).dehl == a * a
    assert h[1].call("mul16s_hi", a, b).dehl == golden.mul16s_hi(a, b)


@settings(max_examples=200, deadline=None)
@given(st.integers(-(1 << 15), (1 << 15) - 1))
def test_mulk_equals_the_exact_product_for_every_constant(h, x):
    """Each build constant's table product (mulk) is the exact k x, as mul16s gives it, in
    144 T."""
    from impctl.firmware.generate import MULK_CONSTANTS

    entry_t = h[1].call("neg16").t - 34  # test_entry's own T-states (neg16 takes 34 with RET)
    for name in MULK_CONSTANTS:
        k = h[1].sym[name]
        r = h[1].call("mulk", x & 0xFFFF, h[1].sym["MK_" + name] << 8)
        assert r.dehl == k * x, name
        assert r.t - entry_t == 127, name  # 144 with the caller's CALL


def test_mul16s_sq16_every_edge_pair(h):
    """Every pair of edge values (the sign, byte and carry boundaries of the byte products)."""
    for a in EDGES16:
        assert h[1].call("sq16", a).dehl == a * a, a
        for b in EDGES16:
            assert h[1].call("mul16s", a, b).dehl == a * b, (a, b)


def test_mul16s_every_byte_pair_sum_and_parity(h):
    """Each 8 x 8 partial product sees every (x + y) >> 1 and parity: sweep one byte of each
    operand over 0..255 against fixed other bytes of both signs."""
    for k in range(256):
        pairs = ((k, 0x80FF), (k << 8 | 0x5A, -3), (k * 257, 0xC3A5), (-k, 0x7FFF),
                 (k << 8, (255 - k) << 8 | k))
        for a, b in ((golden.s16(a), golden.s16(b)) for a, b in pairs):
            assert h[1].call("mul16s", a, b).dehl == a * b, (a, b)
        x = golden.s16(k << 8 | (255 - k))
        assert h[1].call("sq16", x).dehl == x * x


def test_mul16s_uses_no_static_ram(h):
    """Re-entrant: the RAM scratch of the old routine (m_a .. m_t) is never written."""
    h[1].poke("m_a", bytes(range(0x40, 0x4A)))
    for a, b in ((12345, -321), (-32768, -32768), (0x7FFF, -1)):
        assert h[1].call("mul16s", a, b).dehl == a * b
        assert h[1].call("sq16", a).dehl == a * a
    assert h[1].peek("m_a", 10) == bytes(range(0x40, 0x4A))


ROUND32 = [2**31 - 1, -(2**31), 0x7FFF8000, 0x7FFFC000, 0x7FFFFF80, -0x8000, 0x3FFFC000, 0, 1, -1,
           0xFF, -0x100, 0x7FFF, 0x8000, -0x8001, 0xFFFF, 0x10000, 0x00FFFF00, 0x7FFFFFFF - 0xFF]


def _round_edges():
    """For every n: the saturation thresholds +-(2^(15+n)) -+ 2^(n-1) and their neighbours,
    and the values whose rounding carries through whole bytes."""
    out = set(ROUND32)
    for n in (8, 10, 11, 12, 13, 14, 15, 16):
        for base in ((32767 << n) + (1 << (n - 1)), (-32768 << n) - (1 << (n - 1))):
            out.update(base + d for d in (-2, -1, 0, 1, 2))
        for top in (0, 0xFF, 0x7F, 0x80, 0xFFFF, 0x7FFF):
            out.add((top << 16 | 0xFFFF) - (1 << (n - 1)) + 1)
    return sorted(x for x in out if -(2**31) <= x < 2**31)


ROUND_EDGES = _round_edges()


@settings(max_examples=150, deadline=None)
@given(st.one_of(s32, st.sampled_from(ROUND_EDGES),
                 st.integers(-(2**24), 2**24), st.integers(-(2**30), 2**30)))
def test_rounding_shifts(h, x):
    u = x & 0xFFFFFFFF
    for n in (8, 10, 11, 12, 13, 14, 15, 16):
        name = f"rnd{n}"
        got = golden.s16(h[1].call(name, u & 0xFFFF, u >> 16).hl)
        assert got == golden.rnd16s(x, n), name


def test_rounding_shifts_every_edge(h):
    for x in ROUND_EDGES:
        u = x & 0xFFFFFFFF
        for n in (8, 10, 11, 12, 13, 14, 15, 16):
            got = golden.s16(h[1].call(f"rnd{n}", u & 0xFFFF, u >> 16).hl)
            assert got == golden.rnd16s(x, n), (n, x)


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.integers(0, 65535),
                 st.sampled_from([0, 1, 15, 16, 17, 0x3FFF, 0x4000, 0x4001, 0x7FFF, 0x8000,
                                  0xBFFF, 0xC000, 0xC001, 0xFFFF, 0x00FF, 0xFF00])))
def test_sin_cos(h, a):
    assert golden.s16(h[1].call("sin16", a).hl) == golden.sin16(a)
    assert golden.s16(h[1].call("cos16", a).hl) == golden.cos16(a)
    assert abs(golden.sin16(a) / 32768 - math.sin(a * 2 * math.pi / 65536)) < 4e-5


def test_sin_cos_every_fraction_and_quadrant_edge(h):
    """All 16 interpolation fractions in each quadrant, at both ends of the quarter wave."""
    for q in range(4):
        for i in (0, 1, 2, 511, 512, 1021, 1022, 1023):
            for f in range(16):
                a = q << 14 | i << 4 | f
                assert golden.s16(h[1].call("sin16", a).hl) == golden.sin16(a), a
                assert golden.s16(h[1].call("cos16", a).hl) == golden.cos16(a), a


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_whole_tick_equals_golden(h, seed, edge):
    s = domain.draw(np.random.default_rng(seed), edge=edge)
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    for n in (1, 2, 3):
        dac = h[n].tick(s.inp, s.params, {k: counts[k - 1] for k in (1, 2, 3) if k != n})
        g = golden.tick(n, s.inp, s.params, C)
        tr = h[n].trace()
        assert (tr.x, tr.part, tr.f, tr.tau32, tr.counts) == (g.x, g.part, g.f, g.tau32,
                                                              g.counts)
        assert (tr.base, tr.kc, tr.bc) == (g.base, g.kc, g.bc)  # the local loop's base
        if n == golden.STIFF_AXIS:  # the axis that computes the stiffness share
            assert tr.e == g.e
        assert dac == g.dac


def test_edges_zero_extension_wrap_and_rim(h):
    rng = np.random.default_rng(7)
    s = domain.draw(rng, edge=True)
    for th, ph, rho in ((0xFFFF, 0, 0), (0, 0x4000, 1), (0x8000, 0xC000, 32767),
                        (0x4000, 0x3FFF, 18022)):
        s.inp = golden.TickInputs(th, ph, rho, -300, 0)
        # a hill whose rim passes exactly through the end point
        x = np.array(golden.tick(3, s.inp, s.params, C).x) * 2.0**-29
        iota, gain = domain.hill_counts(0.25, 40.0)
        r_eff = 1 / math.sqrt(iota / 64)
        s.params.obs_c = (tuple(int(round(v * 2**14)) for v in x - [r_eff, 0, 0]),
                          s.params.obs_c[1])
        s.params.obs_iota = (iota, s.params.obs_iota[1])
        s.params.obs_gain = (gain, s.params.obs_gain[1])
        s.params.flags = 7
        for n in (1, 2, 3):
            others = {k: (th, ph, rho)[k - 1] for k in (1, 2, 3) if k != n}
            assert h[n].tick(s.inp, s.params, others) == golden.tick(n, s.inp, s.params, C).dac


def test_saturation_rate_and_torque_limits(h):
    s = domain.draw(np.random.default_rng(3))
    s.params.k_diag = (16000, 16000, 16000)
    s.params.force = (5000, -5000, 5000)
    for tl, rl, prev in ((2047, 4095, 0), (300, 4095, 0), (2047, 10, 1000), (0, 0, 0),
                         (-5, -5, -2047)):
        s.params.torque_limit, s.params.rate_limit = tl, rl
        s.inp.prev = prev
        for n in (1, 2, 3):
            counts = (s.inp.th, s.inp.ph, s.inp.rho)
            dac = h[n].tick(s.inp, s.params, {k: counts[k - 1] for k in (1, 2, 3) if k != n})
            g = golden.tick(n, s.inp, s.params, C)
            assert dac == g.dac
            assert abs(g.counts) <= max(0, tl)
            if abs(prev) <= max(0, tl):
                assert abs(g.counts - prev) <= max(0, rl)


def test_golden_vs_float_within_the_derived_bound():
    """Every sample's error within the bound at its own magnitudes (its extension, K, forces,
    hills, damping and speed: error_bound.sample_bound_lsb), and that within the domain's."""
    rng = np.random.default_rng(11)
    errs: dict[int, list[float]] = {1: [], 2: [], 3: []}
    for i in range(2000):
        s = domain.draw(rng, edge=(i % 5 == 0))
        for n in (1, 2, 3):
            err = abs(golden.tick(n, s.inp, s.params, C).counts - float_counts(n, s, C))
            errs[n].append(err)
            assert err <= sample_bound_lsb(n, s, 25) <= bound_lsb(n), (i, n, err)
    for n in (1, 2, 3):
        assert max(errs[n]) <= bound_lsb(n)
        # The project's target is 2 LSB at the stiffest K; it holds at the 99th percentile.
        # The tails exceed it near steep small hills (impctl accuracy reports the maxima).
        assert np.percentile(errs[n], 99) <= 1.2


def test_parameter_updates_are_atomic_whatever_the_frame_timing():
    """Two complete parameter sets A and B alternate; their records arrive at random times
    within ticks (mid-law included) and are committed at random times, on the three boards
    sharing the force over the bus. Every tick's output must be that of A or of B, never of a
    mixture (and never a mixture across the axes: each axis's partial is of the same set)."""
    from impctl.emulator.harness import BoardsOnBus

    rng = np.random.default_rng(5)
    sa = domain.draw(rng)
    sa.inp.dq = 0  # the encoders stand still: every tick sees the same inputs
    sb = domain.draw(rng)
    sb.inp = sa.inp
    for s in (sa, sb):  # both re-arm the axes, which start in their safe state; both inside
        s.params = domain.fit_to(s.params, domain.render_limits(FW.rate_hz))  # the limits
        s.params.flags |= FLAG_ARM
    sets = {"A": sa.params, "B": sb.params}
    expect = {k: tuple(golden.tick(n, sa.inp, p, C).counts for n in (1, 2, 3))
              for k, p in sets.items()}
    assert expect["A"] != expect["B"]
    h = BoardsOnBus(FW)
    h.run_until(h.period_t // 2)
    h.set_encoders((sa.inp.th, sa.inp.ph, sa.inp.rho))
    budget = h.period_t
    sym = FW.image.symbols
    seen = []
    enc = Encoder()
    for k in range(24):
        name = "AB"[k % 2]
        t0 = h.t
        *records, commit_frame = enc.frames(sets[name])
        for msg in records:
            h.send([msg], at_t=t0 + int(rng.integers(0, budget)))
        h.send([commit_frame], at_t=t0 + budget + int(rng.integers(0, budget)))
        h.run_until(t0 + 2 * budget)
        seen.append(tuple(golden.s16(int.from_bytes(h.peek(n, "v_counts"), "little"))
                          for n in (1, 2, 3)))
    # the first period ran on the safe set, before the first commit re-armed the axes
    assert set(seen[1:]) <= {expect["A"], expect["B"]}
    assert {expect["A"], expect["B"]} <= set(seen)
    for n in (1, 2, 3):
        assert h.peek(n, "overruns", 1)[0] == 0 and h.peek(n, "safe", 1)[0] == 0
        assert h.peek(n, "commits", 1)[0] == 24
    assert sym["set_a"] >> 8 == (sym["set_c"] + 59) >> 8  # set_crc steps through one page


def test_docs_table_is_rendered_from_the_formats():
    from pathlib import Path

    from impctl.firmware.formats import table_markdown

    doc = (Path(__file__).parents[1] / "docs" / "fixed-point.md").read_text()
    inside = doc.split("<!-- formats-table:begin -->\n")[1].split("\n<!-- formats-table:end -->")[0]
    assert inside == table_markdown()


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), st.integers(0, 0xFFFF))
def test_sin17_and_cos17_equal_golden(h, a, b):
    """The unrounded interpolations behind cos(phi) cos(theta) and cos(phi) sin(theta) (their
    rounded half sums are checked through X in the whole-tick test)."""
    def a_hl(r):  # A:HL as a signed 24-bit value (A is the top byte of AF)
        v = ((r.af >> 8) << 16) | r.hl
        return v - (1 << 24) if v & 0x800000 else v

    assert a_hl(h[1].call("sin17", a)) == golden.sin17(a)
    assert a_hl(h[1].call("cos17", b)) == golden.cos17(b)


def test_the_inline_32_bit_sums_saturate_toward_the_true_sign(h):
    """``add32_ovf``, which ACC32 and PROD_POP call on an overflowed sum: a sum that wrapped
    negative was a positive overflow (to 7FFFFFFFh), one that wrapped positive a negative one
    (to 80000000h)."""
    for wrapped, want in ((0x8000_0001, 2**31 - 1), (0xFFFF_FFFF, 2**31 - 1),
                          (0x7FFF_FFFF, -(2**31)), (0x0000_0000, -(2**31))):
        r = h[1].call("add32_ovf", wrapped & 0xFFFF, wrapped >> 16)
        assert r.dehl == want
