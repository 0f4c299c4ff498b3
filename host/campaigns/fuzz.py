"""Fuzzing one axis board's receive path with random and mutated CAN frames.

After every frame the board is checked: the PC in ROM, the stack pointer inside its region, no
board fault (writes to ROM or unmapped memory, watchdog), the committed parameter set one of
the valid sets the fuzzer sends (anything else got in without a valid command), and the
firmware's acceptance state (committed set, sequence, rejection counters) equal to the golden
model's (``firmware.acceptance``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import can
import numpy as np
from impctl.emulator.board import Board, BoardConfig
from impctl.firmware import hardware as hw
from impctl.firmware.acceptance import REASONS, Acceptor, limits
from impctl.firmware.build import DEFAULT_RATE_HZ, cached
from impctl.firmware.golden import ParamSet
from impctl.firmware.safety import LOCAL_ISR_T
from impctl.protocol import dbc
from impctl.protocol.codec import (
    ALIVE_MOD,
    JS_DLC,
    JS_TICK,
    Encoder,
    crc8,
    joint_state,
    joint_state_taken,
    params_from_command,
    partial,
    partial_taken,
)
from impctl.protocol.dbc import AXES
from impctl.reference.scenarios import contact, figure3

from . import campaign

KINDS = ("random", "command_random", "bit_flip", "out_of_range", "replay", "wrong_dlc",
         "remote", "bad_seq", "partial_set", "valid_set", "joint_state", "partial")
WEIGHTS = (0.17, 0.14, 0.16, 0.12, 0.1, 0.05, 0.03, 0.03, 0.02, 0.06, 0.06, 0.06)
EDGE_CLEAR_T = 2000
"""A partial is delivered no closer than this to a timer edge, before or after it (and, with
the local loop, its correction's LOCAL_ISR_T more: that interrupt runs at the edge before the
tick starts): the tick's start (which the edge's interrupt only requests) clears the partials
taken and ages the states, and the golden model reads both before the frame arrives."""


def _valid_sets() -> list[ParamSet]:
    """Parameter sets inside the limits: the scenarios' commands, with and without a hill."""
    sc = figure3()
    out = [params_from_command(sc.command_for(0.0, None)),
           params_from_command(sc.command_for(0.0, np.array([0.7, 0.0, 0.7]))),
           params_from_command(contact().command)]
    return out


def commands_done(board: Board, sym: dict[str, int], limit_t: int = 2_000_000) -> None:
    """Run the board until its command queue is empty and no COMMIT is half-way through its
    stages (the firmware accepts commands in the main line, between ticks)."""
    t0 = board.t
    while board.t - t0 < limit_t:
        count, stage = board.read_ram(sym["cq_count"], 1)[0], board.read_ram(sym["c_stage"], 1)[0]
        if count == 0 and stage == 0:
            return
        board.run_until(board.t + 500)
    raise RuntimeError(f"the command queue did not drain within {limit_t} T")


class Fuzzer:
    def __init__(self, seed: int | list[int] = 0, core: str = "z80", node: int = 1,
                 gap_t: int = 6000, rate_hz: int = DEFAULT_RATE_HZ) -> None:
        self.gap_t = gap_t
        self._last_t = 0
        self.rng = np.random.default_rng(seed)
        self.fw = cached("axis", rate_hz)  # the rate's design (25 Hz: the local loop)
        self.lim = limits(rate_hz)
        self.sym = self.fw.image.symbols
        self.board = Board(self.fw.rom, BoardConfig(node_id=node, rate_hz=self.fw.rate_hz,
                                                    core=core))
        self.board.run_until(20_000)  # past init
        self.golden = Acceptor(cmd_base=dbc.message("CMD_X0").frame_id,
                               commit_id=dbc.message("COMMIT").frame_id, rate_hz=rate_hz)
        self.enc = Encoder()
        self.sets = _valid_sets()
        self._valid_bytes = {p.to_bytes() for p in self.sets}
        self.history: list[can.Message] = []
        self.expected = bytes(60)  # the committed set: zeros until a valid set is committed
        self.stats = Counter()
        self.rejected = Counter({r: 0 for r in REASONS})
        # the golden model of the joint states the axis takes: per axis the TICK and count it
        # took last (RAM starts zeroed), and the frames it refused since the last check
        self.js_ids = {m.frame_id: n for n, m in dbc.families()["JOINT_STATE"].items()}
        self.js_tick = dict.fromkeys(self.js_ids.values(), 0)
        self.js_pos: dict[int, int] = {}
        self.js_refused = 0
        # the golden model of the partials it takes: per tick (its TICK count) the senders
        # whose good share came, and each one's slot
        self.part_ids = {m.frame_id: n for n, m in dbc.families()["PARTIAL"].items()}
        self.part_tick: int | None = None
        self.part_have: set[int] = set()
        self.part_slot: dict[int, bytes] = {}
        self.node = node
        self.by_kind = Counter()

    # -- frames ------------------------------------------------------------------------------
    def _seal(self, can_id: int, payload6: bytes) -> can.Message:
        alive = self.enc.seq % ALIVE_MOD  # the pending set's counter
        body = payload6 + bytes([alive])
        return can.Message(arbitration_id=can_id, data=body + bytes([crc8(can_id, body)]),
                           is_extended_id=False)

    def _frames(self, kind: str) -> list[can.Message]:
        rng = self.rng
        base = dbc.message("CMD_X0").frame_id
        if kind == "random":
            dlc = int(rng.integers(0, 9))
            return [can.Message(arbitration_id=int(rng.integers(0, 0x800)), dlc=dlc,
                                data=rng.bytes(dlc), is_extended_id=False)]
        if kind == "command_random":
            return [can.Message(arbitration_id=base + int(rng.integers(0, 16)),
                                data=rng.bytes(8), is_extended_id=False)]
        if kind == "wrong_dlc":
            dlc = int(rng.choice([0, 1, 2, 3, 4, 5, 6, 7]))
            return [can.Message(arbitration_id=base + int(rng.integers(0, 16)), dlc=dlc,
                                data=rng.bytes(dlc), is_extended_id=False)]
        if kind == "remote":
            return [can.Message(arbitration_id=int(rng.integers(0, 0x800)), is_remote_frame=True,
                                dlc=int(rng.integers(0, 9)), is_extended_id=False)]
        if kind == "replay":
            if not self.history:
                return []
            return [self.history[int(rng.integers(0, len(self.history)))]]
        if kind == "bit_flip":
            p = self.sets[int(rng.integers(0, len(self.sets)))]
            msg = Encoder(seq=self.enc.seq).frames(p, full=True)[int(rng.integers(0, 11))]
            data = bytearray(msg.data)
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(0, 8))] ^= 1 << int(rng.integers(0, 8))
            msg.data = data
            return [msg]
        if kind == "out_of_range":
            return [self._out_of_range(base)]
        if kind == "joint_state":
            return [self._joint_state()]
        if kind == "partial":
            return [self._partial()]
        if kind == "bad_seq":  # a COMMIT sealed for the pending set, with a wrong SEQ
            last = self.golden.last_seq or 0
            seq = (last + int(rng.choice([0, 2, 3, 0x8000]))) & 0xFFFF
            commit = dbc.message("COMMIT").frame_id
            return [self._seal(commit, seq.to_bytes(2, "little") + b"\xff\x03" + bytes(2))]
        if kind == "partial_set":  # a valid set with one record missing
            p = self.sets[int(rng.integers(0, len(self.sets)))]
            frames = Encoder(seq=self.golden.last_seq or 0).frames(p, full=True)
            del frames[int(rng.integers(0, 10))]
            return frames
        # a whole valid set, all ten records and its COMMIT, after the last one the axis
        # accepted (as the supervisor learns it from AXIS_E2E)
        p = self.sets[int(rng.integers(0, len(self.sets)))]
        self.enc.seq = self.golden.last_seq or 0
        frames = self.enc.frames(p, full=True)
        self._pending_valid = p.to_bytes()
        return frames

    def _joint_state(self) -> can.Message:
        """Another axis's JOINT_STATE: sealed with a new TICK, its last TICK again, with bits
        flipped, or of a wrong length."""
        rng = self.rng
        n = int(rng.choice([k for k in self.js_tick if k != self.node]))
        last = self.js_tick[n]
        tick = last if rng.random() < 0.2 else int(rng.integers(0, 256))
        msg = joint_state(n, int(rng.integers(0, 65536)), tick)
        how = rng.random()
        if how < 0.25:
            data = bytearray(msg.data)
            data[int(rng.integers(0, JS_DLC))] ^= 1 << int(rng.integers(0, 8))
            msg.data = data
        elif how < 0.35:  # shorter, or longer with bytes after the CRC
            dlc = int(rng.choice([k for k in range(9) if k != JS_DLC]))
            data = (bytes(msg.data) + bytes(rng.integers(0, 256, 8).astype("uint8")))[:dlc]
            msg = can.Message(arbitration_id=msg.arbitration_id, data=data,
                              is_extended_id=False)
        return msg

    def _partial(self) -> can.Message:
        """Another axis's PARTIAL: sealed for the set in use with the TICK the axis expects
        (its state's, or that plus the state's age), with a TICK at random, for another set,
        with bits flipped, of a wrong length, or a remote frame."""
        rng = self.rng
        n = int(rng.choice([k for k in AXES if k != self.node]))
        rd = self.board.read_ram
        age = rd(self.sym["rx_age"] + n - 1, 1)[0]
        tick = self.js_tick[n] + (age if rng.random() < 0.5 else 0)
        set_crc = rd(self.sym["u_crc"], 1)[0]
        how = rng.random()
        if 0.4 <= how < 0.55:
            tick = int(rng.integers(0, 256))
        elif 0.55 <= how < 0.65:
            set_crc ^= int(rng.integers(1, 256))
        force = tuple(int(v) for v in rng.integers(-32768, 32768, 3))
        msg = partial(n, force, tick, set_crc)
        if 0.65 <= how < 0.85:
            data = bytearray(msg.data)
            data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
            msg.data = data
        elif 0.85 <= how < 0.95:
            dlc = int(rng.integers(0, 8))
            msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data)[:dlc],
                              is_extended_id=False)
        elif how >= 0.95:
            msg = can.Message(arbitration_id=msg.arbitration_id, is_remote_frame=True, dlc=8,
                              is_extended_id=False)
        return msg

    def _partial_golden(self, msg: can.Message) -> None:
        """Before a partial reaches the board: the golden model's verdict from the board's
        tick, its states' ages and the set in use at that moment (kept clear of a timer
        edge)."""
        b, rd, sym = self.board, self.board.read_ram, self.sym
        # with the local loop, its correction at the edge comes before the tick starts
        clear = EDGE_CLEAR_T + (LOCAL_ISR_T if self.fw.local_n else 0)
        since = b.t - (b.next_edge - b.config.budget_t)
        if b.next_edge - b.t < clear:
            b.run_until(b.next_edge + clear)
        elif since < clear:
            b.run_until(b.t + clear - since)
        tick = rd(sym["tick_count"], 1)[0]
        if tick != self.part_tick:  # a new tick: no share taken yet
            self.part_tick, self.part_have = tick, set()
        n = self.part_ids[msg.arbitration_id]
        age = rd(sym["rx_age"] + n - 1, 1)[0]
        if partial_taken(msg, self.js_tick[n], age, rd(sym["u_crc"], 1)[0],
                         n in self.part_have):
            self.part_have.add(n)
            self.part_slot[n] = bytes(msg.data)[:6]
            self.stats["partials_taken"] += 1

    def _partial_check(self) -> None:
        """Right after the board handled a partial: the shares it took this tick, and their
        slots, equal the golden model's."""
        rd, sym = self.board.read_ram, self.sym
        mask = rd(sym["part_mask"], 1)[0]
        want = sum(1 << (n - 1) for n in self.part_have)
        slots_ok = all(rd(sym["rx_part"] + 8 * (n - 1), 6) == self.part_slot[n]
                       for n in self.part_have)
        if mask != want or not slots_ok:
            self.stats["mismatches_vs_golden"] += 1

    def _joint_state_golden(self, msg: can.Message) -> None:
        n = self.js_ids.get(msg.arbitration_id)
        if n is None or msg.is_remote_frame:
            return
        if joint_state_taken(msg, self.js_tick[n]):
            self.js_tick[n] = msg.data[JS_TICK]
            self.js_pos[n] = int.from_bytes(bytes(msg.data[:2]), "little")
        else:
            self.js_refused += 1

    def _out_of_range(self, base: int) -> can.Message:
        """A record with one value beyond its limit, correctly sealed for the pending set."""
        rng = self.rng
        lim = self.lim
        bad = {1: [(0, -1), (0, lim["K_ROW"] + 1)], 2: [(0, lim["K_ROW"] + 1)],
               3: [(0, lim["B"] + 1), (1, 0), (1, lim["ELIM"] + 1), (2, 8)],
               4: [(2, lim["F"] + 1), (0, -lim["F"] - 1)],
               6: [(0, lim["IOTA_MIN"] - 1), (1, lim["GAIN"] + 1), (1, -1)],
               8: [(0, lim["IOTA_MAX"] + 1), (1, 5000)],
               9: [(0, lim["RL"] + 1), (1, lim["TL"] + 1)]}
        k = int(rng.choice(list(bad)))
        field, value = bad[k][int(rng.integers(0, len(bad[k])))]
        rec = list(self.sets[0].records()[k])
        rec[field] = value
        if k in (6, 8) and field == 1 and value == 5000:
            rec[0] = lim["IOTA_MIN"]  # in range on its own, but the peak force is not
        payload = b"".join((v & 0xFFFF).to_bytes(2, "little") for v in rec)
        return self._seal(base + k, payload)

    # -- checking ------------------------------------------------------------------------------
    def _committed(self) -> bytes:
        rd = self.board.read_ram
        fresh = rd(self.sym["fresh"], 1)[0]
        ptr = int.from_bytes(rd(self.sym["p_r" if fresh else "p_u"], 2), "little")
        return rd(ptr, 60)

    def _deliver(self, msg: can.Message) -> None:
        """Deliver one frame and run until the board has handled it, and at least ``gap_t``
        T-states after the previous frame (a busy bus, not a saturated one: the control
        loop keeps running; ``impctl run flood`` is the saturated case)."""
        b = self.board
        b.run_until(self._last_t + self.gap_t)
        is_partial = msg.arbitration_id in self.part_ids and not msg.is_extended_id
        if is_partial:
            self._partial_golden(msg)
        b.deliver(msg)
        t0 = b.t
        b.run_until(b.t + 200)
        while b.can.fifo and b.t - t0 < 200_000:
            b.run_until(b.t + 300)
        b.run_until(b.t + 100)  # the handler's epilogue
        if is_partial:
            self._partial_check()
        commands_done(b, self.sym)
        while not b.core.accepts():  # not inside a DI window (the tick swapping its sets)
            b.run_until(b.t + 4)
        self._last_t = t0

    def _check(self) -> None:
        b, rd, sym = self.board, self.board.read_ram, self.sym
        if not hw.ROM_START <= b.core.pc < hw.ROM_START + hw.ROM_SIZE:
            self.stats["pc_outside_rom"] += 1
        sp = b.core.sp
        if not hw.STACK_TOP - hw.STACK_SIZE <= sp <= hw.STACK_TOP:
            self.stats["stack_overflow"] += 1
        if b.faults:
            self.stats["crashes"] += len(b.faults)
            b.faults.clear()
        committed = self._committed()
        if committed != self.expected:
            # A change to one of the valid sets is a valid command's doing (a partial set whose
            # missing record was supplied, identically, by a replay of the same set is one);
            # any other content got in without a valid command.
            if committed not in self._valid_bytes:
                self.stats["accepted_invalid"] += 1
            self.expected = committed  # count each unexpected change once
        # the firmware's counters, read and cleared so they never saturate
        counts = rd(sym["rej_counts"], len(REASONS))
        b.core.write_block(sym["rej_counts"], bytes(len(REASONS)))
        for r, n in zip(REASONS, counts, strict=True):
            self.rejected[r] += n
            if n != self.golden.rejected[r]:
                self.stats["mismatches_vs_golden"] += 1
        self.golden.rejected = dict.fromkeys(REASONS, 0)
        # joint states: the TICK and count taken per axis, the refusals (read and cleared)
        refused = rd(sym["js_bad"], 1)[0]
        b.core.write_block(sym["js_bad"], b"\0")
        self.rejected["state"] += refused
        ticks = rd(sym["js_tick"], 3)
        pos = {n: int.from_bytes(rd(sym["rx_pos"] + 2 * (n - 1), 2), "little")
               for n in self.js_pos if n != self.node}
        if refused != self.js_refused or list(ticks) != [self.js_tick[n] for n in AXES] \
                or any(pos[n] != self.js_pos[n] for n in pos):
            self.stats["mismatches_vs_golden"] += 1
        self.js_refused = 0
        seq = int.from_bytes(rd(sym["last_seq"], 2), "little")
        if committed != bytes(self.golden.committed) or \
                (self.golden.last_seq is not None and seq != self.golden.last_seq):
            self.stats["mismatches_vs_golden"] += 1

    def run(self, frames: int, progress: Callable[[int, int], None] | None = None) -> dict:
        sent = 0
        while sent < frames:
            kind = str(self.rng.choice(KINDS, p=WEIGHTS))
            self._pending_valid = None
            batch = self._frames(kind)[:frames - sent]
            commit_id = dbc.message("COMMIT").frame_id
            for msg in batch:
                self._deliver(msg)
                outcome = self.golden.frame(msg.arbitration_id, bytes(msg.data), dlc=msg.dlc,
                                            remote=msg.is_remote_frame)
                self._joint_state_golden(msg)
                if kind == "valid_set" and msg.arbitration_id == commit_id:
                    # accepted unless a record out of limits (sealed for this very set by an
                    # earlier out_of_range frame) poisoned it: then the set stays as it was
                    self.stats["valid_sets_sent"] += 1
                    if outcome == "commit":
                        self.expected = self._pending_valid
                        self.stats["valid_sets_committed"] += 1
                self._check()
                if msg.arbitration_id < 0x7E0:
                    self.history.append(msg)
                    if len(self.history) > 500:
                        self.history.pop(0)
                self.by_kind[kind] += 1
                sent += 1
                if progress is not None:
                    progress(sent, frames)
        sym = self.sym
        return {
            "frames": sent,
            "crashes": self.stats["crashes"],
            "accepted_invalid": self.stats["accepted_invalid"],
            "rejected": dict(self.rejected),
            "pc_outside_rom": self.stats["pc_outside_rom"],
            "stack_overflow": self.stats["stack_overflow"],
            "mismatches_vs_golden": self.stats["mismatches_vs_golden"],
            "valid_sets_sent": self.stats["valid_sets_sent"],
            "valid_sets_committed": self.stats["valid_sets_committed"],
            "partials_taken": self.stats["partials_taken"],
            "firmware_commits_mod_256": self.board.read_ram(sym["commits"], 1)[0],
            "by_kind": dict(self.by_kind),
            "simulated_s": self.board.t / self.board.config.clock_hz,
        }


FUZZ_CHUNK = 10_000
"""Frames per work item of a fuzz campaign: item j is a fresh board fuzzed from its own
generator (seed, j), so the merged counts are the same for any number of workers."""


def _fuzz_chunk(item: tuple[int, int, int, str, int]) -> dict:
    seed, j, frames, core, rate_hz = item
    return Fuzzer([seed, j], core, rate_hz=rate_hz).run(frames)


SUMMED = ("frames", "crashes", "accepted_invalid", "pc_outside_rom", "stack_overflow",
          "mismatches_vs_golden", "valid_sets_sent", "valid_sets_committed", "partials_taken",
          "simulated_s")
"""The counts of a fuzz run that add up over boards."""


def merge(results: list[dict]) -> dict:
    """The counts of several fuzz runs added up (``firmware_commits_mod_256``: each board's
    commit counter, in item order)."""
    rejected: Counter[str] = Counter()
    by_kind: Counter[str] = Counter()
    for r in results:
        rejected.update(r["rejected"])
        by_kind.update(r["by_kind"])
    return {**{key: sum(r[key] for r in results) for key in SUMMED},
            "firmware_commits_mod_256": [r["firmware_commits_mod_256"] for r in results],
            "rejected": dict(rejected), "by_kind": dict(by_kind), "boards": len(results)}


def fuzz(frames: int, seed: int = 0, core: str = "z80", progress=None,
         workers: int | None = None, scheduler: str | None = None,
         chunk: int = FUZZ_CHUNK, rate_hz: int = DEFAULT_RATE_HZ) -> dict:
    """``frames`` fuzz frames to axis boards in chunks of ``chunk`` (a fresh board each), on
    ``workers`` processes (default every core) or a Dask ``scheduler``, the firmware built for
    ``rate_hz`` (its design: at 25 Hz the local loop)."""
    items = [(seed, j, min(chunk, frames - j * chunk), core, rate_hz)
             for j in range(-(-frames // chunk))]
    done = None if progress is None else \
        (lambda k, _n: progress(min(k * chunk, frames), frames))
    try:
        return {**merge(campaign.run(_fuzz_chunk, items, workers, scheduler, done)),
                "interrupted": False}
    except campaign.Interrupted as stop:  # Ctrl-C: the counts of the boards that finished
        if not stop.done:
            raise
        return {**merge(stop.done), "interrupted": True}
