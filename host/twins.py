"""The rig's twins: the same plant, the same DAC timing and the same commands, with the law
evaluated off the boards — by the float law (``reference``) or by the golden integer model
(:class:`GoldenLaw`). The golden twin shows that the rig is the golden law on the plant, to
the bit; the float twin shows what the 16-bit arithmetic costs against the paper's law."""

from __future__ import annotations

import numpy as np
from impctl.emulator.rig import to_counts
from impctl.firmware import golden
from impctl.firmware.hardware import DAC_ZERO
from impctl.protocol.codec import params_from_command
from impctl.protocol.dbc import AXES
from impctl.reference.command import ImpedanceCommand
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
