"""`impctl cycles` and the three-board harness: exact, deterministic T-state properties (no
timed assertions)."""

import dataclasses
import math

import numpy as np
import pytest
from impctl.emulator.board import Board, BoardConfig
from impctl.emulator.harness import BoardsOnBus
from impctl.firmware.build import cached
from impctl.host.campaigns import fixedpoint

FW = cached("axis", 25)

# A firmware shaped like the axis one: the timer ISR only raises a flag, the main loop runs the
# tick with interrupts on, so that a tick that outlasts the period queues the next request.
CHAINED = """
  org 0
  di
  ld sp, STACK_TOP
  ld a, VECTOR_PAGE
  ld i, a
  im 2
main:
  di
  ld a, (RAM_START)
  or a
  jr nz, work
  ei
  halt
  jr main
work:
  xor a
  ld (RAM_START), a
  ei
  ld b, 0
spin:
  djnz spin
  out (PORT_WDT), a
  out (PORT_TICK_DONE), a
  jr main
isr:
  push af
  ld a, 1
  ld (RAM_START), a
  pop af
  ei
  reti
  org VECTOR_PAGE * 256 + VEC_TIMER
  dw isr
"""


@pytest.mark.parametrize("core", ["z80", "z80-python"])
def test_back_to_back_ticks_count_their_own_work_only(assemble, core):
    # ~3.4 kT of work per tick at 2 kHz (budget 1000 T): every tick overruns and the next runs
    # straight after it. Each tick's busy time starts where the previous one ended, so the
    # chained ticks tile the time exactly, and none is counted from a request it waited on.
    board = Board(assemble(CHAINED), BoardConfig(core=core, rate_hz=2000, watchdog_periods=100))
    board.run_ticks(30)
    done = [t for t in board.ticks if t.done_t is not None]
    assert len(done) >= 5 and board.overruns > 0
    chained = done[1:]
    assert all(t.start_t == prev.done_t for prev, t in zip(done, chained, strict=False))
    assert sum(t.busy_t for t in chained) == chained[-1].done_t - chained[0].start_t
    assert all(3300 < t.busy_t < 4000 for t in done)


def _worst_harness(period_t: int) -> tuple[BoardsOnBus, list]:
    s = fixedpoint.workload("worst", np.random.default_rng(0))
    h = BoardsOnBus(FW, period_t=period_t, hb_offset_t=40_000)
    h.run_until(h.period_t // 2)
    h.set_params(s.params)
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    h.run_ticks(4, lambda k, e: h.set_encoders(tuple((c + 3 * k) & 0xFFFF for c in counts)))
    busy = [[t.busy_t for t in b.ticks] for b in h.boards.values()]
    return h, busy


def test_a_longer_timer_period_leaves_each_tick_exactly_as_it_was():
    # The measurement of a rate that does not fit stretches the period: exact only if that
    # changes nothing within a tick.
    h1, busy1 = _worst_harness(80_000)
    h2, busy2 = _worst_harness(240_000)
    assert busy1 == busy2 and all(len(b) == 4 and None not in b for b in busy1)
    assert [b.dac_history[-1][1] for b in h1.boards.values()] == \
        [b.dac_history[-1][1] for b in h2.boards.values()]
    assert h1.late_deliveries == h2.late_deliveries == 0


def test_the_lockstep_is_exact_whatever_the_step():
    # Any step at or below the exact lookahead gives the same T-states; frames are never late.
    _, exact = _worst_harness(80_000)
    h = BoardsOnBus(FW, slice_t=16, hb_offset_t=40_000)
    s = fixedpoint.workload("worst", np.random.default_rng(0))
    h.run_until(h.period_t // 2)
    h.set_params(s.params)
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    h.run_ticks(4, lambda k, e: h.set_encoders(tuple((c + 3 * k) & 0xFFFF for c in counts)))
    assert [[t.busy_t for t in b.ticks] for b in h.boards.values()] == exact
    assert h.late_deliveries == 0


def test_one_tick_of_the_three_boards_is_deterministic_and_complete():
    h = BoardsOnBus(FW, period_t=8 * round(2_000_000 / FW.rate_hz))
    s = fixedpoint.workload("typical", np.random.default_rng(3))
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    a = h.tick(counts, dq=s.inp.dq, prev=s.inp.prev, params=s.params)
    b = h.tick(counts, dq=(s.inp.dq,) * 3, prev=s.inp.prev, params=s.params)
    assert a == b and all(0 <= v < 4096 for v in a)
    assert all(len(brd.ticks) == 2 and brd.ticks[-1].done_t is not None
               for brd in h.boards.values())
    assert h.late_deliveries == 0 and all(brd.overruns == 0 for brd in h.boards.values())


KEYS = {"clock_hz", "rate_hz", "budget_t", "core", "workloads", "axes", "worst_busy_t",
        "max_rate_hz", "worst_with_command_busy_t", "max_rate_hz_with_command", "fits",
        "over_by_t", "over_by_pct", "highest_rate_hz", "command_at_t", "late_deliveries"}
AXIS_KEYS = {"axis", "busy_t", "utilization", "overruns", "ticks_overrun", "fits", "over_by_t",
             "measured_period_t"}


@pytest.fixture(scope="module")
def at_25():
    return fixedpoint.cycles(25, 4)


@pytest.fixture(scope="module")
def at_100():
    return fixedpoint.cycles(100, 4)


def _check_report(r):
    assert set(r) >= KEYS
    assert set(r["workloads"]) == set(fixedpoint.WORKLOADS)
    assert r["axes"] == r["workloads"]["worst"]
    assert r["budget_t"] == round(2_000_000 / r["rate_hz"])
    assert r["late_deliveries"] == 0
    for axes in r["workloads"].values():
        assert [a["axis"] for a in axes] == [1, 2, 3]
        for a in axes:
            assert set(a) >= AXIS_KEYS
            worst = a["busy_t"]["max"]
            assert 0 < a["busy_t"]["min"] <= worst
            assert a["over_by_t"] == max(0, worst - r["budget_t"])
            assert a["fits"] == (a["overruns"] == 0 and not a.get("safe_at_rate")
                                 and worst <= r["budget_t"])
            assert a["measured_period_t"] % r["budget_t"] == 0
        stretched = {a["measured_period_t"] != r["budget_t"] for a in axes}
        # measured again in a stretched period: a tick that overran at the rate, or ended on
        # the safe set there (after an overrun in the warm-up)
        assert stretched == {any(a["overruns"] or a.get("safe_at_rate") for a in axes)}
        assert "routines" in axes[1] and axes[1]["routines"]["tick"] > 0
    for a in r["workloads"]["worst+command"]:
        assert a["command_frames_in_tick"] == 1  # a record or a COMMIT, in every measured tick
        if a["fits"]:  # the set before the warm-up, then two one-record sets (commands are
            # accepted between ticks: where the ticks overrun, none is)
            assert a.get("commits", 3) == 3
    longest = max(r["worst_busy_t"], r["worst_with_command_busy_t"])
    assert r["highest_rate_hz"] == math.floor(r["clock_hz"] / longest)
    # the command path: the latest end of a worst or worst+command tick (halts included, so
    # never before its busy time is over), the gap after it and the longest step's guard
    from impctl.firmware.safety import CMD_STEP_T

    ends = [a["tick_end_t"] for wl in ("worst", "worst+command") for a in r["workloads"][wl]]
    assert r["tick_end_t"] == max(ends) >= longest
    assert r["command_gap_t"] == r["budget_t"] - r["tick_end_t"]
    assert r["command_step_t"] == CMD_STEP_T
    # the firmware's guard: TICK_16T - ceil(CMD_STEP_T / 16), in 16-T units
    deadline = 16 * (r["budget_t"] // 16 - (CMD_STEP_T + 15) // 16)
    assert r["command_deadline_t"] == deadline == fixedpoint.step_deadline_t(r["budget_t"])
    assert r["command_step_fits"] == (r["tick_end_t"] < deadline)
    top = r["highest_rate_hz_with_command_step"]
    period = round(r["clock_hz"] / top)
    assert r["tick_end_t"] < fixedpoint.step_deadline_t(period)
    assert r["tick_end_t"] >= fixedpoint.step_deadline_t(round(r["clock_hz"] / (top + 1)))
    assert "command steps between ticks" in fixedpoint.format_cycles(r)
    assert r["over_by_t"] == max(0, longest - r["budget_t"])
    assert r["fits"] == all(a["fits"] for wl in fixedpoint.REPORTED
                            for a in r["workloads"][wl])


def test_report_at_a_fitting_rate(at_25):
    _check_report(at_25)
    assert at_25["rate_hz"] == 25 and at_25["budget_t"] == 80_000
    assert at_25["command_step_fits"]


def test_report_at_a_rate_that_does_not_fit(at_100):
    r = at_100
    _check_report(r)
    assert not r["fits"] and r["over_by_t"] > 0 and r["highest_rate_hz"] < 100
    assert not r["command_step_fits"] and r["highest_rate_hz_with_command_step"] < \
        r["highest_rate_hz"]
    assert "does not fit" in fixedpoint.format_cycles(r)
    for a in r["workloads"]["worst"]:
        # at the rate each axis overran, or runs on the (lighter) safe set an overrun in the
        # warm-up put it on
        assert (a["overruns"] > 0 or a["safe_at_rate"]) and not a["fits"]
        if not a["faults"]:
            # the true work of a tick, beyond the period
            assert a["busy_t"]["min"] > r["budget_t"] and a["ticks_measured"] == r["ticks"]
            assert a["ticks_overrun"] > 0 or a["safe_at_rate"]


def test_the_same_rom_gives_the_same_ticks_whether_its_rate_fits_or_not():
    # The 25 Hz ROM relabelled 100 Hz: the ticks do not fit, are measured stretched, and are
    # the 25 Hz ticks but for where the heartbeat lands (a quarter instead of half a period in).
    # The ROM without the local loop: the loop's samples are scheduled in its own period.
    whole = cached("axis", 25, local_n=0)
    at_25 = fixedpoint.cycles(25, 4, fw=whole)
    r = fixedpoint.cycles(100, 4, fw=dataclasses.replace(whole, rate_hz=100, local_n=0))
    assert not r["fits"]
    for wl in ("worst", "idle"):
        for a, b in zip(r["workloads"][wl], at_25["workloads"][wl], strict=True):
            # (an axis may overrun only in the warm-up: on its safe set then, it keeps up)
            assert not a["fits"] and b["overruns"] == 0
            assert abs(a["busy_t"]["max"] - b["busy_t"]["max"]) <= 2000
            assert abs(a["busy_t"]["median"] - b["busy_t"]["median"]) <= 2000


def _variant(tmp_path, extra_nops: int):
    """The project's axis firmware with ``extra_nops`` NOPs at the end of every tick (after
    the DAC write and the status frame): a user's own firmware, written beside the tests —
    the map copied, and its own tick.asm beside it, which an INCLUDE finds before ours."""
    from impctl.firmware.build import FIRMWARE_DIR

    src = (FIRMWARE_DIR / "tick.asm").read_text()
    end = "        out (PORT_WDT), a\n        ret\n"
    assert src.count(end) == 1
    src = src.replace(end, f"        out (PORT_WDT), a\n        REPT {extra_nops}\n        nop\n"
                           "        ENDM\n        ret\n")
    (tmp_path / "tick.asm").write_text(src)
    path = tmp_path / "mine.asm"
    path.write_text((FIRMWARE_DIR / "axis.asm").read_text())  # the other INCLUDEs (law.asm,
    return path                                               # impctl.inc …): the include path


def test_a_users_own_firmware_is_measured_to_the_t_state(tmp_path, capsys):
    import json

    from impctl.firmware.build import user_firmware
    from impctl.host.cli import main

    mine = _variant(tmp_path, 100)
    ours = fixedpoint.cycles(50, 3)
    theirs = fixedpoint.cycles(50, 3, fw=user_firmware(mine, 50))
    for wl in ("worst", "idle"):
        for a, b in zip(ours["workloads"][wl], theirs["workloads"][wl], strict=True):
            assert b["busy_t"]["max"] - a["busy_t"]["max"] == 400  # 100 NOPs, 4 T each
    assert main(["cycles", "--firmware", str(mine), "--ticks", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["firmware"] == str(mine) and r["fits"]


def test_a_users_firmware_that_does_not_assemble_is_refused_naming_file_and_line(tmp_path,
                                                                                 capsys):
    from impctl.host.cli import main

    bad = tmp_path / "bad.asm"
    bad.write_text('        INCLUDE "impctl.inc"\n        ld a, (nowhere)\n')
    assert main(["cycles", "--firmware", str(bad)]) == 2
    assert f"{bad}:2: undefined symbol 'nowhere'" in capsys.readouterr().err
    assert main(["run", "figure3", "--firmware", str(tmp_path / "absent.asm")]) == 2
    assert "absent.asm: no such firmware source" in capsys.readouterr().err
    assert main(["run", "compare", "--firmware", str(bad)]) == 2


def test_a_users_own_firmware_runs_a_scenario_on_the_rig(tmp_path, capsys):
    import json

    from impctl.host.cli import main

    mine = _variant(tmp_path, 100)  # the same law, 400 T later done: the same arm motion
    assert main(["run", "figure3", "--firmware", str(mine), "--duration", "0.5", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["firmware"] == str(mine) and r["overruns"] == 0
    assert r["max_deviation_from_golden_m"] < 1e-3
