"""Two interchangeable Z-80 cores behind one small interface.

``z80`` (C++, fast) and ``z80-python`` (pure Python, one documented rule per method) are both
real, independently written cores. The board drives either the same way: run to a T-state
deadline (stopping at the first instruction boundary at or after it), stop early after an
instruction that the board flagged, accept a maskable interrupt with a vector byte. Elapsed
T-states are counted exactly; time spent executing HALT is counted separately.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Callable
from functools import cache

import z80
from impctl.firmware.hardware import RAM_SIZE, RAM_START
from z80_python import Z80CPU

HALT_OPCODE = 0x76
_ENABLES = re.compile(rb"\xFB|\xED[\x45\x4D\x55\x5D\x65\x6D\x75\x7D]")
"""EI, and RETN/RETI with their ED-page mirrors (ED 45 + 8n): where IFF1 may turn on."""

IoRead = Callable[[int], int]
IoWrite = Callable[[int, int], None]


@cache
def io_offsets() -> dict[tuple[int, int], int]:
    """T-states from the start of each I/O instruction to its I/O access on the C++ core,
    measured once (on first use) in a scratch machine: the C++ core reports time per machine
    cycle, and the board dates every I/O access at the start of its instruction (as
    z80-python does)."""
    forms = [(0xDB, 0x10), (0xD3, 0x10)]
    forms += [(0xED, 0x40 | r << 3 | k) for r in range(8) for k in (0, 1)]
    forms += [(0xED, b) for b in (0xA2, 0xA3, 0xAA, 0xAB, 0xB2, 0xB3, 0xBA, 0xBB)]
    out: dict[tuple[int, int], int] = {}
    for b0, b1 in forms:
        m = z80.Z80Machine()
        m.set_memory_block(0x100, bytes([b0, b1, HALT_OPCODE]))
        m.pc, m.b = 0x100, 2
        seen: list[int] = []
        m.set_input_callback(lambda p, _m=m, _s=seen: _s.append(_m.frame_tick) or 0)
        m.set_output_callback(lambda p, v, _m=m, _s=seen: _s.append(_m.frame_tick))
        start = m.frame_tick
        m.ticks_to_stop = 1
        m.run()
        key = (b0, b1) if b0 == 0xED else (b0, -1)
        out[key] = seen[0] - start
    return out


class Core(ABC):
    """Everything a board uses of a core; both cores implement it. ``t`` is elapsed T-states
    since construction."""

    name = ""
    t: int
    halted_t: int
    """T-states spent in HALT so far (the HALT instruction itself included)."""

    def __init__(self) -> None:
        self.t = 0
        self.halted_t = 0
        self._halt_since: int | None = None
        self._stop = False
        self.trace: Callable[[int, int], None] | None = None
        """Called as trace(pc, sp) before each instruction where the core supports it."""

    def request_stop(self) -> None:
        """From an I/O callback: return from :meth:`run_until` after this instruction."""
        self._stop = True

    def io_time(self) -> int:
        """From an I/O callback: the T-state at which the current instruction started."""
        return self.t

    @abstractmethod
    def run_until(self, deadline: int) -> None:
        """Run to the first instruction boundary at or after T-state ``deadline`` (or earlier,
        after an instruction that requested a stop)."""

    def run_until_accepting(self, deadline: int) -> None:
        """Run, one instruction after another, to the first boundary at which a maskable
        interrupt would be accepted, or to the first at or after ``deadline``, or until an
        instruction requests a stop: where :meth:`run_until` with each boundary as its
        deadline would stop (at least one instruction runs)."""
        self.run_until(self.t)
        while self.t < deadline and not self._stop and not self.accepts():
            self.run_until(self.t)

    @abstractmethod
    def accepts(self) -> bool:
        """Would a maskable interrupt be accepted at this boundary?"""

    @abstractmethod
    def accept_interrupt(self, vector: int) -> bool:
        """Take a maskable interrupt (IM 2) with this vector byte, if it is accepted now."""

    @abstractmethod
    def reset(self) -> None:
        """The /RESET line: PC 0, interrupts off."""

    @abstractmethod
    def jump(self, pc: int, sp: int, interrupts: bool = False) -> None:
        """Continue at ``pc`` with stack ``sp``, not halted, interrupts disabled (enabled with
        ``interrupts``)."""

    @property
    @abstractmethod
    def pc(self) -> int: ...

    @property
    @abstractmethod
    def sp(self) -> int: ...

    @abstractmethod
    def read(self, addr: int) -> int:
        """The byte at ``addr``."""

    @abstractmethod
    def write_ram(self, addr: int, value: int) -> None:
        """Store a byte without the board's write checks (tests and harnesses)."""

    @abstractmethod
    def write_block(self, addr: int, data: bytes) -> None:
        """Store bytes without the board's write checks (tests and harnesses)."""

    def _halt_end(self) -> None:
        if self._halt_since is not None:
            self.halted_t += self.t - self._halt_since
            self._halt_since = None

    @property
    def halting(self) -> bool:
        """Is the CPU halted now?"""
        return self._halt_since is not None

    @property
    def halted_now(self) -> int:
        """Halted T-states including a HALT still in progress."""
        extra = self.t - self._halt_since if self._halt_since is not None else 0
        return self.halted_t + extra


class CppCore(Core):
    """The ``z80`` package's C++ core (``Z80Machine``)."""

    name = "z80"
    _BREAK = 1

    def __init__(self, rom: bytes, write_hook: Callable[[int, int], None],
                 writable: Callable[[int], bool],
                 io_read: IoRead, io_write: IoWrite) -> None:
        super().__init__()
        m = z80.Z80Machine()
        self.m = m
        self.rom = rom
        m.set_memory_block(0, rom)

        def on_write(addr: int, value: int) -> None:
            write_hook(addr, value)

        m.set_write_callback(on_write)
        # Every non-RAM address goes through the board (ROM writes are faults).
        for a in range(0, 0x10000, 0x100):
            if not writable(a):
                m.mark_addrs(a, 0x100, m.WRITE_MARK)
        m.set_input_callback(lambda port: io_read(port & 0xFF))
        m.set_output_callback(lambda port, v: io_write(port & 0xFF, v))
        self._vector = 0xFF
        m.set_get_int_vector_callback(lambda: self._vector)
        # the state image's frame_tick field: the package gives frame_tick no setter, and the
        # board must zero it before every run (see _zero_frame)
        self._frame_view = m._StateBase__frame_tick
        self._frame = m.frame_tick
        self._halts = {h.start() for h in re.finditer(bytes([HALT_OPCODE]), rom)}
        self._extra_breaks: set[int] = set()
        for a in self._halts:
            m.set_breakpoint(a)
        # Where the CPU may come to accept interrupts: EI, RETN/RETI (which copy IFF2 to
        # IFF1), and any address in RAM (code run from RAM is not scanned). An
        # operand or data byte that looks like one never stops the core: only an
        # instruction fetched at its address would.
        self._enables = {e.start() for e in re.finditer(_ENABLES, rom)}
        self._waiting = False
        self._rom_end = len(rom)
        # Code outside the ROM can only be in RAM: the core stores no write elsewhere (those
        # go to the board's write hook), so the rest of the space stays zero, NOPs.
        ram = range(RAM_START, RAM_START + RAM_SIZE)
        for a in (*sorted(self._enables), *ram):
            m.set_breakpoint(a)

    def request_stop(self) -> None:
        super().request_stop()
        self.m.ticks_to_stop = 1  # ends the run when this instruction completes

    def io_time(self) -> int:
        m = self.m
        live = self.t + m.frame_tick - self._frame
        pc = m.pc
        b0, b1 = m.memory[(pc - 2) & 0xFFFF], m.memory[(pc - 1) & 0xFFFF]
        key = (b0, b1) if b0 == 0xED else (b0, -1)
        return live - io_offsets().get(key, 0)

    def set_breakpoints(self, addrs: set[int]) -> None:
        """Additional stop points (used by the routine profiler)."""
        for a in self._extra_breaks - addrs:
            if a not in self._halts and a not in self._enables and a < self._rom_end:
                self.m.clear_breakpoint(a)
        for a in addrs:
            self.m.set_breakpoint(a)
        self._extra_breaks = set(addrs)

    # The core counts T-states in a frame counter that wraps at 100 000 and then raises an
    # end-of-frame event; seen here, a wrap right after stepping over a breakpoint leaves that
    # event set, so that run() returns at once ever after. The board needs no frames: the
    # counter is zeroed before every run, and no run is longer than _MAX_RUN.
    _MAX_RUN = 50_000

    def _zero_frame(self) -> None:
        self._frame_view[:] = b"\0\0\0\0"
        self._frame = 0

    def _sync(self) -> None:
        f = self.m.frame_tick
        self.t += f - self._frame
        self._frame = f

    def run_until(self, deadline: int) -> None:
        m = self.m
        self._stop = False
        first = True
        # run() also returns at every 100 000-T frame end of the core: loop to the deadline.
        while first or (self.t < deadline and not self._stop):
            first = False
            self._zero_frame()
            m.ticks_to_stop = min(self._MAX_RUN, max(1, deadline - self.t))
            events = m.run()
            self._sync()
            if events & self._BREAK:
                pc = m.pc
                enable = pc in self._enables or pc >= self._rom_end
                board_stop = pc in self._extra_breaks or m.memory[pc] == HALT_OPCODE
                if board_stop:
                    if self.trace is not None:
                        self.trace(pc, m.sp)
                    if m.memory[pc] == HALT_OPCODE and not m.halted:
                        self._halt_since = self.t
                m.step_over_breakpoint()  # (an enable alone: as if no breakpoint were set)
                self._sync()
                if enable and self._waiting:
                    return  # the caller steps through an EI's shadow

    def run_until_accepting(self, deadline: int) -> None:
        # Interrupts can only become acceptable after an EI (one instruction later), a RETN
        # or RETI, or code outside the ROM: the core runs free between those breakpoints.
        self.run_until(self.t)
        if self.t >= deadline or self._stop or self.accepts():
            return
        if not (self.m.iff1 and self.m.int_disabled):  # not in an EI's shadow
            self._waiting = True
            try:
                self.run_until(deadline)
            finally:
                self._waiting = False
            if self.t >= deadline or self._stop or self.accepts():
                return
        super().run_until_accepting(deadline)

    def accepts(self) -> bool:
        return bool(self.m.iff1) and not self.m.int_disabled

    def accept_interrupt(self, vector: int) -> bool:
        if not self.accepts():
            return False
        self._vector = vector
        was_halted = self.m.halted
        if was_halted:
            self._halt_end()
        self._zero_frame()
        ok = bool(self.m.on_handle_active_int())
        self._sync()
        return ok

    def jump(self, pc: int, sp: int, interrupts: bool = False) -> None:
        self._halt_end()
        m = self.m
        m.pc, m.sp = pc, sp
        m.iff1 = m.iff2 = int(interrupts)
        m.halted = False

    def reset(self) -> None:
        m = self.m
        self._halt_end()
        m.pc = 0
        m.sp = 0xFFFF
        m.iff1 = m.iff2 = 0
        m.halted = False
        m.i = 0
        m.r = 0
        m.af = 0xFFFF

    @property
    def pc(self) -> int:
        return self.m.pc

    @property
    def sp(self) -> int:
        return self.m.sp

    def read(self, addr: int) -> int:
        return self.m.memory[addr]

    def write_ram(self, addr: int, value: int) -> None:
        self.m.memory[addr] = value

    def write_block(self, addr: int, data: bytes) -> None:
        self.m.set_memory_block(addr, data)


class PyCore(Core):
    """The ``z80-python`` core (``Z80CPU``), stepped one instruction at a time."""

    name = "z80-python"

    def __init__(self, rom: bytes, write_hook: Callable[[int, int], None],
                 writable: Callable[[int], bool],
                 io_read: IoRead, io_write: IoWrite) -> None:
        super().__init__()
        self.mem = bytearray(0x10000)
        self.mem[: len(rom)] = rom
        mem = self.mem

        def write_byte(addr: int, value: int) -> None:
            if writable(addr):
                mem[addr] = value
            else:
                write_hook(addr, value)

        self.cpu = Z80CPU(mem.__getitem__, write_byte,
                          read_port=lambda p: io_read(p & 0xFF),
                          write_port=lambda p, v: io_write(p & 0xFF, v))

    def run_until(self, deadline: int) -> None:
        self._run(deadline, accepting=False)

    def run_until_accepting(self, deadline: int) -> None:
        self._run(deadline, accepting=True)

    def _run(self, deadline: int, accepting: bool) -> None:
        """Step to ``deadline`` (at least one instruction, or one 4-T halted cycle); with
        ``accepting``, also stop at the first boundary where an interrupt would be taken."""
        cpu = self.cpu
        mem = self.mem
        self._stop = False
        first = True
        while first or self.t < deadline:
            first = False
            if cpu.halted:
                # A halted Z-80 repeats 4-T NOP cycles; skip them in one stride.
                n = max(1, -(-(deadline - self.t) // 4))
                self.t += 4 * n
                cpu.r = (cpu.r & 0x80) | ((cpu.r + n) & 0x7F)
                return
            pc = cpu.pc
            if self.trace is not None:
                self.trace(pc, cpu.sp)
            if mem[pc] == HALT_OPCODE:
                self._halt_since = self.t
            self.t += cpu.step()
            if self._stop or (accepting and cpu.iff1 and self.accepts()):
                return

    def accepts(self) -> bool:
        return bool(self.cpu.iff1) and not self.cpu.capture_state().ei_delay

    def accept_interrupt(self, vector: int) -> bool:
        cpu = self.cpu
        if not self.accepts():
            return False
        if cpu.halted:
            self._halt_end()
        cpu.request_maskable_interrupt(vector)
        self.t += cpu.step()
        return True

    def jump(self, pc: int, sp: int, interrupts: bool = False) -> None:
        self._halt_end()
        cpu = self.cpu
        cpu.pc, cpu.sp = pc, sp
        cpu.iff1 = cpu.iff2 = interrupts
        cpu.halted = False

    def reset(self) -> None:
        self._halt_end()
        cpu = self.cpu
        cpu.request_reset()
        cpu.step()
        cpu.clear_reset()

    @property
    def pc(self) -> int:
        return self.cpu.pc

    @property
    def sp(self) -> int:
        return self.cpu.sp

    def read(self, addr: int) -> int:
        return self.mem[addr]

    def write_ram(self, addr: int, value: int) -> None:
        self.mem[addr] = value

    def write_block(self, addr: int, data: bytes) -> None:
        self.mem[addr : addr + len(data)] = data


CORES = {"z80": CppCore, "z80-python": PyCore}
