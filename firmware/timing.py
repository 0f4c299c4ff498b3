"""Exact T-states of an encoded instruction, measured on the ``z80-python`` core.

Each instruction is executed in a scratch machine under the conditions that decide its timing
(flags all clear / all set; B and BC counters at 0, 1 and 2), and the distinct counts the core
reports are returned, fastest first: ``(4,)`` for NOP, ``(7, 12)`` for JR NZ (not taken, taken),
``(16, 21)`` for LDIR (last, repeating). No T-state table is typed here: the core's documented
counts are the single source.
"""

from __future__ import annotations

from functools import cache

from z80_python import Z80CPU


@cache
def tstates(code: bytes) -> tuple[int, ...]:
    """Distinct T-state counts of the instruction whose bytes are ``code``."""
    seen: set[int] = set()
    for flags in (0x00, 0xFF):
        for bc in (0x0001, 0x0101, 0x0202):
            mem = bytearray(0x10000)
            mem[0x4000 : 0x4000 + len(code)] = code
            cpu = Z80CPU(mem.__getitem__, mem.__setitem__, read_port=lambda p: 0)
            cpu.pc = 0x4000
            cpu.sp = 0x8000
            cpu.f = flags
            cpu.b, cpu.c = bc >> 8, bc & 0xFF
            cpu.h, cpu.l = 0x90, 0x00
            cpu.d, cpu.e = 0xA0, 0x00
            seen.add(cpu.step())
    return tuple(sorted(seen))


def format_tstates(ts: tuple[int, ...] | None) -> str:
    """``"4"``, ``"7/12"``, or empty for data."""
    return "/".join(str(t) for t in ts) if ts else ""
