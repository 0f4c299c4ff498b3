"""The float law as a multi-rate controller: the force field refreshed at a fraction of the rate.

A design for a controller too slow to form the whole law every tick (issue 10: the 2 MHz
axes at 100 Hz): the **force field** — every end-point component but the damping (the
stiffness valley, the hills, the commanded force) — is formed from the joint state sampled
at every ``every``-th tick and takes effect ``late`` ticks after that sample, held until the
next one arrives; the **damping**, the projection onto the Jacobian's columns and the gravity
compensation are formed every tick from that tick's state. With ``every=1, late=0`` it is the
plain law (``Impedance.torque``, to float rounding: the damping is added after the field). In
the first ``late`` ticks no field has arrived yet: the arm has damping and gravity support
only, as a controller whose first field is still being formed.

Run it on the float plant with ``closedloop.run_float(..., controller=FieldEvery(2, 1))``:
what the design would render, before any firmware is written for it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import spherical
from .command import ImpedanceCommand
from .impedance import Damping, GravityCompensation
from .params import DEFAULT_ARM, ArmParams

Array = np.ndarray


@dataclass
class FieldEvery:
    """The law with its force field from every ``every``-th tick's state, ``late`` ticks late
    (a new controller per run: it counts the ticks it is called for)."""

    every: int = 2
    late: int = 1
    arm: ArmParams = DEFAULT_ARM
    _tick: int = field(default=0, init=False, repr=False)
    _due: deque = field(default_factory=deque, init=False, repr=False)
    _held: Array = field(default_factory=lambda: np.zeros(3), init=False, repr=False)

    def __post_init__(self) -> None:
        if self.every < 1 or self.late < 0:
            raise ValueError(f"FieldEvery: every ≥ 1 and late ≥ 0 ticks, got every="
                             f"{self.every}, late={self.late}")

    def torque(self, t: float, command: ImpedanceCommand, q: Array, qd: Array) -> Array:
        imp = command.impedance(self.arm)
        x = spherical.forward(q, imp.arm)
        jac = spherical.jacobian(q, imp.arm)
        v = jac @ qd
        if self._tick % self.every == 0:
            f = np.zeros(3)
            for c in imp.components:
                if not isinstance(c, Damping | GravityCompensation):
                    f = f + c.force(x, v)
            self._due.append((self._tick + self.late, f))
        while self._due and self._due[0][0] <= self._tick:
            self._held = self._due.popleft()[1]
        self._tick += 1
        total = self._held.copy()
        for c in imp.components:
            if isinstance(c, Damping):
                total = total + c.force(x, v)
        tau = jac.T @ total
        for c in imp.components:
            if isinstance(c, GravityCompensation):
                tau = tau + c.torque(q, qd)
        return tau
