"""What a command may ask for: the operating domain of the fixed-point law (the limits the
codec and the axes hold commands to), the impedance region each build rate renders (from
``impctl zwidth``, in ``render_limits.json``), and a hill's counts from its radius and peak.
Part of the wire contract, so it lives with the records, below the firmware."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from impctl.reference.impedance import OBSTACLE_PEAK_RATIO

from . import dbc

DEFAULT_RATE_HZ = 25
"""The control rate firmware is built for unless told otherwise: the full law at 25 Hz with
its fast local loop, eight corrections a tick (LOCAL_N_BY_RATE), the design that renders the
most within the period (the busiest period with a command 80 % of it: `impctl cycles`; the rig
holds K up to 8 000 N/m, where 50 Hz's whole law alone holds 600–800: docs/fixed-point.md).
50 Hz runs the whole law alone (every workload fits, a whole set in a tick included); 70 Hz
fits the worst tick with a command frame but not a whole set."""

LOCAL_N_BY_RATE = {25: 8}
"""The design a build rate gets unless told otherwise: corrections per tick of the fast local
loop (firmware/local.asm; 0 for a rate not listed). At 25 Hz, eight a tick (a 200 Hz loop)
fit the period with the whole law (docs/fixed-point.md)."""


def local_n_for(rate_hz: float) -> int:
    """The local loop's corrections per tick of the default design at ``rate_hz``."""
    return LOCAL_N_BY_RATE.get(int(rate_hz), 0)


K_MAX = 8000.0
"""N/m: the stiffest K the fixed-point law represents (k in 1/4 N/m reaches 8 191), as a bound
on each row's sum of |k_ij| (the arithmetic domain; what a design holds stably may be less:
:func:`render_limits`)."""
KE_MAX = 190.0
"""N: the largest force the valley may pull with, a row's |K| sum times the error clamp: the
stiffness share (2^-7 N in s16, ±256 N) must hold it with the commanded force and the
sliding mass's weight besides (F_MAX + 22 N)."""
K_DRAW_MAX = 1000.0
"""N/m: the stiffest row sum the accuracy sampler draws by default (``domain.draw``)."""
B_MAX = 100.0  # N·s/m
F_MAX = 40.0  # N per component of the commanded force
ELIM_MAX = 0.12  # m
HILL_PEAK_MAX = 45.0  # N per hill
HILL_R = (0.06, 0.5)  # m


RENDER_LIMITS_PATH = Path(__file__).with_name("render_limits.json")
RENDER_MARGIN = 0.0
"""The fraction of the held box's stiffness the firmware gives up. 0: the box's corners are
grid points measured held, and the margin is the grid's step to the first stiffness not held
throughout the band (``k_fail`` in the table)."""
"""The impedance region the rig held at each measured rate (``impctl zwidth --write-limits``)."""


@dataclass(frozen=True)
class RenderLimits:
    """What a firmware built for ``rate_hz`` accepts: each row of |K| summing to at most
    ``k_max`` (N/m), damping from ``b_min`` to ``b_max`` (N·s/m) — the largest box the rig held
    at ``measured_rate_hz`` in free space and on the wall, its stiffness reduced by ``margin``,
    and within the arithmetic domain (:data:`K_MAX`, :data:`B_MAX`)."""

    rate_hz: int
    k_max: float
    b_min: float
    b_max: float
    measured_rate_hz: int
    margin: float
    source: str
    k_fail: float | None = None
    """The first stiffness of the measured grid not held throughout the damping band."""
    steps: tuple[tuple[float, float, float], ...] = ()
    """The staircase: (b_lo, b_hi, k_max) bands, each the largest row sum held at both ends
    of its damping band; () for a single box (k_max over b_min..b_max)."""

    def bands(self) -> tuple[tuple[float, float, float], ...]:
        """The staircase's bands, the single box as one."""
        return self.steps or ((self.b_min, self.b_max, self.k_max),)

    def k_max_at(self, b: float) -> float | None:
        """The largest row sum of |K| accepted with damping ``b`` (None: b refused)."""
        ks = [k for lo, hi, k in self.bands() if lo - 1e-9 <= b <= hi + 1e-9]
        return max(ks) if ks else None


@cache
def _render_table() -> dict:
    return json.loads(RENDER_LIMITS_PATH.read_text())


def reload() -> None:
    """Read render_limits.json again (after ``impctl zwidth --write-limits`` rewrote it)."""
    _render_table.cache_clear()


def render_limits(rate_hz: int = DEFAULT_RATE_HZ, table: dict | None = None) -> RenderLimits:
    """The acceptance region for a firmware built for ``rate_hz``: from the highest measured
    rate at or below it (a faster rate holds at least as much), or the lowest measured one;
    from ``table`` (a ``render_limits.json`` not yet written) instead of the file."""
    table = _render_table() if table is None else table
    rates = sorted(int(r) for r in table["rates"])
    below = [r for r in rates if r <= rate_hz]
    src = max(below) if below else rates[0]
    box = table["rates"][str(src)]
    margin = float(table["margin"])
    steps = tuple((max(0.0, lo), min(B_MAX, hi), min(K_MAX, k * (1 - margin)))
                  for lo, hi, k in box.get("steps", ()))
    return RenderLimits(int(rate_hz), min(K_MAX, box["k_max"] * (1 - margin)),
                        max(0.0, box["b_min"]), min(B_MAX, box["b_max"]), src, margin,
                        table["command"], box.get("k_fail"), steps)


def hill_counts(radius: float, peak: float) -> tuple[int, int]:
    """(ι, gain) counts for a hill of radius R (m) and peak force (N): gain = 6A/R²."""
    iota_lsb, gain_lsb = dbc.lsb("CMD_OBS0_P", "IOTA"), dbc.lsb("CMD_OBS0_P", "GAIN")
    iota = int(round(1.0 / radius**2 / iota_lsb))
    r_eff = 1.0 / math.sqrt(iota * iota_lsb)
    height = peak * r_eff / OBSTACLE_PEAK_RATIO
    return iota, int(round(6.0 * height / r_eff**2 / gain_lsb))
