"""Impedance commands on the wire, in physical units at the edge.

An :class:`~impctl.reference.command.ImpedanceCommand` becomes ten CMD_* records and a COMMIT,
each 8 bytes: three s16 counts (or SEQ …) at the DBC's scales (its factors, read through
:func:`dbc.lsb`: the quantisation rule of each field — floor for K, nearest for the rest — is
the codec's, so it writes the counts itself and cantools decodes them), an E2E alive counter
in byte 6 and a CRC-8 in byte 7, AUTOSAR E2E profile 1 style (CRC-8-SAE J1850 over the two
bytes of the data ID = the CAN identifier, then bytes 0–6). Values are checked against the
limits the firmware is designed for before anything is encoded; a bad value raises
:class:`CommandError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import can
import numpy as np
from crccheck.crc import Crc8SaeJ1850
from impctl.reference.command import ImpedanceCommand, isotropic
from impctl.reference.impedance import OBSTACLE_PEAK_RATIO, Obstacle

from . import dbc, limits, paramset
from .limits import DEFAULT_RATE_HZ

ALIVE_MOD = 15  # profile 1: the counter runs 0..14
X_LSB = dbc.lsb("CMD_X0", "X")  # m: the equilibrium
C_LSB = dbc.lsb("CMD_OBS0_C", "X")  # m: the obstacle centres
ELIM_LSB = dbc.lsb("CMD_DAMP", "ELIM")  # m: the error clamp
K_LSB = dbc.lsb("CMD_K_DIAG", "K11")  # N/m
B_LSB = dbc.lsb("CMD_DAMP", "B")  # N·s/m
F_LSB = dbc.lsb("CMD_FORCE", "FX")  # N


class CommandError(ValueError):
    """A command value outside what the axes accept."""


class FrameError(ValueError):
    """A received frame that is malformed or fails its E2E check."""


def crc8(can_id: int, payload: bytes) -> int:
    """CRC-8 SAE J1850 over the identifier's two bytes and the payload (the data before the
    CRC byte; a PARTIAL's also the in-use set's identity, :func:`set_crc`, as a ninth byte)."""
    return Crc8SaeJ1850.calc(bytes([can_id & 0xFF, can_id >> 8]) + bytes(payload))


def set_crc(params) -> int:
    """SET_CRC: the CRC-8 of a whole parameter set, as the COMMIT carries it and the axes
    remember the set in use by (a PARTIAL's CRC covers it)."""
    return Crc8SaeJ1850.calc(params.to_bytes())


def _isotropic(b: np.ndarray) -> float:
    b = np.asarray(b, float)
    if b.shape == ():
        return float(b)
    if np.any(np.abs(b - np.diag(np.diag(b))) > 1e-12) or np.ptp(np.diag(b)) > 1e-12:
        raise CommandError("damping: the axes implement isotropic damping b·I only")
    return float(b[0, 0])


def k_counts(k: float) -> int:
    """A stiffness entry (N/m) as the wire carries it: toward zero, so row sums never grow."""
    return int(math.floor(abs(k) / K_LSB) * math.copysign(1, k))


def elim_counts(elim: float | None) -> int:
    """The error clamp (m; None: the largest) as the wire carries it: rounded, at most 2047."""
    return min(2047, round((elim or limits.ELIM_MAX) / ELIM_LSB))


def elim_max_for(row_sum: float) -> float:
    """The largest error clamp (m) the wire carries that a row of |K| summing to ``row_sum``
    N/m may pull with (row · clamp ≤ limits.KE_MAX, both as the boards hold them)."""
    row_q = k_counts(row_sum) * K_LSB
    if row_q <= 0:
        return limits.ELIM_MAX
    return min(limits.ELIM_MAX, math.floor(limits.KE_MAX / row_q / ELIM_LSB) * ELIM_LSB)


def validate(cmd: ImpedanceCommand, rate_hz: int = DEFAULT_RATE_HZ) -> None:
    """Raise CommandError for any value the firmware built for ``rate_hz`` refuses: the
    arithmetic domain, and stiffness and damping inside the region the rig held at that rate
    (``limits.render_limits``: ``impctl zwidth``)."""
    lim = limits.render_limits(rate_hz)
    held = f"what the rig holds at {rate_hz} Hz (impctl zwidth)"
    k = np.asarray(cmd.k, float)
    if k.shape != (3, 3) or np.any(np.abs(k - k.T) > 1e-9):
        raise CommandError("stiffness: K must be a symmetric 3×3 matrix")
    rows = np.sum(np.abs(k), axis=1)
    b = _isotropic(cmd.b)
    k_max = lim.k_max_at(b)
    if k_max is None:
        raise CommandError(f"damping: b = {b:g} N·s/m is outside {lim.b_min:g}..{lim.b_max:g}, "
                           f"{held}")
    if np.any(rows > k_max + 1e-9) or np.any(np.diag(k) < 0):
        band = f" with b = {b:g} N·s/m" if lim.steps else ""
        raise CommandError(f"stiffness: each row of |K| must sum to ≤ {k_max:g} N/m{band}, "
                           f"{held}, and the diagonal be ≥ 0 (row sums "
                           f"{np.round(rows, 1).tolist()})")
    elim = cmd.error_limit if cmd.error_limit is not None else limits.ELIM_MAX
    if not 0.0 < elim <= limits.ELIM_MAX:
        raise CommandError(f"error limit: {elim:g} m is outside (0, {limits.ELIM_MAX:g}]")
    # as the boards hold them: K toward zero in counts, the clamp rounded to its counts
    rows_q = np.array([sum(abs(k_counts(v)) for v in row) for row in k]) * K_LSB
    elim_q = elim_counts(elim) * ELIM_LSB
    if float(rows_q.max()) * elim_q > limits.KE_MAX + 1e-9:
        raise CommandError(f"error limit: {elim:g} m with a row of |K| of {rows.max():g} N/m "
                           f"pulls {rows_q.max() * elim_q:.1f} N, past the law's "
                           f"{limits.KE_MAX:g} N: at most {elim_max_for(rows.max()):.6g} m")
    f = np.asarray(cmd.force, float) + b * np.asarray(cmd.v0, float)
    if np.any(np.abs(f) > limits.F_MAX):
        raise CommandError(f"force: |F + b·V0| = {np.round(f, 2).tolist()} N exceeds "
                           f"{limits.F_MAX:g} N on a component")
    if np.any(np.abs(np.asarray(cmd.x0, float)) >= 2.0):
        raise CommandError("equilibrium: X0 must lie within ±2 m")
    if len(cmd.obstacles) > 2:
        raise CommandError(f"obstacles: at most 2, got {len(cmd.obstacles)}")
    for i, ob in enumerate(cmd.obstacles):
        if not limits.HILL_R[0] <= ob.radius <= limits.HILL_R[1]:
            raise CommandError(f"obstacle {i}: radius {ob.radius:g} m is outside "
                               f"{limits.HILL_R[0]:g}..{limits.HILL_R[1]:g}")
        if not 0.0 <= ob.peak_force <= limits.HILL_PEAK_MAX:
            raise CommandError(f"obstacle {i}: strength {ob.peak_force:g} N is outside "
                               f"0..{limits.HILL_PEAK_MAX:g}")
        if np.any(np.abs(np.asarray(ob.centre, float)) >= 2.0):
            raise CommandError(f"obstacle {i}: centre must lie within ±2 m")
    if not all(math.isfinite(v) for v in np.concatenate([k.ravel(), f, cmd.x0])):
        raise CommandError("command values must be finite")


def params_from_command(cmd: ImpedanceCommand, rate_limit: int = 4095,
                        torque_limit: int = 2047,
                        rate_hz: int = DEFAULT_RATE_HZ) -> paramset.ParamSet:
    """The parameter set (counts) the axes built for ``rate_hz`` will hold for this command."""
    validate(cmd, rate_hz)
    q14 = [max(-32768, min(32767, round(v / X_LSB))) for v in cmd.x0]
    k = np.asarray(cmd.k, float)
    kq = [k_counts(v) for v in (k[0, 0], k[1, 1], k[2, 2], k[0, 1], k[0, 2], k[1, 2])]
    b = _isotropic(cmd.b)
    f = np.asarray(cmd.force, float) + b * np.asarray(cmd.v0, float)
    p = paramset.ParamSet(
        x0=tuple(q14), k_diag=tuple(kq[:3]), k_off=tuple(kq[3:]), b=round(b / B_LSB),
        elim=elim_counts(cmd.error_limit),
        force=tuple(round(v / F_LSB) for v in f), rate_limit=rate_limit,
        torque_limit=torque_limit,
    )
    flags = paramset.FLAG_GRAVITY if cmd.gravity_compensation else 0
    # an unused hill still carries in-range values (the axes check every record they get)
    cs, iotas, gains = [(0, 0, 0), (0, 0, 0)], [limits.hill_counts(limits.HILL_R[1], 0)[0]] * 2, \
        [0, 0]
    for i, ob in enumerate(cmd.obstacles):
        cs[i] = tuple(max(-32768, min(32767, round(v / C_LSB))) for v in ob.centre)
        iotas[i], gains[i] = limits.hill_counts(ob.radius, ob.peak_force)
        flags |= paramset.FLAG_OBS0 << i
    p.obs_c, p.obs_iota, p.obs_gain, p.flags = (cs[0], cs[1]), tuple(iotas), tuple(gains), flags
    return p


def command_from_params(p: paramset.ParamSet, like: ImpedanceCommand) -> ImpedanceCommand:
    """The command the axes hold as ``p``, in physical units: ``like`` (the command sent,
    for what the set does not carry) with every value the set carries at its counts — the
    clamp, K, b, X0, the force (b·V0 folded in, as the set holds it) and each hill's
    centre, ι and gain (its radius 1/√ι and its peak force from them)."""
    k = np.zeros((3, 3))
    for (i, j), v in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)),
                         (*p.k_diag, *p.k_off), strict=True):
        k[i, j] = k[j, i] = v * K_LSB
    iota_lsb, gain_lsb = dbc.lsb("CMD_OBS0_P", "IOTA"), dbc.lsb("CMD_OBS0_P", "GAIN")
    hills = []
    for o in range(2):
        if p.flags & (paramset.FLAG_OBS0 << o):
            radius = 1.0 / math.sqrt(p.obs_iota[o] * iota_lsb)
            height = p.obs_gain[o] * gain_lsb * radius**2 / 6.0  # gain = 6A/R²
            hills.append(Obstacle(np.array(p.obs_c[o], float) * C_LSB, radius,
                                  height * OBSTACLE_PEAK_RATIO / radius))
    return replace(like, x0=np.array(p.x0, float) * X_LSB, k=k, b=isotropic(p.b * B_LSB),
                   v0=np.zeros(3), error_limit=max(0, p.elim) * ELIM_LSB,
                   obstacles=tuple(hills), force=np.array(p.force, float) * F_LSB,
                   gravity_compensation=bool(p.flags & paramset.FLAG_GRAVITY))


def held_command(cmd: ImpedanceCommand, rate_hz: int = DEFAULT_RATE_HZ) -> ImpedanceCommand:
    """``cmd`` as the axes built for ``rate_hz`` hold it: at the counts the wire carries.
    A twin that runs the float law beside the boards runs it on this, not on ``cmd``: an
    error clamp of 0.02 m, for one, travels as 328 counts of 2^-14 m (0.020 020 m), and at
    K = 1 000 N/m every clamped component then pulls 0.02 N harder, a bias that a clamped
    approach integrates into millimetres."""
    return command_from_params(params_from_command(cmd, rate_hz=rate_hz), cmd)


@dataclass
class Encoder:
    """Seals parameter sets for the bus: set number ``seq`` (its COMMIT's SEQ) and, in every
    frame of it, the alive counter (seq − 1) mod 15. Only the records that differ from the
    last set sent travel (all ten the first time, or with ``full``); the COMMIT names them
    (RECORDS) and carries the CRC-8 of the whole resulting set (SET_CRC), so an axis that
    missed a record, or took one from another attempt at the same sequence number, rejects the
    set instead of half-applying it.
    ``seq`` is the last set sent: a sender that joins a running rig starts from the sequence
    the axes report (AXIS_E2E)."""

    seq: int = 0
    sent: paramset.ParamSet | None = None
    rate_hz: int = DEFAULT_RATE_HZ
    """The rate of the axes' firmware: the limits :meth:`command` validates against."""

    def _seal(self, can_id: int, payload6: bytes, alive: int) -> can.Message:
        body = payload6 + bytes([alive])
        return can.Message(arbitration_id=can_id, is_extended_id=False,
                           data=body + bytes([crc8(can_id, body)]))

    def frames(self, params: paramset.ParamSet, full: bool = False) -> list[can.Message]:
        """The changed records (or all ten) and a COMMIT carrying ``params``, sealed."""
        self.seq = (self.seq + 1) & 0xFFFF
        alive = (self.seq - 1) % ALIVE_MOD
        old = None if full or self.sent is None else self.sent.records()
        out, mask = [], 0
        for k, (name, rec) in enumerate(zip(paramset.PARAM_RECORDS, params.records(),
                                            strict=True)):
            if old is not None and old[k] == rec:
                continue
            msg = dbc.message(f"CMD_{name}")
            payload = b"".join((v & 0xFFFF).to_bytes(2, "little") for v in rec)
            out.append(self._seal(msg.frame_id, payload, alive))
            mask |= 1 << k
        commit = dbc.message("COMMIT")
        whole = set_crc(params)  # the whole set the axes will hold
        out.append(self._seal(commit.frame_id, self.seq.to_bytes(2, "little")
                              + mask.to_bytes(2, "little") + bytes([whole, 0]), alive))
        self.sent = params
        return out

    def command(self, cmd: ImpedanceCommand, **limits: int) -> list[can.Message]:
        return self.frames(params_from_command(cmd, **limits, rate_hz=self.rate_hz))


def check(msg: can.Message) -> dict[str, float]:
    """Decode a command frame to physical values after its E2E check; FrameError if bad."""
    try:
        m = dbc.database().get_message_by_frame_id(msg.arbitration_id)
    except KeyError:
        raise FrameError(f"identifier {msg.arbitration_id:#05x} is not in the DBC") from None
    if not m.name.startswith(("CMD_", "COMMIT")):
        raise FrameError(f"{m.name} is not a command frame")
    if msg.is_remote_frame or len(msg.data) != 8:
        raise FrameError(f"{m.name}: expected 8 data bytes, got DLC {msg.dlc}")
    data = bytes(msg.data)
    if data[7] != crc8(msg.arbitration_id, data[:7]):
        raise FrameError(f"{m.name}: CRC mismatch")
    if data[6] >= ALIVE_MOD:
        raise FrameError(f"{m.name}: alive counter {data[6]} out of range")
    return m.decode(data)


_JS = dbc.families()["JOINT_STATE"][1]
JS_DLC = _JS.length
"""A JOINT_STATE's length: the count, TICK and the CRC (the DBC's layout, as the firmware's)."""
JS_TICK = _JS.get_signal_by_name("TICK").start // 8
"""The byte of its TICK."""


def joint_state(node: int, position: int, tick: int) -> can.Message:
    """JOINT_STATE_<node> as an axis sends it: the count, TICK (its alive counter) and the
    CRC-8 over the identifier and those three bytes."""
    fid = dbc.families()["JOINT_STATE"][node].frame_id
    body = (position & 0xFFFF).to_bytes(2, "little") + bytes([tick & 0xFF])
    return can.Message(arbitration_id=fid, is_extended_id=False,
                       data=body + bytes([crc8(fid, body)]))


_PART = dbc.message("PARTIAL_1")
PART_DLC = _PART.length
PART_TICK = _PART.get_signal_by_name("TICK").start // 8
PART_CRC = _PART.get_signal_by_name("CRC").start // 8


def partial(node: int, force: tuple[int, int, int], tick: int, set_crc: int) -> can.Message:
    """PARTIAL_<node> as an axis sends it: its share of F (three counts of 2^-7 N), the TICK of
    its joint state of this tick, and the CRC-8 over the identifier, those seven bytes and the
    SET_CRC of the parameter set it was computed with (a ninth byte that is not sent: a share
    of another set fails the receiver's check)."""
    fid = dbc.families()["PARTIAL"][node].frame_id
    body = b"".join((v & 0xFFFF).to_bytes(2, "little") for v in force) + bytes([tick & 0xFF])
    return can.Message(arbitration_id=fid, is_extended_id=False,
                       data=body + bytes([crc8(fid, body + bytes([set_crc & 0xFF]))]))


def partial_taken(msg: can.Message, state_tick: int, state_age: int, set_crc: int,
                  have: bool) -> bool:
    """Does an axis take this PARTIAL_n as n's share of this tick (the golden model of the
    firmware's check, ``RX_PARTIAL``): no good share of n taken this tick yet (``have``), a
    data frame of its DLC, the CRC-8 over the identifier, data and the set in use
    (``set_crc``), and a TICK equal to the TICK of n's latest state taken or to that TICK plus
    the state's age (the axes tick together: a refused or lost state of this tick leaves the
    sender's TICK known)."""
    data = bytes(msg.data)
    if have or msg.is_remote_frame or msg.dlc != PART_DLC or len(data) != PART_DLC:
        return False
    if crc8(msg.arbitration_id, data[:PART_CRC] + bytes([set_crc & 0xFF])) != data[PART_CRC]:
        return False
    return data[PART_TICK] in (state_tick & 0xFF, (state_tick + state_age) & 0xFF)


def joint_state_taken(msg: can.Message, last_tick: int | None) -> bool:
    """Does an axis take this JOINT_STATE (the golden model of the firmware's check): its DLC,
    its CRC-8, and a TICK other than the one it took last from that axis."""
    data = bytes(msg.data)
    if msg.is_remote_frame or msg.dlc != JS_DLC or len(data) != JS_DLC:
        return False
    if crc8(msg.arbitration_id, data[:-1]) != data[-1]:
        return False
    return data[JS_TICK] != last_tick
