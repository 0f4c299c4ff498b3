"""Exact CAN 2.0 frame lengths on the wire (bit stuffing included) and bus load."""

from __future__ import annotations


def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def frame_bits(
    can_id: int, data: bytes, extended: bool = False, remote: bool = False, dlc: int | None = None
) -> int:
    """Bits a data/remote frame occupies on the bus, from SOF to the end of the 3-bit intermission,
    with the stuff bits its actual content needs."""
    dlc = len(data) if dlc is None else dlc
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18), int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    payload = [] if remote else [b for byte in data for b in _bits(byte, 8)]
    stuffed_part = head + _bits(dlc, 4) + payload
    stuffed_part += _bits(_crc15(stuffed_part), 15)
    stuff = 0
    run_bit, run_len = None, 0
    for b in stuffed_part:
        if b == run_bit:
            run_len += 1
        else:
            run_bit, run_len = b, 1
        if run_len == 5:
            stuff += 1
            run_bit, run_len = 1 - b, 1  # the stuff bit starts a new run
    # CRC delimiter, ACK slot, ACK delimiter, 7-bit EOF, 3-bit intermission: not stuffed.
    return len(stuffed_part) + stuff + 1 + 2 + 7 + 3


def frame_time_s(can_id: int, data: bytes, bitrate: int = 1_000_000, **kw) -> float:
    return frame_bits(can_id, data, **kw) / bitrate
