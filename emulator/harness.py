"""Drive the axis firmware on a board for tests and reports: call one routine, or run one
whole tick from given inputs, and read back every intermediate the golden model names."""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import can
from impctl.firmware import golden
from impctl.firmware import hardware as hw
from impctl.firmware.build import Build
from impctl.protocol.bustiming import MIN_FRAME_BITS
from impctl.protocol.dbc import AXES

from .board import Board, BoardConfig
from .bus import SUPERVISOR, BusModel


def _u16(v: int) -> bytes:
    return (v & 0xFFFF).to_bytes(2, "little")


def feed_tick(board: Board, edge_t: int, node: int, others: dict[int, int],
              tick: int = 0) -> None:
    """The bus traffic of a healthy rig around one timer edge, for a board on its own: the
    other axes' JOINT_STATE frames of tick ``tick`` (sealed as the axes send them, at about
    the times the rig's bus delivers them) and the supervisor's HEARTBEAT, so that the axis
    waits no longer than in the rig and stays armed."""
    from impctl.protocol import dbc
    from impctl.protocol.codec import joint_state

    hb = dbc.message("HEARTBEAT")
    board.deliver(can.Message(arbitration_id=hb.frame_id, data=bytes([tick & 0xFF, 0]),
                              is_extended_id=False), at_t=edge_t - 8000)  # COUNTER: the tick
    for i, (other, count) in enumerate(sorted(others.items())):
        if other == node:
            continue
        board.deliver(joint_state(other, count, tick), at_t=edge_t + 400 + 250 * i)


@dataclass
class RoutineResult:
    hl: int
    de: int
    t: int
    af: int = 0

    @property
    def zero(self) -> bool:
        """The Z flag the routine returned with."""
        return bool(self.af & 0x40)

    @property
    def dehl(self) -> int:
        """DE:HL as a signed 32-bit value."""
        v = (self.de << 16) | self.hl
        return v - (1 << 32) if v & 0x80000000 else v


class AxisHarness:
    """One axis board running the axis firmware, with direct access to its RAM."""

    def __init__(self, fw: Build, node: int, core: str = "z80") -> None:
        self.fw = fw
        self.node = node
        # The board's timer runs slower than the rate the ROM was built for, so that one
        # tick always completes before the next: the harness measures values, not timing.
        cfg = BoardConfig(node_id=node, core=core, rate_hz=fw.rate_hz / 8,
                          watchdog_resets=False)
        self.board = Board(fw.rom, cfg)
        self.sym = fw.image.symbols
        self.board.run_until(cfg.budget_t // 2)  # boot: init runs, then the CPU halts
        self._tick = 0

    # -- memory ----------------------------------------------------------------------------
    def poke(self, name: str, data: bytes, offset: int = 0) -> None:
        self.board.core.write_block(self.sym[name] + offset, data)

    def peek(self, name: str, n: int = 2, offset: int = 0) -> bytes:
        return self.board.read_ram(self.sym[name] + offset, n)

    def s16(self, name: str, offset: int = 0) -> int:
        return golden.s16(int.from_bytes(self.peek(name, 2, offset), "little"))

    def s32(self, name: str, offset: int = 0) -> int:
        v = int.from_bytes(self.peek(name, 4, offset), "little")
        return v - (1 << 32) if v & 0x80000000 else v

    # -- one routine -----------------------------------------------------------------------
    def call(self, routine: str, hl: int = 0, de: int = 0, ix: int = 0,
             limit_t: int = 200_000) -> RoutineResult:
        """Run ``routine`` with HL, DE, IX set, from test_entry; return HL, DE, T-states."""
        self.poke("tc_target", _u16(self.sym[routine]))
        self.poke("tc_hl", _u16(hl))
        self.poke("tc_de", _u16(de))
        self.poke("tc_ix", _u16(ix))
        core = self.board.core
        core.jump(self.sym["test_entry"], hw.STACK_TOP)
        t0 = core.t
        self.board._done = False
        while not self.board._done and core.t < t0 + limit_t:
            core.run_until(t0 + limit_t)  # (an OUT that re-plans the board's run stops it)
        if not self.board._done:
            raise RuntimeError(f"{routine} did not return within {limit_t} T")
        self.board._done = False
        core.jump(self.sym["main"], hw.STACK_TOP)  # back to the idle loop (it re-enables EI)
        self.board.resync_timer()
        out_hl = int.from_bytes(self.peek("tc_out_hl"), "little")
        out_de = int.from_bytes(self.peek("tc_out_de"), "little")
        out_af = int.from_bytes(self.peek("tc_out_af"), "little")
        return RoutineResult(out_hl, out_de, core.t - t0, out_af)

    # -- one whole tick --------------------------------------------------------------------
    def tick(self, inp: golden.TickInputs, params: golden.ParamSet,
             others: dict[int, int]) -> int:
        """Run one timer tick of the firmware with these inputs; return the DAC value it
        wrote.

        ``others`` gives the joint counts of the other axes (node -> count), as if their
        JOINT_STATE frames had arrived; ``inp`` carries this axis's own count via th/ph/rho.
        """
        b = self.board
        b.run_until(b.next_edge - 9000)  # idle, before the next timer edge
        own = (inp.th, inp.ph, inp.rho)[self.node - 1]
        self._tick = (self._tick + 1) & 0xFF  # one heartbeat and a new TICK per tick
        feed_tick(b, b.next_edge, self.node, others, self._tick)
        b.run_until(b.next_edge - 16)
        self.poke("safe", b"\x00")  # armed (the harness sets the parameters directly)
        self.poke("last_pos", _u16(own - inp.dq))
        self.poke("prev_counts", _u16(inp.prev))
        p_u = int.from_bytes(self.peek("p_u"), "little")
        self.board.core.write_block(p_u, params.to_bytes())
        self.poke("fresh", b"\x00")
        self.board.encoder = own & 0xFFFF
        self._feed_partials(inp, params)
        n = len(self.board.ticks)
        budget = self.board.config.budget_t
        for _ in range(4):
            if len(self.board.ticks) > n and self.board.ticks[n].done_t is not None:
                break
            self.board.run_until(self.board.t + budget)
        else:
            raise RuntimeError(f"axis {self.node}: the tick did not complete")
        return int.from_bytes(self.peek("v_dac"), "little")  # its own write (the local
        # loop's corrections may follow it)

    def _feed_partials(self, inp: golden.TickInputs, params: golden.ParamSet) -> None:
        """The other axes' PARTIAL frames of the coming tick, as the golden model computes them
        from the same joint counts (the TICK of feed_tick's joint states): they reach the
        board when its own PARTIAL has gone out, as on the rig's bus (the axes finish their
        shares at about the same time)."""
        from impctl.protocol import dbc
        from impctl.protocol.codec import partial

        c = golden.AxisConstants(rate_hz=self.fw.rate_hz)
        t = golden.TickTrace()
        golden.geometry(inp, c, t)
        set_id = self.peek("u_crc", 1)[0]  # the set in use, as the board knows it
        frames = [partial(m, golden.partial(m, t.x, params, c), self._tick, set_id)
                  for m in sorted(dbc.families()["PARTIAL"]) if m != self.node]
        own = dbc.families()["PARTIAL"][self.node].frame_id

        def on_transmit(msg: can.Message, at_t: int) -> None:
            if msg.arbitration_id == own and frames:
                for i, f in enumerate(frames):
                    self.board.deliver(f, at_t=at_t + 300 * (i + 1))
                frames.clear()
                self.board.core.request_stop()  # the board's run re-plans around the arrivals

        self.board.on_transmit = on_transmit

    def trace(self) -> golden.TickTrace:
        """The intermediates the last law run left in RAM, in golden.TickTrace form."""
        t = golden.TickTrace(
            s_th=self.s16("v_sth"), c_th=self.s16("v_cth"), s_ph=self.s16("v_sph"),
            c_ph=self.s16("v_cph"), cc=self.s16("v_cc"), cs=self.s16("v_cs"),
            sc=self.s16("v_sc"), ss=self.s16("v_ss"),
            rc=self.s16("v_rc"),
            x=[self.s32("v_x", 4 * j) for j in range(3)],
            e=[self.s16("v_e", 2 * j) for j in range(3)],
            part=[self.s16("v_part", 2 * j) for j in range(3)],
            f=[self.s16("v_f", 2 * j) for j in range(3)],
            tau32=self.s32("v_tau32"), tau16=self.s16("v_tau16"),
            counts=self.s16("v_counts"), dac=self.s16("v_dac"), base=self.s16("v_base"),
            kc=self.s16("l_nkc"), bc=self.s16("l_nbc"),
        )
        if self.node != 3:
            t.p = self.s16("v_p")
        return t


# -- three boards on the rig's bus -------------------------------------------------------------

MAX_OVERSHOOT_T = 22 + 4
"""How far past its deadline a board may stop: the rest of the instruction under way (23 T at
most) and a HALT stepped over at its breakpoint."""
TRACED_OVERSHOOT_T = 22 + 23
"""The same for a traced core (a profiler's breakpoints): a whole instruction stepped over."""
GUARD_T = 64
"""How far before a timer edge :meth:`BoardsOnBus.run_ticks` stops (more than any overshoot)."""


def _per_axis(v: int | tuple[int, int, int]) -> tuple[int, int, int]:
    return (v, v, v) if isinstance(v, int) else tuple(v)


class BoardsOnBus:
    """The three axis boards (nodes 1..3) of the rig on its own bus model (``bus.BusModel``),
    with a supervisor (node 0) that sends HEARTBEAT every period, as ``host.supervisor`` does in
    the rig, and whatever else :meth:`send` schedules. No plant: the encoders hold what
    :meth:`set_encoders` (or :meth:`tick`) put there; the parameters in use are written straight
    into each board's RAM (:meth:`set_params`), as a committed and adopted set would leave them.

    Time is exact. Every frame a board sends is timed by the bus at its stuffed length after
    the frames queued before it (in the order their transmissions start) and reaches the other
    nodes at its end, at that very T-state: the boards advance in a conservative lockstep in
    which no board runs past the earliest time a frame not yet on the bus could reach it (a
    running board may send at once; a halted one not before its next timer edge, frame arrival
    or transmit completion; the shortest frame lasts ``MIN_FRAME_BITS``). ``late_deliveries``
    counts frames that reached a board after its clock had passed their end: always 0, unless a
    fixed ``slice_t`` was asked for instead, which trades that for speed as the rig's slices do.
    Nothing here knows which frames the axes exchange: it runs the boards and the bus.

    ``period_t`` is the boards' timer period (default: the budget of the rate ``fw`` was built
    for); a longer one lets every tick finish before the next edge (values, not timing). The
    supervisor's HEARTBEAT goes ``hb_offset_t`` after every timer edge (default: half a period,
    where the rig's supervisor sends). Boards are built as ``Rig`` builds them, except that
    their watchdog only records a bite (``watchdog_resets``), so that a tick longer than two
    periods can still be measured.
    """

    def __init__(self, fw: Build, core: str = "z80", *, period_t: int | None = None,
                 clock_hz: int = hw.CLOCK_HZ, bitrate: int = 1_000_000, heartbeat: bool = True,
                 hb_offset_t: int | None = None, watchdog_resets: bool = False,
                 slice_t: int | None = None, boards: dict[int, Board] | None = None,
                 bus=None) -> None:
        """``boards`` and ``bus`` (a ``bus.BusModel``): schedule these instead of building
        new ones (the rig's exact mode); their frames then go through the hold queue."""
        from impctl.protocol import dbc

        self.fw = fw
        self.sym = fw.image.symbols
        self.clock_hz = clock_hz
        self.budget_t = round(clock_hz / fw.rate_hz)
        self.period_t = int(period_t or self.budget_t)
        self.bus = BusModel(clock_hz, bitrate) if bus is None else bus
        if boards is None:
            boards = {}
            for node in AXES:
                cfg = BoardConfig(node_id=node, clock_hz=clock_hz,
                                  rate_hz=clock_hz / self.period_t, core=core, bitrate=bitrate,
                                  watchdog_resets=watchdog_resets)
                boards[node] = Board(fw.rom, cfg)
        self.boards: dict[int, Board] = boards
        for node, b in boards.items():
            b.on_transmit = lambda msg, t, n=node: self._transmitted(t, n, msg)
        if any(b.config.budget_t != self.period_t for b in self.boards.values()):
            raise ValueError(f"period of {self.period_t} T is not one the board's timer can run")
        self.bus.nodes = self.boards
        self._sup = SUPERVISOR
        self.min_frame_t = MIN_FRAME_BITS * clock_hz // bitrate
        self.slice_t = slice_t
        if slice_t is None and self.min_frame_t <= TRACED_OVERSHOOT_T:
            raise ValueError("bitrate too high for the lockstep at this clock: give slice_t")
        self.heartbeat = heartbeat
        self.hb_offset_t = self.period_t // 2 if hb_offset_t is None else int(hb_offset_t)
        self._hb_id = dbc.message("HEARTBEAT").frame_id
        self._hb_count = 0
        self._act: dict[int, int] | None = None
        self._next_hb = self.hb_offset_t
        self._scheduled: list[tuple[int, int, can.Message]] = []  # (t, seq, frame), sorted
        self._held: list[tuple[int, int, int, can.Message]] = []  # (t, sender, seq, frame)
        self._seq = 0

    @property
    def late_deliveries(self) -> int:
        """Frames that reached a board after its clock had passed their end (the bus counts
        them: ``BusModel.late_deliveries``)."""
        return self.bus.late_deliveries

    # -- time ------------------------------------------------------------------------------
    @property
    def t(self) -> int:
        """The T-state every board has reached."""
        return min(b.t for b in self.boards.values())

    @property
    def next_edge(self) -> int:
        """The next timer edge (the boards' timers run in step)."""
        return min(b.next_edge for b in self.boards.values())

    def _transmitted(self, t: int, sender: int, msg: can.Message) -> None:
        self._seq += 1
        self._held.append((t, sender, self._seq, msg))

    @staticmethod
    def _earliest_tx(b: Board) -> int:
        """No frame from ``b`` can start before this T-state."""
        core = b.core
        if core._halt_since is None or (b._pending_vector() is not None and core.accepts()):
            return core.t
        e = b.next_edge
        if b._arrivals:
            e = min(e, b._arrivals[0][0])
        if b._tx_irq_armed:
            e = min(e, b.can.tx_busy_until)
        return max(e, core.t)

    def _next_supervisor_t(self) -> int:
        t = self._scheduled[0][0] if self._scheduled else None
        if self.heartbeat:
            t = self._next_hb if t is None else min(t, self._next_hb)
        return t if t is not None else 1 << 62

    def _supervisor_until(self, t_end: int) -> None:
        """The supervisor's frames that start before ``t_end``, onto the hold queue."""
        while True:
            t = self._next_supervisor_t()
            if t >= t_end:
                return
            if self._scheduled and self._scheduled[0][0] == t:
                _, _, msg = self._scheduled.pop(0)
            else:
                msg = can.Message(arbitration_id=self._hb_id, is_extended_id=False,
                                  data=bytes([self._hb_count & 0xFF, self._activation()]))
                self._hb_count += 1
                self._next_hb += self.period_t
            self._transmitted(t, self._sup, msg)

    def _activation(self) -> int:
        """HEARTBEAT STATE by the supervisor's rule (``safety.activation``), on the commit
        counts read from the boards' RAM (the supervisor reads them from AXIS_STATUS)."""
        from impctl.firmware.safety import activation

        counts = {n: self.peek(n, "commits", 1)[0] for n in self.boards}
        state, self._act = activation(self._act, counts)
        return state

    def _release(self, before: int) -> None:
        """Put the held frames that started before ``before`` (no node can start one earlier
        any more) on the bus, in the order they started."""
        if not self._held:
            return
        self._held.sort(key=lambda h: (h[0], h[1], h[2]))
        n = 0
        for t, sender, _, msg in self._held:
            if t >= before:
                break
            self.bus.submit(sender, msg, t)
            n += 1
        del self._held[:n]

    def _lookahead(self, b: Board) -> int:
        """How far past the earliest start of another node's frame ``b`` may run."""
        if self.slice_t is not None:
            return self.slice_t
        return self.min_frame_t - (TRACED_OVERSHOOT_T if b.core.trace else MAX_OVERSHOOT_T)

    def run_until(self, t_end: int) -> None:
        """Advance every board (and the bus, and the supervisor) to ``t_end``."""
        boards = list(self.boards.items())
        sup = self._sup
        held = self._held
        while True:
            # e[n]: no frame of node n that is not sent yet starts before e[n]
            e = {n: self._earliest_tx(b) for n, b in boards}
            e[sup] = self._next_supervisor_t()
            if held:
                self._release(min(e.values()))
            if all(b.t >= t_end for _, b in boards):
                break
            c = dict(e)  # ... nor one sent but still held
            for t, sender, _, _ in held:
                if t < c[sender]:
                    c[sender] = t
            (n0, c0), (_, c1) = sorted(c.items(), key=lambda kv: kv[1])[:2]
            # the supervisor sends what starts before every other party's earliest frame, and
            # also at a tie with the earliest (nothing can start before it; left waiting, the
            # tied frame held by a board would wait for it and it for the frame)
            self._supervisor_until(min(t_end, c1 if n0 == sup else
                                       c0 + 1 if c[sup] == c0 else c0))
            for n, b in boards:
                target = min(t_end, (c1 if n == n0 else c0) + self._lookahead(b))
                # a halted board with nothing due before the target can wait
                if b.t < target and (e[n] < target or target == t_end):
                    b.run_until(target)

    def run_ticks(self, n: int, before_edge=None) -> None:
        """Run ``n`` timer periods, stopping just before an edge each time; ``before_edge(k,
        edge_t)`` (if given) runs then, before tick k (set encoders, :meth:`send` frames)."""
        for k in range(n):
            edge = self.next_edge
            if before_edge is not None:
                before_edge(k, edge)
            self.run_until(edge + self.period_t - GUARD_T)

    # -- the supervisor --------------------------------------------------------------------
    def send(self, frames: list[can.Message], at_t: int | None = None) -> None:
        """The supervisor transmits ``frames`` at ``at_t`` (default: now), back to back."""
        at = self.t if at_t is None else max(int(at_t), self.t)
        for msg in frames:
            self._seq += 1
            bisect.insort(self._scheduled, (at, self._seq, msg), key=lambda e: (e[0], e[1]))

    # -- memory and inputs -----------------------------------------------------------------
    def poke(self, name: str, data: bytes, offset: int = 0,
             nodes: tuple[int, ...] = AXES) -> None:
        for n in nodes:
            self.boards[n].core.write_block(self.sym[name] + offset, data)

    def peek(self, node: int, name: str, n: int = 2, offset: int = 0) -> bytes:
        return self.boards[node].read_ram(self.sym[name] + offset, n)

    def set_params(self, params: golden.ParamSet, arm: bool = True) -> None:
        """Write ``params`` into every board's parameter set in use (``p_u``); with ``arm``,
        clear ``safe`` (armed, as after a valid command)."""
        from impctl.protocol.codec import set_crc

        data = params.to_bytes()
        self.poke("u_crc", bytes([set_crc(params)]))  # as an adoption leaves it
        for n, b in self.boards.items():
            p_u = int.from_bytes(self.peek(n, "p_u"), "little")
            if not hw.RAM_START <= p_u < hw.RAM_START + hw.RAM_SIZE - len(data):
                raise RuntimeError(f"axis {n} has not finished its init (p_u = {p_u:#06x})")
            b.core.write_block(p_u, data)
        if arm:
            self.poke("safe", bytes(1))

    def set_encoders(self, counts: tuple[int, int, int]) -> None:
        for n, c in zip(AXES, counts, strict=True):
            self.boards[n].encoder = c & 0xFFFF

    def busy(self) -> bool:
        """Is a tick running, or a tick request waiting, on any board?"""
        return any(b._open is not None or b._queued is not None or b._timer_pending
                   for b in self.boards.values())

    # -- one whole tick --------------------------------------------------------------------
    def tick(self, counts: tuple[int, int, int], dq: int | tuple[int, int, int] = 0,
             prev: int | tuple[int, int, int] = 0,
             params: golden.ParamSet | None = None) -> tuple[int, int, int]:
        """Run exactly one timer tick of all three boards from these inputs; return the three
        DAC values (axes 1, 2, 3).

        ``counts`` are the encoder counts (θ, φ, ρ) the tick samples; ``dq`` each axis's count
        change over the previous tick and ``prev`` its previous torque command (DAC counts −
        2048), one value for all axes or one per axis; ``params`` (if given) becomes the set in
        use on every board, armed. The boards first finish any tick still running; then, idle
        before the next edge, they get the inputs, and the method returns once every board has
        finished the tick that edge starts, with the bus and the heartbeat running throughout.
        Raises RuntimeError if a tick overran (its values would not be the inputs' alone: give
        a longer ``period_t``) or did not finish within four periods.
        """
        for _ in range(4):
            edge = self.next_edge
            self.run_until(edge - GUARD_T)
            if not self.busy() and self.t < edge:
                break
            self.run_until(edge + self.period_t // 2)
        else:
            raise RuntimeError("the boards did not come to rest between ticks")
        dqs, prevs = _per_axis(dq), _per_axis(prev)
        for n in AXES:
            self.poke("last_pos", _u16(counts[n - 1] - dqs[n - 1]), nodes=(n,))
            self.poke("prev_counts", _u16(prevs[n - 1]), nodes=(n,))
        if params is not None:
            self.set_params(params)
        self.poke("fresh", b"\x00")
        self.set_encoders(counts)
        first = {n: len(b.ticks) for n, b in self.boards.items()}
        overruns = {n: b.overruns for n, b in self.boards.items()}

        def done() -> bool:
            return all(len(b.ticks) > first[n] and b.ticks[first[n]].done_t is not None
                       for n, b in self.boards.items())

        step = self.period_t // 8
        limit = edge + 4 * self.period_t
        while not done():
            if self.t >= limit:
                raise RuntimeError("a tick did not complete within four periods")
            self.run_until(min(limit, self.t + step))
        if any(b.overruns != overruns[n] for n, b in self.boards.items()):
            raise RuntimeError("the tick overran its period: give the boards a longer period_t")
        return tuple(self.boards[n].dac for n in AXES)
