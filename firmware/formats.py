"""The one table of every fixed-point quantity in the axis firmware, golden model and codecs.

Names follow the firmware's RAM/parameter fields. ``scale`` is the value of one LSB in the unit
given (for the commanded quantities the DBC's factor: the wire contract defines those);
``bits`` is the storage width (s = signed, u = unsigned). Every conversion between physical
units and counts goes through :func:`to_q` / :func:`from_q` with this table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from impctl.protocol.dbc import lsb


@dataclass(frozen=True)
class Q:
    name: str
    bits: str  # "s16", "u16", "s32"
    scale: float  # physical value of 1 LSB
    unit: str
    source: str  # who produces it
    note: str = ""

    @property
    def range(self) -> tuple[float, float]:
        width = int(self.bits[1:])
        if self.bits[0] == "u":
            return 0.0, (2**width - 1) * self.scale
        return -(2 ** (width - 1)) * self.scale, (2 ** (width - 1) - 1) * self.scale


TWO_PI = 2.0 * math.pi

FORMATS: dict[str, Q] = {q.name: q for q in [
    Q("theta", "u16", TWO_PI / 65536, "rad", "azimuth encoder", "binary angle, wraps"),
    Q("phi", "s16", TWO_PI / 65536, "rad", "elevation encoder", "binary angle"),
    Q("r", "u16", 2.0**-14, "m", "extension encoder", "shoulder to end point"),
    Q("dq", "s16", 1.0, "count/tick", "own encoder difference", "velocity estimate"),
    Q("sincos", "s16", 2.0**-15, "1", "sin/cos table + interpolation", "+1 saturates to 32767"),
    Q("x", "s32", 2.0**-29, "m", "r·u products", "end-point position X = L(q)"),
    Q("x0", "s16", lsb("CMD_X0", "X"), "m", "command X0", "equilibrium; also obstacle centres"),
    Q("elim", "s16", lsb("CMD_DAMP", "ELIM"), "m", "command",
      "error clamp per component, < 0.125 m"),
    Q("e", "s16", 2.0**-17, "m", "X0 − X rounded, clamped", "±elim; pair sums e_i + e_j fit too"),
    Q("k", "s16", lsb("CMD_K_DIAG", "K11"), "N/m", "command",
      "stiffness entries k11 k22 k33 k12 k13 k23"),
    Q("f32", "s32", 2.0**-22, "N", "force accumulators", "a hill's force; K e in 2^-19 N"),
    Q("part", "s16", 2.0**-7, "N", "each axis's share of F (PARTIAL_n)",
      "K e + force + weight; a hill"),
    Q("f", "s16", lsb("CMD_FORCE", "FX"), "N", "sum of the three shares; command force", "±256 N"),
    Q("iota", "s16", lsb("CMD_OBS0_P", "IOTA"), "1/m²", "command",
      "1/R² of a hill, 256..25600 (R 0.05–0.5 m)"),
    Q("gain", "s16", lsb("CMD_OBS0_P", "GAIN"), "N/m", "command", "6A/R² of an obstacle hill"),
    Q("d", "s16", 2.0**-16, "m", "X − c rounded", "offset from an obstacle centre (< 0.5 m)"),
    Q("d2", "s16", 2.0**-19, "m²", "|d|² rounded", "2^-17 m² when |d|² ≥ 0.0625 m²"),
    Q("u", "s16", 2.0**-15, "1", "d²·ι", "normalised distance², < 1 inside"),
    Q("w", "s16", 2.0**-15, "1", "(1 − u)²", ""),
    Q("s", "s16", 2.0**-3, "N/m", "gain·w rounded", "a hill's scalar: its force is s·d"),
    Q("b", "s16", lsb("CMD_DAMP", "B"), "N·s/m", "command", "isotropic damping"),
    Q("omega", "s16", 2.0**-12, "rad/s", "dq · rate", "own joint rate"),
    Q("v", "s16", 2.0**-13, "m/s", "lever · ω", "end-point speed along the own column"),
    Q("lever", "s16", 2.0**-14, "m", "r·cosφ or r", "length of the own Jacobian column"),
    Q("p", "s16", 2.0**-7, "N", "ĵ·F rounded", "force along the own column"),
    Q("tau32", "s32", 2.0**-21, "N·m (N on axis 3: 2^-22)", "lever·p", "joint torque"),
    Q("dac", "u16", 1.0, "count", "DAC", "12-bit offset binary, 2048 = zero torque"),
]}


def to_q(name: str, value: float) -> int:
    """Physical value → nearest count of format ``name``, saturated to its range."""
    q = FORMATS[name]
    width = int(q.bits[1:])
    lo, hi = (0, 2**width - 1) if q.bits[0] == "u" else (-(2 ** (width - 1)), 2 ** (width - 1) - 1)
    return max(lo, min(hi, round(value / q.scale)))


def from_q(name: str, count: int) -> float:
    return count * FORMATS[name].scale


def table_markdown() -> str:
    rows = ["| quantity | storage | LSB | range | unit | produced by | note |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for q in FORMATS.values():
        lo, hi = q.range
        rows.append(f"| `{q.name}` | {q.bits} | {q.scale:.4g} | {lo:.4g} … {hi:.4g} | {q.unit} |"
                    f" {q.source} | {q.note} |")
    return "\n".join(rows)
