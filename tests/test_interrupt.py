"""An interrupted run (SIGINT, SIGTERM) leaves its trajectory and bus log complete up to the
interruption and readable; SIGTERM ends the monitor and the campaigns as Ctrl-C does."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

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
    # the log stops with the run: its boot (a few periods before period 0) and one period
    assert frames[-1].timestamp <= report["duration_s"] + 5 / report["rate_hz"]
    assert json.loads((out / "report.json").read_text())["interrupted"] == sig.name


IMPCTL = [sys.executable, "-m", "impctl.host.cli"]


def _impctl(*args: str) -> subprocess.Popen:
    """The CLI in a session of its own (its workers with it)."""
    return subprocess.Popen([*IMPCTL, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _terminate_once_it_catches_sigterm(proc: subprocess.Popen, settle_s: float = 0.0,
                                       group: bool = False,
                                       timeout_s: float = 30.0) -> tuple[str, str]:
    """SIGTERM to ``proc`` (``group``: to its whole process group, as ``timeout`` and systemd
    send it) once it has a handler for it (Linux: SigCgt in /proc; elsewhere, or after
    ``timeout_s``, anyway) and ``settle_s`` later; its stdout and stderr once every process
    holding them ended."""
    status = Path(f"/proc/{proc.pid}/status")
    t_end = time.monotonic() + timeout_s
    while status.exists() and time.monotonic() < t_end and proc.poll() is None:
        caught = next(line for line in status.read_text().splitlines()
                      if line.startswith("SigCgt:"))
        if int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1:
            break
        time.sleep(0.02)
    time.sleep(settle_s)
    if group:
        os.killpg(proc.pid, signal.SIGTERM)
    else:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # it, or a worker it left, still runs
        raise


def test_sigterm_ends_the_monitor_with_its_summary():
    proc = _impctl("monitor", "--interface", "virtual", "--json")
    stdout, stderr = _terminate_once_it_catches_sigterm(proc)
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["frames"] == 0 and set(summary["axes"]) == {"1", "2", "3"}  # none heard


@pytest.mark.parametrize("workers, group", [(1, False), (2, False), (2, True)])
def test_sigterm_ends_a_campaign_with_its_partial_report(tmp_path, workers, group):
    """As Ctrl-C: the report over the runs that finished, its files written, no worker left
    running (the float engine's runs take milliseconds; all 5 000 would take minutes)."""
    out = tmp_path / "sweep"
    proc = _impctl("sweep", "free", "--engine", "float", "--seeds", "0-4999", "--duration",
                   "0.2", "--workers", str(workers), "--out", str(out), "--json")
    stdout, stderr = _terminate_once_it_catches_sigterm(proc, settle_s=0.5, group=group)
    assert proc.returncode == 0, stderr
    r = json.loads(stdout)
    assert r["interrupted"] and 0 < len(r["rows"]) < 5000
    assert [row["seed"] for row in r["rows"]] == list(range(len(r["rows"])))
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert rows == r["rows"]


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
