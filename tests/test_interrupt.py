"""An interrupted run (SIGINT, SIGTERM) leaves its trajectory and bus log complete up to the
interruption and readable."""

import csv
import json
import signal
import subprocess
import sys
import time

import can
import pytest
from impctl.protocol import dbc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_leaves_complete_readable_logs(tmp_path, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "impctl.host.cli", "run", "figure3",
                             "--duration", "120", "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    traj = out / "trajectory.csv"
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        if traj.exists() and len(traj.read_text().splitlines()) > 12:
            break
        time.sleep(0.1)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    report = json.loads(stdout)
    assert report["interrupted"] == sig.name
    rows = list(csv.reader(traj.open()))
    assert len(rows) - 1 == round(report["duration_s"] * report["rate_hz"]) > 10
    assert all(len(r) == 13 for r in rows)
    float(rows[-1][0])  # the last row is whole
    db = dbc.database()
    frames = list(can.CanutilsLogReader(str(out / "bus.log")))
    assert len(frames) > 50
    for m in frames:  # every frame decodes with our DBC
        db.decode_message(m.arbitration_id, bytes(m.data))
    assert frames[-1].timestamp <= report["duration_s"] + 0.1
    assert json.loads((out / "report.json").read_text())["interrupted"] == sig.name


@pytest.mark.parametrize("core_name", ["z80", "z80-python"])
@pytest.mark.parametrize("program, breaks", [
    (bytes([0xF3, 0, 0, 0, 0xFB, 0x76]), set()),  # di; nop x3; ei; halt
    (bytes([0xF3, 0, 0, 0, 0xFB, 0x76]), {4}),  # the same, a profiler's stop on the EI
    (bytes([0xF3, 0, 0xFB, 0xFB, 0, 0x76]), {3}),  # ei; ei: the shadow starts again
    (bytes([0xF3, 0, 0xDD, 0xFB, 0, 0x76]), {3}),  # a prefixed EI
    (bytes([0xF3, 0, 0xFB, 0xF3, 0, 0xFB, 0, 0x76]), {5}),  # ei; di: not accepting yet
])
def test_the_free_run_to_an_accepting_boundary_stops_where_single_steps_do(core_name, program,
                                                                          breaks):
    """Where an interrupt is held off, ``run_until_accepting`` ends at the boundary (and with
    the halted time) that one-instruction steps reach, whatever other stops are set."""
    from impctl.emulator.board import Board
    from impctl.emulator.cores import CORES

    def make():
        core = CORES[core_name](program + bytes(64), lambda a, v: None, Board._writable,
                                lambda p: 0xFF, lambda p, v: None)
        if breaks and hasattr(core, "set_breakpoints"):
            core.set_breakpoints(set(breaks))
        return core

    for deadline in (6, 20, 40, 200):
        free, ref = make(), make()
        free.run_until_accepting(deadline)
        ref.run_until(ref.t)
        while ref.t < deadline and not ref.accepts():
            ref.run_until(ref.t)
        assert (free.t, free.pc, free.halted_now, free.accepts()) == (
            ref.t, ref.pc, ref.halted_now, ref.accepts())
