"""The axis board: timer, interrupts, cycle accounting, faults, CAN controller, both cores."""

import json

import can
import pytest
from impctl.emulator.board import Board, BoardConfig
from impctl.emulator.bus_link import BusLink
from impctl.firmware import hardware
from impctl.firmware.build import build
from impctl.protocol import dbc

CORES = ["z80", "z80-python"]

# A timer ISR of known instructions. Busy T-states, by the Zilog manual (UM0080):
# IM 2 acknowledge 19, PUSH AF 11, LD A,n 7, ADD A,n 7, LD (nn),A 13, POP AF 10,
# OUT (n),A 11  -> 78.
KNOWN = """
  org 0
  di
  ld sp, STACK_TOP
  ld a, VECTOR_PAGE
  ld i, a
  im 2
  out (PORT_WDT), a
loop:
  ei
  halt
  jr loop
isr:
  push af
  ld a, 5
  add a, 3
  ld (RAM_START), a
  pop af
  out (PORT_TICK_DONE), a
  out (PORT_WDT), a
  ei
  reti
  org VECTOR_PAGE * 256 + VEC_TIMER
  dw isr
"""


@pytest.mark.parametrize("core", CORES)
def test_timer_period_and_known_busy_t(assemble, core):
    board = Board(assemble(KNOWN), BoardConfig(core=core, rate_hz=200))
    board.run_ticks(50)
    budget = board.config.budget_t
    assert budget == 10_000
    ticks = [t for t in board.ticks if t.done_t is not None]
    assert len(ticks) == 49
    assert [t.edge_t for t in ticks] == [budget * (k + 1) for k in range(49)]
    # The request comes exactly every budget_t; a halted CPU takes it at the end of its
    # current 4-T halt cycle, so acceptance lags the edge by 0..3 T.
    assert all(0 <= t.accept_t - t.edge_t <= 3 for t in ticks)
    assert {t.busy_t for t in ticks} == {78}
    assert board.read_ram(hardware.RAM_START) == b"\x08"
    assert board.overruns == 0 and board.faults == []


@pytest.mark.parametrize("core", CORES)
def test_overrun_when_a_tick_outlasts_the_period(assemble, core):
    slow = KNOWN.replace("  pop af\n", "  pop af\n  ld b, 0\nspin: djnz spin\n  djnz spin\n")
    # 2 × 256 DJNZ ≈ 6.6 kT of work at 2 kHz (budget 1000 T): every tick overruns.
    board = Board(assemble(slow), BoardConfig(core=core, rate_hz=2000, watchdog_periods=100))
    board.run_ticks(20)
    assert board.overruns >= 10
    assert any(t.overrun for t in board.ticks)


@pytest.mark.parametrize("core", CORES)
def test_a_hold_scheduled_inside_a_tick_makes_that_tick_overrun(assemble, core):
    """``stall_at``: the CPU runs on until the hold's T-state, then is held off the bus for its
    length while the timer runs on: the tick it falls in outlasts the period, once."""
    board = Board(assemble(KNOWN), BoardConfig(core=core, rate_hz=200))
    budget = board.config.budget_t
    board.run_ticks(3)
    hold_t = 3 * budget + 20  # inside tick 3's 78 busy T
    board.stall_at(hold_t, round(1.2 * budget))
    board.run_until(hold_t - 30)  # (a run ends at most an instruction past its target)
    assert board.t < hold_t and board.overruns == 0  # not before its time
    board.run_ticks(4)
    assert board.overruns == 1
    late = [t for t in board.ticks if t.overrun]
    assert [t.edge_t for t in late] == [3 * budget]


@pytest.mark.parametrize("core", CORES)
def test_rom_write_is_a_fault_and_leaves_rom_intact(assemble, core):
    prog = ("  org 0\n  ld a, 0x55\n  ld (0x0100), a\n  ld (RAM_START + RAM_SIZE), a\n"
            "  out (PORT_WDT), a\n  halt\n")
    rom = assemble(prog)
    board = Board(rom, BoardConfig(core=core))
    board.run_until(500)
    kinds = [f.kind for f in board.faults]
    assert kinds == ["rom_write", "unmapped_write"]
    assert board.core.read(0x0100) == rom[0x100]


@pytest.mark.parametrize("core", CORES)
def test_missed_watchdog_kick_is_reported_and_resets(assemble, core):
    prog = KNOWN.replace("  out (PORT_WDT), a\n  ei\n  reti", "  ei\n  reti").replace(
        "  out (PORT_WDT), a\nloop:", "loop:")
    board = Board(assemble(prog), BoardConfig(core=core, watchdog_periods=2))
    board.run_ticks(10)
    assert [f.kind for f in board.faults].count("watchdog") >= 2
    assert board.resets >= 2


def frame(can_id, data=b"", **kw):
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False, **kw)


@pytest.mark.parametrize("core", CORES)
def test_full_rx_fifo_overflows_and_counts_every_lost_frame(assemble, core):
    prog = """
  org 0
  di
  ld sp, STACK_TOP
  halt
"""
    board = Board(assemble(prog), BoardConfig(core=core, watchdog_resets=False))
    depth = board.can.depth
    for k in range(depth + 5):
        board.deliver(frame(0x100 + k, bytes([k])), at_t=100 + k)
    board.deliver(can.Message(arbitration_id=0x1ABCDE, is_extended_id=True), at_t=150)
    board.run_until(1000)
    c = board.can
    assert len(c.fifo) == depth and c.lost == 5 and c.overflow and c.filtered == 1
    assert c.received + c.lost + c.filtered == depth + 6
    assert board._in(0x13) == depth and board._in(0x14) == 5
    assert board._in(0x10) & 0x02  # CAN_ST_RX_OVERFLOW


def run_bringup(core, ticks=1000):
    fw = build("bringup")
    board = Board(fw.rom, BoardConfig(node_id=2, core=core))
    ping = dbc.message("PING")
    for k in range(ticks):
        board.encoder = (board.encoder + 37 * (k % 7) - 100) & 0xFFFF
        if k % 97 == 3:
            board.deliver(frame(ping.frame_id, ping.encode({"TARGET": 2 if k % 2 else 0})))
        if k % 211 == 5:  # noise: other identifiers, remote frames, bad DLCs
            board.deliver(frame(0x7E0, b""))
            board.deliver(frame(0x7E0, b"", is_remote_frame=True, dlc=1))
            board.deliver(frame(0x123, bytes(8)))
        board.run_ticks(1)
    return board


def test_both_cores_identical_on_bringup_over_1000_ticks():
    a, b = run_bringup("z80"), run_bringup("z80-python")
    assert len(a.ticks) >= 1000
    assert [(t.edge_t, t.accept_t, t.done_t, t.busy_t) for t in a.ticks] == [
        (t.edge_t, t.accept_t, t.done_t, t.busy_t) for t in b.ticks
    ]
    frames_a = [(t, m.arbitration_id, bytes(m.data)) for t, m in a.sent]
    frames_b = [(t, m.arbitration_id, bytes(m.data)) for t, m in b.sent]
    assert frames_a == frames_b and len(frames_a) > 1000
    assert a.faults == b.faults == [] and a.overruns == b.overruns == 0
    ram = hardware.RAM_START
    assert bytes(a.read_ram(ram, 0x100)) == bytes(b.read_ram(ram, 0x100))


def test_bringup_joint_state_and_ping_answer_on_a_virtual_bus():
    fw = build("bringup")
    board = Board(fw.rom, BoardConfig(node_id=3))
    db = dbc.database()
    with can.Bus(interface="virtual", channel="test-ping") as b_bus, \
            can.Bus(interface="virtual", channel="test-ping") as tester:
        link = BusLink(board, b_bus)
        board.encoder = 1234
        board.run_ticks(3)
        tester.send(frame(db.get_message_by_name("PING").frame_id, b"\x03"))
        tester.send(frame(db.get_message_by_name("PING").frame_id, b"\x01"))  # not for us
        link.poll()
        board.run_ticks(2)
        got = []
        while (m := tester.recv(timeout=0)) is not None:
            got.append(db.decode_message(m.arbitration_id, m.data) | {"id": m.arbitration_id})
    pongs = [g for g in got if g["id"] == db.get_message_by_name("PONG_3").frame_id]
    assert len(pongs) == 1 and pongs[0]["NODE"] == 3 and pongs[0]["FW_VERSION"] == 1
    states = [g for g in got if g["id"] == db.get_message_by_name("JOINT_STATE_3").frame_id]
    assert len(states) >= 4 and states[-1]["POSITION"] == 1234
    assert [s["TICK"] for s in states] == list(range(1, len(states) + 1))


def test_cli_board_json(capsys):
    from impctl.host.cli import main

    assert main(["board", "--ticks", "1000", "--rate", "200", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["clock_hz"] == 2_000_000 and r["budget_t"] == 10_000 and r["ticks"] == 1000
    assert r["overruns"] == 0 and r["frames"]["pong"] == 10
    assert 0 < r["busy_t"]["min"] <= r["busy_t"]["median"] <= r["busy_t"]["p99"] \
        <= r["busy_t"]["max"] < r["budget_t"]
    assert set(r["routines"]) >= {"tick", "can_send", "isr_timer", "isr_can_rx"}


def test_cli_board_rejects_bad_rate(capsys):
    from impctl.host.cli import main

    with pytest.raises(SystemExit):
        main(["board", "--rate", "-5"])
    assert "--rate" in capsys.readouterr().err


def test_acceptance_ranges_apply_together_and_filter_at_no_cpu_cost():
    from impctl.emulator.can_controller import CanController

    c = CanController()
    assert c.passes(0x000) and c.passes(0x7FF)  # nothing programmed: every standard frame
    for slot, (lo, hi) in enumerate(((0x010, 0x010), (0x200, 0x20F))):
        for port, value in ((0, slot), (1, lo & 0xFF), (2, lo >> 8), (3, hi & 0xFF),
                            (4, hi >> 8)):
            c.write_filter(port, value)
    assert c.passes(0x000)  # staged, not yet in effect
    c.write_filter(0, 0x80)
    assert [c.passes(i) for i in (0x000, 0x010, 0x011, 0x200, 0x20F, 0x210)] == \
        [False, True, False, True, True, False]
    assert not c.accept(frame(0x000, b"")) and c.filtered == 1 and not c.fifo
    assert c.accept(frame(0x205, bytes(8)))


def test_both_cores_implement_the_whole_core_interface_and_calibrate_lazily():
    import inspect
    import subprocess
    import sys

    from impctl.emulator import cores

    with pytest.raises(TypeError):
        cores.Core()  # abstract: the interface a board uses, nothing more
    abstract = cores.Core.__abstractmethods__
    assert {"run_until", "accepts", "accept_interrupt", "reset", "jump", "pc", "sp", "read",
            "write_ram", "write_block"} <= abstract
    for cls in cores.CORES.values():
        assert not inspect.isabstract(cls) and not cls.__abstractmethods__
    fresh = subprocess.run([sys.executable, "-c", "import impctl.emulator.cores as c; "
                            "print(c.io_offsets.cache_info().currsize)"],
                           capture_output=True, text=True, check=True)
    assert fresh.stdout.strip() == "0"  # importing the module measures nothing
    assert cores.io_offsets()[(0xDB, -1)] > 0  # IN A,(n): its read comes after the fetch


def test_docs_board_is_rendered_from_the_board_contract():
    from pathlib import Path

    from impctl.firmware import hardware

    doc = (Path(__file__).parents[1] / "docs" / "board.md").read_text()
    inside = doc.split("<!-- board-table:begin -->\n")[1].split("\n<!-- board-table:end -->")[0]
    assert inside == hardware.board_markdown()
    assert all(f"`{name}`" in inside for name in hardware.PORTS)


TX_DONE_FIRMWARE = """
        INCLUDE "impctl.inc"
        ORG 0
        di
        ld sp, STACK_TOP
        ld a, VECTOR_PAGE
        ld i, a
        im 2
        ld a, CAN_IE_TX
        out (PORT_CAN_IE), a
        ld a, 1
        out (PORT_CAN_TX_DLC), a
        ld a, CAN_CMD_TX_SEND
        out (PORT_CAN_CMD), a
        ei
spin:   jr spin
isr_tx: out (PORT_WDT), a       ; the transmit-done interrupt kicks the watchdog
        ei
        reti
isr_any:
        ei
        reti
        ORG VECTOR_PAGE * 256
        DW isr_any, isr_any, isr_tx
"""


@pytest.mark.parametrize("reference", [False, True])
def test_a_transmit_done_interrupt_comes_when_the_frame_ends_on_the_wire(tmp_path, reference):
    """A frame sent in the middle of a run makes its end an event of that run: the TX-done
    interrupt is taken at the first boundary after it, not at the run's next stop."""
    from impctl.firmware.build import user_firmware

    src = tmp_path / "tx_done.asm"
    src.write_text(TX_DONE_FIRMWARE)
    board = Board(user_firmware(src, 50).rom,
                  BoardConfig(rate_hz=50, reference_stepping=reference))
    board.run_until(3000)
    (sent_t, _), = board.sent
    assert board.can.tx_busy_until < board.last_kick < board.can.tx_busy_until + 60
    assert sent_t < board.can.tx_busy_until


# The compare channel: an ISR that re-arms it from a table of tick times (16 T units), as a
# fast loop does, and counts its matches in RAM.
COMPARE = """
  org 0
  di
  ld sp, STACK_TOP
  ld a, VECTOR_PAGE
  ld i, a
  im 2
  xor a
  ld (RAM_START), a
  ld a, 100 & 0FFh
  out (PORT_CMP_LO), a
  ld a, 100 >> 8
  out (PORT_CMP_HI), a
loop:
  ei
  halt
  jr loop
tick:
  out (PORT_WDT), a
  out (PORT_TICK_DONE), a
  ei
  reti
cmp:
  push af
  push hl
  ld a, (RAM_START)
  inc a
  cp 3
  jr c, cmp_k
  xor a
cmp_k:
  ld (RAM_START), a
  add a, a
  ld l, a
  ld h, at >> 8
  ld a, (hl)
  out (PORT_CMP_LO), a
  inc l
  ld a, (hl)
  out (PORT_CMP_HI), a
  pop hl
  pop af
  ei
  reti
  org 0200h
at:
  dw 100, 300, 500
  org VECTOR_PAGE * 256 + VEC_TIMER
  dw tick
  org VECTOR_PAGE * 256 + VEC_CMP
  dw cmp
"""


@pytest.mark.parametrize("core", CORES)
def test_the_compare_channel_matches_at_the_tick_time_it_was_armed_for(assemble, core):
    """Armed for 100, 300, 500 (×16 T) after each edge, each from the match before; 100 is
    armed at 500, behind: it matches in the next period. A time past the period never."""
    board = Board(assemble(COMPARE), BoardConfig(core=core, rate_hz=200))
    budget = board.config.budget_t
    board.run_ticks(6)
    assert board.cmp_history == [k * budget + 16 * at for k in range(6)
                                 for at in (100, 300, 500)]
    assert board.cmp_overruns == 0 and board.faults == []
    never = COMPARE.replace("dw 100, 300, 500", "dw 100, 300, 9999")
    board = Board(assemble(never), BoardConfig(core=core, rate_hz=200))
    board.run_ticks(3)
    assert board.cmp_history == [1600, 4800]


@pytest.mark.parametrize("core", CORES)
def test_a_compare_match_while_the_last_is_unserved_is_an_overrun(assemble, core):
    """The CPU holds interrupts off across two matches: the second merges into the first,
    counted as a compare overrun."""
    held = COMPARE.replace("loop:\n  ei\n  halt\n  jr loop\n",
                           "  ld a, 10\n  out (PORT_CMP_LO), a\n  xor a\n  out (PORT_CMP_HI), a\n"
                           "  ld b, 0\nspin: djnz spin\n  ld a, 250\n  out (PORT_CMP_LO), a\n"
                           "  xor a\n  out (PORT_CMP_HI), a\nspin2: djnz spin2\n"
                           "loop:\n  ei\n  halt\n  jr loop\n")
    board = Board(assemble(held), BoardConfig(core=core, rate_hz=200))
    board.run_until(board.config.budget_t * 3 // 4)
    assert board.cmp_history[:2] == [160, 4000]  # both while interrupts were off
    assert board.cmp_overruns == 1
    assert board.read_ram(hardware.RAM_START) == b"\x01"  # one VEC_CMP served for the two


def test_vec_cmp_ranks_after_the_timer_and_before_the_can_controller():
    from impctl.firmware import hardware as hw

    assert list(hw.VECTORS) == ["VEC_TIMER", "VEC_CMP", "VEC_CAN_RX", "VEC_CAN_TX"]
    assert len(set(hw.VECTORS.values())) == 4
