"""CAN 2.0 frames on the wire: the bit stream a transceiver's RX pin shows (bit stuffing
included), its exact length, and bus load.

:func:`frame_line` is the one model of a frame's bits; :func:`frame_bits` (what the bus model
and the boards time frames by) is its length, so the waveforms and the timing cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

DOMINANT, RECESSIVE = 0, 1

MIN_FRAME_BITS = 47
"""The shortest frame CAN 2.0A allows on the wire (a remote or DLC-0 data frame without stuff
bits: SOF, identifier, RTR, IDE, r0, DLC, CRC, delimiters, ACK, EOF, intermission)."""

TAIL_BITS = 1 + 2 + 7 + 3
"""CRC delimiter, ACK slot and delimiter, 7-bit end of frame, 3-bit intermission: not stuffed."""


def crc15(bits: list[int]) -> int:
    """The CAN CRC-15 (polynomial 0x4599) of a bit sequence, MSB first."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


@dataclass(frozen=True)
class FrameLine:
    """One frame as the bus carries it, from SOF to the end of the intermission."""

    bits: tuple[int, ...]
    """Line levels, one per bit time (0 dominant, 1 recessive)."""
    stuff_at: tuple[int, ...]
    """Indices into ``bits`` of the stuff bits."""
    crc: int
    """The CRC-15 the frame carries."""

    def __len__(self) -> int:
        return len(self.bits)


def frame_line(can_id: int, data: bytes, extended: bool = False, remote: bool = False,
               dlc: int | None = None) -> FrameLine:
    """The bit stream of a data or remote frame: SOF, arbitration, control, data and CRC with
    a stuff bit after every five equal bits, then the CRC delimiter, the ACK slot (dominant:
    the other nodes acknowledge), the ACK delimiter, EOF and intermission."""
    dlc = len(data) if dlc is None else dlc
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18), int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    payload = [] if remote else [b for byte in data for b in _bits(byte, 8)]
    body = head + _bits(dlc, 4) + payload
    crc = crc15(body)
    body += _bits(crc, 15)
    out: list[int] = []
    stuff_at: list[int] = []
    run_bit, run_len = None, 0
    for b in body:
        out.append(b)
        if b == run_bit:
            run_len += 1
        else:
            run_bit, run_len = b, 1
        if run_len == 5:
            stuff_at.append(len(out))
            out.append(1 - b)
            run_bit, run_len = 1 - b, 1  # the stuff bit starts a new run
    out += [RECESSIVE, DOMINANT, RECESSIVE] + [RECESSIVE] * 10
    return FrameLine(tuple(out), tuple(stuff_at), crc)


def frame_bits(
    can_id: int, data: bytes, extended: bool = False, remote: bool = False, dlc: int | None = None
) -> int:
    """Bits a data/remote frame occupies on the bus, from SOF to the end of the 3-bit intermission,
    with the stuff bits its actual content needs (remembered for the last 4 096 frames: the
    sender's controller and the bus time each frame, and many frames recur)."""
    return _frame_bits(can_id, bytes(data), extended, remote, len(data) if dlc is None else dlc)


@lru_cache(maxsize=4096)
def _frame_bits(can_id: int, data: bytes, extended: bool, remote: bool, dlc: int) -> int:
    return len(frame_line(can_id, data, extended, remote, dlc))


def frame_time_s(can_id: int, data: bytes, bitrate: int = 1_000_000, **kw) -> float:
    return frame_bits(can_id, data, **kw) / bitrate
