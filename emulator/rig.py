"""The rig: three axis boards, the plant and the supervisor on one CAN bus, in lockstep.

Time is the boards' T-state clock. The bus is modelled at its bitrate: a frame occupies it for
its exact stuffed length, waits while the bus is busy, and reaches every other node when its
transmission ends. Boards advance in slices of ``slice_t`` T-states, so a frame is delivered at
most one slice late (``BusModel.late_deliveries`` counts how often, ``late_t_max`` by how
much); in each slice the stiffness axis runs first (``Rig.order``), so that the share every
other axis waits for, the last to be sent, reaches them on time. Each control period the
plant integrates with the torques the DACs hold; the encoders are sampled from the plant.
Every frame goes to a candump-format log through python-can's writer, and optionally onto a
python-can bus for monitors.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import can
import numpy as np
from impctl.firmware.build import DEFAULT_RATE_HZ, Build, cached
from impctl.firmware.formats import FORMATS, to_q
from impctl.firmware.golden import STIFF_AXIS
from impctl.firmware.hardware import CLOCK_HZ, DAC_ZERO
from impctl.protocol.dbc import AXES
from impctl.reference.params import DEFAULT_ARM, ArmParams
from impctl.reference.plant import Plant

from .board import Board, BoardConfig
from .bus import SUPERVISOR, BusModel


def to_counts(q: np.ndarray) -> tuple[int, int, int]:
    """Encoder counts of the joint vector (firmware.formats: binary angles, which wrap, and the
    extension, which saturates)."""
    th = round(q[0] / FORMATS["theta"].scale) & 0xFFFF
    ph = round(q[1] / FORMATS["phi"].scale) & 0xFFFF
    return th, ph, to_q("r", q[2])


@dataclass
class Rig:
    plant: Plant
    rate_hz: int = DEFAULT_RATE_HZ
    core: str = "z80"
    clock_hz: int = CLOCK_HZ
    bitrate: int = 1_000_000
    slice_t: int = 1000
    arm: ArmParams = DEFAULT_ARM
    sample_listeners: list[Callable[[int], None]] = field(default_factory=list)
    """Called as listener(t) each time the encoders are sampled from the plant (every slice
    of a period)."""
    firmware: Build | None = None
    """The ROM the three boards run (None: the project's axis firmware for ``rate_hz``)."""
    reference_stepping: bool = False
    """The boards' slow reference stepping (``BoardConfig.reference_stepping``)."""
    exact: bool = False
    """Frames reach every board at their very end on the wire: the boards and the bus run in
    the conservative lockstep of ``harness.BoardsOnBus`` (no board runs past the earliest
    moment a frame not yet on the bus could reach it) instead of slice by slice; the plant
    keeps its ``slice_t`` grid. ``bus.late_deliveries`` stays 0."""

    def __post_init__(self) -> None:
        fw = self.firmware or cached("axis", self.rate_hz)
        self.fw = fw
        self.budget_t = round(self.clock_hz / self.rate_hz)
        self.bus = BusModel(self.clock_hz, self.bitrate)
        self.boards = {}
        for node in AXES:
            b = Board(fw.rom, BoardConfig(node_id=node, clock_hz=self.clock_hz,
                                          rate_hz=self.rate_hz, core=self.core,
                                          bitrate=self.bitrate,
                                          reference_stepping=self.reference_stepping))
            b.on_transmit = lambda msg, t, n=node: self.bus.submit(n, msg, t)
            self.boards[node] = b
        self.bus.nodes = self.boards
        self.order = (STIFF_AXIS, *(n for n in AXES if n != STIFF_AXIS))
        """The order the boards run each slice in: the stiffness axis first. Its partial force
        is the last share of a tick to be sent (about 18 600 T after the edge at 70 Hz) and
        the others wait for it until their partial deadline; a board that ran the slice
        before the sender takes a frame up to a slice late, which at 70 Hz took it past the
        deadline and dropped armed axes to the safe set on the sliced rig only. The hill axes'
        shares, sent early, reach the stiffness axis late but long before it sums them."""
        self._sched = None
        if self.exact:
            from .harness import BoardsOnBus

            self._sched = BoardsOnBus(fw, self.core, clock_hz=self.clock_hz,
                                      bitrate=self.bitrate, heartbeat=False,
                                      boards=self.boards, bus=self.bus)
        self._sample_encoders()
        self.t = 0
        self.t0 = self.budget_t
        self.state0: dict[int, dict[str, int]] = {}
        """Each board's local-loop state when the run's period 0 starts (:meth:`boot`)."""

    def _sample_encoders(self) -> None:
        for node, count in zip(AXES, to_counts(self.plant.q), strict=True):
            self.boards[node].encoder = count

    def torques(self) -> np.ndarray:
        lims = np.asarray(self.arm.torque_limits)
        dac = np.array([self.boards[n].dac for n in AXES], float)
        return (dac - DAC_ZERO) * lims / DAC_ZERO

    def send(self, frames: list[can.Message]) -> None:
        """The supervisor transmits now."""
        if self._sched is not None:
            self._sched.send(frames, at_t=self.t)
            return
        for msg in frames:
            self.bus.submit(SUPERVISOR, msg, self.t)

    def _run_boards(self, t_end: int) -> None:
        """Every board (and the bus between them) to ``t_end``."""
        if self._sched is not None:
            self._sched.run_until(t_end)
            return
        for node in self.order:
            self.boards[node].run_until(t_end)

    def boot(self, midway: Callable[[], None] | None = None,
             each_period: Callable[[], None] | None = None, until_committed: bool = False,
             max_periods: int = 8) -> None:
        """Let the boards start, with the arm held still (the plant does not advance during
        boot); ``midway`` runs halfway through the first period, once the boards listen (the
        supervisor's first command). The boards accept commands between ticks, a step at a
        time: with ``until_committed``, boot goes on, a whole period at a time (at most
        ``max_periods``, ``each_period`` running halfway through each: the supervisor's
        heartbeat, which activates the set once every axis has committed it), until every
        axis has adopted that first set, so that the run's first tick runs on it. ``t0`` is
        the T-state at which the run's period 0 starts."""
        sym = self.fw.image.symbols
        commits, fresh = sym["commits"], sym["fresh"]
        for half, t_end in enumerate((self.t + self.budget_t // 2, self.t + self.budget_t)):
            self._boards_until(t_end)
            if half == 0 and midway is not None:
                midway()
        for _ in range(max_periods if until_committed else 0):
            if all(b.read_ram(commits, 1)[0] and not b.read_ram(fresh, 1)[0]
                   for b in self.boards.values()):
                break  # committed and adopted
            for half, t_end in enumerate((self.t + self.budget_t // 2, self.t + self.budget_t)):
                self._boards_until(t_end)
                if half == 0 and each_period is not None:
                    each_period()
        self.t0 = self.t
        self.state0 = self.local_state()

    def _boards_until(self, t_end: int) -> None:
        """The boards (and the bus between them) in slices to ``t_end``, the plant held still."""
        while self.t < t_end:
            nxt = min(t_end, self.t + self.slice_t)
            self._run_boards(nxt)
            self.t = nxt

    def step(self, midway: Callable[[], None] | None = None) -> None:
        """One control period in slices: the boards run (with bus traffic) while the plant
        integrates with the torques the DACs hold, and the encoders follow the plant.
        ``midway`` runs halfway through the period (the supervisor sends then, so that a
        command is committed before the next tick adopts its parameter set)."""
        t_end = self.t + self.budget_t
        t_mid = self.t + self.budget_t // 2
        while self.t < t_end:
            if midway is not None and self.t >= t_mid:
                midway()
                midway = None
            nxt = min(t_end, self.t + self.slice_t)
            tau = self.torques()
            self._run_boards(nxt)
            self.plant.advance(tau, (nxt - self.t) / self.clock_hz)
            self._sample_encoders()
            self.t = nxt
            for listen in self.sample_listeners:
                listen(nxt)

    def trim(self, keep: int) -> None:
        """Forget all but the last ``keep`` entries of every history of the boards and the bus
        (the live rig, which runs for days, streams what it keeps to its files instead)."""
        for b in self.boards.values():
            b.trim(keep)
        del self.bus.frames[:-keep]

    @property
    def period_hz(self) -> float:
        """The boards' control rate as their timer runs it: a period is a whole number of
        T-states (28 571 T at 70 Hz, so not quite 70 Hz)."""
        return self.clock_hz / self.budget_t

    def slice_grid(self) -> tuple[tuple[float, float], ...]:
        """The plant's slices in each period: (the fraction of the period at which each ends,
        as ``dac_latency`` gives them, its duration in s, as ``step`` integrates it). A twin
        that integrates on them steps the plant as the rig does."""
        ends = [*range(self.slice_t, self.budget_t, self.slice_t), self.budget_t]
        return tuple((e / self.budget_t, (e - s) / self.clock_hz)
                     for s, e in zip([0, *ends], ends, strict=False))

    def dac_latency(self, ticks: int) -> np.ndarray:
        """(ticks × 3) fractions of each control period at which each axis's new torque took
        effect in the plant: the end of the slice in which its board wrote the DAC (the plant
        integrates each slice with the torques held at its start); 1.0 when the board wrote
        none (the old torque held all period). Period k of the run starts after the boot
        period."""
        out = np.ones((ticks, 3))
        for col, node in enumerate(AXES):
            for t, _ in self.boards[node].dac_history:
                k, rem = divmod(t - self.t0, self.budget_t)
                if 0 <= k < ticks:
                    taken = min(self.budget_t, -(-(rem + 1) // self.slice_t) * self.slice_t)
                    out[k, col] = min(out[k, col], taken / self.budget_t)
        return out

    LOCAL_STATE: ClassVar[dict[str, bool]] = {
        "l_base": True, "l_q": False, "l_dq": True, "l_kc": True, "l_bc": True, "l_rl": False,
        "l_tl": False, "l_prev": False, "prev_counts": True, "last_pos": False}
    """The RAM words of a board's local-loop state (True: signed)."""

    def local_state(self) -> dict[int, dict[str, int]]:
        """Each board's local loop as its RAM holds it now (a twin's starting point): the base,
        the last write, the window's start, the full law's last sample, the base's age."""
        sym = self.fw.image.symbols
        if "l_base" not in sym:
            return {}
        out = {}
        for node, b in self.boards.items():
            st = {name: int.from_bytes(b.read_ram(sym[name], 2), "little", signed=signed)
                  for name, signed in self.LOCAL_STATE.items()}
            st["l_age"] = b.read_ram(sym["l_age"], 1)[0]
            out[node] = st
        return out

    def slice_of(self, t: int) -> tuple[int, int]:
        """(period of the run, slice within it) of T-state ``t``: period 0 starts at ``t0``; the
        slice is the plant's piece the instant falls in (a DAC write takes effect at its end)."""
        k, rem = divmod(t - self.t0, self.budget_t)
        return k, min(rem // self.slice_t, len(self.slice_grid()) - 1)

    def local_events(self, ticks: int) -> list[dict[int, list[tuple[str, int, int]]]]:
        """What each axis did in each period of the run, in order: ("sample", k, slice) for the
        k-th encoder sample of its tick (the local loop's interrupt; k = 0 at the edge, the
        full law's sample too), ("write", k, slice) for that interrupt's correction, and
        ("write", -1, slice) for the full law's own write; ``slice`` where the sample was read
        or the write took effect. Twins replay it (host.twins)."""
        out: list[dict[int, list[tuple[str, int, int]]]] = [
            {n: [] for n in AXES} for _ in range(ticks)]
        n_local = max(1, self.fw.local_n)
        step = self.budget_t // n_local
        for node in AXES:
            b = self.boards[node]
            events: list[tuple[int, int, str, int]] = []  # (t, order, kind, k)
            for t in b.enc_reads:
                events.append((t, 0, "sample", ((t - self.t0) % self.budget_t) // step))
            own = {i for _, i in b.cmp_writes()} if self.fw.local_n else set()
            for i, (t, _) in enumerate(b.dac_history):
                k = ((t - self.t0) % self.budget_t) // step if i in own else -1
                events.append((t, 1, "write", k))
            for t, _, kind, k in sorted(events):
                p, sl = self.slice_of(t)
                if 0 <= p < ticks:
                    out[p][node].append((kind, k, sl))
        return out

    def write_log(self, path: Path) -> None:
        """The bus traffic as a candump log (python-can's CanutilsLogWriter)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with can.io.CanutilsLogWriter(str(path), channel="vcan0") as w:
            for _, _, msg in sorted(self.bus.frames, key=lambda e: (e[0], e[1])):
                m = can.Message(arbitration_id=msg.arbitration_id, data=msg.data,
                                is_extended_id=False, timestamp=msg.timestamp,
                                is_remote_frame=msg.is_remote_frame, dlc=msg.dlc)
                w.on_message_received(m)
