"""The fast local loop (local.asm): its corrections ≡ golden.correction bit for bit, the
coefficients the full law leaves it, the compare channel's schedule, and the loop on a board."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from impctl.emulator.harness import AxisHarness
from impctl.firmware import golden
from impctl.firmware.build import cached
from impctl.protocol.paramset import ParamSet

s16 = st.integers(-32768, 32767)
u16 = st.integers(0, 65535)
DESIGNS = [(25, 8), (25, 4)]  # (50 Hz + 4 does not fit: its partial deadline comes too early)


def _boards() -> dict:
    return {(rate, n, axis): AxisHarness(cached("axis", rate, local_n=n), axis)
            for rate, n in DESIGNS for axis in (1, 2, 3)}


@pytest.fixture(scope="module")
def boards():
    """Boards whose local loop is driven by hand (their sample schedule poked)."""
    return _boards()


@pytest.fixture(scope="module")
def ticking():
    """Boards that run whole ticks, their schedule untouched."""
    return _boards()


def _u16(v: int) -> bytes:
    return (v & 0xFFFF).to_bytes(2, "little")


@settings(max_examples=120, deadline=None)
@given(design=st.sampled_from(DESIGNS), axis=st.sampled_from([1, 2, 3]),
       base=st.integers(-4096, 4096), q=u16, near=st.integers(-300, 300),
       window=st.one_of(st.integers(-150, 150), st.integers(-6000, 6000)),
       dq=st.one_of(st.integers(-600, 600), s16), kc=st.integers(-20000, 20000),
       bc=st.integers(-20000, 20000), prev=st.integers(-2047, 2047),
       rl=st.integers(0, 4095), tl=st.integers(0, 2047), age=st.integers(0, 40))
def test_a_correction_equals_golden(boards, design, axis, base, q, near, window, dq, kc, bc,
                                    prev, rl, tl, age):
    """isr_local from a base and a sample: the DAC write and its command are golden's."""
    rate, n = design
    h = boards[rate, n, axis]
    q_base, q_prev = (q - near) & 0xFFFF, (q - window) & 0xFFFF
    for name, v in (("l_base", base), ("l_q", q_base), ("l_dq", dq), ("l_kc", kc),
                    ("l_bc", bc), ("l_rl", rl), ("l_tl", tl), ("l_prev", q_prev),
                    ("prev_counts", prev), ("l_at", 0)):
        h.poke(name, _u16(v))
    h.poke("l_k", b"\x01")
    h.poke("l_age", bytes([age]))
    h.board.encoder = q
    writes = len(h.board.dac_history)
    h.call("isr_local")
    c = golden.AxisConstants(rate_hz=rate, local_n=n)
    p = ParamSet(rate_limit=rl, torque_limit=tl)
    want = golden.correction(golden.LocalBase(base, q_base, dq, kc, bc, min(255, age + 1)),
                             q, q_prev, prev, p, c)
    assert h.s16("l_counts") == want
    assert h.board.dac_history[-1][1] == golden.DAC_ZERO + want
    assert len(h.board.dac_history) == writes + 1  # one write, whole (never torn)
    assert int.from_bytes(h.peek("l_prev"), "little") == q  # the next window starts here


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.sampled_from(DESIGNS))
def test_the_full_law_leaves_the_golden_coefficients(ticking, seed, edge, design):
    """A whole tick of the local-loop build: its base and the coefficients kc and bc it leaves
    the loop are golden's (valley with its linear mask, damping, lever²). (Its write's limits
    run against the last correction's write: tests/test_law.py holds them, the same code.)"""
    import numpy as np
    from impctl.firmware import domain

    rate, n = design
    c = golden.AxisConstants(rate_hz=rate, local_n=n)
    s = domain.draw(np.random.default_rng(seed), edge=edge)
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    for axis in (1, 2, 3):
        h = ticking[rate, n, axis]
        h.tick(s.inp, s.params, {k: counts[k - 1] for k in (1, 2, 3) if k != axis})
        tr, g = h.trace(), golden.tick(axis, s.inp, s.params, c)
        assert (tr.base, tr.kc, tr.bc) == (g.base, g.kc, g.bc)


@pytest.mark.parametrize("local_n, held", [(8, True), (0, False)])
def test_the_rig_holds_a_stiffness_the_whole_law_alone_does_not(monkeypatch, local_n, held):
    """zwidth's rig trials (the command over the bus, free space and the wall) at 25 Hz,
    K = 2 000 N/m, b = 60 N·s/m: held with 8 corrections a tick, not by the whole law alone;
    never an overrun or the safe set."""
    from impctl.host.campaigns import zwidth
    from impctl.host.rig import scenario_runner

    fw = cached("axis", 25, local_n=local_n)
    run_rig = scenario_runner.run_rig
    monkeypatch.setattr(scenario_runner, "run_rig",
                        lambda sc, **kw: run_rig(sc, firmware=fw, **kw))
    for case in ("free", "wall"):
        t = zwidth.run_trial("rig", 25, case, 2000.0, 60.0)
        assert t.via_bus
        assert t.held is held, (case, t)
        if held:
            assert t.overruns == 0 and not t.safe


def test_accuracy_checks_every_correction_against_golden_and_the_float_law():
    """impctl accuracy at the local loop's design: each sample's tick and one correction of it
    per axis, firmware ≡ golden bit for bit, the corrections' error against the float
    two-rate law reported beside the full law's."""
    from impctl.host.campaigns import fixedpoint

    r = fixedpoint.accuracy(40, seed=3, rate_hz=25, workers=1)
    assert r["mismatches_vs_golden"] == 0 and r["local_n"] == 8
    assert [a["axis"] for a in r["corrections"]] == [1, 2, 3]
    assert all(0 < a["max_err_lsb"] < 10 for a in r["corrections"])
    assert "corrections" not in fixedpoint.accuracy(10, seed=3, rate_hz=50, workers=1)


def test_a_stiff_contact_presses_as_the_float_law_does(capsys):
    """impctl run contact at 25 Hz (the local loop) with K = 3 000 N/m normal to the wall:
    the rig presses within 2 % of the float two-rate law on the same plant (both ~5.7 % below
    K·penetration: the wall's stiffness is in series), the golden twin is the rig to the bit;
    an error clamp that would pull past 190 N is refused, naming the clamp."""
    import json

    from impctl.host.cli import main

    args = ["run", "contact", "--rate", "25", "--stiffness", "3000,400,400", "--damping", "60"]
    assert main([*args, "--error-limit", "0.023", "--duration", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["force_error_vs_float"] < 0.02 and r["max_deviation_from_golden_m"] == 0.0
    assert r["contact_force_n"] < r["expected_force_n"] and r["overruns"] == 0
    assert main([*args, "--error-limit", "0.1"]) == 2
    assert "error limit: 0.1 m with a row of |K| of 3000 N/m pulls 299.9 N" in \
        capsys.readouterr().err


def test_the_fuzzer_finds_the_local_loop_build_equal_to_golden():
    """impctl fuzz --rate 25: random, mutated and replayed frames to a board of the local
    loop's design, checked after every one against the golden models (its correction at the
    edge delays the tick's start: the partials are kept clear of that too)."""
    from impctl.host.campaigns.fuzz import Fuzzer

    r = Fuzzer(seed=5, rate_hz=25).run(2000)
    assert r["crashes"] == 0 and r["accepted_invalid"] == 0
    assert r["mismatches_vs_golden"] == 0 and r["partials_taken"] > 0


def test_the_deadline_reserve_holds_the_loops_longest_work():
    """safety.LOCAL_COEF_T and LOCAL_ISR_T, which the partial deadline keeps room for, bound
    what local_coef and isr_local take at their longest: a full K (every off-diagonal entry)
    with no component of the error clamped, on each axis (T-states exact, called whole)."""
    import numpy as np
    from impctl.firmware import domain
    from impctl.firmware.safety import LOCAL_COEF_T, LOCAL_ISR_T

    fw = cached("axis", 25)
    s = domain.draw(np.random.default_rng(1))
    x = golden.tick(3, s.inp, s.params, golden.AxisConstants(rate_hz=25)).x
    s.params.x0 = tuple(round(v / 2**15) for v in x)  # X0 at X: nothing clamped
    s.params.k_diag, s.params.k_off, s.params.elim = (8000,) * 3, (-3000, 2000, -1500), 700
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    longest = 0
    for axis in (1, 2, 3):
        h = AxisHarness(fw, axis)
        h.tick(s.inp, s.params, {k: counts[k - 1] for k in (1, 2, 3) if k != axis})
        assert golden.linear_mask(h.trace().x, s.params) == (1, 1, 1)
        coef = h.call("local_coef", ix=int.from_bytes(h.peek("p_u"), "little")).t
        longest = max(longest, coef)
        assert h.call("isr_local").t <= LOCAL_ISR_T
    assert 0.9 * LOCAL_COEF_T < longest <= LOCAL_COEF_T
