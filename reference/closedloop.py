"""The float closed loop: the float law driving the float plant (the float twin of the rig).

Each control period (1/rate s) the law samples (q, q̇), computes τ = Jᵀ ΣF + g(q), saturates it
and holds it while the plant integrates. The supervisor senses the invader every
1/sense_rate s and moves the obstacle hill over the sensed position.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from . import spherical
from .command import ImpedanceCommand
from .impedance import saturate_torque
from .params import DEFAULT_ARM, ArmParams
from .plant import Plant, joints_for
from .scenarios import Scenario

Array = np.ndarray


class Controller(Protocol):
    def torque(self, t: float, command: ImpedanceCommand, q: Array, qd: Array) -> Array: ...


@dataclass
class Trajectory:
    """Samples of a closed-loop run, one row per control tick."""

    t: list[float] = field(default_factory=list)
    q: list[Array] = field(default_factory=list)
    qd: list[Array] = field(default_factory=list)
    x: list[Array] = field(default_factory=list)
    tau: list[Array] = field(default_factory=list)
    invader: list[Array | None] = field(default_factory=list)
    contact_force: list[Array] = field(default_factory=list)

    def record(self, t: float, plant: Plant, tau: Array, invader: Array | None,
               arm: ArmParams = DEFAULT_ARM) -> None:
        """One row: the plant's state at time ``t``, the torques acting and the invader (the
        float loop and the rig's scenario runner record alike)."""
        self.t.append(t)
        self.q.append(plant.q.copy())
        self.qd.append(plant.qd.copy())
        self.x.append(spherical.forward(plant.q, arm))
        self.tau.append(tau)
        self.invader.append(invader)
        self.contact_force.append(plant.external_force(plant.q, plant.qd))

    def arrays(self) -> dict[str, Array]:
        return {
            "t": np.array(self.t),
            "q": np.array(self.q),
            "qd": np.array(self.qd),
            "x": np.array(self.x),
            "tau": np.array(self.tau),
            "contact_force": np.array(self.contact_force),
        }


def clearance(scenario: Scenario, x: Array, invader_pos: Array | None) -> float:
    """Surface-to-surface distance between effector and invader, m (inf without an invader)."""
    if invader_pos is None or scenario.invader is None:
        return float("inf")
    gap = float(np.linalg.norm(x - invader_pos))
    return gap - scenario.invader.radius - scenario.effector_radius


@dataclass(frozen=True)
class Summary:
    """Figures of merit of a run."""

    final_error_m: float
    min_clearance_m: float
    collisions: int
    time_to_target_s: float | None
    contact_force_n: float
    expected_force_n: float

    @property
    def force_error(self) -> float:
        if self.expected_force_n == 0.0:
            return 0.0
        return abs(self.contact_force_n - self.expected_force_n) / self.expected_force_n


def summarize(scenario: Scenario, traj: Trajectory, tolerance_m: float = 0.005) -> Summary:
    """Final error, clearance, collisions (ticks in contact with the invader), contact force."""
    xs = np.array(traj.x)
    x0 = scenario.equilibrium_at(traj.t[-1])
    err = np.linalg.norm(xs - x0, axis=1)
    clear = [clearance(scenario, x, inv) for x, inv in zip(xs, traj.invader, strict=True)]
    collisions = int(sum(1 for c in clear if c < 0.0))
    t_target = None
    if scenario.wall is None:
        last_move = max((when for when, _ in scenario.moves), default=0.0)
        outside = np.nonzero((err > tolerance_m) | (np.array(traj.t) < last_move))[0]
        if len(outside) == 0:
            t_target = traj.t[0]
        elif outside[-1] + 1 < len(traj.t):
            t_target = traj.t[outside[-1] + 1]
    contact_n = expected_n = 0.0
    if scenario.wall is not None:
        tail = max(1, len(traj.t) // 10)
        n = np.asarray(scenario.wall.normal, float)
        contact_n = float(np.mean([f @ n for f in traj.contact_force[-tail:]]))
        # K·penetration: the spring's pull along the normal with the end point held on the
        # wall's surface while X0 lies ``depth`` inside the wall; the wall pushes back as much.
        depth = scenario.wall.penetration(x0)
        expected_n = float(n @ np.asarray(scenario.command.k, float) @ n * depth)
    return Summary(
        final_error_m=float(err[-1]),
        min_clearance_m=float(min(clear)) if clear else float("inf"),
        collisions=collisions,
        time_to_target_s=t_target,
        contact_force_n=contact_n,
        expected_force_n=expected_n,
    )


@dataclass
class CommandSchedule:
    """The command in effect at each tick of a run: the scenario's own (its equilibrium
    moves, the hill over the invader as sensed every 1/sense_rate s) unless ``commands``
    gives one for that tick (see :func:`run_float`)."""

    scenario: Scenario
    rate_hz: float
    commands: Sequence[ImpedanceCommand | None] | None = None
    sensed: Array | None = None

    def at(self, k: int) -> tuple[ImpedanceCommand, Array | None]:
        """Tick ``k``'s command and the invader's position at its start (None: none)."""
        t = k * (1.0 / self.rate_hz)  # as the run's dt gives it, to the bit
        inv = self.scenario.invader.position(t) if self.scenario.invader is not None else None
        sense_every = max(1, round(self.rate_hz / self.scenario.sense_rate_hz))
        if inv is not None and k % sense_every == 0:
            self.sensed = inv
        command = self.scenario.command_for(t, self.sensed)
        if self.commands is not None and k < len(self.commands) and \
                self.commands[k] is not None:
            command = self.commands[k]
        return command, inv


def _advance_on(plant: Plant, tau: Array, start: float, end: float, dt: float,
                grid: Sequence[tuple[float, float]] | None) -> None:
    """Integrate ``plant`` from fraction ``start`` to ``end`` of a period of ``dt`` s with
    ``tau`` held: piece by piece where both ends are points of the ``grid`` ((end fraction,
    duration s) of each piece), else in one go."""
    if grid:
        ends = [f for f, _ in grid]
        if (start == 0.0 or start in ends) and end in ends:
            for f, d in grid:
                if start < f <= end:
                    plant.advance(tau, d)
            return
    plant.advance(tau, (end - start) * dt)


def run_float(
    scenario: Scenario,
    rate_hz: float = 200.0,
    duration_s: float | None = None,
    arm: ArmParams = DEFAULT_ARM,
    step_s: float = 0.5e-3,
    latency: float | Array = 0.0,
    differenced_rates: bool = False,
    controller: Controller | None = None,
    commands: Sequence[ImpedanceCommand | None] | None = None,
    tau0: Array | None = None,
    grid: Sequence[tuple[float, float]] | None = None,
) -> Trajectory:
    """Run the float law on the float plant for the scenario.

    ``latency`` delays each new torque as the axis boards' computation does: one fraction of
    the control period for every axis and tick, or an array (ticks × 3) of the fractions at
    which each axis's new torque takes effect in each tick (the boards' DAC write times);
    ``differenced_rates`` makes the law see q̇ as the change of q over the last period, as the
    firmware's encoder differences do. Both default to the ideal law. ``controller``
    replaces the impedance law (e.g. the conventional joint servo), same plant, same timing.
    ``commands`` gives the command in effect at each tick (as the rig's axes held them: they
    accept commands between ticks, so a new one takes effect a tick or a few after it was
    sent); None, or ticks past its end, use the scenario's own schedule. ``tau0`` is the
    torque the actuators hold when the run starts (default zero), until the first tick's
    new torque takes effect. ``grid``: the pieces the rig integrates each period in, as (the
    fraction of the period at which a piece ends, its duration in s), ascending to 1.0 (its
    slices, on which the new torques take effect): the twin then steps the plant exactly as
    the rig does, even where the period is no whole number of slices.
    """
    duration = scenario.duration_s if duration_s is None else duration_s
    plant = Plant(arm=arm, wall=scenario.wall, step_s=step_s, q=joints_for(scenario.start, arm))
    dt = 1.0 / rate_hz
    ticks = round(duration * rate_hz)
    schedule = CommandSchedule(scenario, rate_hz, commands)
    traj = Trajectory()
    tau_held = np.zeros(3) if tau0 is None else np.array(tau0, float)
    q_prev = plant.q.copy()
    ideal = np.isscalar(latency) and latency == 0.0
    for k in range(ticks):
        t = k * dt
        command, inv = schedule.at(k)
        qd_seen = plant.qd
        if differenced_rates:
            qd_seen = (plant.q - q_prev) / dt if k else np.zeros(3)
            q_prev = plant.q.copy()
        if controller is None:
            tau_raw = command.impedance(arm).torque(plant.q, qd_seen)
        else:
            tau_raw = controller.torque(t, command, plant.q, qd_seen)
        tau_new = saturate_torque(tau_raw, arm)
        lat = np.zeros(3) if ideal else np.broadcast_to(np.asarray(latency, float), (ticks, 3))[k]
        tau = tau_new if ideal else tau_held
        traj.record(t, plant, tau, inv, arm)
        if ideal:
            plant.advance(tau, dt)
        else:
            held, done = tau_held.copy(), 0.0
            for axis in np.argsort(lat, kind="stable"):
                frac = float(min(max(lat[axis], 0.0), 1.0))
                if frac > done:
                    _advance_on(plant, held, done, frac, dt, grid)
                    done = frac
                held[axis] = tau_new[axis]
            if done < 1.0:
                _advance_on(plant, held, done, 1.0, dt, grid)
            tau_held = tau_new
    return traj
