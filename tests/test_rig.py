"""The lockstep rig: three axis boards, the bus and the plant."""

import numpy as np
import pytest
from impctl.host.rig.scenario_runner import run_rig
from impctl.reference import scenarios


def run(seed=0):
    return run_rig(scenarios.figure3(seed), duration_s=0.6)


def test_rig_is_deterministic_frame_for_frame():
    a, b = run(), run()
    fa = [(t, s, m.arbitration_id, bytes(m.data)) for t, s, m in a.rig.bus.frames]
    fb = [(t, s, m.arbitration_id, bytes(m.data)) for t, s, m in b.rig.bus.frames]
    assert fa == fb and len(fa) > 50
    np.testing.assert_array_equal(np.array(a.traj.x), np.array(b.traj.x))


def _everything(r) -> tuple:
    """Every frame (end T-state, sender, identifier, data), every DAC write, every tick
    record, each board's clock and halted time, and the plant's state at the end."""
    frames = [(t, s, m.arbitration_id, bytes(m.data), m.dlc, m.is_remote_frame)
              for t, s, m in r.rig.bus.frames]
    boards = [(b.dac_history, [(k.edge_t, k.accept_t, k.done_t, k.busy_t, k.overrun)
                               for k in b.ticks], b.core.t, b.core.halted_t)
              for b in r.rig.boards.values()]
    return frames, boards, r.rig.plant.q.tobytes(), r.rig.plant.qd.tobytes()


@pytest.mark.parametrize("core, seconds", [("z80", 0.3), ("z80-python", 0.04)])
def test_the_free_run_to_an_accepted_interrupt_is_the_one_instruction_reference(core, seconds):
    """Where an interrupt is pending but held off, the boards run free to the boundary where
    the CPU would take it; the reference steps one instruction at a time: the same run."""
    sc = scenarios.figure3()
    fast = run_rig(sc, duration_s=seconds, core=core)
    ref = run_rig(sc, duration_s=seconds, core=core, reference_stepping=True)
    assert len(fast.rig.bus.frames) > 20
    assert _everything(fast) == _everything(ref)


def test_rig_boards_commit_commands_and_exchange_states():
    r = run()
    for board in r.rig.boards.values():
        sym = r.rig.fw.image.symbols
        assert board.read_ram(sym["commits"], 1)[0] >= 1
        assert board.overruns == 0 and board.can.lost == 0 and board.faults == []
        ages = board.read_ram(sym["rx_age"], 3)
        assert max(ages) <= 1  # every axis heard every other axis within a tick
    # the arm moves under the command (it starts away from the target)
    x = np.array(r.traj.x)
    assert np.linalg.norm(x[-1] - x[0]) > 0.01


def test_bus_log_is_candump_and_decodes_with_the_dbc(tmp_path):
    import cantools
    from impctl.protocol import dbc

    r = run()
    path = tmp_path / "bus.log"
    r.rig.write_log(path)
    lines = path.read_text().splitlines()
    assert len(lines) == len(r.rig.bus.frames)
    first = lines[0].split()
    assert first[0].startswith("(") and first[1] == "vcan0" and "#" in first[2]
    db = dbc.database()
    decoded = 0
    for line in lines:
        can_id, data = line.split()[2].split("#")
        try:
            db.decode_message(int(can_id, 16), bytes.fromhex(data))
            decoded += 1
        except KeyError:
            pass
    assert decoded == len(lines)
    assert isinstance(cantools.__version__, str)


def test_bench_reports_both_cores(capsys):
    import json

    from impctl.host.cli import main

    assert main(["bench", "--rate", "25", "--seconds", "0.08", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r["cores"]) == {"z80", "z80-python"}
    for c in r["cores"].values():
        assert c["real_time_factor"] > 0 and c["t_states_per_s"] > 0 and c["overruns"] == 0
        assert c["raw_t_states_per_s"] > 0
        # three boards cannot run faster than the bare core runs the T-states they execute
        assert 0.3 < c["busy_fraction"] < 1
        assert c["ceiling_real_time_factor"] == pytest.approx(
            c["raw_t_states_per_s"] / (6e6 * c["busy_fraction"]), rel=0.05)
    assert main(["bench", "--rate", "25", "--seconds", "0.04", "--core", "z80"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "figure3 at 25 Hz" in out[0] and out[1].split()[0] == "z80" and "x real time" in out[1]
    assert main(["bench", "--rate", "25", "--seconds", "0.04", "--core", "z80", "--exact",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["exact"] and r["cores"]["z80"]["overruns"] == 0


def test_contact_on_the_rig_presses_k_times_penetration_and_follows_the_twin(capsys):
    import json

    from impctl.host.cli import main

    assert main(["run", "contact", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["force_error"] < 0.02
    # the settled press matches the float twin to a fraction of a millimetre; the impact's
    # bounce is where the fixed-point law's differences show (~1.5 mm), and the golden twin
    # follows the rig there too
    assert r["max_deviation_from_float_m"] < 2e-3
    # the golden twin's torques are the rig's to the count (tests/test_law.py); its end point
    # differs only by the float rounding of the two integrations, which the stiff wall
    # (5·10⁴ N/m) amplifies: far below the encoder's 61 µm
    assert r["max_deviation_from_golden_m"] < 1e-6
    assert r["overruns"] == 0 and r["rx_lost"] == 0


def test_axis_status_reports_torque_and_busy_time_as_the_boards_measure_them():
    from impctl.protocol import dbc

    r = run()
    db = dbc.database()
    rig = r.rig
    for node, board in rig.boards.items():
        msg = db.get_message_by_name(f"AXIS_STATUS_{node}")
        sent = [(t, m) for t, m in board.sent if m.arbitration_id == msg.frame_id]
        assert len(sent) >= len(board.ticks) - 1
        local = {i for _, i in board.cmp_writes()}  # the local loop's corrections
        writes = {t: v for i, (t, v) in enumerate(board.dac_history) if i not in local}
        tmax = rig.arm.torque_limits[node - 1]
        for t_sent, m in sent:
            st = msg.decode(bytes(m.data), scaling=False)
            t_dac, dac = max((tw, v) for tw, v in writes.items() if tw <= t_sent)
            assert st["TORQUE"] == dac - 2048
            edge = (t_dac // rig.budget_t) * rig.budget_t
            # read by the instruction after the write, interrupts still off (local_install)
            assert 0 <= 16 * st["BUSY"] - (t_dac - edge) + 16 < 48
            assert msg.decode(bytes(m.data))["TORQUE"] == (dac - 2048) * tmax / 2048
            assert st["OVERRUNS"] == 0 and st["AGE_MAX"] <= 1


def test_figure3_on_the_rig_follows_the_float_twin(capsys):
    """The rig avoids the invader and reaches the target as its float twin does. Sliding past
    the hill amplifies the fixed-point law's differences from the float law (a few LSB of
    torque): on seed 0 the rig drifts up to ~3 mm from the float twin during the avoidance and
    rejoins it at the target (seeds 1-4: 0.2-1.4 mm). The golden twin test below shows the
    drift is the integer law's, not the rig's."""
    import json

    from impctl.host.cli import main

    assert main(["run", "figure3", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["collisions"] == 0 and r["min_clearance_m"] > 0.05 and r["final_error_m"] <= 0.005
    assert r["max_deviation_from_float_m"] < 1e-2


def test_the_rig_is_the_golden_law_on_the_plant(capsys):
    """The three boards, the bus, the command timing and the DAC latency, against the golden
    integer law evaluated off the boards on the same plant with the same timing: the same
    trajectory (to float rounding), where the float law drifts by millimetres past the hill."""
    import json

    from impctl.host.cli import main

    assert main(["run", "figure3", "--duration", "1.5", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["max_deviation_from_golden_m"] == 0.0  # the plant stepped on the rig's slices
    assert r["max_deviation_from_float_m"] > 1e-4  # the twin that is not bit-exact does differ


def test_the_lockstep_delivers_a_frame_at_most_one_slice_late_and_counts_it():
    """Boards run slice by slice, one after another: a frame sent by a later board reaches an
    earlier one, already at the slice's end, after the frame ended on the wire. The bus counts
    those deliveries and their longest delay, which one slice bounds."""
    r = run()
    bus = r.rig.bus
    assert 0 < bus.late_deliveries < 2 * len(bus.frames)  # some, not every delivery
    assert 0 < bus.late_t_max <= r.rig.slice_t


def test_the_exact_rig_delivers_every_frame_at_its_end_and_steps_free_the_same(capsys):
    """``exact``: the boards and the bus in the conservative lockstep, the plant on its grid:
    no frame reaches a board late, the arm is still armed and on its way, and the free run to
    an accepted interrupt is again the one-instruction reference, frame for frame."""
    import json

    from impctl.host.cli import main

    sc = scenarios.figure3()
    fast = run_rig(sc, duration_s=0.3, exact=True)
    ref = run_rig(sc, duration_s=0.3, exact=True, reference_stepping=True)
    assert fast.rig.bus.late_deliveries == 0 and len(fast.rig.bus.frames) > 100
    assert _everything(fast) == _everything(ref)
    sym = fast.rig.fw.image.symbols
    assert all(b.read_ram(sym["safe"], 1)[0] == 0 and b.overruns == 0 and not b.faults
               for b in fast.rig.boards.values())
    assert main(["run", "figure3", "--exact", "--duration", "0.2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["exact"] and r["late_deliveries"] == 0 and r["collisions"] == 0


def test_the_golden_twin_keeps_the_boards_period_at_any_rate(capsys):
    """At 70 Hz the boards' period is 28 571 T, not 1/70 s, and no whole number of slices:
    the twins run on the boards' period and integrate the plant on the rig's slices (its last
    one 571 T), so the rig is the golden twin bit for bit, where it drifted from it by a
    fraction of a T-state a tick (3.3e-4 m after 1.5 s) and then by the plant's steps."""
    import json

    from impctl.host.cli import main

    assert main(["run", "contact", "--rate", "70", "--duration", "1.0", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["max_deviation_from_golden_m"] == 0.0


def test_the_sliced_rig_runs_the_stiffness_axis_first_and_moves_as_the_exact_rig():
    """Each slice runs the stiffness axis first, whose partial force the others wait for: the
    sliced rig then writes every DAC value at the same T-state as the exact rig and the plant
    follows the same states, bit for bit (frames of one burst may still take the bus in
    another order, a few T-states apart); at 70 Hz, where that partial comes about 18 600 T
    after the edge, the sliced rig's axes hold the safe set exactly when the exact rig's do
    (with the order 1, 2, 3 they dropped to it for a partial the slicing made late)."""
    from impctl.firmware.golden import STIFF_AXIS
    from impctl.host.rig import faults

    sc = scenarios.figure3()
    sliced, exact = run_rig(sc, duration_s=0.6), run_rig(sc, duration_s=0.6, exact=True)
    assert sliced.rig.order[0] == STIFF_AXIS and sliced.rig.bus.late_deliveries > 0
    assert [b.dac_history for b in sliced.rig.boards.values()] == \
        [b.dac_history for b in exact.rig.boards.values()]
    assert np.array_equal(np.array(sliced.traj.q), np.array(exact.traj.q))
    assert sliced.rig.plant.q.tobytes() == exact.rig.plant.q.tobytes()
    sliced, exact = (run_rig(faults.base_scenario(), rate_hz=70, duration_s=0.6, exact=e)
                     for e in (False, True))
    assert faults._status_ticks(sliced.rig) == faults._status_ticks(exact.rig)
    assert [b.dac_history for b in sliced.rig.boards.values()] == \
        [b.dac_history for b in exact.rig.boards.values()]
