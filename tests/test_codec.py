"""The command codec: physical units to DBC records, E2E counter and CRC, validation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from impctl.firmware import golden
from impctl.protocol import dbc
from impctl.protocol.codec import (
    CommandError,
    Encoder,
    FrameError,
    check,
    crc8,
    held_command,
    params_from_command,
    validate,
)
from impctl.reference.command import ImpedanceCommand, isotropic
from impctl.reference.impedance import Obstacle
from impctl.reference.scenarios import figure3


def test_crc8_is_sae_j1850():
    # The AUTOSAR CRC-8 (SAE J1850) check value of "123456789" is 0x4B.
    from crccheck.crc import Crc8SaeJ1850

    assert Crc8SaeJ1850.calc(b"123456789") == 0x4B
    assert crc8(0x200, bytes(7)) == Crc8SaeJ1850.calc(b"\x00\x02" + bytes(7))


def test_frames_decode_with_the_dbc_to_the_physical_command():
    cmd = figure3().command_for(0.0, np.array([0.7, 0.0, 0.7]))
    frames = Encoder().command(cmd)
    assert len(frames) == 11
    x0 = check(frames[0])
    assert x0["X"] == pytest.approx(cmd.x0[0], abs=2**-14)
    assert x0["Z"] == pytest.approx(cmd.x0[2], abs=2**-14)
    kd = check(frames[1])
    assert kd["K11"] == pytest.approx(cmd.k[0, 0], abs=dbc.lsb("CMD_K_DIAG", "K11"))
    damp = check(frames[3])
    assert damp["B"] == pytest.approx(cmd.b[0, 0], abs=1 / 128)
    obs = check(frames[5])
    assert obs["X"] == pytest.approx(0.7, abs=2**-14)
    assert check(frames[10])["SEQ"] == 1
    # Names agree with the DBC, counters advance per identifier.
    assert [dbc.database().get_message_by_frame_id(f.arbitration_id).name
            for f in frames][-1] == "COMMIT"
    again = Encoder()
    a, b = again.command(cmd), again.command(cmd)
    assert a[0].data[6] == 0 and b[0].data[6] == 1


def test_params_round_trip_through_the_frames():
    cmd = ImpedanceCommand(x0=np.array([0.5, -0.2, 1.0]), k=np.diag([400.0, 300.0, 200.0]),
                           b=isotropic(30.0), obstacles=(Obstacle(np.array([0.6, 0, 0.8]), 0.2,
                                                                  30.0),))
    p = params_from_command(cmd)
    frames = Encoder().frames(p)
    raw = b"".join(bytes(f.data[:6]) for f in frames[:10])
    assert golden.ParamSet.from_bytes(raw) == p
    assert p.flags == golden.FLAG_GRAVITY | golden.FLAG_OBS0


def test_the_held_command_is_the_set_the_axes_hold_in_physical_units():
    """held_command is the parameter set back in physical units: encoding it again gives the
    same set, and each value is the one the counts carry (the float twins run on it)."""
    cmd = ImpedanceCommand(x0=np.array([0.5, -0.2, 1.0]), k=isotropic(1000.0),
                           b=isotropic(40.0), v0=np.array([0.01, 0.0, 0.0]), error_limit=0.02,
                           obstacles=(Obstacle(np.array([0.61, 0.0, 0.79]), 0.35, 45.0),))
    held = held_command(cmd, rate_hz=25)
    assert params_from_command(held, rate_hz=25) == params_from_command(cmd, rate_hz=25)
    assert held.error_limit == 328 * 2.0**-14  # 0.02 m is 327.68 counts: 19.5 µm more
    np.testing.assert_array_equal(held.v0, np.zeros(3))  # b·V0 is in the force, as held
    np.testing.assert_allclose(held.force, [0.3984375, 0.0, 0.0])  # 51 counts of 2^-7 N
    hill, sent = held.obstacles[0], cmd.obstacles[0]
    assert abs(hill.radius - sent.radius) < 2e-3 and abs(hill.peak_force - sent.peak_force) < 0.1
    assert held.gravity_compensation


@settings(max_examples=200)
@given(st.integers(0, 10), st.integers(0, 7), st.integers(0, 255))
def test_any_single_bit_flip_is_detected(frame_no, byte, bit):
    frames = Encoder().command(figure3().command)
    f = frames[frame_no]
    data = bytearray(f.data)
    data[byte % 8] ^= 1 << (bit % 8)
    f.data = data
    with pytest.raises(FrameError):
        check(f)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"k": np.diag([9000.0, 1.0, 1.0])}, "stiffness"),
        ({"k": np.array([[1.0, 2, 0], [0, 1, 0], [0, 0, 1]])}, "symmetric"),
        ({"b": np.diag([1.0, 2.0, 3.0])}, "isotropic"),
        ({"b": isotropic(500.0)}, "damping"),
        ({"error_limit": 0.5}, "error limit"),
        ({"force": np.array([0.0, 0.0, 90.0])}, "force"),
        ({"x0": np.array([3.0, 0.0, 0.0])}, "equilibrium"),
        ({"obstacles": (Obstacle(np.zeros(3), 0.01, 10.0),)}, "radius"),
        ({"obstacles": (Obstacle(np.zeros(3), 0.2, 100.0),)}, "strength"),
    ],
)
def test_out_of_range_commands_name_the_field(change, message):
    from dataclasses import replace

    with pytest.raises(CommandError, match=message):
        Encoder().command(replace(figure3().command, **change))


def test_malformed_frames_are_refused():
    import can

    with pytest.raises(FrameError, match="not in the DBC"):
        check(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
    with pytest.raises(FrameError, match="DLC"):
        check(can.Message(arbitration_id=0x200, data=bytes(3), is_extended_id=False))
    with pytest.raises(FrameError, match="not a command"):
        check(can.Message(arbitration_id=0x7E0, data=bytes(1), is_extended_id=False))


def test_every_field_lies_where_the_firmware_reads_it():
    # P_<name> (protocol.paramset.field_offsets, generated into impctl.inc) against ParamSet
    from impctl.protocol.paramset import RECORD_FIELDS, ParamSet, field_offsets

    ofs = field_offsets()
    p = ParamSet(x0=(1, 2, 3), k_diag=(4, 5, 6), k_off=(7, 8, 9), b=10, elim=11, flags=12,
                 force=(13, 14, 15), obs_c=((16, 17, 18), (19, 20, 21)), obs_iota=(22, 23),
                 obs_gain=(24, 25), rate_limit=26, torque_limit=27)
    data = p.to_bytes()

    def at(name: str, i: int = 0) -> int:
        return int.from_bytes(data[ofs[name] + 2 * i:ofs[name] + 2 * i + 2], "little")

    assert [at("X0", i) for i in range(3)] == [1, 2, 3]
    assert [at("KD", i) for i in range(3)] == [4, 5, 6]
    assert [at("KO", i) for i in range(3)] == [7, 8, 9]
    assert (at("B"), at("ELIM"), at("FLAGS")) == (10, 11, 12)
    assert [at("FORCE", i) for i in range(3)] == [13, 14, 15]
    assert [at("O0C", i) for i in range(3)] + [at("O1C", i) for i in range(3)] == \
        [16, 17, 18, 19, 20, 21]
    assert (at("O0I"), at("O1I"), at("O0G"), at("O1G")) == (22, 23, 24, 25)
    assert (at("RL"), at("TL")) == (26, 27)
    assert len(ofs) == sum(len(r) for r in RECORD_FIELDS)


def test_no_frame_is_shorter_than_the_lookahead_assumes():
    """The exact lockstep lets a board run MIN_FRAME_BITS past another party's earliest send:
    every frame the bus can carry, data or remote, is at least that long on the wire."""
    from impctl.protocol.bustiming import MIN_FRAME_BITS, frame_bits

    shortest = min(frame_bits(i, b"", remote=remote) for i in range(0x800)
                   for remote in (False, True))
    assert MIN_FRAME_BITS <= shortest <= MIN_FRAME_BITS + 1


def test_partial_taken_names_each_rule_of_the_firmware_check():
    """codec.partial_taken, the golden model of RX_PARTIAL: the first good share of a tick,
    of its DLC, sealed for the set in use, with the sender's state TICK or that plus its age."""
    import can
    from impctl.protocol.codec import PART_DLC, partial, partial_taken

    msg = partial(2, (100, -200, 32767), tick=41, set_crc=0x5A)
    assert msg.dlc == PART_DLC == 8
    assert partial_taken(msg, state_tick=41, state_age=0, set_crc=0x5A, have=False)
    assert partial_taken(msg, state_tick=40, state_age=1, set_crc=0x5A, have=False)  # + age
    assert not partial_taken(msg, state_tick=40, state_age=0, set_crc=0x5A, have=False)
    assert not partial_taken(msg, state_tick=41, state_age=0, set_crc=0x5A, have=True)
    assert not partial_taken(msg, state_tick=41, state_age=0, set_crc=0x5B, have=False)
    wrapped = partial(3, (0, 0, 0), tick=2, set_crc=0)
    assert partial_taken(wrapped, state_tick=255, state_age=3, set_crc=0, have=False)
    flipped = bytearray(msg.data)
    flipped[3] ^= 0x10
    for bad in (can.Message(arbitration_id=msg.arbitration_id, data=bytes(flipped),
                            is_extended_id=False),
                can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data)[:7],
                            is_extended_id=False),
                can.Message(arbitration_id=msg.arbitration_id, is_remote_frame=True, dlc=8,
                            is_extended_id=False)):
        assert not partial_taken(bad, state_tick=41, state_age=0, set_crc=0x5A, have=False)


@pytest.mark.parametrize("k", [400.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 7000.0,
                               8000.0, 1234.5])
def test_the_error_clamp_the_host_accepts_is_the_one_the_firmware_accepts(k):
    """At the edge of KE_MAX (the stiffest row times the clamp), validate decides with the
    values the boards hold (K toward zero, the clamp rounded to its counts), as COMMIT does:
    the largest clamp elim_max_for gives is accepted by both, one count more by neither."""
    from dataclasses import replace

    from impctl.firmware.acceptance import within_limits
    from impctl.protocol.codec import ELIM_LSB, elim_counts, elim_max_for

    b = 100.0
    for elim, ok in ((elim_max_for(k), True), (elim_max_for(k) + ELIM_LSB, False)):
        cmd = ImpedanceCommand(x0=np.array([0.5, 0.0, 0.5]), k=isotropic(k), b=isotropic(b),
                               error_limit=elim)
        p = params_from_command(replace(cmd, error_limit=0.001))  # the set, unvalidated clamp
        p.elim = elim_counts(elim)
        firmware = within_limits(p.to_bytes())
        try:
            validate(cmd)
            host = True
        except CommandError:
            host = False
        assert host == firmware == ok, (k, elim, host, firmware)
