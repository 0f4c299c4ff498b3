"""A scenario run on the rig: the three emulated axis boards, the timed bus and the plant with
the supervisor in the loop, recorded period by period as the float loop records its own
(:class:`~impctl.reference.closedloop.Trajectory`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from impctl.emulator.rig import Rig
from impctl.firmware.build import DEFAULT_RATE_HZ, Build
from impctl.firmware.golden import ParamSet
from impctl.reference import closedloop
from impctl.reference.command import ImpedanceCommand
from impctl.reference.plant import Plant, joints_for
from impctl.reference.scenarios import Scenario

from .supervisor import Supervisor, safe_command, unarmed


@dataclass
class RigRun:
    traj: closedloop.Trajectory
    rig: Rig
    supervisor: Supervisor
    held: list[ImpedanceCommand | None] = field(default_factory=list)
    """Per period, the command the axes' law ran on (read from axis 1's set in use; the safe
    impedance while it held it): what the float twin must follow."""


def run_rig(sc: Scenario, rate_hz: int = DEFAULT_RATE_HZ, duration_s: float | None = None,
            core: str = "z80", progress=None, mirror=None,
            fault: Callable[[Rig, Supervisor, int], None] | None = None,
            on_period: Callable[[closedloop.Trajectory, Rig], None] | None = None,
            stop: Callable[[], bool] | None = None,
            on_rig: Callable[[Rig], None] | None = None,
            firmware: Build | None = None, reference_stepping: bool = False,
            exact: bool = False) -> RigRun:
    """Run ``sc`` with the emulated boards in the loop; the same bookkeeping as the float twin.
    ``mirror`` (a python-can bus) receives a copy of every frame as it ends on the wire;
    ``fault(rig, supervisor, k)`` runs before boot (k = −1) and at the start of every period
    k (fault injection); ``on_period(traj, rig)`` after every period; the run ends early when
    ``stop()`` turns true; ``on_rig(rig)`` runs as soon as the rig exists, before it powers up
    (instruments: waveforms); ``firmware``: the boards' ROM (None: the project's);
    ``reference_stepping``: the boards' slow reference stepping (``Rig.reference_stepping``);
    ``exact``: frames delivered at their very end on the wire (``Rig.exact``)."""
    plant = Plant(wall=sc.wall, q=joints_for(sc.start))
    rig = Rig(plant, rate_hz=rate_hz, core=core, firmware=firmware,
              reference_stepping=reference_stepping, exact=exact)
    if on_rig is not None:
        on_rig(rig)
    if mirror is not None:
        rig.bus.listeners.append(mirror.send)
    sup = Supervisor(rig)
    duration = sc.duration_s if duration_s is None else duration_s
    ticks = round(duration * rate_hz)
    period_hz = rig.period_hz  # the scenario's clock is the boards', as the twins' is
    sense_every = max(1, round(rate_hz / sc.sense_rate_hz))
    traj = closedloop.Trajectory()
    held: list[ImpedanceCommand | None] = []
    sensed = None
    if fault is not None:
        fault(rig, sup, -1)

    def command(t: float) -> None:
        """Sense at time t and send what the tick that starts at t needs."""
        nonlocal sensed
        inv = sc.invader.position(t) if sc.invader is not None else None
        if inv is not None and round(t * period_hz) % sense_every == 0:
            sensed = inv
        sup.period(sc.command_for(t, sensed))

    rig.boot(midway=lambda: command(0.0), each_period=lambda: sup.period(None),
             until_committed=True)
    for k in range(ticks):
        if fault is not None:
            fault(rig, sup, k)
        t = k / period_hz
        inv = sc.invader.position(t) if sc.invader is not None else None
        traj.record(t, plant, rig.torques(), inv)
        rig.step(midway=lambda k=k: command((k + 1) / period_hz))
        held.append(_held_command(rig, sup))
        if on_period is not None:
            on_period(traj, rig)
        if progress is not None:
            progress(k + 1, ticks)
        if stop is not None and stop():
            break
    return RigRun(traj, rig, sup, held)


def _held_command(rig: Rig, sup: Supervisor) -> ImpedanceCommand | None:
    """The command whose set axis 1's law ran on in the period just done (the safe impedance
    while it held it; None for a set the supervisor did not send)."""
    board, sym = rig.boards[1], rig.fw.image.symbols
    if board.read_ram(sym["safe"], 1)[0]:
        return safe_command()
    p_u = int.from_bytes(board.read_ram(sym["p_u"], 2), "little")
    data = board.read_ram(p_u, len(ParamSet().to_bytes()))
    return sup.sent.get(unarmed(ParamSet.from_bytes(data)))

