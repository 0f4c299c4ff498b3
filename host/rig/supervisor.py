"""The supervisor (the PDP-11/44's role): sends impedance commands and heartbeats, senses the
invader and moves the obstacle field, watches the axes' status, re-arms an axis that rebooted.
A scenario on the rig with it in the loop: :mod:`scenario_runner`."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import can
import numpy as np
from impctl.emulator.rig import Rig
from impctl.firmware import domain, safety
from impctl.firmware.golden import ParamSet
from impctl.protocol import dbc
from impctl.protocol.codec import Encoder, params_from_command
from impctl.reference.command import ImpedanceCommand, isotropic

IN_FLIGHT = 2
"""Sets the supervisor keeps on their way at once (sent, not yet committed by every axis):
the next goes out while the axes still take the last, a step at a time between ticks (the
axes' command queue holds two whole sets)."""
LAG_S = 0.12
"""Seconds a set may stay uncommitted by an axis before the supervisor asks for its sequence
(PING) and sends the whole set again."""
REARM_RAMP_S = 1.0
"""Seconds over which a re-arm after a reboot ramps the stiffness from a tenth of the
command's up to it. On the safe set the arm sags; armed at once with a stiff K it comes back
with its error clamped, where the local loop's coefficients have no stiffness (the clamped
valley is flat) and the full law's torque is most of a period old: the arm crosses the clamp's
band within a tick and rings, saturating (docs/safety.md). With K ramped it is back inside
the band before the stiffness is."""


@dataclass
class Supervisor:
    """Every control period (``period``): a HEARTBEAT, then the parameter set for the next
    tick if it changed (only the changed records travel), once every axis has committed the
    previous one (the axes accept commands between ticks, a step at a time; commands that
    change meanwhile are superseded by the newest). The first set, and a full set after an
    axis reports it has just booted, carry FLAG_ARM; after such a re-arm the stiffness ramps
    up over REARM_RAMP_S. When an axis's commit count lags the sets sent for LAG_S (a set
    lost or corrupted on the way: the axes then refuse the following ones), it PINGs, and
    sends the whole set again after the sequence the axes report."""

    rig: Rig
    enc: Encoder = field(default_factory=Encoder)
    heartbeat: bool = True
    commands: bool = True
    last: ParamSet | None = None
    safe: dict[int, int] = field(default_factory=dict)
    rearms: int = 0
    resyncs: int = 0
    commits: dict[int, int] = field(default_factory=dict)
    sent: dict[bytes, ImpedanceCommand] = field(default_factory=dict)
    """Every set sent (FLAG_ARM cleared) and the command it renders."""
    _hb: int = 0
    _sets: int = 0
    _base: dict[int, int] = field(default_factory=dict)
    """Per axis, the sets sent before its commit count last started (a reboot, a resync)."""
    _armed: set[int] = field(default_factory=set)
    _act: dict[int, int] | None = None
    """Per axis, its commit count when the last activation went out."""
    _behind: int = 0
    _arming: bool = False
    """An armed set is on its way: no other set follows until every axis has committed it
    (then the activation that heartbeat carries makes them adopt it, not a later set)."""
    _seen: tuple = ()
    """The axes' commit counts at the last period (progress resets the lag)."""
    _axis_seq: int | None = None
    _ramp_from: int | None = None
    """The heartbeat count at a re-arm after a reboot (the stiffness ramp's start)."""

    def __post_init__(self) -> None:
        fam = dbc.families()
        self._status = {m.frame_id: n for n, m in fam["AXIS_STATUS"].items()}
        self._e2e = {m.frame_id: n for n, m in fam["AXIS_E2E"].items()}
        self._hb_id = dbc.message("HEARTBEAT").frame_id
        self._ping = dbc.message("PING").frame_id
        self._db = dbc.database()
        self.rig.bus.listeners.append(self._watch)

    def _watch(self, msg: can.Message) -> None:
        fid = msg.arbitration_id
        if fid in self._status:
            st = self._db.decode_message(fid, bytes(msg.data))
            self.safe[self._status[fid]] = int(st["SAFE"])
            self.commits[self._status[fid]] = int(st["COMMITS"])
        elif fid in self._e2e:
            self._axis_seq = int(self._db.decode_message(fid, bytes(msg.data))["SEQ"])

    def _ramped(self, cmd: ImpedanceCommand) -> ImpedanceCommand:
        """``cmd`` with its stiffness on the re-arm ramp while one runs: from a tenth of it
        up to it over REARM_RAMP_S."""
        if self._ramp_from is None:
            return cmd
        n = max(1, round(REARM_RAMP_S * self.rig.rate_hz))
        s = min(1.0, 0.1 + 0.9 * (self._hb - self._ramp_from) / n)
        if s >= 1.0:
            self._ramp_from = None
            return cmd
        return replace(cmd, k=np.asarray(cmd.k, float) * s)

    def _send(self, frames: list[can.Message]) -> None:
        self.rig.send(frames)
        self._sets += 1

    def _activation(self) -> int:
        """HEARTBEAT STATE (``safety.activation``): HB_ACTIVATE once every axis has committed a
        set since the last activation (from this supervisor or any other sender), so that the
        three adopt it at the same tick."""
        state, self._act = safety.activation(self._act, self.commits)
        return state

    def _in_flight(self) -> int:
        """Sets sent and not yet committed by every axis (as their AXIS_STATUS tell). The axes
        accept commands between ticks, a step at a time: a set takes a period or a few."""
        if len(self.commits) < 3 or self.last is None:
            return 0
        return max((self._sets - self._base.get(n, 0) - c) & 0xFF
                   for n, c in self.commits.items())

    def _pending(self) -> bool:
        """Is a set sent not yet committed by every axis?"""
        return self._in_flight() > 0

    def _lagging(self) -> bool:
        """Has a set stayed uncommitted by some axis for LAG_S with no axis committing
        anything meanwhile (a set lost or corrupted on the way: the axes then refuse the
        following ones)?"""
        seen = tuple(sorted(self.commits.items()))
        moved, self._seen = seen != self._seen, seen
        self._behind = self._behind + 1 if self._pending() and not moved else 0
        return self._behind >= max(3, round(LAG_S * self.rig.rate_hz))

    def period(self, cmd: ImpedanceCommand | None) -> None:
        if self.heartbeat:
            self.rig.send([can.Message(arbitration_id=self._hb_id, is_extended_id=False,
                                       data=bytes([self._hb & 0xFF, self._activation()]))])
            self._hb += 1
        if not self.commands or cmd is None:
            return
        for n, bits in self.safe.items():  # an axis that was armed and reports boot again
            if bits == 0:                   # has rebooted: its commit count starts afresh
                self._armed.add(n)
        rebooted = [n for n in sorted(self._armed)
                    if self.safe.get(n, 0) & safety.SAFE_BOOT]
        if rebooted and self.last is not None:
            self._ramp_from = self._hb  # come back from the safe set on a soft spring
        cmd = self._ramped(cmd)
        params = params_from_command(cmd, rate_hz=self.rig.rate_hz)
        self.sent.setdefault(unarmed(params), cmd)
        if self._axis_seq is not None:  # an AXIS_E2E answer: continue from the axes' set
            self.enc.seq, self._axis_seq = self._axis_seq, None
            self._send(self.enc.frames(params, full=True))
            self._base = {n: (self._sets - c - 1) & 0xFF for n, c in self.commits.items()}
            self.resyncs += 1
        elif self.last is None or rebooted:
            for n in rebooted:
                self._base[n] = self._sets
                self._armed.discard(n)
            armed = replace(params, flags=params.flags | safety.FLAG_ARM)
            self._send(self.enc.frames(armed, full=True))
            self.rearms += bool(rebooted)
            self.safe.clear()
            self._arming = True
        elif self._lagging():
            self.rig.send([can.Message(arbitration_id=self._ping, data=b"\0",
                                       is_extended_id=False)])
            self._behind = 0
            return
        elif self._arming:  # the armed set alone, until committed (this heartbeat activates it)
            self._arming = self._in_flight() > 0
            return
        elif self._in_flight() >= IN_FLIGHT:
            return  # the newest command goes out once the axes hold an earlier one
        elif params != self.last:
            self._send(self.enc.frames(params))  # committed atomically
        self.last = params


def unarmed(p: ParamSet) -> bytes:
    """A set's bytes without FLAG_ARM: the key under which the supervisor remembers what it
    sent (an armed and an unarmed copy of one command are the same command)."""
    return replace(p, flags=p.flags & ~safety.FLAG_ARM).to_bytes()


def fit_command(cmd: ImpedanceCommand, rate_hz: int) -> ImpedanceCommand:
    """``cmd`` with its damping clamped into the band the firmware built for ``rate_hz``
    accepts and its stiffness scaled down (the largest row sum of |K| to the limit at that
    damping)."""
    lim = domain.render_limits(rate_hz)
    b = float(np.asarray(cmd.b, float).reshape(-1)[0])
    b = min(lim.b_max, max(lim.b_min, b))
    k = np.asarray(cmd.k, float)
    top = float(np.max(np.sum(np.abs(k), axis=1)))
    k_max = lim.k_max_at(b) or 0.0
    if top > k_max:
        k = k * (k_max / top)
    return replace(cmd, k=k, b=isotropic(b))


def safe_command() -> ImpedanceCommand:
    """The safe impedance (firmware.safety.safe_params) as a command: no stiffness, isotropic
    damping, gravity compensation."""
    return ImpedanceCommand(x0=np.zeros(3), k=np.zeros((3, 3)), b=isotropic(safety.SAFE_B),
                            gravity_compensation=True)
