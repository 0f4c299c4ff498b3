"""The rig's twins: the same plant, the same DAC timing and the same commands, with the law
evaluated off the boards — by the float law (``reference``) or by the golden integer model
(:class:`GoldenLaw`). The golden twin shows that the rig is the golden law on the plant, to
the bit; the float twin shows what the 16-bit arithmetic costs against the paper's law."""

from __future__ import annotations

import numpy as np
from impctl.emulator.rig import to_counts
from impctl.firmware import golden
from impctl.firmware.hardware import DAC_ZERO
from impctl.protocol.codec import held_command, params_from_command
from impctl.protocol.dbc import AXES
from impctl.reference.command import ImpedanceCommand
from impctl.reference.impedance import saturate_torque
from impctl.reference.locallaw import LocalModel, correction, local_coefficients
from impctl.reference.params import DEFAULT_ARM, ArmParams


class GoldenLaw:
    """A closed-loop controller (``reference.closedloop.Controller``) that runs the golden
    integer model of the axis firmware: encoder counts of q, the count change since the last
    tick, the command as its parameter set, each axis's DAC counts, back to N·m (N)."""

    def __init__(self, rate_hz: int, arm: ArmParams = DEFAULT_ARM) -> None:
        self.c = golden.AxisConstants(rate_hz=rate_hz)
        self.arm = arm
        self._last: tuple[int, int, int] | None = None
        self._prev = [0, 0, 0]

    def torque(self, t: float, command: ImpedanceCommand, q: np.ndarray,
               qd: np.ndarray) -> np.ndarray:
        del t, qd  # the firmware differences its own encoder
        counts = to_counts(q)
        last = counts if self._last is None else self._last
        self._last = counts
        params = params_from_command(command, rate_hz=self.c.rate_hz)  # its build's limits
        out = []
        for n in AXES:
            dq = golden.s16(counts[n - 1] - last[n - 1])
            inp = golden.TickInputs(counts[0], counts[1], counts[2], dq, self._prev[n - 1])
            self._prev[n - 1] = golden.tick(n, inp, params, self.c).counts
            out.append(self._prev[n - 1] * self.arm.torque_limits[n - 1] / DAC_ZERO)
        return np.array(out)


# -- twins of a rig with the fast local loop ---------------------------------------------------
# Each axis's period as the rig's boards ran it (Rig.local_events): encoder samples, the local
# loop's corrections and the full law's write, each in the plant's slice where it happened.
# A twin replays that sequence on its own plant, forming each write from what it sampled:
# the golden twin by the golden model (the rig, to the bit), the float twin by the float
# two-rate law (reference.locallaw's coefficients), both from the rig's state at period 0.


class _GoldenAxes:
    """The golden model of the three axes' full law and local loop."""

    def __init__(self, rate_hz: int, local_n: int, state0: dict, arm: ArmParams) -> None:
        self.c = golden.AxisConstants(rate_hz=rate_hz, local_n=local_n)
        self.arm = arm
        self.base, self.limits, self.prev, self.q_prev, self.last = {}, {}, {}, {}, {}
        for n in AXES:
            st = state0.get(n, {})
            self.base[n] = golden.LocalBase(st.get("l_base", 0), st.get("l_q", 0) & 0xFFFF,
                                            st.get("l_dq", 0), st.get("l_kc", 0),
                                            st.get("l_bc", 0), st.get("l_age", 0))
            self.limits[n] = golden.ParamSet(rate_limit=st.get("l_rl", 0),
                                             torque_limit=st.get("l_tl", 0))
            self.prev[n] = st.get("prev_counts", 0)
            self.q_prev[n] = st.get("l_prev", 0) & 0xFFFF
            self.last[n] = st.get("last_pos", 0) & 0xFFFF
        self.s0: dict[int, int] = {}

    def torque(self, n: int, counts: int) -> float:
        return counts * self.arm.torque_limits[n - 1] / DAC_ZERO

    def sample(self, n: int, k: int, q: np.ndarray) -> float | None:
        """The axis's k-th sample of the tick: its correction's torque (None: no loop)."""
        count = to_counts(q)[n - 1]
        if k == 0:
            self.s0[n] = count
        if not self.c.local_n:
            self.q_prev[n] = count
            return None
        b = self.base[n]
        b.age = min(255, b.age + 1)
        out = golden.correction(b, count, self.q_prev[n], self.prev[n], self.limits[n], self.c)
        self.q_prev[n], self.prev[n] = count, out
        return self.torque(n, out)

    def full(self, n: int, command: ImpedanceCommand) -> float:
        """The axis's full-law write, and the base it leaves the loop."""
        params = params_from_command(command, rate_hz=self.c.rate_hz)
        th, ph, rho = (self.s0[m] for m in AXES)
        dq = golden.s16(self.s0[n] - self.last[n])
        t = golden.tick(n, golden.TickInputs(th, ph, rho, dq, self.prev[n]), params, self.c)
        self.base[n] = golden.LocalBase(t.base, self.s0[n], dq, t.kc, t.bc, 0)
        self.limits[n] = params
        self.last[n], self.prev[n] = self.s0[n], t.counts
        return self.torque(n, t.counts)


FIRMWARE_TERMS = ("stiffness", "damping")
"""The local model's terms the firmware's loop carries (local.asm: the valley and the damping;
no hill term yet)."""


class _FloatAxes:
    """The float two-rate law: the full law's torque from the tick's sample (its rates the
    sample's difference over the period), and each correction by the law's own local
    derivative (reference.locallaw.local_coefficients), its rate over the fixed window. The
    law runs on each command as the boards hold it (codec.held_command: the values the wire
    carries), so that what the twin differs by is the boards' arithmetic, not the command's
    quantisation (``impctl accuracy`` compares the float law at the set's values too)."""

    def __init__(self, period_s: float, local_n: int, command0: ImpedanceCommand,
                 q_start: np.ndarray, arm: ArmParams, rate_hz: int) -> None:
        """The loop starts as the boards' does after boot (the arm held still): on the base
        the law forms at the start pose with no motion."""
        self.dt, self.n, self.arm, self.rate_hz = period_s, local_n, arm, rate_hz
        self._held: dict[int, tuple[ImpedanceCommand, ImpedanceCommand]] = {}
        self.q0 = np.array(q_start, float)
        self.q_last: np.ndarray | None = self.q0.copy()
        self.q_prev = {n: float(self.q0[n - 1]) for n in AXES}
        self.base = LocalModel(np.zeros(3), self.q0.copy(), np.zeros(3), np.zeros(3),
                               np.zeros(3))
        """Each axis's base, as its own full-law write installed it."""
        self.formed: tuple | None = None
        for n in AXES:
            self.full(n, command0)
        self.formed = None

    def begin_period(self) -> None:
        self.formed = None

    def sample(self, n: int, k: int, q: np.ndarray) -> float | None:
        i = n - 1
        if k == 0:  # the tick's sample (every axis samples the same instant, the edge)
            self.q0 = q.copy()
        prev = self.q_prev.get(n, q[i])
        self.q_prev[n] = q[i]
        if not self.n:
            return None
        qd_w = np.zeros(3)
        qd_w[i] = (q[i] - prev) / (self.dt / self.n)
        tau = correction(self.base, q, qd_w)[i]
        lim = self.arm.torque_limits[i]
        return float(min(lim, max(-lim, tau)))

    def held(self, command: ImpedanceCommand) -> ImpedanceCommand:
        """``command`` at the values the boards hold (each command decoded once)."""
        sent, held = self._held.get(id(command), (None, None))
        if sent is not command:
            held = held_command(command, self.rate_hz)
            self._held[id(command)] = (command, held)
        return held

    def full(self, n: int, command: ImpedanceCommand) -> float:
        if self.formed is None:  # once a period, from the tick's sample
            command = self.held(command)
            qd = (self.q0 - self.q_last) / self.dt if self.q_last is not None else np.zeros(3)
            tau = saturate_torque(command.impedance(self.arm).torque(self.q0, qd), self.arm)
            self.formed = (tau, *local_coefficients(command, self.q0, self.arm, FIRMWARE_TERMS),
                           qd)
        tau, kappa, beta, qd = self.formed
        i, b = n - 1, self.base
        b.tau[i], b.stiffness[i], b.damping[i], b.q[i], b.qd[i] = \
            tau[i], kappa[i], beta[i], self.q0[i], qd[i]
        return float(tau[i])

    def end_of_period(self) -> None:
        self.q_last = self.q0.copy()


def replay(sc, rig, commands, tau0: np.ndarray, law: str, arm: ArmParams = DEFAULT_ARM):
    """A twin of ``rig``'s run (a ``closedloop.Trajectory``): ``law`` "golden" or "float", on
    its own plant, each period replaying the rig's samples and writes (Rig.local_events) in
    the rig's slices; ``commands`` the command each tick held (scenario_runner's ``held``)."""
    from impctl.reference.closedloop import CommandSchedule, Trajectory
    from impctl.reference.plant import Plant, joints_for

    ticks = len(commands)
    events = rig.local_events(ticks)
    grid = rig.slice_grid()
    plant = Plant(arm=arm, wall=sc.wall, q=joints_for(sc.start, arm))
    period_s = 1.0 / rig.period_hz
    schedule = CommandSchedule(sc, rig.period_hz, commands)
    axes = (_GoldenAxes(rig.rate_hz, rig.fw.local_n, rig.state0, arm) if law == "golden"
            else _FloatAxes(period_s, rig.fw.local_n, CommandSchedule(sc, rig.period_hz,
                                                                      commands).at(0)[0],
                            plant.q, arm, rig.rate_hz))
    held = np.array(tau0, float)
    traj = Trajectory()
    for p in range(ticks):
        command, inv = schedule.at(p)
        traj.record(p * period_s, plant, held.copy(), inv, arm)
        if isinstance(axes, _FloatAxes):
            axes.begin_period()
        pending: dict[int, list[tuple[int, float]]] = {}
        queue = {n: list(events[p][n]) for n in AXES}
        for s, (_, dur) in enumerate(grid):
            for n in AXES:  # what each axis did in this slice, in its order
                while queue[n] and queue[n][0][2] == s:
                    kind, k, _ = queue[n].pop(0)
                    if kind == "write" and k == -1:
                        tau = axes.full(n, command)
                    elif kind == "sample":
                        tau = axes.sample(n, k, plant.q)
                        if not (queue[n] and queue[n][0][:2] == ("write", k)):
                            continue  # a sample alone (no loop)
                        _, _, at = queue[n].pop(0)  # its correction: written by the ISR
                        if tau is None:
                            continue
                        pending.setdefault(at, []).append((n, tau))
                        continue
                    else:
                        continue
                    pending.setdefault(s, []).append((n, tau))
            plant.advance(held, dur)
            for n, tau in pending.pop(s, []):
                held[n - 1] = tau
        if isinstance(axes, _FloatAxes):
            axes.end_of_period()
    return traj
