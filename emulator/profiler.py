"""Exact T-states per routine, inclusive of what the routine calls.

A routine is entered when the PC reaches one of its entry points (a CALL target or an interrupt
handler; see ``firmware.build.routine_entries``) and left when the PC reaches the return address
that was on the stack at entry with the stack pointer back above it. On ``z80-python`` the
profiler sees every instruction; on the C++ core it sees the same boundaries through breakpoints
at the entries and at the pending return addresses, so both give the same counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .cores import Core, CppCore


@dataclass
class RoutineStats:
    calls: int = 0
    total_t: int = 0
    min_t: int | None = None
    max_t: int = 0

    def add(self, t: int) -> None:
        self.calls += 1
        self.total_t += t
        self.max_t = max(self.max_t, t)
        self.min_t = t if self.min_t is None else min(self.min_t, t)


@dataclass
class _Frame:
    name: str
    sp: int
    ret: int
    t0: int


@dataclass
class Profiler:
    entries: dict[int, str]
    core: Core
    stats: dict[str, RoutineStats] = field(default_factory=dict)
    extra_breaks: set[int] = field(default_factory=set)
    """Further addresses the C++ core stops at, so that a tracer chained behind the profiler
    sees them (wait loops, HALTs are always seen)."""
    _stack: list[_Frame] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.core.trace = self.on_instruction
        self._sync_breakpoints()

    def _sync_breakpoints(self) -> None:
        if isinstance(self.core, CppCore):
            self.core.set_breakpoints(set(self.entries) | self.extra_breaks
                                      | {f.ret for f in self._stack})

    def on_instruction(self, pc: int, sp: int) -> None:
        t = self.core.t
        changed = False
        while self._stack and pc == self._stack[-1].ret and sp >= self._stack[-1].sp + 2:
            f = self._stack.pop()
            self.stats.setdefault(f.name, RoutineStats()).add(t - f.t0)
            changed = True
        # Discard frames a reset or a stack switch abandoned.
        while self._stack and sp > self._stack[-1].sp + 2:
            self._stack.pop()
            changed = True
        name = self.entries.get(pc)
        if name is not None:
            ret = self.core.read(sp) | self.core.read((sp + 1) & 0xFFFF) << 8
            self._stack.append(_Frame(name, sp, ret, t))
            changed = True
        if changed:
            self._sync_breakpoints()

    @property
    def stack(self) -> list[str]:
        """The routines the CPU is in now, outermost first."""
        return [f.name for f in self._stack]

    def detach(self) -> None:
        """Stop tracing: the core runs without the profiler's stops from here on."""
        self.core.trace = None
        if isinstance(self.core, CppCore):
            self.core.set_breakpoints(set())

    def report(self) -> dict[str, dict[str, int]]:
        """Per routine: calls, and min/max/mean inclusive T-states per call."""
        return {
            name: {
                "calls": s.calls,
                "min_t": s.min_t or 0,
                "max_t": s.max_t,
                "mean_t": round(s.total_t / s.calls) if s.calls else 0,
            }
            for name, s in sorted(self.stats.items())
        }
