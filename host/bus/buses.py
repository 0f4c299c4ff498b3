"""The python-can interfaces impctl talks on, and their default channels."""

from __future__ import annotations

from collections import Counter

import can

INTERFACES = ("virtual", "socketcan", "udp_multicast")
DEFAULT_CHANNELS = {
    "virtual": "impctl",
    "socketcan": "vcan0",
    "udp_multicast": "239.74.163.2",  # python-can's default IPv4 group
}


def default_channel(interface: str) -> str:
    return DEFAULT_CHANNELS[interface]


def open_bus(interface: str, channel: str | None) -> can.BusABC:
    """A python-can bus on ``interface`` (its default channel if ``channel`` is None)."""
    return can.Bus(interface=interface, channel=channel or default_channel(interface),
                   receive_own_messages=False)


def receive(bus: can.BusABC, timeout: float, dropped: Counter | None = None) -> can.Message | None:
    """The next frame from ``bus`` that a CAN 2.0 node could have sent, or None at the timeout.
    Whatever else arrives is dropped and counted in ``dropped`` by kind: ``undecodable`` (a
    datagram on the multicast group that is no python-can message: not msgpack, wrong fields,
    too large), ``error_frame``, ``extended`` (a 29-bit identifier), ``fd``, ``bad_dlc``
    (more than eight bytes, or a DLC that disagrees with the data)."""
    import time

    t_end = time.monotonic() + timeout
    while True:
        left = max(0.0, t_end - time.monotonic())
        try:
            msg = bus.recv(timeout=left)
        except (can.CanOperationError, ValueError, TypeError):
            why = "undecodable"
        else:
            if msg is None:
                return None
            why = ("error_frame" if msg.is_error_frame else "extended" if msg.is_extended_id
                   else "fd" if msg.is_fd else
                   "bad_dlc" if msg.dlc > 8 or (not msg.is_remote_frame
                                                and len(msg.data) != msg.dlc) else None)
            if why is None:
                return msg
        if dropped is not None:
            dropped[why] += 1
        if time.monotonic() >= t_end:
            return None
