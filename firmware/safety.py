"""The axes' safe state: when an axis stops trusting its inputs, what it does and when.

An axis holds its safe impedance — zero stiffness, pure damping, gravity off-loaded, a quarter
of its torque range, a slow torque-rate limit — from reset until a valid command re-arms it,
and again whenever, at the start of a tick, one of these holds:

- heartbeat: no HEARTBEAT frame for more than ``HB_TIMEOUT_TICKS`` ticks;
- stale state: another axis's joint state is older than ``STALE_TICKS`` ticks;
- overrun: a timer tick came while the previous tick was still running;
- partial: an armed axis did not get the other axes' partial forces of this tick before
  ``PART_DEADLINE`` (checked mid-tick: the rest of that tick already runs on the safe set);
- supervisors: at least ``HB_BREAKS`` of the last eight HEARTBEATs broke the COUNTER sequence
  (a counter other than the last + 1): more than one supervisor is sending.

The switch takes effect in the tick that detects the condition (the law of that very tick runs
on the safe set). Only an accepted parameter set carrying ``FLAG_ARM``, adopted at a tick where
none of the conditions holds, leaves the safe state. AXIS_STATUS reports the reasons (SAFE).
"""

from __future__ import annotations

from impctl.protocol.paramset import FLAG_GRAVITY, ParamSet

FLAG_ARM = 8
"""Parameter-set flag: adopt this set as a re-arm (leave the safe state)."""

SAFE_BOOT, SAFE_HEARTBEAT, SAFE_STALE, SAFE_OVERRUN, SAFE_PARTIAL = 1, 2, 4, 8, 16
SAFE_SUPERVISORS = 32
HB_BREAKS = 3
"""Breaks of the HEARTBEAT COUNTER sequence among the last eight heartbeats at which an axis
concludes that two supervisors are sending: a heartbeat lost or corrupted on the way, or a
supervisor that restarted, makes one break; a second sender makes one at nearly every
heartbeat. The safe state it causes lasts until one sender remains for long enough that the
last eight heartbeats hold fewer breaks, and a re-arm."""
HB_TIMEOUT_TICKS = 3
STALE_TICKS = 3
SAFE_B = 20.0  # N·s/m
SAFE_TORQUE_FRACTION = 0.25
PART_RESERVE_T = 7000
"""T-states kept after the partial-force deadline for the rest of the tick (the output stage,
the DAC write, AXIS_STATUS): the deadline is the tick budget less this (and, with the local
loop, less LOCAL_COEF_T and the corrections that fall in what is kept)."""
LOCAL_COEF_T = 15_000
"""T-states the local loop's coefficients may take after the deadline (local_coef: at most
14 016 T measured, on axis 2 for a full K with no component clamped; tests/test_local.py)."""
LOCAL_ISR_T = 3_100
"""T-states one correction's interrupt takes (isr_local: 2 633 to 2 881 T from its sample to
its DAC write measured by impctl cycles, 2 926 T called whole)."""
HB_ACTIVATE = 1
"""HEARTBEAT STATE bit: adopt the committed set at the next tick. The supervisor sets it once
every axis reports the set committed, so that all three switch at the same tick (the force is
shared: partials of two sets must never mix)."""
def activation(last: dict[int, int] | None,
               commits: dict[int, int]) -> tuple[int, dict[int, int] | None]:
    """The supervisor's rule for HEARTBEAT STATE: HB_ACTIVATE once every axis's commit count
    has moved since the last activation (``last``; None: none yet, and the axes booted with
    none committed, so the reference is zero: at a slow rate the first status heard may
    already count the first set). Returns the STATE byte and the reference to keep. An
    activation that finds no committed set waiting changes nothing."""
    if len(commits) < 3:
        return 0, last
    if not last:
        last = dict.fromkeys(commits, 0)
    if any(last.get(n) == c for n, c in commits.items()):
        return 0, last  # not every axis has a new set yet
    return HB_ACTIVATE, dict(commits)


CMD_STEP_T = 2500
"""T-states the longest command-acceptance step may take (cmd_step: a record, either step of a
hill's record, a COMMIT's stage): none starts later than this before the next timer edge, so a
step never holds a tick off."""
SAFE_RATE_LIMIT = 512  # DAC counts per tick: gravity support in the first tick after a reset


def safe_params() -> ParamSet:
    """The safe impedance as a parameter set (in ROM)."""
    return ParamSet(b=round(SAFE_B * 128), elim=1, flags=FLAG_GRAVITY,
                    rate_limit=SAFE_RATE_LIMIT, torque_limit=round(2047 * SAFE_TORQUE_FRACTION))


def reasons(bits: int) -> list[str]:
    names = {SAFE_BOOT: "boot", SAFE_HEARTBEAT: "heartbeat", SAFE_STALE: "stale_state",
             SAFE_OVERRUN: "overrun", SAFE_PARTIAL: "partial", SAFE_SUPERVISORS: "supervisors"}
    return [n for b, n in names.items() if bits & b]


def constants() -> dict[str, int]:
    return {"FLAG_ARM": FLAG_ARM, "SAFE_BOOT": SAFE_BOOT, "SAFE_HEARTBEAT": SAFE_HEARTBEAT,
            "SAFE_STALE": SAFE_STALE, "SAFE_OVERRUN": SAFE_OVERRUN, "SAFE_PARTIAL": SAFE_PARTIAL,
            "SAFE_SUPERVISORS": SAFE_SUPERVISORS, "HB_BREAKS": HB_BREAKS,
            "HB_TIMEOUT": HB_TIMEOUT_TICKS, "STALE_TICKS": STALE_TICKS, "CMD_STEP_T": CMD_STEP_T,
            "HB_ACTIVATE": HB_ACTIVATE}
