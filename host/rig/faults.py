"""Fault scenarios: the rig runs a move, a fault is injected at ``FAULT_AT_S``, and the report
says whether and when the axes noticed, how the arm behaved, and whether anything invalid was
accepted.

Detection is read from the bus, as a supervisor would: the first AXIS_STATUS frame whose SAFE
field carries the fault's reason (or, for faults the axes answer by rejecting frames, the first
rise of a rejection counter in AXIS_E2E). The status of a tick is sent after that tick's law ran,
so a reason in the status of tick k means the law of tick k already ran on the safe set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import can
import numpy as np
from impctl.firmware import safety
from impctl.firmware.acceptance import REASONS
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.protocol import dbc
from impctl.protocol.bustiming import MIN_FRAME_BITS
from impctl.reference import scenarios, spherical
from impctl.reference.command import ImpedanceCommand, isotropic

from .scenario_runner import run_rig

FAULT_AT_S = 1.0
FLOOD_S = 0.5
CORRUPT_FRACTION = 0.1
BASE_K = 150.0
"""N/m: the base move's stiffness unless told (``run_fault(..., stiffness=)``)."""


def base_scenario(stiffness: float = BASE_K) -> scenarios.Scenario:
    """A slow move across the workspace, its equilibrium stepped every 0.1 s (so commands
    keep flowing), so that a fault strikes an arm in motion; isotropic ``stiffness`` (N/m),
    b = 40 N·s/m, the error clamp 0.04 m (or what the stiffness may pull)."""
    from impctl.protocol.limits import KE_MAX

    start = np.array([0.60, -0.20, 0.80])
    end = np.array([0.75, 0.20, 0.65])
    cmd = ImpedanceCommand(x0=start, k=isotropic(stiffness), b=isotropic(40.0),
                           error_limit=min(0.04, KE_MAX / max(stiffness, 1e-9)))
    steps = 20
    moves = tuple((0.1 * i, start + (end - start) * i / steps) for i in range(1, steps + 1))
    return scenarios.Scenario("fault", start, cmd, duration_s=2.5, moves=moves)


@dataclass
class Fault:
    """A fault injected from tick FAULT_AT_S · rate on, through the bus (``on_frame``: each
    frame a sender submits, to the frame the wire carries or None) and at the start of every
    period (``strike``); an instance is the hook ``run_rig`` calls (``__call__``). ``reason``:
    the SAFE_* bits the axes should report (None: they answer by rejecting frames)."""

    rate_hz: int
    seed: int = 0
    reason: ClassVar[int | None] = None
    safe_torque_held: ClassVar[bool] = True
    """Every axis's torque stays within the safe limit once it reports the fault."""
    active: bool = False

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.fault_tick = round(FAULT_AT_S * self.rate_hz)
        self.recorded: list[can.Message] = []
        self.injected = 0
        self._cmd_ids = {m.frame_id for m in dbc.database().messages
                         if m.name.startswith(("CMD_", "COMMIT"))}

    def tamper(self, sender: int, msg: can.Message) -> can.Message | None:
        if msg.arbitration_id in self._cmd_ids and len(self.recorded) < 200:
            self.recorded.append(msg)  # what a replay attacker captures
        return self.on_frame(sender, msg) if self.active else msg

    def __call__(self, rig, sup, k: int) -> None:
        """Called before boot (k = −1) and at the start of every period k."""
        if k < 0:
            rig.bus.tamper = self.tamper
        if k < self.fault_tick:
            return
        self.active = True
        self.strike(rig, sup, k)

    def on_frame(self, sender: int, msg: can.Message) -> can.Message | None:
        return msg

    def strike(self, rig, sup, k: int) -> None:
        pass


class SupervisorLoss(Fault):
    """The supervisor stops: no heartbeat, no commands."""

    reason = safety.SAFE_HEARTBEAT

    def strike(self, rig, sup, k: int) -> None:
        sup.heartbeat = sup.commands = False


class _Drop(Fault):
    """The frames of one identifier no longer reach the bus."""

    frame: ClassVar[str]

    def on_frame(self, sender: int, msg: can.Message) -> can.Message | None:
        return None if msg.arbitration_id == dbc.message(self.frame).frame_id else msg


class StaleState(_Drop):
    """Axis 3's joint states no longer reach the bus."""

    reason = safety.SAFE_STALE
    frame = "JOINT_STATE_3"


class PartialLoss(_Drop):
    """Axis 1's share of the force no longer reaches the others."""

    reason = safety.SAFE_PARTIAL
    frame = "PARTIAL_1"


class Corrupt(Fault):
    """CORRUPT_FRACTION of the frames with data get one bit flipped."""

    def on_frame(self, sender: int, msg: can.Message) -> can.Message | None:
        if self.rng.random() < CORRUPT_FRACTION and msg.dlc:
            data = bytearray(msg.data)
            data[int(self.rng.integers(0, len(data)))] ^= 1 << int(self.rng.integers(0, 8))
            self.injected += 1
            return can.Message(arbitration_id=msg.arbitration_id, data=bytes(data),
                               is_extended_id=False)
        return msg


class Replay(Fault):
    """Old valid command frames, 40 per period for 10 periods."""

    def strike(self, rig, sup, k: int) -> None:
        if k < self.fault_tick + 10:
            rig.send(self.recorded[:40])
            self.injected += min(40, len(self.recorded))


class Flood(Fault):
    """A babbling node at identifier 0 wins every arbitration for FLOOD_S: nothing else
    reaches the wire meanwhile; what waits goes out, in order, once it stops."""

    reason = safety.SAFE_STALE | safety.SAFE_HEARTBEAT

    def strike(self, rig, sup, k: int) -> None:
        if k != self.fault_tick:
            return
        hold = round(FLOOD_S * rig.clock_hz)
        frame_t = MIN_FRAME_BITS * rig.clock_hz // rig.bitrate + 1  # its DLC-0 frames
        start = rig.bus.hold(rig.t, hold)
        babble = can.Message(arbitration_id=0x000, data=b"", is_extended_id=False)
        for board in rig.boards.values():  # the axes' filters drop it: shown once
            board.deliver(babble, at_t=start + frame_t)
        self.injected += hold // frame_t


class Reboot(Fault):
    """Axis 2 resets (a brown-out) and boots again."""

    reason = safety.SAFE_BOOT
    safe_torque_held = False  # (the torque check is not applied to a reboot)

    def strike(self, rig, sup, k: int) -> None:
        if k == self.fault_tick:
            rig.boards[2].reset()
            self.injected += 1


class Overrun(Fault):
    """Axis 1 stalls 1.2 periods into a tick (a bus hold)."""

    reason = safety.SAFE_OVERRUN

    def strike(self, rig, sup, k: int) -> None:
        if k == self.fault_tick:  # into the tick, then the hold
            rig.boards[1].stall_at(rig.t + 5000, round(1.2 * rig.budget_t))
            self.injected += 1


class Stall(Fault):
    """Axis 2's main line runs away into a loop (its interrupts still served): the full law
    stops, the local loop goes on alone on its last base (damping only once it is two periods
    old), nothing kicks the watchdog, which resets the board; it boots on the safe set."""

    reason = safety.SAFE_BOOT
    safe_torque_held = False  # (as a reboot: the torque check is not applied)

    def strike(self, rig, sup, k: int) -> None:
        if k == self.fault_tick:
            rig.boards[2].hang_at(rig.t + rig.budget_t // 8, rig.fw.image.symbols["tc_halt"])
            self.injected += 1


class SecondSupervisor(Fault):
    """Another supervisor's heartbeat every period, a quarter period after the first's, with
    its own COUNTER."""

    reason = safety.SAFE_SUPERVISORS

    def strike(self, rig, sup, k: int) -> None:
        hb = dbc.message("HEARTBEAT").frame_id
        msg = can.Message(arbitration_id=hb, data=bytes([(100 + self.injected) & 0xFF, 0]),
                          is_extended_id=False)
        rig.bus.submit(4, msg, rig.t + rig.budget_t // 4)
        self.injected += 1


FAULTS: dict[str, type[Fault]] = {
    "supervisor-loss": SupervisorLoss, "stale-state": StaleState, "partial-loss": PartialLoss,
    "corrupt": Corrupt, "replay": Replay, "flood": Flood, "reboot": Reboot,
    "overrun": Overrun, "second-supervisor": SecondSupervisor, "stall": Stall}
"""The fault scenarios by name (``impctl run NAME``), in the order of the table."""


def _status_ticks(rig) -> dict[int, list[tuple[int, dict]]]:
    """Per axis: (tick, decoded AXIS_STATUS), by the time each board queued the frame (a
    flooded bus delivers them late)."""
    db = dbc.database()
    out: dict[int, list[tuple[int, dict]]] = {}
    for n, board in rig.boards.items():
        fid = dbc.message(f"AXIS_STATUS_{n}").frame_id
        out[n] = [((t - rig.t0) // rig.budget_t, db.decode_message(fid, bytes(m.data)))
                  for t, m in board.sent if m.arbitration_id == fid]
    return out


def run_fault(kind: str, rate_hz: int = DEFAULT_RATE_HZ, seed: int = 0,
              exact: bool = False, stiffness: float = BASE_K) -> dict:
    """Run the base move on the rig with fault ``kind`` from FAULT_AT_S and report detection
    (from the axes' status frames), the arm's peak speed and force after the fault, the frames
    rejected by reason, and whether anything invalid was accepted; ``exact``: on the rig's
    exact lockstep (``Rig.exact``)."""
    if kind not in FAULTS:
        raise ValueError(f"unknown fault {kind!r}: choose from {', '.join(FAULTS)}")
    sc = base_scenario(stiffness)
    inj = FAULTS[kind](rate_hz, seed)
    r = run_rig(sc, rate_hz=rate_hz, fault=inj, exact=exact)
    rig, sup = r.rig, r.supervisor
    ft = inj.fault_tick
    want = inj.reason
    status = _status_ticks(rig)
    per_axis = {}
    detect_ticks = []
    for n, rows in status.items():
        first = next((t for t, st in rows if t >= ft and want and int(st["SAFE"]) & want), None)
        safe_after = [int(st["SAFE"]) for t, st in rows if t >= ft]
        torques = [abs(float(st["TORQUE"])) for t, st in rows if first is not None and t >= first]
        tmax = rig.arm.torque_limits[n - 1]
        per_axis[n] = {"detected_tick": first,
                       "safe_at_end": safety.reasons(safe_after[-1]) if safe_after else None,
                       "max_torque_after_detection": max(torques, default=None),
                       "safe_torque_limit": tmax * safety.SAFE_TORQUE_FRACTION}
        if first is not None:
            detect_ticks.append(first)
    sym = rig.fw.image.symbols
    rejected = {reason: sum(b.read_ram(sym["rej_counts"] + i, 1)[0] for b in rig.boards.values())
                for i, reason in enumerate(REASONS)}
    # joint states refused (DLC, CRC, TICK): the last good state stays, with its age
    rejected["state"] = sum(b.read_ram(sym["js_bad"], 1)[0] for b in rig.boards.values())
    sets_sent = sup.enc.seq
    commits = {n: b.read_ram(sym["commits"], 1)[0] for n, b in rig.boards.items()}
    accepted_invalid = max(0, max(commits.values()) - sets_sent)
    if want is None:  # corrupt, replay: the axes answer by rejecting frames (commands, joint
        # states) or, for a corrupted partial force, with the safe set for the rest of the tick
        detected = sum(rejected.values()) > 0 or any(
            a["safe_at_end"] and "partial" in a["safe_at_end"] for a in per_axis.values())
        latency = 0 if detected else None
        safe_ticks = None
    else:
        detected = bool(detect_ticks)
        latency = min(detect_ticks) - ft if detected else None
        safe_ticks = 0 if detected else None  # the status of tick k: its law ran on the safe set
        for a in per_axis.values():  # check it: the torque stays within the safe limit
            if a["max_torque_after_detection"] is not None and inj.safe_torque_held and \
                    a["max_torque_after_detection"] > a["safe_torque_limit"] + 1e-9:
                safe_ticks = None
    traj = r.traj
    x = np.array(traj.x)
    t = np.array(traj.t)
    after = t >= FAULT_AT_S
    speed = np.linalg.norm(np.diff(x, axis=0), axis=1) / np.diff(t)
    peak_speed = float(speed[after[1:]].max())
    forces = []  # the end-point force of the joint torques beyond gravity support
    for q, tau in zip(np.array(traj.q)[after], np.array(traj.tau)[after], strict=True):
        j = spherical.jacobian(q)
        net = tau - spherical.gravity(q)
        forces.append(float(np.linalg.norm(np.linalg.lstsq(j.T, net, rcond=None)[0])))
    return {
        "scenario": kind, "rate_hz": rate_hz, "seed": seed, "fault_at_s": FAULT_AT_S,
        "stiffness_n_per_m": stiffness,
        "detected": detected, "detection_latency_ticks": latency,
        "safe_state_ticks": safe_ticks, "peak_speed_mps": peak_speed,
        "peak_force_n": max(forces), "accepted_invalid": accepted_invalid,
        "frames_injected": inj.injected, "rejected": rejected, "rearms": sup.rearms,
        "resyncs": sup.resyncs,
        "axes": per_axis, "overruns": sum(b.overruns for b in rig.boards.values()),
        "final_x_m": x[-1].tolist(),
        "bus_load": rig.bus.busy_t / rig.t,
        "exact": exact, "late_deliveries": rig.bus.late_deliveries,
    }


def format_fault(r: dict) -> str:
    lines = [f"impctl run {r['scenario']} (rig, {r['rate_hz']} Hz, fault at "
             f"{r['fault_at_s']:g} s, seed {r['seed']})",
             f"  detected           {r['detected']}",
             f"  detection latency  {r['detection_latency_ticks']} ticks",
             f"  to safe state      {r['safe_state_ticks']} ticks",
             f"  peak speed         {r['peak_speed_mps']:.3f} m/s after the fault",
             f"  peak force         {r['peak_force_n']:.1f} N (beyond gravity support)",
             f"  accepted invalid   {r['accepted_invalid']}",
             "  rejected           " + ", ".join(f"{k} {v}" for k, v in r["rejected"].items()),
             f"  re-arms {r['rearms']}, resyncs {r['resyncs']}, overruns {r['overruns']}"]
    for n, a in r["axes"].items():
        lines.append(f"  axis {n}: detected at tick {a['detected_tick']}, safe at the end: "
                     f"{', '.join(a['safe_at_end']) or 'no (armed)'}")
    return "\n".join(lines)


def fault_table(rows: list[dict]) -> str:
    lines = ["| fault | detected | latency (ticks) | to safe (ticks) | peak speed (m/s) | "
             "peak force (N) | accepted invalid |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['detected']} | {r['detection_latency_ticks']} | "
                     f"{r['safe_state_ticks']} | {r['peak_speed_mps']:.3f} | "
                     f"{r['peak_force_n']:.1f} | {r['accepted_invalid']} |")
    return "\n".join(lines)


