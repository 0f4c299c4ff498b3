"""hill.asm's `obstacle` on the axis firmware ≡ golden.obstacle_force, bit for bit: inside the
hill (both |d|² ranges), on its rim, outside it, with ι and gain anywhere in s16 (accepted or
not), X anywhere in s32; v_f32 and v_part pre-loaded: inside the hill both are overwritten with
the force and its rounded share of F, outside both are left alone."""

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from impctl.emulator.harness import AxisHarness
from impctl.firmware import golden
from impctl.firmware.acceptance import LIMITS
from impctl.firmware.build import cached

FW = cached("axis", 25)
S16 = st.integers(-32768, 32767)
S32 = st.integers(-(2**31), 2**31 - 1)
IOTA = st.one_of(st.integers(LIMITS["IOTA_MIN"], LIMITS["IOTA_MAX"]),
                 st.sampled_from([-32768, -1, 0, 1, 2, 100, 255, 256, 257, 17778, 17779, 32767]),
                 S16)
GAIN = st.one_of(st.integers(0, LIMITS["GAIN"]),
                 st.sampled_from([-32768, -1, 0, 1, LIMITS["GAIN"], 16384, 32767]), S16)
ACC = st.one_of(st.just(0), S32, st.sampled_from([2**31 - 1, -(2**31), 2**30, -(2**30)]))


@pytest.fixture(scope="module")
def h():
    return AxisHarness(FW, 2)


def _s32(v: int) -> bytes:
    return (v & 0xFFFFFFFF).to_bytes(4, "little")


PART_BEFORE = (0x1357, -0x2468, 0x0ACE)
"""v_part before `obstacle`: left alone outside the hill."""


def run(h, x, c, iota, gain, acc):
    """v_f32 after `obstacle` with v_x = x, v_f32 = acc, v_part = PART_BEFORE and the record
    (c, iota, gain); checks v_part against v_f32 (its rounded share inside, untouched
    outside)."""
    h.poke("v_x", b"".join(_s32(v) for v in x))
    h.poke("v_f32", b"".join(_s32(v) for v in acc))
    h.poke("v_part", b"".join((v & 0xFFFF).to_bytes(2, "little") for v in PART_BEFORE))
    rec = b"".join((v & 0xFFFF).to_bytes(2, "little") for v in (*c, iota, gain))
    h.poke("set_a", rec)
    ix = 0x5A5A
    r = h.call("obstacle", h.sym["set_a"], 0x1234, ix)
    assert h.peek("set_a", len(rec)) == rec  # the record is read only
    got = [h.s32("v_f32", 4 * j) for j in range(3)]
    part = tuple(h.s16("v_part", 2 * j) for j in range(3))
    if part != PART_BEFORE or got != list(acc):
        assert part == tuple(golden.rnd16s(v, 15) for v in got)
    return got, r


def check(h, x, c, iota, gain, acc=(0, 0, 0)):
    """`obstacle` against golden: inside the hill v_f32 is the force; outside (a zero force)
    v_f32 keeps ``acc``."""
    got, _ = run(h, x, c, iota, gain, acc)
    force = golden.obstacle_force(list(x), tuple(c), iota, gain)
    assert got == force or (force == [0, 0, 0] and got == list(acc))
    return force


@st.composite
def near_x(draw, lo: float = 0.0, hi: float = 0.5):
    """A centre and an end point at a distance in [lo, hi) m from it (2^-29 m resolution)."""
    c = [draw(S16) for _ in range(3)]
    r = draw(st.floats(lo, hi, exclude_max=True))
    v = [draw(st.floats(-1.0, 1.0)) for _ in range(3)]
    n = math.sqrt(sum(a * a for a in v)) or 1.0
    jitter = [draw(st.integers(-(1 << 14), 1 << 14)) for _ in range(3)]
    x = [golden.sat32((c[j] << 15) + int(v[j] / n * r * 2**29) + jitter[j]) for j in range(3)]
    return x, c


@settings(max_examples=400, deadline=None)
@given(near_x(0.0, 0.25), IOTA, GAIN, st.tuples(ACC, ACC, ACC))
def test_inside_near_range(h, xc, iota, gain, acc):
    check(h, *xc, iota, gain, acc)


@settings(max_examples=400, deadline=None)
@given(near_x(0.25, 0.5), st.one_of(st.integers(1, 300), IOTA), GAIN, st.tuples(ACC, ACC, ACC))
def test_inside_far_range(h, xc, iota, gain, acc):
    check(h, *xc, iota, gain, acc)


@settings(max_examples=500, deadline=None)
@given(near_x(0.0, 0.5), st.floats(0.0, 1.0), GAIN, st.tuples(ACC, ACC, ACC))
def test_inside_a_hill_that_reaches_x(h, xc, f, gain, acc):
    """ι of a hill whose radius R lies between |X - c| and 0.5 m: the force is (mostly) not
    zero, in both |d|² ranges, and ι spans the accepted range and below."""
    x, c = xc
    r = math.sqrt(sum(((x[j] - (c[j] << 15)) * 2.0**-29) ** 2 for j in range(3)))
    radius = min(0.5, r + (0.5 - r) * f) or 0.5
    iota = max(1, min(32767, int(64.0 / radius**2)))
    check(h, x, c, iota, gain, acc)


@settings(max_examples=300, deadline=None)
@given(near_x(0.0, 0.25), st.integers(0, 2), st.sampled_from([-1, 1]), IOTA, GAIN,
       st.tuples(ACC, ACC, ACC))
def test_one_axis_at_half_a_metre(h, xc, j, sign, iota, gain, acc):
    """X_j - c_j at and around ±0.5 m (± a few rounding steps): the early exit, the rnd13
    saturation at +2^15 and the -2^15 offset whose square is 2^30."""
    x, c = xc
    x[j] = golden.sat32((c[j] << 15) + sign * (1 << 28) + (x[j] - (c[j] << 15)) % 12289 - 6144)
    check(h, x, c, iota, gain, acc)


@settings(max_examples=300, deadline=None)
@given(st.tuples(S32, S32, S32), st.tuples(S16, S16, S16), IOTA, GAIN, st.tuples(ACC, ACC, ACC))
def test_anywhere(h, x, c, iota, gain, acc):
    check(h, list(x), c, iota, gain, acc)


@settings(max_examples=300, deadline=None)
@given(near_x(0.0, 0.5), st.floats(0.06, 0.5), GAIN, st.tuples(ACC, ACC, ACC))
def test_rim(h, xc, radius, gain, acc):
    """ι such that |d|² ι is within a count or two of 1: the u >= 32767 boundary."""
    x, c = xc
    d = [golden.rnd16s(x[j] - (c[j] << 15), 13) for j in range(3)]
    d2 = sum(v * v for v in d)
    if d2 == 0:
        return
    d2_16 = golden.rnd16s(d2, 13) if d2 < 1 << 28 else golden.rnd16s(d2, 15)
    full = (1 << 25) if d2 < 1 << 28 else (1 << 23)
    for iota in {max(1, full // max(1, d2_16) + k) for k in (-2, -1, 0, 1)}:
        if iota <= 32767:
            check(h, x, c, iota, gain, acc)


@example(xc=([0, 0, 0], [0, 0, 0]), iota=256, gain=32767)
@example(xc=([0, 0, 0], [0, 0, 0]), iota=0, gain=-32768)
@settings(max_examples=200, deadline=None)
@given(near_x(0.0, 0.5), IOTA, st.sampled_from([-32768, -32767, 32767, 16385, -16385]))
def test_saturation_of_s_and_of_the_force(h, xc, iota, gain):
    """Large |gain|: s saturates to s16, s d << 3 to s32 (v_f32 pre-loaded anyhow)."""
    for acc in ((0, 0, 0), (2**31 - 1, -(2**31), 2**31 - 1), (-(2**31), 2**31 - 1, 12345)):
        check(h, *xc, iota, gain, acc)


def test_outside_leaves_v_f32_and_ix_alone(h):
    acc = (123456789, -987654321, 5)
    for x, c in (([0, 0, 0], [0, 0, 32767]), ([1 << 28, 0, 0], [0, 0, 0]),
                 ([0, -(1 << 28) - 1, 0], [0, 0, 0]), ([2**31 - 1] * 3, [-32768] * 3),
                 ([0, 0, 3 << 27], [0, 0, 0])):
        force = check(h, x, c, 1000, 5000, acc)
        assert force == [0, 0, 0]
    got, _ = run(h, [0, 0, 1 << 20], [0, 0, 0], 1000, 5000, (0, 0, 0))
    assert any(got)


def test_hill_asm_leaves_ix_alone():
    """law_part keeps its parameter-set pointer in IX across `obstacle`: hill.asm never names
    IX (the math.asm routines it calls do not either; test_law's whole ticks cover the rest)."""
    from pathlib import Path

    src = Path(__file__).parents[1] / "firmware" / "hill.asm"
    code = [ln.split(";")[0].lower() for ln in src.read_text().splitlines()]
    assert not [ln for ln in code if "ix" in ln.replace(",", " ").split()
                or "(ix" in ln or "ixh" in ln or "ixl" in ln]


@pytest.mark.parametrize("off", [(1 << 28) - 1, (1 << 28) - 4096, (1 << 28) - 4097, 1 << 28,
                                 -(1 << 28), -(1 << 28) + 4095, -(1 << 28) + 4096, -(1 << 28) - 1])
@pytest.mark.parametrize("iota", [1, 100, 255, 256])
def test_offset_saturation_at_half_a_metre(h, off, iota):
    """rnd13 of an offset just below +0.5 m saturates to 32767 (and a small ι still sees it);
    -0.5 m rounds to -32768, whose square 2^30 is outside."""
    for j in range(3):
        c = [1000, -2000, 3000]
        x = [(c[k] << 15) + (off if k == j else 5 << 13) for k in range(3)]
        check(h, x, c, iota, 1000, (0, 0, 0))
        check(h, x, c, iota, -32768, (2**31 - 1, -(2**31), 0))
    x = [(1 << 28) - 1, 0, 0]
    assert any(golden.obstacle_force(x, (0, 0, 0), 100, 1000))
