"""One axis board: a Z-80 with ROM and RAM, a control-rate timer with a compare channel, an
encoder, a 12-bit DAC, node-ID jumpers, a watchdog, a CAN controller, and a tick-done port.

The board advances in T-states. Devices raise their events at exact T-state times; the CPU runs
to the next event and is interrupted (IM 2, daisy-chain priority timer > compare > CAN RX >
CAN TX) at the
first instruction boundary where it accepts. Per tick it records the busy T-states: from the
start of the tick's work to the end of its write to ``PORT_TICK_DONE``, less any halted T-states
in between. A tick's work starts at the acceptance of its timer interrupt or, when that request
came while the previous tick still ran (an overrun: the firmware runs the next tick straight
after), at the end of the previous tick's ``PORT_TICK_DONE`` write; so the busy T-states of
back-to-back ticks never overlap, and each is the true work of its tick even when it exceeds
the period.
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import can
from impctl.firmware import hardware as hw
from impctl.protocol.bustiming import frame_bits

from .can_controller import CanController
from .cores import CORES, Core

P = hw.PORTS


@dataclass
class TickRecord:
    index: int
    edge_t: int
    accept_t: int
    done_t: int | None = None
    busy_t: int | None = None
    overrun: bool = False
    start_t: int | None = None
    """Where the tick's work started: ``accept_t``, or for a tick whose request waited behind
    an overrunning tick, that tick's ``done_t``."""


@dataclass
class Fault:
    t: int
    kind: str
    detail: str


@dataclass(frozen=True)
class BoardConfig:
    node_id: int = 1
    clock_hz: int = hw.CLOCK_HZ
    rate_hz: float = 200.0
    core: str = "z80"
    bitrate: int = 1_000_000
    watchdog_periods: float = 2.0
    """The watchdog bites when no kick came for this many tick periods."""
    watchdog_resets: bool = True
    rx_fifo_depth: int = hw.CAN_RX_FIFO_DEPTH
    reference_stepping: bool = False
    """Go one instruction at a time, checking for an interrupt at every boundary, wherever
    one is pending but held off (the slow reference the free run is tested against; by
    default the core runs free to where the CPU would accept it)."""

    @property
    def budget_t(self) -> int:
        """T-states per control tick."""
        return round(self.clock_hz / self.rate_hz)


@dataclass
class Board:
    rom: bytes
    config: BoardConfig = field(default_factory=BoardConfig)
    on_transmit: Callable[[can.Message, int], None] | None = None
    """Called with each frame the firmware sends and the T-state its transmission starts."""
    io_listeners: list[Callable[[int, int, int], None]] = field(default_factory=list)
    """Called as listener(t, port, value) after every OUT the firmware does (probes)."""
    irq_listeners: list[Callable[[int, int], None]] = field(default_factory=list)
    """Called as listener(t, vector) at every interrupt the CPU accepts, ``t`` the T-state
    at which the acknowledge began (probes)."""

    def __post_init__(self) -> None:
        if len(self.rom) > hw.ROM_SIZE:
            raise ValueError(f"ROM image of {len(self.rom)} bytes exceeds {hw.ROM_SIZE}")
        rom = self.rom + bytes([0xFF]) * (hw.ROM_SIZE - len(self.rom))
        self.can = CanController(depth=self.config.rx_fifo_depth)
        self.encoder = 0
        self._enc_latch = 0
        self._dac_lo = 0
        self.dac = hw.DAC_ZERO
        self.dac_writes = 0
        self.dac_history: list[tuple[int, int]] = []
        self.ticks: list[TickRecord] = []
        self.faults: list[Fault] = []
        self.overruns = 0
        self.resets = 0
        self.last_kick = 0
        self.sent: list[tuple[int, can.Message]] = []
        self._arrivals: list[tuple[int, int, can.Message]] = []
        self._seq = 0
        self._timer_pending = False
        self._open: TickRecord | None = None
        self._open_halted = 0
        self._queued: TickRecord | None = None
        self._done = False
        self._tx_irq_armed = False
        self._stall_at: tuple[int, int] | None = None
        self._hang_at: tuple[int, int] | None = None
        self._next_edge = self.config.budget_t
        self._tick_time_latch = 0
        self._cmp_lo = 0
        self._cmp_at: int | None = None
        """The T-state of the compare channel's armed match (None: disarmed)."""
        self._cmp_pending = False
        self.cmp_overruns = 0
        """Compare matches while the previous VEC_CMP request was still unserved."""
        self.cmp_history: list[int] = []
        """The T-state of every compare match (the fast loop's samples are due then)."""
        self.cmp_taken: list[int] = []
        """The T-state at which the CPU took each VEC_CMP (its handler began)."""
        self.enc_reads: list[int] = []
        """The T-state of every encoder latch (PORT_ENC_LO read): when the firmware sampled."""
        self.edge_halted: list[tuple[int, int]] = []
        """(timer edge, halted T-states so far) at every edge: a period's busy T-states are
        its length less the halted ones, whatever ran in it (the tick, every interrupt, the
        command steps)."""
        core_cls = CORES.get(self.config.core)
        if core_cls is None:
            raise ValueError(f"unknown core {self.config.core!r}: choose from {sorted(CORES)}")
        self.core: Core = core_cls(rom, self._bad_write, self._writable, self._in, self._out)

    # -- memory ----------------------------------------------------------------------------
    @staticmethod
    def _writable(addr: int) -> bool:
        return hw.RAM_START <= addr < hw.RAM_START + hw.RAM_SIZE

    def _bad_write(self, addr: int, value: int) -> None:
        kind = "rom_write" if addr < hw.ROM_START + hw.ROM_SIZE else "unmapped_write"
        self._fault(kind, f"write of {value:#04x} to {addr:#06x} at pc≈{self.core.pc:#06x}")

    def _fault(self, kind: str, detail: str) -> None:
        self.faults.append(Fault(self.core.t, kind, detail))

    def read_ram(self, addr: int, n: int = 1) -> bytes:
        return bytes(self.core.read(a) for a in range(addr, addr + n))

    # -- I/O -------------------------------------------------------------------------------
    def _in(self, port: int) -> int:
        if port == P["PORT_ENC_LO"]:
            self._enc_latch = self.encoder & 0xFFFF
            self.enc_reads.append(self.core.io_time())
            return self._enc_latch & 0xFF
        if port == P["PORT_ENC_HI"]:
            return self._enc_latch >> 8
        if port == P["PORT_NODE_ID"]:
            return self.config.node_id
        if port == P["PORT_TICK_TIME_LO"]:
            since = self.core.io_time() - (self._next_edge - self.config.budget_t)
            self._tick_time_latch = min(0xFFFF, max(0, since) // 16)
            return self._tick_time_latch & 0xFF
        if port == P["PORT_TICK_TIME_HI"]:
            return self._tick_time_latch >> 8
        if port == P["PORT_CAN_STATUS"]:
            return self.can.status(self.core.io_time())
        if port == P["PORT_CAN_RX_COUNT"]:
            return len(self.can.fifo)
        if port == P["PORT_CAN_RX_LOST"]:
            return min(self.can.lost, 255)
        if P["PORT_CAN_RX_IDH"] <= port <= P["PORT_CAN_RX_DLC"]:
            return self.can.read_rx(port - P["PORT_CAN_RX_IDH"])
        if P["PORT_CAN_RX_DATA"] <= port < P["PORT_CAN_RX_DATA"] + 8:
            return self.can.read_rx(8 + port - P["PORT_CAN_RX_DATA"])
        return 0xFF

    def _out(self, port: int, value: int) -> None:
        if port == P["PORT_DAC_LO"]:
            self._dac_lo = value
        elif port == P["PORT_DAC_HI"]:
            self.dac = ((value & 0x0F) << 8) | self._dac_lo
            self.dac_writes += 1
            self.dac_history.append((self.core.io_time(), self.dac))
        elif port == P["PORT_CMP_LO"]:
            self._cmp_lo = value
        elif port == P["PORT_CMP_HI"]:
            self._arm_compare((value << 8 | self._cmp_lo) * 16)
        elif port == P["PORT_WDT"]:
            self.last_kick = self.core.io_time()
        elif port == P["PORT_TICK_DONE"]:
            self._done = True
            self.core.request_stop()
        elif port == P["PORT_CAN_CMD"]:
            self._can_cmd(value)
        elif port == P["PORT_CAN_IE"]:
            self.can.ie = value
        elif port == P["PORT_CAN_TX_IDH"]:
            self.can.tx_id = ((value & 0x07) << 8) | (self.can.tx_id & 0xFF)
        elif port == P["PORT_CAN_TX_IDL"]:
            self.can.tx_id = (self.can.tx_id & 0x700) | value
        elif port == P["PORT_CAN_TX_DLC"]:
            self.can.tx_dlc = value
        elif P["PORT_CAN_TX_DATA"] <= port < P["PORT_CAN_TX_DATA"] + 8:
            self.can.tx_data[port - P["PORT_CAN_TX_DATA"]] = value
        elif P["PORT_CAN_FILT"] <= port < P["PORT_CAN_FILT"] + 5:
            self.can.write_filter(port - P["PORT_CAN_FILT"], value)
        if self.io_listeners:
            t = self.core.io_time()  # the I/O's date (the start of its instruction)
            for listen in self.io_listeners:
                listen(t, port, value)

    def _can_cmd(self, value: int) -> None:
        bits = hw.CAN_BITS
        if value & bits["CAN_CMD_RX_POP"] and self.can.fifo:
            self.can.fifo.popleft()
        if value & bits["CAN_CMD_CLR_OVERFLOW"]:
            self.can.overflow = False
        if value & bits["CAN_CMD_TX_SEND"]:
            t = self.core.io_time()
            if t < self.can.tx_busy_until:
                self._fault("tx_overrun", "TX_SEND while the TX buffer was busy")
                return
            msg = self.can.tx_message()
            msg.timestamp = t / self.config.clock_hz
            bits_on_wire = frame_bits(msg.arbitration_id, bytes(msg.data))
            self.can.tx_busy_until = t + -(-bits_on_wire * self.config.clock_hz
                                           // self.config.bitrate)
            self._tx_irq_armed = True
            self.core.request_stop()  # the run's next event is now this frame's end as well
            self.sent.append((t, msg))
            if self.on_transmit is not None:
                self.on_transmit(msg, t)

    def _arm_compare(self, at: int) -> None:
        """The compare channel matches when the tick time next reaches ``at`` T-states after a
        timer edge: in this period if that is still ahead, else in the next; never when it
        lies past the period (the counter restarts at every edge first)."""
        budget = self.config.budget_t
        self.core.request_stop()  # the run's next event may now be this match
        if at >= budget:
            self._cmp_at = None
            return
        start = self._next_edge - budget
        t = self.core.io_time()
        self._cmp_at = start + at if start + at > t else start + budget + at

    # -- the bus side ----------------------------------------------------------------------
    def deliver(self, msg: can.Message, at_t: int | None = None) -> None:
        """A frame reaches this node's controller at T-state ``at_t`` (default: now)."""
        at = self.core.t if at_t is None else max(at_t, 0)
        self._seq += 1
        bisect.insort(self._arrivals, (at, self._seq, msg), key=lambda e: (e[0], e[1]))

    # -- time ------------------------------------------------------------------------------
    @property
    def t(self) -> int:
        return self.core.t

    @property
    def next_edge(self) -> int:
        """The T-state of the timer's next edge (the next tick's request)."""
        return self._next_edge

    def _service(self) -> None:
        t = self.core.t
        while self._arrivals and self._arrivals[0][0] <= t:
            _, _, msg = self._arrivals.pop(0)
            self.can.accept(msg)
        if self._tx_irq_armed and t >= self.can.tx_busy_until:
            self._tx_irq_armed = False
            if self.can.ie & hw.CAN_BITS["CAN_IE_TX"]:
                self.can.tx_done_pending = True
        while t >= self._next_edge:
            self._timer_edge(self._next_edge)
            self._next_edge += self.config.budget_t
        if self._cmp_at is not None and t >= self._cmp_at:
            if self._cmp_pending:
                self.cmp_overruns += 1
            self.cmp_history.append(self._cmp_at)
            self._cmp_pending = True
            self._cmp_at = None

    def _timer_edge(self, edge: int) -> None:
        self.edge_halted.append((edge, self.core.halted_now))
        if self._open is not None or self._timer_pending:
            self.overruns += 1
            if self._open is not None:
                self._open.overrun = True
        self._timer_pending = True
        period = self.config.budget_t * self.config.watchdog_periods
        if edge - self.last_kick > period:
            self._fault("watchdog", f"no kick for {edge - self.last_kick} T")
            self.last_kick = edge
            if self.config.watchdog_resets:
                self.reset()

    def resync_timer(self) -> None:
        """After the CPU was driven directly (tests): drop timer edges that passed meanwhile."""
        budget = self.config.budget_t
        self._next_edge = (self.core.t // budget + 1) * budget
        self._timer_pending = False
        self.last_kick = self.core.t

    def stall(self, t_states: int) -> None:
        """Hold the CPU off the bus for ``t_states`` (a fault: as a DMA or bus request would);
        the timer runs on, so the tick in progress overruns if the hold is long enough."""
        self.core.t += t_states

    def stall_at(self, t: int, t_states: int) -> None:
        """The same hold, starting when the CPU reaches T-state ``t`` (at the first instruction
        boundary there): the board keeps running in step with the others until then, and the
        frames that end meanwhile reach its controller on time."""
        self._stall_at = (t, t_states)

    def hang_at(self, t: int, pc: int) -> None:
        """A fault: the main line runs away into the loop at ``pc`` (its interrupts still on)
        from the first instruction boundary at or after T-state ``t`` where the main line
        runs with interrupts enabled (so not inside a handler): the interrupts go on being
        served, the main line's work (the tick, the watchdog's kick) stops."""
        self._hang_at = (t, pc)

    def reset(self) -> None:
        """Board reset: CPU and CAN controller; RAM keeps its contents (as static RAM does)."""
        self.resets += 1
        self.core.reset()
        self.can.reset()
        self._timer_pending = False
        self._cmp_at = None
        self._cmp_pending = False
        self._open = None
        self._queued = None
        self._done = False

    def _pending_vector(self) -> int | None:
        if self._timer_pending:
            return hw.VECTORS["VEC_TIMER"]
        if self._cmp_pending:
            return hw.VECTORS["VEC_CMP"]
        if self.can.rx_irq():
            return hw.VECTORS["VEC_CAN_RX"]
        if self.can.tx_done_pending:
            return hw.VECTORS["VEC_CAN_TX"]
        return None

    def _try_interrupt(self) -> bool:
        vec = self._pending_vector()
        if vec is None or not self.core.accepts():
            return False
        t0 = self.core.t
        halted0 = self.core.halted_now
        if self.core.trace is not None:  # let a profiler see the boundary being interrupted
            self.core.trace(self.core.pc, self.core.sp)
        if not self.core.accept_interrupt(vec):
            return False
        for listen in self.irq_listeners:
            listen(t0, vec)
        if vec == hw.VECTORS["VEC_TIMER"]:
            self._timer_pending = False
            rec = TickRecord(len(self.ticks), self._next_edge - self.config.budget_t, t0)
            if self._open is None:
                rec.start_t = t0
                self._open, self._open_halted = rec, halted0
                self.ticks.append(rec)
            elif self._queued is None:
                # The firmware keeps one pending tick request: this one starts when the
                # running tick is done (its busy time counts from then).
                self._queued = rec
            # a further request while one is queued merges into it (an overrun, counted)
        elif vec == hw.VECTORS["VEC_CMP"]:
            self._cmp_pending = False
            self.cmp_taken.append(t0)
        elif vec == hw.VECTORS["VEC_CAN_TX"]:
            self.can.tx_done_pending = False
        return True

    def run_until(self, t_end: int) -> None:
        """Advance the board to T-state ``t_end`` (it may end a few T-states past it, at the
        first instruction boundary)."""
        core = self.core
        while core.t < t_end:
            if self._stall_at is not None and core.t >= self._stall_at[0]:
                self.stall(self._stall_at[1])
                self._stall_at = None
                continue
            if self._hang_at is not None and core.t >= self._hang_at[0] and core.accepts() \
                    and self._open is None:
                core.jump(self._hang_at[1], core.sp, interrupts=True)
                self._hang_at = None
            self._service()
            if self._try_interrupt():
                continue
            nxt = min(self._next_edge, t_end)
            if self._stall_at is not None:
                nxt = min(nxt, self._stall_at[0])
            if self._hang_at is not None and core.t < self._hang_at[0]:
                nxt = min(nxt, self._hang_at[0])
            if self._arrivals:
                nxt = min(nxt, self._arrivals[0][0])
            if self._tx_irq_armed:
                nxt = min(nxt, self.can.tx_busy_until)
            if self._cmp_at is not None:
                nxt = min(nxt, self._cmp_at)
            if self._pending_vector() is None:
                core.run_until(nxt)
            elif self.config.reference_stepping:
                core.run_until(core.t)  # held off: one instruction at a time
            else:
                core.run_until_accepting(nxt)  # held off: to where it would be taken
            if self._done:
                self._done = False
                if self._open is not None:
                    rec = self._open
                    rec.done_t = core.t
                    rec.busy_t = core.t - rec.start_t - (core.halted_now - self._open_halted)
                    self._open = None
                    if self._queued is not None:
                        self._open, self._open_halted = self._queued, core.halted_now
                        self._open.start_t = core.t
                        self.ticks.append(self._open)
                        self._queued = None
        self._service()

    def trim(self, keep: int) -> None:
        """Forget all but the last ``keep`` entries of every history this board keeps (DAC
        writes, frames sent, tick records, faults): a board that runs for days."""
        for history in (self.dac_history, self.sent, self.ticks, self.faults, self.cmp_history,
                        self.cmp_taken, self.edge_halted, self.enc_reads):
            del history[:-keep]

    def cmp_writes(self) -> list[tuple[int, int]]:
        """(taken, index in dac_history) of each DAC write a VEC_CMP handler made: its first
        write after the CPU took it (a handler that runs with interrupts off writes before
        anything else can); a handler that wrote nothing (a sample alone) has none."""
        writes = [t for t, _ in self.dac_history]
        out = []
        for k, a in enumerate(self.cmp_taken):
            i = bisect.bisect_left(writes, a)
            nxt = self.cmp_taken[k + 1] if k + 1 < len(self.cmp_taken) else None
            if i < len(writes) and (nxt is None or writes[i] < nxt):
                out.append((a, i))
        return out

    def period_busy(self, since_t: int = 0) -> list[int]:
        """Busy T-states of every whole period from the edge at or after ``since_t``: the
        period less its halted T-states (to the instruction at the edges)."""
        marks = [m for m in self.edge_halted if m[0] >= since_t]
        return [(e1 - e0) - (h1 - h0) for (e0, h0), (e1, h1) in itertools.pairwise(marks)]

    def run_ticks(self, n: int) -> None:
        self.run_until(self.core.t + n * self.config.budget_t)

    # -- checks ----------------------------------------------------------------------------
    def pc_in_rom(self) -> bool:
        return hw.ROM_START <= self.core.pc < hw.ROM_START + len(self.rom)

    def stack_ok(self) -> bool:
        sp = self.core.sp
        return hw.STACK_TOP - hw.STACK_SIZE <= sp <= hw.STACK_TOP
