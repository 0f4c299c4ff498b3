"""The VCD waveforms: read back with a VCD reader, the CAN line decoded by a decoder written
here from the CAN 2.0A specification (not the generator reversed), and every frame of the bus
log found in it, ending where the bus model freed the bus; the probes' signals agree with the
board's own records."""

from __future__ import annotations

import bisect
import itertools
import re
import shutil
import subprocess
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import pytest
from impctl.emulator.probe import SIGNALS
from impctl.emulator.waves import LOGIC_SCOPE, Waves
from impctl.firmware import hardware as hw
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.firmware.timing import tstates
from impctl.host.rig.scenario_runner import run_rig
from impctl.reference import scenarios
from vcd.reader import TokenKind, tokenize

CLOCK_HZ, BITRATE = 2_000_000, 1_000_000


# -- a VCD reader's view ---------------------------------------------------------------------
@dataclass
class Dump:
    step_s: Fraction
    vars: dict[str, str]  # "scope.name" -> id code
    changes: dict[str, list[tuple[int, object]]]  # id code -> (time in steps, value)

    def signal(self, name: str) -> list[tuple[int, object]]:
        return self.changes[self.vars[name]]


def read_vcd(path: Path) -> Dump:
    """Each signal by ``scope.name``; the logic file's one scope is left out of the names, as
    sigrok leaves it out (its names are already ``scope.name``)."""
    unit = {"s": 0, "ms": -3, "us": -6, "ns": -9, "ps": -12, "fs": -15}
    scopes: list[str] = []
    names: dict[str, str] = {}
    changes: dict[str, list[tuple[int, object]]] = {}
    step = Fraction(1)
    now = 0
    with path.open("rb") as fh:
        for tok in tokenize(fh):
            if tok.kind is TokenKind.TIMESCALE:
                step = Fraction(int(tok.timescale.magnitude)) * \
                    Fraction(10) ** unit[tok.timescale.unit.value]
            elif tok.kind is TokenKind.SCOPE:
                scopes.append(tok.scope.ident)
            elif tok.kind is TokenKind.UPSCOPE:
                scopes.pop()
            elif tok.kind is TokenKind.VAR:
                names[".".join([*(s for s in scopes if s != LOGIC_SCOPE),
                                tok.var.reference])] = tok.var.id_code
                changes.setdefault(tok.var.id_code, [])
            elif tok.kind is TokenKind.CHANGE_TIME:
                now = tok.time_change
            elif tok.kind in (TokenKind.CHANGE_SCALAR, TokenKind.CHANGE_VECTOR,
                              TokenKind.CHANGE_STRING):
                changes[tok.data.id_code].append((now, tok.data.value))
    return Dump(step, names, changes)


# -- CAN 2.0A from the specification -----------------------------------------------------------
@dataclass
class Decoded:
    sof_s: Fraction
    end_s: Fraction  # after the 3-bit intermission
    can_id: int
    rtr: bool
    dlc: int
    data: bytes
    crc_ok: bool
    stuff_bits: int


def crc15_spec(bits: list[int]) -> int:
    """ISO 11898-1's CRC procedure: CRC_RG shifted left, XOR 0x4599 when NXTBIT ^ CRC_RG(14)."""
    reg = 0
    for nxt in bits:
        crcnxt = nxt ^ (reg >> 14 & 1)
        reg = reg << 1 & 0x7FFF
        if crcnxt:
            reg ^= 0x4599
    return reg


class _BitClock:
    """Bit timing of a receiving node: hard synchronisation on SOF, resynchronisation on
    every recessive-to-dominant edge, sampling in the middle of each bit."""

    def __init__(self, edges: list[tuple[Fraction, int]], bit_s: Fraction) -> None:
        self.edges = edges
        self.times = [t for t, _ in edges]
        self.falls = [t for t, v in edges if v == 0]
        self.bit_s = bit_s
        self.sync, self.n = Fraction(0), 0

    def level_at(self, t: Fraction) -> int:
        k = bisect.bisect_right(self.times, t)
        return self.edges[k - 1][1] if k else 1

    def hard_sync(self, t: Fraction) -> None:
        self.sync, self.n = t, 0

    def sample(self) -> int:
        start = self.sync + self.n * self.bit_s
        k = bisect.bisect_right(self.falls, start)
        if k < len(self.falls) and self.falls[k] < start + self.bit_s / 2:
            start = self.falls[k]  # resynchronise on this bit's leading edge
            self.hard_sync(start)
        self.n += 1
        return self.level_at(start + self.bit_s / 2)


def _field_len(bits: list[int]) -> int:
    """SOF, identifier 11, RTR, IDE, r0, DLC 4, the data, CRC 15: the stuffed part's length
    (destuffed), once the DLC is known."""
    if len(bits) < 19:
        return 19
    rtr, dlc = bits[12], _int(bits[15:19])
    return 19 + (0 if rtr else 8 * min(dlc, 8)) + 15


def _int(bits: list[int]) -> int:
    return int("".join(map(str, bits)), 2)


def decode_can(edges: list[tuple[Fraction, int]], bit_s: Fraction) -> list[Decoded]:
    """Frames on a line given as (time in s, level) changes, idle recessive; destuffing (a
    sixth equal bit is a stuff error) from SOF to the end of the CRC sequence; form checks of
    the delimiters, the ACK slot and EOF."""
    clock = _BitClock(sorted(edges), bit_s)
    frames: list[Decoded] = []
    i = 0
    while i < len(clock.falls):
        sof = clock.falls[i]
        clock.hard_sync(sof)
        bits: list[int] = []  # destuffed, SOF..CRC
        run_bit, run_len, stuffed = -1, 0, 0
        while len(bits) < _field_len(bits) or run_len == 5:
            b = clock.sample()
            if run_len == 5:  # after five equal bits (even the CRC's last): a stuff bit
                assert b != run_bit, f"stuff error at {float(sof):.6f} s"
                stuffed += 1
                run_bit, run_len = b, 1
                continue
            bits.append(b)
            run_len = run_len + 1 if b == run_bit else 1
            run_bit = b
        tail = [clock.sample() for _ in range(10)]  # CRC delimiter, ACK, ACK delimiter, EOF
        assert bits[0] == 0 and bits[13] == 0, "SOF dominant, IDE dominant (standard frame)"
        assert tail == [1, 0, 1] + [1] * 7, f"form error in the tail at {float(sof):.6f} s"
        rtr = bool(bits[12])
        dlc = _int(bits[15:19])
        nbytes = 0 if rtr else min(dlc, 8)
        data = bytes(_int(bits[19 + 8 * k:27 + 8 * k]) for k in range(nbytes))
        body, crc = bits[:19 + 8 * nbytes], bits[19 + 8 * nbytes:]
        end = sof + (len(bits) + stuffed + 10 + 3) * bit_s  # + intermission
        frames.append(Decoded(sof, end, _int(bits[1:12]), rtr, dlc, data,
                              crc15_spec(body) == _int(crc), stuffed))
        while i < len(clock.falls) and clock.falls[i] < end:
            i += 1
    return frames


# -- the tests -------------------------------------------------------------------------------
def _run(name: str, duration_s: float, tmp: Path, boards: bool, t_to_s: float | None = None):
    """The scenario's run, the dump of the VCD file with every signal, and the paths of the
    two files (the one-bit signals, every signal)."""
    box: dict[str, Waves] = {}
    t_to = None if t_to_s is None else round(t_to_s * CLOCK_HZ)
    run = run_rig(scenarios.SCENARIOS[name](), duration_s=duration_s,
                  on_rig=lambda rig: box.setdefault("w", Waves(rig, 0, t_to, boards=boards)))
    w = box["w"]
    if t_to is None:
        w.stop()
    paths = w.write_vcd(tmp / f"{name}.vcd")
    return run, read_vcd(paths[1]), paths


@pytest.mark.parametrize("name", sorted(scenarios.SCENARIOS))
def test_can_line_decodes_to_the_bus_log(name: str, tmp_path: Path) -> None:
    """Every frame the bus carried in the scenario's first 0.5 s (boot included) is on the
    VCD's line: identifier, DLC, data, a valid CRC, and its end exactly where the bus model
    freed the bus."""
    run, dump, _ = _run(name, 0.5, tmp_path, boards=False)
    step = dump.step_s
    edges = [(t * step, int(v)) for t, v in dump.signal("bus.can_rx")]
    got = decode_can(edges, Fraction(1, BITRATE))
    want = sorted(run.rig.bus.frames, key=lambda e: e[0])
    assert len(got) == len(want) > 100
    for d, (end, _, msg) in zip(got, want, strict=True):
        assert (d.can_id, d.rtr, d.data) == (msg.arbitration_id, msg.is_remote_frame,
                                             bytes(msg.data))
        assert d.dlc == msg.dlc
        assert d.crc_ok
        assert d.end_s == Fraction(end, CLOCK_HZ)
    assert any(d.stuff_bits for d in got)


@pytest.mark.parametrize("kind", ["corrupt", "flood"])
def test_can_line_decodes_under_faults(kind: str, tmp_path: Path) -> None:
    """The line of the fault scenarios' 0.3 s after the fault strikes (corrupted data, a
    flood of frames back to back) decodes to the bus log too."""
    from impctl.host.rig import faults

    box: dict[str, Waves] = {}
    t_from = round(faults.FAULT_AT_S * CLOCK_HZ)
    run = run_rig(faults.base_scenario(), duration_s=faults.FAULT_AT_S + 0.3,
                  fault=faults.FAULTS[kind](DEFAULT_RATE_HZ, 0),
                  on_rig=lambda rig: box.setdefault("w", Waves(rig, t_from, boards=False)))
    box["w"].stop()
    dump = read_vcd(box["w"].write_vcd(tmp_path / f"{kind}.vcd")[0])
    edges = [(t * dump.step_s, int(v)) for t, v in dump.signal("bus.can_rx")]
    got = decode_can(edges, Fraction(1, BITRATE))
    want = sorted((e for e in run.rig.bus.frames if e[0] - 300 >= t_from), key=lambda e: e[0])
    got = [d for d in got if d.end_s >= Fraction(want[0][0], CLOCK_HZ)]
    assert len(got) == len(want) > 30
    for d, (end, _, msg) in zip(got, want, strict=True):
        assert (d.can_id, d.data, d.crc_ok) == (msg.arbitration_id, bytes(msg.data), True)
        assert d.end_s == Fraction(end, CLOCK_HZ)


def test_probes_follow_the_boards(tmp_path: Path) -> None:
    """figure3's first 0.3 s with every probe: each board's DAC changes and tick-done strobes
    are in the file at the T-states the board recorded, its busy line goes low, and the
    routine signal names the law, the waits, the handlers and the halt."""
    t_to = round(0.3 * CLOCK_HZ)
    run, dump, (_, path) = _run("figure3", 0.4, tmp_path, boards=True, t_to_s=0.3)
    moved = 0
    per_t = Fraction(1, CLOCK_HZ) / dump.step_s
    for node, board in run.rig.boards.items():
        scope = f"axis{node}"
        assert {f"{scope}.{s}" for s in SIGNALS} <= set(dump.vars)
        dac = [(t, int(v)) for t, v in dump.signal(f"{scope}.dac")]
        want, last = [], dac[0][1]
        for t, v in board.dac_history:
            if t <= t_to and v != last:
                want.append((t * per_t, v))
                last = v
        assert dac[1:] == want
        moved += len(want)
        done = [t for t, v in dump.signal(f"{scope}.tick_done") if int(v) == 1]
        ticks = [r for r in board.ticks if r.done_t is not None and r.done_t <= t_to]
        assert len(done) == len(ticks) >= 4
        # busy low = halted: the halted T-states of each complete tick period
        busy = dump.signal(f"{scope}.busy")
        low = sum(b[0] - a[0] for a, b in itertools.pairwise(busy) if int(a[1]) == 0)
        assert low > 0
        routines = {v for _, v in dump.signal(f"{scope}.routine")}
        assert {"tick", "law_x", "law_out", "mul16s", "isr_timer", "isr_can_rx",
                "halt"} <= routines
        assert "state_wait" in routines or "partial_wait" in routines
    assert moved > 10
    assert path.stat().st_size < 5_000_000


def test_busy_line_matches_the_tick_records(tmp_path: Path) -> None:
    """Between a tick's timer acknowledge and its tick-done write, the busy line is high for
    exactly the busy T-states the board recorded for that tick."""
    window = 5 / DEFAULT_RATE_HZ  # five periods (and the boot before)
    run, dump, _ = _run("figure3", window + 0.02, tmp_path, boards=True, t_to_s=window)
    per_t = Fraction(1, CLOCK_HZ) / dump.step_s
    board = run.rig.boards[2]
    busy = [(Fraction(t) / per_t, int(v)) for t, v in dump.signal("axis2.busy")]
    checked = 0
    for rec in board.ticks:
        if rec.done_t is None or rec.done_t > round(window * CLOCK_HZ) or rec.overrun:
            continue
        a, b = rec.start_t, rec.done_t
        high, level, at = 0, 1, a
        for t, v in busy:
            if t <= a:
                level = v
                continue
            if t >= b:
                break
            high += (t - at) * level
            level, at = v, t
        high += (b - at) * level
        assert high == rec.busy_t
        checked += 1
    assert checked >= 4


@pytest.fixture(scope="module")
def readme_vcd(tmp_path_factory):
    """What the README's example ``impctl run figure3 --out out/ --vcd out/figure3.vcd
    --vcd-to 0.1`` writes (boards included): the dump of every signal, the two files' paths,
    and the frames that started in the window (one still on the wire at its end is written
    whole)."""
    from impctl.protocol.bustiming import frame_bits

    run, dump, paths = _run("figure3", 0.12, tmp_path_factory.mktemp("readme"), boards=True,
                            t_to_s=0.1)

    def start(end: int, m) -> int:
        bits = frame_bits(m.arbitration_id, bytes(m.data), remote=m.is_remote_frame,
                          dlc=m.dlc)
        return end - -(-bits * CLOCK_HZ // BITRATE)

    want = [m for end, _, m in sorted(run.rig.bus.frames, key=lambda e: e[0])
            if start(end, m) <= round(0.1 * CLOCK_HZ)]
    return dump, paths, want


def test_the_logic_file_is_what_sigrok_reads(readme_vcd) -> None:
    """The README's VCD holds what sigrok's VCD input reads, and only that: one-bit wires in
    the one scope libsigrok's own VCD files have, each named ``scope.signal`` and unique
    (sigrok 0.5 names a channel by its reference alone: the boards' lines would share their
    names), no strings and no vectors in the header or the changes (sigrok 0.5 stops at the
    first vector change and warns at each string's). Its CAN line decodes to every frame of
    the window and each line is the one in the file with every signal."""
    full, (logic, _), want = readme_vcd
    scopes, refs, kinds = [], [], set()
    with logic.open("rb") as fh:
        for tok in tokenize(fh):
            if tok.kind is TokenKind.SCOPE:
                scopes.append(tok.scope.ident)
            elif tok.kind is TokenKind.VAR:
                refs.append(tok.var.reference)
                assert (tok.var.type_.value, tok.var.size) == ("wire", 1), tok.var
            elif tok.kind.name.startswith("CHANGE_") and tok.kind is not TokenKind.CHANGE_TIME:
                kinds.add(tok.kind)
    assert scopes == [LOGIC_SCOPE] and kinds == {TokenKind.CHANGE_SCALAR}
    one_bit = [f"{n}.{s}" for n in ("axis1", "axis2", "axis3")
               for s, width in SIGNALS.items() if width == 1]
    assert refs == ["bus.can_rx", "supervisor.send", "plant.sample", *one_bit]
    dump = read_vcd(logic)
    for name in refs:
        assert dump.signal(name) == full.signal(name), name
    edges = [(t * dump.step_s, int(v)) for t, v in dump.signal("bus.can_rx")]
    got = decode_can(edges, Fraction(1, BITRATE))
    assert [(d.can_id, d.data, d.crc_ok) for d in got] == [
        (m.arbitration_id, bytes(m.data), True) for m in want] and len(want) > 20


@pytest.mark.skipif(shutil.which("sigrok-cli") is None,
                    reason="sigrok-cli is not installed (Debian: apt-get install sigrok-cli)")
def test_sigrok_decodes_the_can_line(readme_vcd) -> None:
    """sigrok's own CAN decoder, by the command in docs/waveforms.md, reads every frame of the
    README's VCD (the boards' lines included) and says nothing: no decoder warning, nothing
    from its VCD input."""
    _, (logic, _), want = readme_vcd
    out = subprocess.run(
        ["sigrok-cli", "-I", "vcd", "-i", str(logic), "-P",
         "can:can_rx=bus.can_rx:nominal_bitrate=1000000", "-A", "can=id:data:warnings"],
        capture_output=True, text=True, check=True, timeout=300)
    assert out.stderr.strip() == ""
    frames: list[tuple[int, bytes]] = []
    for line in out.stdout.splitlines():
        assert "arning" not in line, line
        if m := re.search(r"Identifier: (\d+)", line):
            frames.append((int(m.group(1)), b""))
        elif m := re.search(r"Data byte \d+: 0x([0-9a-f]{2})", line):
            frames[-1] = (frames[-1][0], frames[-1][1] + bytes.fromhex(m.group(1)))
    assert frames == [(m.arbitration_id, bytes(m.data)) for m in want]


def test_cycles_timeline_and_vcd(tmp_path: Path, capsys) -> None:
    """``impctl cycles --timeline --vcd``: the picture, both workloads' VCD files, and a tick
    view whose spans tile the period, with its non-halted time exactly each board's busy
    T-states of that tick."""
    import json

    from impctl.host.campaigns import fixedpoint
    from impctl.host.cli import main
    from impctl.host.reports import timeline

    png, vcd = tmp_path / "worst.png", tmp_path / "worst.vcd"
    assert main(["cycles", "--ticks", "3", "--timeline", str(png), "--vcd", str(vcd),
                 "--profile", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    prof = r["profile"]["axes"]
    assert set(prof) == {"1", "2", "3"}
    stems = ["worst", *(f"worst-{tag}" for tag in ("command", "typical", "idle"))]
    assert r["files"] == [str(png), *(str(tmp_path / f"{stem}{kind}.vcd") for stem in stems
                                      for kind in ("", ".full"))]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    every = {f"axis{n}.{s}": SIGNALS[s] for n in (1, 2, 3) for s in SIGNALS}
    for logic, full in zip(r["files"][1::2], r["files"][2::2], strict=True):
        assert set(every) <= set(read_vcd(Path(full)).vars)
        assert {v for v, width in every.items() if width == 1} <= set(read_vcd(
            Path(logic)).vars)

    recorded: dict = {}
    fixedpoint.cycles(r["rate_hz"], 3, recorded=recorded)
    waves, edge = recorded["worst"]
    view = timeline.tick_view(waves, edge, "worst")
    for node, spans in view.spans.items():
        assert spans[0].t0 == 0
        assert all(a.t1 == b.t0 for a, b in itertools.pairwise(spans))
        rec = next(t for t in waves.rig.boards[node].ticks if t.edge_t == edge)
        worked = sum(min(s.t1, rec.done_t - edge) - s.t0 for s in spans
                     if s.routine != "halt" and s.t0 < rec.done_t - edge)
        assert worked == rec.busy_t
        # --profile: the same period's own T per routine, summing to its awake time
        own = timeline.own_time(view, node)
        assert sum(own.values()) == sum(s.t1 - s.t0 for s in spans if s.routine != "halt")
        assert own == prof[str(node)]["routines"] and own["mul16s"] > 0
        assert prof[str(node)]["awake_t"] >= rec.busy_t
        kinds = {timeline.kind_of(s.routine) for s in spans}
        assert {"law", "multiply", "sin/cos", "interrupt", "bus"} <= kinds
        # the strobe is dated at the start of the OUT that ends the tick; the record at its end
        out_t = tstates(bytes([0xD3, hw.PORTS["PORT_TICK_DONE"]]))
        assert (rec.done_t - edge - view.done[node],) == out_t
    assert {f[3] for f in view.frames} == {0, 1, 2, 3}


def test_run_writes_vcd_and_timeline(tmp_path: Path, capsys) -> None:
    """``impctl run free --vcd F --vcd-to 0.2 --out D``: the file holds the window only (and
    the end of a frame still on the wire then), the run's outputs list it and the timeline;
    bad windows and engines are usage errors."""
    import json

    from impctl.host.cli import main

    vcd, out = tmp_path / "free.vcd", tmp_path / "out"
    assert main(["run", "free", "--duration", "0.3", "--vcd", str(vcd), "--vcd-to", "0.2",
                 "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert str(vcd) in r["files"] and str(out / "timeline.png") in r["files"]
    assert str(tmp_path / "free.full.vcd") in r["files"]
    dump = read_vcd(vcd)
    last = max(t for ch in dump.changes.values() for t, _ in ch)
    assert last * dump.step_s <= Fraction(2, 10) + Fraction(2, 10_000)  # (a frame < 0.2 ms)
    assert len(dump.signal("axis2.tick_done")) >= 4
    assert main(["run", "free", "--vcd", str(vcd), "--vcd-from", "0.2", "--vcd-to", "0.1"]) == 2
    assert "--vcd-to 0.1 must be after --vcd-from 0.2" in capsys.readouterr().err
    assert main(["run", "compare", "--vcd", str(vcd)]) == 2
    assert main(["run", "free", "--engine", "float", "--vcd", str(vcd)]) == 2


@pytest.mark.skipif(shutil.which("vcd2fst") is None or shutil.which("fst2vcd") is None,
                    reason="GTKWave's vcd2fst/fst2vcd are not installed (Debian: gtkwave)")
def test_gtkwave_reads_the_file(tmp_path: Path) -> None:
    """GTKWave's own reader converts figure3's first 0.1 s (every signal) to its FST format
    and back without losing a change of the CAN line, a DAC value or a routine name."""
    _, dump, (_, path) = _run("figure3", 0.2, tmp_path, boards=True, t_to_s=0.1)
    fst, back = tmp_path / "f3.fst", tmp_path / "back.vcd"
    subprocess.run(["vcd2fst", str(path), str(fst)], check=True, capture_output=True,
                   timeout=120)
    with back.open("w") as fh:
        subprocess.run(["fst2vcd", str(fst)], check=True, stdout=fh, timeout=120)
    again = read_vcd(back)
    for name in ("bus.can_rx", "axis2.dac", "axis2.routine", "axis3.busy"):
        a = [(t, str(v)) for t, v in dump.signal(name)]
        b = [(t, str(v)) for t, v in again.signal(name)]
        assert a == b and len(a) >= 3, name
