"""The rig's CAN bus model: frame timing at the bitrate, delivery to every node but the sender.

Shared by the rig (``rig.Rig``) and the exact lockstep of ``harness.BoardsOnBus``; it sits
below both so neither imports the other for it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import can
from impctl.protocol.bustiming import frame_bits

from .board import Board

SUPERVISOR = 0


@dataclass
class BusModel:
    """Frame timing on a shared CAN bus; delivery to every node but the sender."""

    clock_hz: int
    bitrate: int = 1_000_000
    nodes: dict[int, Board] = field(default_factory=dict)
    free_at: int = 0
    busy_t: int = 0
    frames: list[tuple[int, int, can.Message]] = field(default_factory=list)
    """(end of transmission in T-states, sender, frame)."""
    listeners: list[Callable[[can.Message], None]] = field(default_factory=list)
    observers: list[Callable[[int, int, int, int, can.Message], None]] = field(
        default_factory=list)
    """Called as observer(queued_t, start_t, end_t, sender, frame) for every frame the bus
    carries: when it was submitted, when its SOF went on the wire, when it ended."""
    late_deliveries: int = 0
    """Deliveries of a frame to a board whose clock had already passed the frame's end (the
    lockstep's slices: that board takes it at its next step, up to a slice late)."""
    late_t_max: int = 0
    """The longest such delay, T-states."""
    tamper: Callable[[int, can.Message], can.Message | None] | None = None
    """Fault injection: maps each submitted frame (and its sender) to the frame the wire
    carries, or None to drop it."""

    def hold(self, t: int, duration_t: int) -> int:
        """Something outside the frames the model times (a babbling node that wins every
        arbitration) holds the bus for ``duration_t`` from ``t`` or from when it is free, the
        start returned: every frame queued meanwhile waits, and goes out in order after."""
        start = max(t, self.free_at)
        self.free_at = start + duration_t
        self.busy_t += duration_t
        return start

    def submit(self, sender: int, msg: can.Message, t: int) -> int:
        """Queue ``msg`` at T-state ``t``; return the T-state its transmission ends."""
        if self.tamper is not None:
            msg = self.tamper(sender, msg)
            if msg is None:
                return t
        bits = frame_bits(msg.arbitration_id, bytes(msg.data), remote=msg.is_remote_frame,
                          dlc=msg.dlc)
        dur = -(-bits * self.clock_hz // self.bitrate)
        start = max(t, self.free_at)
        end = start + dur
        self.free_at = end
        self.busy_t += dur
        out = can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data),
                          is_extended_id=False, is_remote_frame=msg.is_remote_frame,
                          dlc=msg.dlc, timestamp=end / self.clock_hz,
                          channel=f"node{sender}")
        self.frames.append((end, sender, out))
        for node, board in self.nodes.items():
            if node != sender:
                if board.t > end:
                    self.late_deliveries += 1
                    self.late_t_max = max(self.late_t_max, board.t - end)
                board.deliver(out, at_t=end)
        for listen in self.listeners:
            listen(out)
        for observe in self.observers:
            observe(t, start, end, sender, out)
        return end
