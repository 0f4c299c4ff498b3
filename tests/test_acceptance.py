"""Command acceptance: the firmware's receive path ≡ its golden model, whole frames and whole
parameter sets; valid sets commit, everything else is rejected by reason; the fuzzer."""

import json

import can
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from impctl.emulator.board import Board, BoardConfig
from impctl.firmware import acceptance
from impctl.firmware.build import DEFAULT_RATE_HZ, cached
from impctl.firmware.golden import PARAM_RECORDS, ParamSet
from impctl.host.campaigns.fuzz import Fuzzer, _valid_sets, commands_done
from impctl.host.cli import main
from impctl.protocol import dbc
from impctl.protocol.codec import Encoder, crc8, params_from_command
from impctl.reference.scenarios import figure3

FW = cached("axis", DEFAULT_RATE_HZ)
BASE = dbc.message("CMD_X0").frame_id
COMMIT = dbc.message("COMMIT").frame_id
s16 = st.integers(-32768, 32767)


def param_sets():
    return st.builds(
        ParamSet, x0=st.tuples(s16, s16, s16), k_diag=st.tuples(s16, s16, s16),
        k_off=st.tuples(s16, s16, s16), b=s16, elim=s16, flags=st.integers(0, 0xFFFF),
        force=st.tuples(s16, s16, s16),
        obs_c=st.tuples(st.tuples(s16, s16, s16), st.tuples(s16, s16, s16)),
        obs_iota=st.tuples(s16, s16), obs_gain=st.tuples(s16, s16), rate_limit=s16,
        torque_limit=s16)


@settings(max_examples=300, deadline=None)
@given(param_sets())
def test_a_set_commits_exactly_when_it_is_within_the_limits(p):
    acc = acceptance.Acceptor()
    frames = Encoder().frames(p)
    outcomes = [acc.frame(m.arbitration_id, bytes(m.data)) for m in frames]
    ok = acceptance.within_limits(p.to_bytes())
    assert (outcomes[-1] == "commit") == ok
    assert bytes(acc.committed) == (p.to_bytes() if ok else bytes(60))


def test_every_command_the_codec_makes_is_accepted():
    for p in _valid_sets():
        acc = acceptance.Acceptor()
        frames = Encoder().frames(p)
        assert [acc.frame(m.arbitration_id, bytes(m.data)) for m in frames][-1] == "commit"
    # and a partial update names only the records that changed
    enc = Encoder()
    sc = figure3()
    a = params_from_command(sc.command_for(0.0, np.array([0.7, 0.0, 0.7])))
    b = params_from_command(sc.command_for(0.0, np.array([0.72, 0.0, 0.7])))
    acc = acceptance.Acceptor()
    for m in enc.frames(a) + enc.frames(b):
        acc.frame(m.arbitration_id, bytes(m.data))
    assert len(enc.frames(b)) == 1  # nothing changed: the COMMIT alone
    assert bytes(acc.committed) == b.to_bytes() and acc.commits == 2


def _board():
    board = Board(FW.rom, BoardConfig(node_id=2, rate_hz=FW.rate_hz))
    board.run_until(20_000)
    return board


def _firmware_state(board):
    sym = FW.image.symbols
    rd = board.read_ram
    fresh = rd(sym["fresh"], 1)[0]
    ptr = int.from_bytes(rd(sym["p_r" if fresh else "p_u"], 2), "little")
    return (rd(ptr, 60), int.from_bytes(rd(sym["last_seq"], 2), "little"),
            list(rd(sym["rej_counts"], len(acceptance.REASONS))), rd(sym["commits"], 1)[0])


frame_kinds = st.one_of(
    st.tuples(st.integers(0, 0x7FF), st.binary(min_size=0, max_size=8)),
    st.tuples(st.integers(BASE, COMMIT), st.binary(min_size=8, max_size=8)),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(frame_kinds, st.just("valid"), st.just("sealed_random")),
                min_size=1, max_size=12), st.integers(0, 2))
def test_firmware_receive_path_equals_the_golden_model(seq, which):
    import can

    board, acc, enc = _board(), acceptance.Acceptor(), Encoder()
    valid = _valid_sets()[which]
    for item in seq:
        if item == "valid":
            enc.seq = acc.last_seq or 0
            msgs = enc.frames(valid, full=True)
        elif item == "sealed_random":  # a well-sealed record of the pending set, any values
            k = int.from_bytes(bytes([len(seq)]), "little") % 10
            body = bytes(range(k, k + 6)) + bytes([(acc.last_seq or 0) % 15])
            msgs = [can.Message(arbitration_id=BASE + k, is_extended_id=False,
                                data=body + bytes([crc8(BASE + k, body)]))]
        else:
            can_id, data = item
            msgs = [can.Message(arbitration_id=can_id, data=data, is_extended_id=False)]
        for m in msgs:
            board.deliver(m)
            board.run_until(board.t + 8000)
            acc.frame(m.arbitration_id, bytes(m.data))
    commands_done(board, FW.image.symbols)
    got = _firmware_state(board)
    rej = [acc.rejected[r] for r in acceptance.REASONS]
    assert got == (bytes(acc.committed), acc.last_seq or 0, rej, acc.commits)
    assert board.faults == []


def test_fuzz_finds_no_crash_and_no_invalid_acceptance(capsys):
    r = Fuzzer(seed=3).run(2500)
    assert r["crashes"] == 0 and r["accepted_invalid"] == 0
    assert r["pc_outside_rom"] == 0 and r["stack_overflow"] == 0
    assert r["mismatches_vs_golden"] == 0
    assert all(n > 0 for n in r["rejected"].values()), r["rejected"]
    assert r["valid_sets_committed"] > 10
    # partial forces too: good, stale, of another set, corrupted, short and remote ones, each
    # taken or refused as codec.partial_taken says (checked after every one)
    assert r["by_kind"]["partial"] > 50 and r["partials_taken"] > 10
    assert main(["fuzz", "--frames", "50", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 50 and out["crashes"] == 0


def test_every_command_step_fits_the_guard_before_the_timer_edge():
    """cmd_step runs between ticks and never starts within CMD_STEP_T of the next timer edge:
    every step (a record, each of a hill record's two, each COMMIT stage) must take at most
    CMD_STEP_T, whatever the frame. T-states are exact: measured, not timed."""
    from impctl.emulator.profiler import Profiler
    from impctl.firmware.safety import CMD_STEP_T

    # the build without the local loop: a step's own T-states, no correction interrupting it
    fw = cached("axis", DEFAULT_RATE_HZ, local_n=0)
    board = Board(fw.rom, BoardConfig(node_id=2, rate_hz=5))  # long periods: steps never wait
    board.run_until(20_000)
    prof = Profiler(fw.routines, board.core)
    enc = Encoder()
    for p in _valid_sets():
        for msg in enc.frames(p, full=True):
            board.deliver(msg)
            board.run_until(board.t + 8000)
        commands_done(board, fw.image.symbols)
    rep = prof.report()["cmd_step"]
    # ten records, the two hills' second steps and four COMMIT stages
    assert rep["calls"] == 16 * len(_valid_sets())
    assert rep["max_t"] <= CMD_STEP_T
    assert board.read_ram(fw.image.symbols["commits"], 1)[0] == len(_valid_sets())


def test_a_hill_record_takes_two_steps_the_peak_check_in_the_second():
    """A hill's record: E2E and its field limits in one step, the peak-force check (two
    products) and the record taken in the next; every other record in one step."""
    from impctl.emulator.profiler import Profiler

    hill_records = {BASE + k for k, name in enumerate(PARAM_RECORDS) if name.endswith("_P")}
    enc = Encoder()
    for p in _valid_sets()[:2]:
        for msg in enc.frames(p, full=True)[:-1]:
            board = Board(FW.rom, BoardConfig(node_id=2, rate_hz=5))
            board.run_until(20_000)
            prof = Profiler(FW.routines, board.core)
            board.deliver(msg)
            board.run_until(board.t + 8000)
            commands_done(board, FW.image.symbols)
            rep = prof.report()
            two = msg.arbitration_id in hill_records
            assert rep["cmd_step"]["calls"] == (2 if two else 1), msg
            assert rep.get("rec_peak", {"calls": 0})["calls"] == (1 if two else 0), msg
            assert board.read_ram(FW.image.symbols["h_stage"], 1)[0] == 0


def test_the_joint_state_interrupt_addresses_its_tables_within_one_page():
    # isr_can_rx forms js_tick + n, rx_age + n and rx_pos + 2n in the low byte only
    for name, size in (("js_tick", 3), ("rx_age", 3), ("rx_pos", 6)):
        assert FW.symbol(name) >> 8 == (FW.symbol(name) + size - 1) >> 8 == \
            FW.symbol("js_tick") >> 8, name


def test_a_remote_frame_on_a_joint_state_identifier_is_ignored_not_refused():
    # (the fuzzer found it: the receive interrupt counted it as a bad state, which the golden
    # model, protocol.codec.joint_state_taken's caller, does not)
    fz = Fuzzer(seed=0)
    for n in (2, 3):
        fid = dbc.families()["JOINT_STATE"][n].frame_id
        for dlc in (0, 1, 4, 8):
            fz._deliver(can.Message(arbitration_id=fid, is_remote_frame=True, dlc=dlc,
                                    is_extended_id=False))
    assert fz.board.read_ram(FW.symbol("js_bad"), 1)[0] == 0
    assert list(fz.board.read_ram(FW.symbol("js_tick"), 3)) == [0, 0, 0]


def test_the_firmware_accepts_the_staircase_and_nothing_beyond():
    """At 25 Hz (the local loop's design) the row-sum limit follows the damping band: each
    band's limit is accepted inside it and one count more refused; the stiffest row times the
    error clamp may pull KE_MAX and no more. The board and the golden model agree."""
    from dataclasses import replace

    fw = cached("axis", 25)
    lim = acceptance.limits(25)
    ke = lim["KE_HI"] << 16 | lim["KE_LO"]  # the first product refused
    base = _valid_sets()[0]
    cases = []
    for i in range(acceptance.STAIR_STEPS):
        lo, hi, k = lim[f"S{i}_BLO"], lim[f"S{i}_BHI"], lim[f"S{i}_K"]
        if lo > hi:
            continue
        b = lo + 1  # inside this band only
        elim = min(base.elim, (ke - 1) // (k + 1))
        cases += [(b, k, elim, True), (b, k + 1, elim, False)]
    k = lim["S3_K"]
    cases += [(lim["S3_BLO"] + 1, k, (ke - 1) // k, True),
              (lim["S3_BLO"] + 1, k, (ke - 1) // k + 1, False)]
    sym = fw.image.symbols
    for b, k, elim, ok in cases:
        p = replace(base, k_diag=(k, k, k), k_off=(0, 0, 0), b=b, elim=elim)
        assert acceptance.within_limits(p.to_bytes(), lim) == ok, (b, k, elim)
        board = Board(fw.rom, BoardConfig(node_id=3, rate_hz=fw.rate_hz))
        board.run_until(20_000)  # a fresh board: its first set, any sequence
        for msg in Encoder(rate_hz=25).frames(p, full=True):
            board.deliver(msg)
            board.run_until(board.t + 8000)
        commands_done(board, sym)
        assert board.read_ram(sym["commits"], 1)[0] == ok, (b, k, elim)
