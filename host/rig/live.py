"""A live rig on a python-can bus, and the tools a lab drives it with from other processes.

``serve`` runs the three axis boards and the plant paced to the wall clock; every frame of its
bus goes onto the python-can bus, and every impedance command (CMD_*, COMMIT, PING) that
another process puts there is delivered to the boards. ``send`` puts one impedance command on
the bus; ``Monitor`` decodes the boards' JOINT_STATE and AXIS_STATUS frames into physical units.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable, Collection
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TextIO

import can
import numpy as np
from cantools.database.errors import DecodeError
from impctl.emulator.rig import Rig
from impctl.firmware import domain, safety
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.firmware.formats import from_q
from impctl.protocol import dbc
from impctl.protocol.codec import Encoder, params_from_command
from impctl.protocol.dbc import AXES
from impctl.reference import spherical
from impctl.reference.command import ImpedanceCommand, isotropic
from impctl.reference.plant import Plant, joints_for

from ..bus.buses import receive

EXTERNAL = 0x10
"""Sender number of frames that came in from the python-can bus (not a board)."""

HOLD_START = np.array([0.70, 0.0, 0.80])


def _command_ids() -> set[int]:
    db = dbc.database()
    return {m.frame_id for m in db.messages if m.name.startswith(("CMD_", "COMMIT", "PING"))}


def hold_command(x: np.ndarray) -> ImpedanceCommand:
    """What the rig's own supervisor commands at start: hold here, softly, gravity off-loaded."""
    return ImpedanceCommand(x0=np.asarray(x, float), k=isotropic(150.0), b=isotropic(40.0),
                            error_limit=0.08)


@dataclass
class ServeReport:
    """What a live run did: ticks and their pacing, commands taken from the bus, the end."""

    ticks: int = 0
    wall_s: float = 0.0
    late_ticks: int = 0
    external_frames: int = 0
    x_final: list[float] = field(default_factory=list)
    commits: dict[int, int] = field(default_factory=dict)
    overruns: int = 0
    stopped_by: str = "duration"
    dropped: dict[str, int] = field(default_factory=dict)
    """What came in that no CAN 2.0 node sends, by kind (``buses.receive``)."""

    def as_dict(self) -> dict:
        return asdict(self)


LIVE_HISTORY = 1000
"""Entries of each history the live rig keeps in memory (its bus log streams to the file)."""

RIG_STATUS_EVERY_S = 1.0
"""Wall-clock interval of the live rig's RIG_STATUS frames (periods run, late periods)."""


def rig_status(periods: int, late: int) -> can.Message:
    """RIG_STATUS: the periods a live rig ran and those that missed their deadline."""
    m = dbc.message("RIG_STATUS")
    cap = (1 << 32) - 1
    return can.Message(arbitration_id=m.frame_id, is_extended_id=False,
                       data=m.encode({"PERIODS": min(periods, cap), "LATE": min(late, cap)}))


def serve(bus: can.BusABC, rate_hz: int = DEFAULT_RATE_HZ, duration_s: float | None = None,
          start: np.ndarray = HOLD_START, hold: bool = True, realtime: bool = True,
          log: Path | None = None, on_tick: Callable[[Rig], None] | None = None,
          echoes_own: bool = False, history: int = LIVE_HISTORY,
          report_every_s: float = 60.0, report_to: TextIO | None = None) -> ServeReport:
    """Run the rig on ``bus`` until ``duration_s`` (None: until SIGINT or SIGTERM).
    ``echoes_own``: the interface hands a sender its own frames back (udp_multicast does).
    The rig keeps the last ``history`` entries of each history in memory; ``log`` receives
    every frame as it ends on the wire (candump format, flushed every period, so it survives
    the process). Paced in real time, it writes a line to ``report_to`` (default stderr) every
    ``report_every_s`` of wall time: the periods that missed their real-time deadline in that
    interval and in all; and it sends RIG_STATUS (periods run, late periods) on ``bus`` every
    ``RIG_STATUS_EVERY_S``, which ``impctl monitor`` shows."""
    report_to = sys.stderr if report_to is None else report_to
    rig = Rig(Plant(q=joints_for(start)), rate_hz=rate_hz)
    writer = None
    if log is not None:
        Path(log).parent.mkdir(parents=True, exist_ok=True)
        writer = can.io.CanutilsLogWriter(str(log), channel="vcan0")
        rig.bus.listeners.append(writer.on_message_received)
    wanted = _command_ids()
    echoes: Counter[tuple[int, bytes]] = Counter()

    def mirror(m: can.Message) -> None:
        """Put a frame of the rig's bus on the python-can bus (not those that came from it).
        Where the interface hands a sender its own frames back, the command frames sent here
        are remembered so that their echoes are not taken for new commands."""
        if m.channel == f"node{EXTERNAL}":
            return
        if echoes_own and m.arbitration_id in wanted:
            echoes[(m.arbitration_id, bytes(m.data))] += 1
        bus.send(m)

    rig.bus.listeners.append(mirror)
    report = ServeReport()
    dropped: Counter[str] = Counter()
    from ..bus.recorder import stop_on_signals
    from .supervisor import Supervisor

    sup = Supervisor(rig)  # the rig's own supervisor: heartbeats, the initial hold
    hold_cmd = hold_command(start) if hold else None
    with stop_on_signals() as stop:  # stop["signal"]: SIGINT or SIGTERM, once one arrived
        try:
            rig.boot(midway=lambda: sup.period(hold_cmd))
            t0 = time.monotonic()
            next_report, late_then = t0 + report_every_s, 0
            next_status = t0
            ticks = None if duration_s is None else round(duration_s * rate_hz)
            k = 0
            while (ticks is None or k < ticks) and stop["signal"] is None:
                while (msg := receive(bus, 0.0, dropped)) is not None:
                    if msg.arbitration_id not in wanted:
                        continue
                    key = (msg.arbitration_id, bytes(msg.data))
                    if echoes[key]:
                        echoes[key] -= 1
                        continue
                    rig.bus.submit(EXTERNAL, msg, rig.t)
                    report.external_frames += 1
                rig.step(midway=lambda: sup.period(None))
                rig.trim(history)
                if writer is not None:
                    writer.file.flush()
                k += 1
                if on_tick is not None:
                    on_tick(rig)
                if realtime:
                    ahead = k / rate_hz - (time.monotonic() - t0)
                    if ahead > 0:
                        time.sleep(ahead)
                    elif ahead < -1.0 / rate_hz:
                        report.late_ticks += 1
                    now = time.monotonic()
                    if now >= next_status:  # the rig's own status, for impctl monitor
                        bus.send(rig_status(k, report.late_ticks))
                        next_status = now + RIG_STATUS_EVERY_S
                    if now >= next_report:
                        print(f"impctl rig: {now - t0:.0f} s, {k} periods; late (deadline missed) "
                              f"{report.late_ticks - late_then} in the last "
                              f"{report_every_s:g} s, {report.late_ticks} in all",
                              file=report_to, flush=True)
                        next_report, late_then = now + report_every_s, report.late_ticks
            report.ticks = k
            report.wall_s = time.monotonic() - t0
            report.stopped_by = stop["signal"] or "duration"
            report.dropped = dict(dropped)
        finally:
            if writer is not None:
                writer.stop()
    sym = rig.fw.image.symbols
    report.x_final = spherical.forward(rig.plant.q).tolist()
    report.commits = {n: b.read_ram(sym["commits"], 1)[0] for n, b in rig.boards.items()}
    report.overruns = sum(b.overruns for b in rig.boards.values())
    return report


class NoAnswer(RuntimeError):
    """No axis answered a PING on the bus."""


def drain(bus: can.BusABC, limit: int = 100_000) -> int:
    """Discard the frames already waiting on ``bus`` (a tool that just joined a busy bus has a
    backlog: answers to a PING must come after it); returns how many."""
    n = 0
    while n < limit and receive(bus, 0.0, Counter()) is not None:
        n += 1
    return n


def last_sequence(bus: can.BusABC, timeout_s: float = 3.0) -> int:
    """PING every axis (again every 0.5 s until they answer) and return the SEQ of the last
    parameter set they accepted (from their AXIS_E2E answers; the largest if they differ)."""
    reports = e2e_reports(bus, timeout_s, ping_every_s=0.5)
    if not reports:
        raise NoAnswer(f"no axis answered PING within {timeout_s:g} s")
    return max(r["last_seq"] for r in reports.values())


FRAMES_PER_PERIOD = 3
"""Command frames :func:`send` puts on the bus per control period at most: a frame costs an
axis about 450 T of receive interrupt in whatever tick it arrives, and a whole set (11
frames, ~5 000 T) in the worst tick would overrun it at 50 Hz (`impctl cycles`, worst+set)."""


def send(bus: can.BusABC, cmd: ImpedanceCommand, seq: int | None = None,
         arm: bool = False, rate_hz: int = DEFAULT_RATE_HZ) -> list[can.Message]:
    """Put one impedance command (all ten records and a COMMIT) on the bus, as the set after
    ``seq`` (default: after the one the axes report), :data:`FRAMES_PER_PERIOD` frames per
    control period (a set takes four periods); ``arm``: a re-arm, which takes axes out of
    their safe state if nothing is wrong any more. Fire and forget: :func:`send_confirmed`
    waits for the axes' answers."""
    last = last_sequence(bus) if seq is None else seq
    params = params_from_command(cmd, rate_hz=rate_hz)
    if arm:
        params = replace(params, flags=params.flags | safety.FLAG_ARM)
    frames = Encoder(seq=last).frames(params, full=True)
    for i, m in enumerate(frames):
        if i and i % FRAMES_PER_PERIOD == 0:
            time.sleep(1.0 / rate_hz)
        bus.send(m)
    return frames


E2E_SIGNALS = {"dlc": "REJ_DLC", "crc": "REJ_CRC", "alive": "REJ_ALIVE", "seq": "REJ_SEQ",
               "incomplete": "REJ_INCOMPLETE", "limit": "REJ_LIMIT"}
"""The rejection counters of AXIS_E2E, by reason (``firmware.acceptance.REASONS``)."""


def e2e_reports(bus: can.BusABC, timeout_s: float = 1.0, want: Collection[int] = dbc.AXES,
                ping_every_s: float = 0.3) -> dict[int, dict[str, int]]:
    """PING every axis (again every ``ping_every_s``) and collect, per axis that answers
    within ``timeout_s``, its AXIS_E2E and PONG: SEQ of the last accepted COMMIT, the
    rejection counters by reason (saturating at 255) and the SET_CRC of the last set it
    committed: ``{"last_seq": …, "dlc": …, …, "limit": …, "set_crc": …}``. It returns once
    every axis in ``want`` has answered (the others' answers that came meanwhile too)."""
    db = dbc.database()
    fam = dbc.families()
    e2e = {m.frame_id: n for n, m in fam["AXIS_E2E"].items()}
    pong = {m.frame_id: n for n, m in fam["PONG"].items()}
    ping = dbc.message("PING")
    got: dict[int, dict[str, int]] = {}
    crcs: dict[int, int] = {}
    drain(bus)
    t_end = time.monotonic() + timeout_s
    next_ping = 0.0
    while not all(n in got and n in crcs for n in want) and time.monotonic() < t_end:
        if time.monotonic() >= next_ping:
            bus.send(can.Message(arbitration_id=ping.frame_id, data=ping.encode({"TARGET": 0}),
                                 is_extended_id=False))
            next_ping = time.monotonic() + ping_every_s
        msg = receive(bus, 0.02)
        if msg is None:
            continue
        if msg.arbitration_id in e2e:
            d = db.decode_message(msg.arbitration_id, bytes(msg.data))
            got[e2e[msg.arbitration_id]] = {"last_seq": int(d["SEQ"]),
                                            **{r: int(d[s]) for r, s in E2E_SIGNALS.items()}}
        elif msg.arbitration_id in pong:
            d = db.decode_message(msg.arbitration_id, bytes(msg.data))
            crcs[pong[msg.arbitration_id]] = int(d["SET_CRC"])
    return {n: {**r, "set_crc": crcs[n]} for n, r in got.items() if n in crcs}


@dataclass
class AxisReply:
    """What one axis made of a command: ``accepted`` at ``seq``, or the ``reason`` it gave
    (a rejection counter of AXIS_E2E that moved: dlc, crc, alive, seq, incomplete, limit; or
    ``no answer``, ``not committed``)."""

    axis: int
    accepted: bool
    seq: int | None
    reason: str | None = None

    def line(self, sent_seq: int, limits: str) -> str:
        if self.accepted:
            return f"axis {self.axis}: accepted at seq {self.seq}"
        why = {"seq": f"seq: sequence {sent_seq} was taken by another sender "
                      f"(the axis holds seq {self.seq})",
               "limit": f"limit: a value outside the axis's limits ({limits})",
               "incomplete": "incomplete: a record missing or from another attempt "
                             "(SET_CRC)",
               "no answer": "no answer to PING",
               "not committed": f"not committed in time (the axis holds seq {self.seq})"}
        return f"axis {self.axis}: rejected — {why.get(self.reason, self.reason)}"


@dataclass
class SendResult:
    """A command sent and confirmed: the sequence it went out as, its frames, and each
    axis's answer. ``exit_code``: 0 all three took it, 1 one or more refused it, 3 none
    answered."""

    seq: int
    frames: list[can.Message]
    axes: dict[int, AxisReply]
    limits: str = ""

    @property
    def ok(self) -> bool:
        return len(self.axes) == 3 and all(a.accepted for a in self.axes.values())

    @property
    def exit_code(self) -> int:
        if all(a.reason == "no answer" for a in self.axes.values()):
            return 3
        return 0 if self.ok else 1

    def lines(self) -> list[str]:
        return [self.axes[n].line(self.seq, self.limits) for n in sorted(self.axes)]


def send_confirmed(bus: can.BusABC, cmd: ImpedanceCommand, seq: int | None = None,
                   arm: bool = False, timeout_s: float = 2.0,
                   rate_hz: int = DEFAULT_RATE_HZ) -> SendResult:
    """Send ``cmd`` (:func:`send`) and wait, at most ``timeout_s``, until every axis reports it
    committed (AXIS_E2E SEQ = the set's, and PONG SET_CRC = the set's: another sender's set
    at the same sequence is "seq", taken by another sender) or refused it (one of its
    rejection counters moved); NoAnswer if no axis answers PING before the send."""
    before = e2e_reports(bus)
    if not before:
        raise NoAnswer("no axis answered PING within 1 s")
    last = max(r["last_seq"] for r in before.values()) if seq is None else seq
    frames = send(bus, cmd, seq=last, arm=arm, rate_hz=rate_hz)
    mine = (last + 1) & 0xFFFF
    commit = dbc.message("COMMIT")
    my_crc = int(commit.decode(bytes(frames[-1].data))["SET_CRC"])
    replies: dict[int, AxisReply] = {}
    t_end = time.monotonic() + timeout_s
    now: dict[int, dict[str, int]] = {}
    while len(replies) < 3 and time.monotonic() < t_end:
        now.update(e2e_reports(bus, timeout_s=0.25,
                               want=[n for n in dbc.AXES if n not in replies]))
        for n, r in now.items():
            if n in replies or n not in before:
                continue
            moved = [why for why in E2E_SIGNALS if r[why] != before[n][why]]
            if r["last_seq"] == mine:  # committed at our sequence: our set, or another's
                ours = r["set_crc"] == my_crc
                replies[n] = AxisReply(n, ours, mine, None if ours else "seq")
            elif moved:
                replies[n] = AxisReply(n, False, r["last_seq"], moved[-1])
    for n in AXES:
        if n not in replies:
            seen = now.get(n) or before.get(n)
            replies[n] = AxisReply(n, False, None if seen is None else seen["last_seq"],
                                   "not committed" if seen else "no answer")
    lim = domain.render_limits(rate_hz)
    return SendResult(mine, frames, replies,
                      f"K ≤ {lim.k_max:g} N/m, b {lim.b_min:g}–{lim.b_max:g} N·s/m at "
                      f"{rate_hz} Hz")


@dataclass
class AxisView:
    position: float | None = None  # rad, rad, m
    tick: int | None = None
    torque: float | None = None  # N·m, N·m, N
    busy_t: int | None = None
    commits: int | None = None
    overruns: int | None = None
    age_max: int | None = None
    safe: list[str] | None = None  # why it holds its safe impedance ([] when armed)
    frames: int = 0


@dataclass
class Monitor:
    """Latest decoded state of each axis, from the frames seen."""

    axes: dict[int, AxisView] = field(default_factory=lambda: {n: AxisView() for n in AXES})
    commits_seen: int = 0
    frames: int = 0
    rig_periods: int | None = None
    rig_late: int | None = None
    """From the live rig's RIG_STATUS: periods run, and those that missed their deadline."""
    dropped: Counter = field(default_factory=Counter)
    """What arrived that no CAN 2.0 node sends, by kind (``buses.receive``)."""

    def __post_init__(self) -> None:
        db = dbc.database()
        fam = dbc.families()
        self._state = {m.frame_id: n for n, m in fam["JOINT_STATE"].items()}
        self._status = {m.frame_id: n for n, m in fam["AXIS_STATUS"].items()}
        self._commit = db.get_message_by_name("COMMIT").frame_id
        self._rig = db.get_message_by_name("RIG_STATUS").frame_id
        self._db = db

    def feed(self, msg: can.Message) -> None:
        """Take one frame in; one that does not decode as its message is counted as
        ``malformed`` in ``dropped``."""
        try:
            self._feed(msg)
        except (DecodeError, ValueError, KeyError, IndexError):
            self.dropped["malformed"] += 1

    def _feed(self, msg: can.Message) -> None:
        self.frames += 1
        fid = msg.arbitration_id
        if fid in self._state:
            n = self._state[fid]
            raw = self._db.decode_message(fid, bytes(msg.data), scaling=False)
            name = {1: "theta", 2: "phi", 3: "r"}[n]
            count = raw["POSITION"] if n == 2 else raw["POSITION"] & 0xFFFF
            view = self.axes[n]
            view.position, view.tick = from_q(name, count), raw["TICK"]
            view.frames += 1
        elif fid in self._status:
            n = self._status[fid]
            st = self._db.decode_message(fid, bytes(msg.data))
            view = self.axes[n]
            view.torque, view.busy_t = float(st["TORQUE"]), int(st["BUSY"])
            view.commits, view.overruns = int(st["COMMITS"]), int(st["OVERRUNS"])
            view.age_max = int(st["AGE_MAX"])
            view.safe = safety.reasons(int(st["SAFE"]))
        elif fid == self._commit:
            self.commits_seen += 1
        elif fid == self._rig:
            st = self._db.decode_message(fid, bytes(msg.data))
            self.rig_periods, self.rig_late = int(st["PERIODS"]), int(st["LATE"])

    def end_point(self) -> list[float] | None:
        q = [self.axes[n].position for n in AXES]
        if any(v is None for v in q):
            return None
        return spherical.forward(np.array(q, float)).tolist()

    def as_dict(self) -> dict:
        return {"frames": self.frames, "commits_seen": self.commits_seen,
                "dropped": dict(self.dropped), "end_point_m": self.end_point(),
                "rig": {"periods": self.rig_periods, "late": self.rig_late},
                "axes": {n: vars(v) for n, v in self.axes.items()}}

    def line(self) -> str:
        x = self.end_point()
        pos = "X = (" + ", ".join(f"{v:+.4f}" for v in x) + ") m" if x else "X = ?"
        parts = [pos]
        for n, v in self.axes.items():
            if v.torque is not None:
                unit = "N" if n == 3 else "N·m"
                state = f" SAFE({','.join(v.safe)})" if v.safe else ""
                parts.append(f"ax{n} {v.torque:+7.2f} {unit} {v.busy_t:6d} T{state}")
        if self.rig_periods is not None:
            parts.append(f"rig late {self.rig_late}/{self.rig_periods}")
        return "  ".join(parts)
