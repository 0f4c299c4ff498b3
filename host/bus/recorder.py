"""Files a run writes as it goes: the trajectory (CSV) and the bus traffic (candump log), one
control period at a time and flushed, so that an interrupted run leaves both complete up to the
interruption and readable; and the stop flag that SIGINT and SIGTERM set."""

from __future__ import annotations

import csv
import os
import signal
import threading
from contextlib import contextmanager
from pathlib import Path

import can
import numpy as np

HEADER = ["t_s", "theta_rad", "phi_rad", "r_m", "x_m", "y_m", "z_m", "tau_theta_nm",
          "tau_phi_nm", "f_r_n", "inv_x_m", "inv_y_m", "inv_z_m"]


def trajectory_row(t, q, x, tau, inv) -> list[str]:
    inv = inv if inv is not None else [np.nan] * 3
    return [f"{t:.4f}", *(f"{v:.6f}" for v in (*q, *x, *tau, *inv))]


class Recorder:
    """Streams a rig run into ``out``/trajectory.csv and ``out``/bus.log."""

    def __init__(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.csv_path, self.log_path = out / "trajectory.csv", out / "bus.log"
        self._fh = self.csv_path.open("w", newline="")
        self._csv = csv.writer(self._fh)
        self._csv.writerow(HEADER)
        self._log = can.io.CanutilsLogWriter(str(self.log_path), channel="vcan0")
        self._rows = 0
        self._frames = 0

    def period(self, traj, rig) -> None:
        """Write what the last period added, and flush."""
        for i in range(self._rows, len(traj.t)):
            self._csv.writerow(trajectory_row(traj.t[i], traj.q[i], traj.x[i], traj.tau[i],
                                              traj.invader[i]))
        self._rows = len(traj.t)
        new = sorted(rig.bus.frames[self._frames:], key=lambda e: (e[0], e[1]))
        for _, _, msg in new:
            self._log.on_message_received(can.Message(
                arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=False,
                timestamp=msg.timestamp, is_remote_frame=msg.is_remote_frame, dlc=msg.dlc))
        self._frames = len(rig.bus.frames)
        self._fh.flush()
        self._log.file.flush()

    def close(self) -> None:
        self._fh.close()
        self._log.stop()


@contextmanager
def stop_on_signals(interrupt: bool = False):
    """A dict whose "signal" entry names SIGINT/SIGTERM once one arrived (main thread only;
    elsewhere nothing is installed and the entry stays None). ``interrupt``: each also raises
    KeyboardInterrupt there, so that SIGTERM stops work that cannot poll the entry (a campaign
    waiting on its items) as Ctrl-C does; not while the dict is :func:`held`."""
    state: dict = {"signal": None, "held": False}
    owner = os.getpid()

    def on_signal(signum, _frame):
        if os.getpid() != owner:  # a child forked meanwhile (a pool's worker): not its stop
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        state["signal"] = signal.Signals(signum).name
        if interrupt and not state["held"]:
            raise KeyboardInterrupt(state["signal"])

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield state
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def held(state: dict):
    """No KeyboardInterrupt from ``stop_on_signals(interrupt=True)`` (its ``state``) inside,
    for code that an exception midway would leave inconsistent (forking a pool's workers): a
    signal that arrives meanwhile raises it at the end."""
    state["held"] = True
    try:
        yield
    finally:
        state["held"] = False
    if state["signal"] is not None:
        raise KeyboardInterrupt(state["signal"])
