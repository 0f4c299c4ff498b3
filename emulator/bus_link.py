"""Attach a board's CAN controller to a python-can bus (any interface python-can offers)."""

from __future__ import annotations

from dataclasses import dataclass

import can

from .board import Board


@dataclass
class BusLink:
    """Frames the firmware sends go out on ``bus``; frames on ``bus`` reach the controller.

    Incoming frames are delivered at the board time of the :meth:`poll` that collects them.
    """

    board: Board
    bus: can.BusABC

    def __post_init__(self) -> None:
        self.board.on_transmit = self._transmit
        self.tx_errors = 0

    def _transmit(self, msg: can.Message, t: int) -> None:
        try:
            self.bus.send(msg)
        except can.CanError:
            self.tx_errors += 1

    def poll(self) -> int:
        """Deliver every frame waiting on the bus; return how many."""
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.board.deliver(msg)
            n += 1
        return n
