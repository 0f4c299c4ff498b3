"""Waveforms of a rig run as a logic analyser would show them, written as a VCD file.

:class:`Waves` attaches to a :class:`~impctl.emulator.rig.Rig` (or to
:class:`~impctl.emulator.harness.BoardsOnBus`) and records, in a window of T-states: every frame
on the bus (with the instants it was queued, started and ended), a :class:`BoardProbe` on each
axis board, and the plant's encoder samples. :meth:`Waves.write_vcd` renders the CAN bus as the
bit-level line a transceiver's RX pin shows (:func:`impctl.protocol.bustiming.frame_line`: SOF
to intermission, stuff bits included, the ACK slot dominant), each frame from the instant the
bus model started it.

Time: VCD allows a timescale of only 1, 10 or 100 of a unit, so the file's unit is the
largest such step that divides both a T-state and a CAN bit time (100 ns for 2 MHz and
1 Mbit/s: a T-state is 5 steps, a bit 10). ``$comment`` in the header says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import can
from impctl.protocol import dbc
from impctl.protocol.bustiming import RECESSIVE, frame_line
from vcd import VCDWriter

from .probe import SIGNALS, BoardProbe

IDLE = "-"
"""A string signal's value when it names nothing (no frame on the bus)."""
_UNITS = (("s", 0), ("ms", -3), ("us", -6), ("ns", -9), ("ps", -12), ("fs", -15))


def timescale(clock_hz: int, bitrate: int) -> tuple[int, str, Fraction]:
    """(magnitude, unit, seconds per step) of the coarsest VCD timescale in which a T-state
    and a CAN bit are whole numbers of steps."""
    for unit, exp in _UNITS:
        for mag in (100, 10, 1):
            step = Fraction(mag) * Fraction(10) ** exp
            if (Fraction(1, clock_hz) / step).denominator == 1 and \
                    (Fraction(1, bitrate) / step).denominator == 1:
                return mag, unit, step
    raise ValueError(f"no VCD timescale fits a {clock_hz} Hz clock and {bitrate} bit/s")


@dataclass(frozen=True)
class WireFrame:
    """A frame as the bus model carried it, in T-states."""

    queued_t: int
    start_t: int
    end_t: int
    sender: int
    msg: can.Message


def frame_label(msg: can.Message) -> str:
    """The frame's DBC name and identifier (no spaces: a VCD string value)."""
    try:
        name = dbc.database().get_message_by_frame_id(msg.arbitration_id).name
    except KeyError:
        name = "frame"
    return f"{name}:{msg.arbitration_id:#05x}"


@dataclass
class Waves:
    """Record ``rig``'s signals from T-state ``t_from`` to ``t_to`` (None: to the end).
    ``boards=False`` records the bus and the plant only (no probes: full core speed)."""

    rig: object
    t_from: int = 0
    t_to: int | None = None
    boards: bool = True
    profilers: dict = field(default_factory=dict)
    """Profilers already on some boards' cores (node -> Profiler): their probes share them."""
    frames: list[WireFrame] = field(default_factory=list)
    samples: list[int] = field(default_factory=list)
    probes: dict[int, BoardProbe] = field(default_factory=dict)
    stopped: bool = False

    def __post_init__(self) -> None:
        rig = self.rig
        self.clock_hz: int = rig.clock_hz
        self.bitrate: int = rig.bus.bitrate
        self.budget_t: int = rig.budget_t
        rig.bus.observers.append(self._frame)
        if hasattr(rig, "sample_listeners"):
            rig.sample_listeners.append(self._sample)
        self._maybe_attach(self._now())

    def _now(self) -> int:
        return max(b.t for b in self.rig.boards.values())

    def _maybe_attach(self, t: int) -> None:
        """Probes go on a period before the window, so that they know the routines by then."""
        if self.boards and not self.probes and not self.stopped and \
                t >= self.t_from - self.budget_t:
            for node, board in self.rig.boards.items():
                self.probes[node] = BoardProbe(board, self.rig.fw, self.profilers.get(node))

    def _frame(self, queued: int, start: int, end: int, sender: int, msg: can.Message) -> None:
        if self.stopped or end < self.t_from or (self.t_to is not None and start > self.t_to):
            return
        self.frames.append(WireFrame(queued, start, end, sender, msg))

    def _sample(self, t: int) -> None:
        if self.stopped:
            return
        if self.t_to is not None and t > self.t_to:
            self.stop()
            return
        self._maybe_attach(t)
        if t >= self.t_from:
            self.samples.append(t)

    def stop(self) -> None:
        """End the recording: the probes come off, the run goes on at full speed."""
        for p in self.probes.values():
            p.detach()
        self.stopped = True

    # -- output ----------------------------------------------------------------------------
    def line_changes(self) -> list[tuple[Fraction, int]]:
        """The CAN line's level changes, in seconds: idle recessive, each frame's bits from
        its start."""
        bit_s = Fraction(1, self.bitrate)
        out: list[tuple[Fraction, int]] = []
        level = RECESSIVE
        for f in sorted(self.frames, key=lambda f: f.start_t):
            m = f.msg
            line = frame_line(m.arbitration_id, bytes(m.data), remote=m.is_remote_frame,
                              dlc=m.dlc)
            t0 = Fraction(f.start_t, self.clock_hz)
            for i, bit in enumerate(line.bits):
                if bit != level:
                    out.append((t0 + i * bit_s, bit))
                    level = bit
        return out

    def signals(self) -> list[tuple[str, str, int | str, int | str, list]]:
        """Every signal recorded: (scope, name, width in bits or ``"string"``, its value at
        power-on, its changes as (seconds from power-on, value)), in the files' order."""
        per_t = Fraction(1, self.clock_hz)
        spans = []
        for f in sorted(self.frames, key=lambda f: f.start_t):
            spans += [(f.start_t * per_t, frame_label(f.msg)), (f.end_t * per_t, IDLE)]
        sent = sorted(f.queued_t for f in self.frames if f.sender == 0)
        out: list[tuple[str, str, int | str, int | str, list]] = [
            ("bus", "can_rx", 1, RECESSIVE, self.line_changes()),
            ("bus", "frame", "string", IDLE, spans),
            ("supervisor", "send", 1, 0,
             [(t * per_t + d, v) for t in sent for d, v in ((0, 1), (per_t, 0))]),
            ("plant", "sample", 1, 0,
             [(t * per_t + d, v) for t in self.samples for d, v in ((0, 1), (per_t, 0))])]
        for node, probe in sorted(self.probes.items()):
            for name, kind in SIGNALS.items():
                out.append((f"axis{node}", name, kind, IDLE if kind == "string" else 0,
                            [(t * per_t, v) for t, v in probe.changes[name]]))
        return out

    def write_vcd(self, path: Path) -> tuple[Path, Path]:
        """Everything recorded, clipped to the window, as two VCD files: at ``path`` the
        one-bit signals (the CAN line, the strobes, each board's busy, interrupt and safe
        lines) as a logic analyser's software reads them — one scope named ``libsigrok``, as
        libsigrok's own VCD output writes, each name ``scope.signal`` and unique, no strings
        and no vectors (sigrok 0.5 stops at a vector and warns at each string) — and at
        :func:`full_path` every signal by its scope, the frames' DBC names, the DAC values and
        the routines too (GTKWave). Returns both paths."""
        mag, unit, step = timescale(self.clock_hz, self.bitrate)
        per_t = Fraction(1, self.clock_hz) / step
        # to the window's end, or past it to the end of a frame still on the wire then (a
        # decoder reads every frame whole)
        t_end = max([self.t_to, *(f.end_t for f in self.frames)]) if self.t_to is not None \
            else max([self._now(), *(f.end_t for f in self.frames)])
        comment = (f"impctl rig: {self.clock_hz} Hz CPUs (1 T-state = {per_t} steps of "
                   f"{mag} {unit}), CAN at {self.bitrate} bit/s; window T {self.t_from}.."
                   f"{t_end}")
        signals = [(scope, name, kind, init, [(at / step, v) for at, v in changes])
                   for scope, name, kind, init, changes in self.signals()]
        window = (self.t_from * per_t, t_end * per_t)
        full = full_path(path)
        _write_vcd(full, signals, window, f"{mag} {unit}", comment)
        _write_vcd(path, [(LOGIC_SCOPE, f"{scope}.{name}", kind, init, changes)
                          for scope, name, kind, init, changes in signals if kind == 1],
                   window, f"{mag} {unit}", comment + f"; the one-bit signals of {full.name}")
        return path, full


LOGIC_SCOPE = "libsigrok"
"""The one scope of the logic file: libsigrok's VCD output writes its channels in a scope of
its package's name, which its VCD input leaves out of the channel names (sigrok 0.5 names a
channel by its reference alone, with any scope)."""


def full_path(path: Path) -> Path:
    """Where :meth:`Waves.write_vcd` puts every signal beside the logic file at ``path``:
    ``FILE.vcd`` → ``FILE.full.vcd``."""
    return path.with_name(f"{path.stem}.full{path.suffix}")


def _write_vcd(path: Path, signals: list[tuple[str, str, int | str, int | str, list]],
               window: tuple[Fraction, Fraction], timescale: str, comment: str) -> None:
    """``signals`` (as :meth:`Waves.signals`, their changes in steps) clipped to ``window``
    (first and last step): the last change before it is the value at its start."""
    lo, hi = window
    events: list[tuple[int, int, object, int | str]] = []  # (step, order, var, value)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as fh, VCDWriter(fh, timescale=timescale, comment=comment,
                                         init_timestamp=int(lo), date="") as w:
        for scope, name, kind, init, changes in signals:
            if kind == "string":
                var = w.register_var(scope, name, "string", init=init)
            else:
                var = w.register_var(scope, name, "wire", size=kind, init=init)
            start = init
            for at, value in changes:
                if at <= lo:
                    start = value
                elif at <= hi:
                    events.append((math.ceil(at), len(events), var, value))
            events.append((int(lo), -1 - len(events), var, start))
        for at, _, var, value in sorted(events, key=lambda e: (e[0], e[1])):
            w.change(var, max(at, int(lo)), value)
