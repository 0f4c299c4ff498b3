"""A logic analyser on one axis board: what probes on its pins and a view of its CPU would
capture, each change dated to the T-state.

Signals (:data:`SIGNALS`): ``busy`` (the CPU is not halted), one line per interrupt handler
(``isr_timer``, ``isr_can_rx``, …: high from the acknowledge to the return), the watchdog kick,
the DAC write strobe and the 12-bit value it transfers, the tick-done strobe, the safe-state
flag (the firmware's ``safe`` byte, non-zero = safe; sampled at every routine boundary and
I/O, so it changes within a routine of the store), ``routine``: the innermost routine the
CPU is in (from the profiler's symbol table), ``main`` between routines, ``halt`` while halted,
or the busy-wait phase of ``tick`` (:data:`impctl.firmware.build.WAIT_PHASES`); and ``step``:
the step of the outermost routine the CPU is in (the routine it called, such as ``law_x`` in
``tick``, interrupt handlers aside; its own code or wait phase otherwise).

Strobes last one I/O write cycle (:data:`STROBE_T`). A probe attached while the CPU is inside
routines knows only those it sees entered.
"""

from __future__ import annotations

from impctl.firmware import hardware as hw
from impctl.firmware.build import Build

from .board import Board
from .profiler import Profiler

HALT_OPCODE = 0x76
STROBE_T = 4
"""T-states a strobe stays high: the I/O write cycle of an OUT (T1, T2, TW, T3)."""
ISR_SIGNALS = {"isr_timer": hw.VECTORS["VEC_TIMER"], "isr_can_rx": hw.VECTORS["VEC_CAN_RX"],
               "isr_can_tx": hw.VECTORS["VEC_CAN_TX"]}
"""Interrupt-handler lines, by the handler's name in the firmware."""
SIGNALS: dict[str, int | str] = {
    "busy": 1, **dict.fromkeys(ISR_SIGNALS, 1), "wdt_kick": 1, "dac_strobe": 1, "dac": 12,
    "tick_done": 1, "safe": 1, "routine": "string", "step": "string",
}
"""Each signal's width in bits, or ``"string"``."""
_STROBES = {hw.PORTS["PORT_WDT"]: "wdt_kick", hw.PORTS["PORT_DAC_HI"]: "dac_strobe",
            hw.PORTS["PORT_TICK_DONE"]: "tick_done"}

_HANDLERS = {v: k for k, v in ISR_SIGNALS.items()}

Change = tuple[int, int | str]


class BoardProbe:
    """Records :data:`SIGNALS` of ``board`` (running ``fw``) from now until :meth:`detach`."""

    def __init__(self, board: Board, fw: Build, profiler: Profiler | None = None) -> None:
        self.board = board
        self.node = board.config.node_id
        self.changes: dict[str, list[Change]] = {name: [] for name in SIGNALS}
        self._last: dict[str, int | str] = {}
        self._phases = fw.phases
        self._phase: tuple[str, int] | None = None  # (phase, stack depth it belongs to)
        self._safe_addr = fw.image.symbols.get("safe")
        self._halted = False
        self.profiler = profiler or Profiler(fw.routines, board.core)
        self.profiler.extra_breaks |= set(self._phases)
        self.profiler._sync_breakpoints()
        self._chained = board.core.trace  # the profiler's own hook
        board.core.trace = self._trace
        board.io_listeners.append(self._io)
        board.irq_listeners.append(self._irq)
        t = board.core.t
        self._halted = board.core.halting
        self._set("busy", t, 0 if self._halted else 1)
        self._set("dac", t, board.dac)
        for name in ("wdt_kick", "dac_strobe", "tick_done", *ISR_SIGNALS):
            self._set(name, t, 0)
        self._sample(t)

    def detach(self) -> None:
        """Stop recording; the board runs as without the probe."""
        b = self.board
        if self._io in b.io_listeners:
            b.io_listeners.remove(self._io)
        if self._irq in b.irq_listeners:
            b.irq_listeners.remove(self._irq)
        self.profiler.detach()

    # -- recording -------------------------------------------------------------------------
    def _set(self, name: str, t: int, value: int | str) -> None:
        if self._last.get(name) != value:
            self._last[name] = value
            self.changes[name].append((t, value))

    def _sample(self, t: int) -> None:
        stack = self.profiler.stack
        if self._phase is not None and self._phase[1] == len(stack):
            routine = self._phase[0]
        elif stack:
            routine = stack[-1]
        else:
            routine = "halt" if self._halted else "main"
        self._set("routine", t, routine)
        steps = [n for n in stack if not n.startswith("isr_")]
        if len(steps) > 1:
            step = steps[1]
        elif steps and self._phase is not None and self._phase[1] == 1:
            step = self._phase[0]
        elif steps:
            step = steps[0]
        else:
            step = stack[-1] if stack else routine
        self._set("step", t, step)
        for name in ISR_SIGNALS:
            self._set(name, t, int(name in stack))
        if self._safe_addr is not None:
            self._set("safe", t, int(self.board.core.read(self._safe_addr) != 0))

    def _trace(self, pc: int, sp: int) -> None:
        self._chained(pc, sp)
        core = self.board.core
        t = core.t
        if pc in self._phases:
            phase = self._phases[pc]
            self._phase = None if phase is None else (phase, len(self.profiler.stack))
        if core.read(pc) == HALT_OPCODE:
            self._halted = True
            self._set("busy", t, 0)
        self._sample(t)

    def _irq(self, t: int, vector: int) -> None:
        """The acknowledge: the CPU wakes, its handler's line rises (its entry follows)."""
        if self._halted:
            self._halted = False
            self._set("busy", t, 1)
        name = _HANDLERS.get(vector)
        if name is not None:
            self._set(name, t, 1)
            self._set("routine", t, name)

    def _io(self, t: int, port: int, value: int) -> None:
        name = _STROBES.get(port)
        if name is None:
            return
        self.changes[name] += [(t, 1), (t + STROBE_T, 0)]
        self._last[name] = 0
        if name == "dac_strobe":
            self._set("dac", t, self.board.dac)
        self._sample(t)
