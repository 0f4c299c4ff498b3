"""The parameter set: the impedance an axis renders, as its ten CAN records carry it (all
counts; the scales are in ``firmware/formats.py``), and the flags of its DAMP record. The wire
contract between the supervisor and the axes: the codec encodes it, the firmware stores it,
the golden model computes with it."""

from __future__ import annotations

from dataclasses import dataclass


def s16(v: int) -> int:
    """Reinterpret an unsigned 16-bit value as signed."""
    v &= 0xFFFF
    return v - 0x10000 if v & 0x8000 else v


# Parameter-set layout: one 6-byte CAN payload (three s16) per record, in this order.
PARAM_RECORDS = ("X0", "K_DIAG", "K_OFF", "DAMP", "FORCE", "OBS0_C", "OBS0_P", "OBS1_C",
                 "OBS1_P", "LIMITS")
FLAG_GRAVITY, FLAG_OBS0, FLAG_OBS1 = 1, 2, 4
RECORD_FIELDS: tuple[tuple[str, ...], ...] = (
    ("X0",), ("KD",), ("KO",), ("B", "ELIM", "FLAGS"), ("FORCE",), ("O0C",), ("O0I", "O0G"),
    ("O1C",), ("O1I", "O1G"), ("RL", "TL"))
"""What each record holds, by the firmware's names (PARAM_RECORDS order): one name for a record
of three values, else one per s16 (a record's unused last slot unnamed)."""


def field_offsets() -> dict[str, int]:
    """The byte offset of each field in a stored set (the firmware's ``P_<name>``): record k at
    6 k, its values 2 bytes apart."""
    return {name: 6 * k + 2 * i for k, names in enumerate(RECORD_FIELDS)
            for i, name in enumerate(names)}


@dataclass
class ParamSet:
    """The impedance parameters as the firmware stores them (all counts; see formats)."""

    x0: tuple[int, int, int] = (0, 0, 0)
    k_diag: tuple[int, int, int] = (0, 0, 0)  # k11 k22 k33
    k_off: tuple[int, int, int] = (0, 0, 0)  # k12 k13 k23
    b: int = 0
    elim: int = 0
    flags: int = 0
    force: tuple[int, int, int] = (0, 0, 0)
    obs_c: tuple[tuple[int, int, int], tuple[int, int, int]] = ((0, 0, 0), (0, 0, 0))
    obs_iota: tuple[int, int] = (64, 64)
    obs_gain: tuple[int, int] = (0, 0)
    rate_limit: int = 4095
    torque_limit: int = 2047

    def records(self) -> list[tuple[int, int, int]]:
        """The ten 3 × s16 records, in PARAM_RECORDS order."""
        return [
            self.x0, self.k_diag, self.k_off, (self.b, self.elim, self.flags), self.force,
            self.obs_c[0], (self.obs_iota[0], self.obs_gain[0], 0),
            self.obs_c[1], (self.obs_iota[1], self.obs_gain[1], 0),
            (self.rate_limit, self.torque_limit, 0),
        ]

    def k_matrix(self) -> tuple[tuple[int, int, int], ...]:
        """The symmetric K (counts of 2^-4 N/m) from its diagonal and off-diagonal records."""
        (k11, k22, k33), (k12, k13, k23) = self.k_diag, self.k_off
        return ((k11, k12, k13), (k12, k22, k23), (k13, k23, k33))

    def to_bytes(self) -> bytes:
        out = bytearray()
        for rec in self.records():
            for v in rec:
                out += (v & 0xFFFF).to_bytes(2, "little")
        return bytes(out)

    @classmethod
    def from_bytes(cls, data: bytes) -> ParamSet:
        v = [s16(int.from_bytes(data[i:i + 2], "little")) for i in range(0, 60, 2)]
        r = [tuple(v[i:i + 3]) for i in range(0, 30, 3)]
        return cls(
            x0=r[0], k_diag=r[1], k_off=r[2], b=r[3][0], elim=r[3][1], flags=r[3][2] & 0xFFFF,
            force=r[4], obs_c=(r[5], r[7]), obs_iota=(r[6][0], r[8][0]),
            obs_gain=(r[6][1], r[8][1]), rate_limit=r[9][0], torque_limit=r[9][1],
        )
