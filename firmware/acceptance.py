"""Command acceptance: which frames change an axis's parameter set (the golden model of the
firmware's CAN receive path, ``isr_can_rx`` in rx.asm, ``cmd_step`` in commands.asm).

A parameter set travels as CMD records and a COMMIT, each 8 bytes: six payload bytes, an alive
counter and a CRC-8 (SAE J1850 over the identifier's two bytes and the first seven data bytes).
Every frame of the set with sequence number s carries the alive counter (s − 1) mod 15, and the
COMMIT names the records of the set (RECORDS, bit k for record k); records not named keep their
committed values.

A record is taken into the set being written only if its DLC is 8, its counter is the pending
set's, its CRC holds (checked in this order), and its values lie inside the limits fixed at
build time (:func:`limits` of the rate it is built for: the operating domain, and the stiffness
and damping the rig held at that rate; :func:`record_within_limits`). A COMMIT
makes the written set the committed one only if, besides, its SEQ is the last accepted one + 1,
exactly the records it names arrived, none of the set's records was out of limits, every row of
|K| sums to at most the stiffest K, and the CRC-8 of the whole written set equals its SET_CRC
(else "incomplete": a record replayed from another attempt at the same sequence number would
pass every per-frame check). Before the first accepted COMMIT any sequence and counter
are taken. Every other command frame is rejected, counted by reason, and changes nothing: after
any frame with the COMMIT identifier, accepted or not, the written set starts again from the
committed one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from crccheck.crc import Crc8SaeJ1850
from impctl.protocol.codec import ALIVE_MOD, B_LSB, ELIM_LSB, F_LSB, K_LSB, crc8, elim_counts
from impctl.protocol.limits import DEFAULT_RATE_HZ
from impctl.protocol.paramset import FLAG_GRAVITY, FLAG_OBS0, FLAG_OBS1, PARAM_RECORDS, s16

from . import domain
from .safety import FLAG_ARM

N_RECORDS = len(PARAM_RECORDS)
SET_SIZE = 6 * N_RECORDS
REASONS = ("dlc", "crc", "alive", "seq", "incomplete", "limit")


def _hill_c() -> int:
    """gain² ≤ C·ι bounds a hill's peak force (∝ gain/√ι) by HILL_PEAK_MAX over all radii."""
    worst = 0.0
    for i in range(400):
        r = domain.HILL_R[0] + (domain.HILL_R[1] - domain.HILL_R[0]) * i / 399
        iota, gain = domain.hill_counts(r, domain.HILL_PEAK_MAX)
        worst = max(worst, gain * gain / iota)
    return math.ceil(worst)


def limits(rate_hz: int = DEFAULT_RATE_HZ) -> dict[str, int]:
    """The limits a firmware built for ``rate_hz`` holds commands to, in counts: the
    arithmetic domain, and stiffness and damping inside the region the rig held at that rate
    (:func:`impctl.firmware.domain.render_limits`)."""
    render = domain.render_limits(rate_hz)
    bands = render.bands()
    if len(bands) > STAIR_STEPS:
        raise ValueError(f"{len(bands)} damping bands at {rate_hz} Hz: the firmware holds "
                         f"{STAIR_STEPS}")
    stair = {}
    for i in range(STAIR_STEPS):  # unused bands hold no damping (lo > hi)
        lo, hi, k = bands[i] if i < len(bands) else (256.0, -1.0, 0.0)
        stair.update({f"S{i}_BLO": math.ceil(lo / B_LSB), f"S{i}_BHI": math.floor(hi / B_LSB),
                      f"S{i}_K": round(k / K_LSB)})
    ke = math.floor(domain.KE_MAX / (K_LSB * ELIM_LSB)) + 1  # the first product refused
    return {
        **stair,
        "KE_LO": ke & 0xFFFF, "KE_HI": ke >> 16,  # Σ|k_ij| · elim of the stiffest row
        "K_ROW": round(render.k_max / K_LSB),  # Σ|k_ij| of a row
        "B_MIN": math.ceil(render.b_min / B_LSB),
        "B": round(render.b_max / B_LSB),
        "ELIM": elim_counts(domain.ELIM_MAX),
        "F": round(domain.F_MAX / F_LSB),
        "IOTA_MIN": domain.hill_counts(domain.HILL_R[1], 0.0)[0],
        "IOTA_MAX": domain.hill_counts(domain.HILL_R[0], 0.0)[0],
        "GAIN": domain.hill_counts(domain.HILL_R[0], domain.HILL_PEAK_MAX)[1],
        "HILL_C": _hill_c(),
        "RL": 4095,
        "TL": 2047,
        "FLAGS": FLAG_GRAVITY | FLAG_OBS0 | FLAG_OBS1 | FLAG_ARM,
    }


STAIR_STEPS = 5
"""Damping bands the firmware's staircase of row-sum limits holds (acceptance.asm stair_k)."""


def stair_k(b: int, lim: dict[str, int]) -> int:
    """The row-sum limit (counts) the staircase gives damping ``b`` (counts): the largest of
    the bands holding it, 0 where none does (the firmware's stair_k)."""
    return max([lim[f"S{i}_K"] for i in range(STAIR_STEPS)
                if lim[f"S{i}_BLO"] <= b <= lim[f"S{i}_BHI"]], default=0)


def record_limits(lim: dict[str, int]) -> dict[str, tuple]:
    """Per record: the (lo, hi) of each of its three s16 fields (None: any value)."""
    f = (-lim["F"], lim["F"])
    hill = ((lim["IOTA_MIN"], lim["IOTA_MAX"]), (0, lim["GAIN"]), None)
    return {
        "X0": (None, None, None),
        "K_DIAG": ((0, lim["K_ROW"]),) * 3,
        "K_OFF": ((-lim["K_ROW"], lim["K_ROW"]),) * 3,
        "DAMP": ((lim["B_MIN"], lim["B"]), (1, lim["ELIM"]), (0, lim["FLAGS"])),
        "FORCE": (f, f, f),
        "OBS0_C": (None, None, None),
        "OBS0_P": hill,
        "OBS1_C": (None, None, None),
        "OBS1_P": hill,
        "LIMITS": ((0, lim["RL"]), (0, lim["TL"]), None),
    }


LIMITS = limits()
"""The limits of the firmware built for the default rate."""
RECORD_LIMITS = record_limits(LIMITS)


def _fields(payload: bytes) -> list[int]:
    return [s16(int.from_bytes(payload[i:i + 2], "little")) for i in (0, 2, 4)]


def record_within_limits(k: int, payload: bytes, lim: dict[str, int] = LIMITS) -> bool:
    """The firmware's check of record k's six payload bytes."""
    v = _fields(payload)
    for val, rng in zip(v, record_limits(lim)[PARAM_RECORDS[k]], strict=True):
        if rng is not None and not rng[0] <= val <= rng[1]:
            return False
    if PARAM_RECORDS[k] in ("OBS0_P", "OBS1_P"):
        iota, gain = v[0], v[1]
        return gain * gain <= lim["HILL_C"] * iota  # peak force within the domain
    return True


def rows_within_limits(data: bytes, lim: dict[str, int] = LIMITS) -> bool:
    """Every row of |K| of a whole set (60 bytes) sums to at most the staircase's limit at the
    set's damping, and the stiffest row times the error clamp to at most KE."""
    k11, k22, k33 = _fields(data[6:12])
    k12, k13, k23 = _fields(data[12:18])
    b, elim, _ = _fields(data[18:24])
    sums = [sum(abs(k) for k in row) for row in ((k11, k12, k13), (k12, k22, k23),
                                                 (k13, k23, k33))]
    return all(v <= stair_k(b, lim) for v in sums) and \
        max(sums) * elim < lim["KE_HI"] << 16 | lim["KE_LO"]


def within_limits(data: bytes, lim: dict[str, int] = LIMITS) -> bool:
    """A whole parameter set (60 bytes) the axes would accept."""
    return all(record_within_limits(k, data[6 * k:6 * k + 6], lim) for k in range(N_RECORDS)) \
        and rows_within_limits(data, lim)


@dataclass
class Acceptor:
    """One axis's acceptance state, frame by frame, as the firmware keeps it."""

    cmd_base: int = 0x200
    commit_id: int = 0x20F
    written: bytearray = field(default_factory=lambda: bytearray(SET_SIZE))
    committed: bytearray = field(default_factory=lambda: bytearray(SET_SIZE))
    last_seq: int | None = None
    mask: int = 0
    bad: bool = False
    commits: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    rate_hz: int = DEFAULT_RATE_HZ
    """The rate of the firmware modelled: its stiffness and damping limits."""

    def __post_init__(self) -> None:
        self.lim = limits(self.rate_hz)

    def _reject(self, why: str) -> str:
        self.rejected[why] = min(255, self.rejected[why] + 1)
        return why

    def _e2e(self, can_id: int, data: bytes) -> str | None:
        """The alive counter first (a cheap reject of replays), then the CRC."""
        if self.last_seq is not None and data[6] != self.last_seq % ALIVE_MOD:
            return "alive"
        if data[7] != crc8(can_id, data[:7]):
            return "crc"
        return None

    def frame(self, can_id: int, data: bytes, dlc: int | None = None,
              remote: bool = False) -> str:
        """Take one received frame; return "record", "commit", "other", or the reason it was
        rejected."""
        dlc = len(data) if dlc is None else dlc
        is_record = self.cmd_base <= can_id < self.cmd_base + N_RECORDS
        if remote or not (is_record or can_id == self.commit_id):
            return "other"
        if dlc != 8:
            why = self._reject("dlc")
            if can_id == self.commit_id:
                self._restart()
            return why
        data = bytes(data[:8])
        why = self._e2e(can_id, data)
        if is_record:
            k = can_id - self.cmd_base
            if why is None and not record_within_limits(k, data[:6], self.lim):
                why = "limit"
                self.bad = True
            if why is not None:
                return self._reject(why)
            self.written[6 * k:6 * k + 6] = data[:6]
            self.mask |= 1 << k
            return "record"
        if why is None:
            seq = int.from_bytes(data[:2], "little")
            if self.last_seq is not None and seq != (self.last_seq + 1) & 0xFFFF:
                why = "seq"
            elif self.mask != int.from_bytes(data[2:4], "little"):
                why = "incomplete"
            elif self.bad or not rows_within_limits(bytes(self.written), self.lim):
                why = "limit"
            elif data[4] != Crc8SaeJ1850.calc(bytes(self.written)):
                why = "incomplete"  # not the set the supervisor meant
        result = "commit" if why is None else self._reject(why)
        if why is None:
            self.committed[:] = self.written
            self.last_seq = seq
            self.commits = min(255, self.commits + 1)
        self._restart()
        return result

    def _restart(self) -> None:
        """After any frame with the COMMIT identifier: the next set starts from the committed."""
        self.written[:] = self.committed
        self.mask, self.bad = 0, False
