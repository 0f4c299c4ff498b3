"""The "invader": an object that wanders through the workspace in an unpredicted way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Invader:
    """A sphere of ``radius`` m moving from ``start`` to ``end`` over ``crossing_s`` seconds,
    with a smooth seeded wobble (a sum of three sinusoids per axis) on top, then staying at the
    end. The wobble keeps its path unpredictable to a planner while remaining reproducible."""

    start: Array
    end: Array
    crossing_s: float
    radius: float = 0.05
    wobble_m: float = 0.04
    seed: int = 0

    def _wobble(self, t: float) -> Array:
        rng = np.random.default_rng(self.seed)
        freq = rng.uniform(0.3, 1.2, size=(3, 3))
        phase = rng.uniform(0.0, 2 * np.pi, size=(3, 3))
        w = np.sin(2 * np.pi * freq * t + phase) - np.sin(phase)
        # The wobble stays in the vertical x–z plane the paper's Figure 3 shows.
        return self.wobble_m / 3.0 * w.sum(axis=1) * np.array([1.0, 0.0, 1.0])

    def position(self, t: float) -> Array:
        s = min(max(t / self.crossing_s, 0.0), 1.0)
        smooth = s * s * (3 - 2 * s)
        start, end = np.asarray(self.start, float), np.asarray(self.end, float)
        base = start + smooth * (end - start)
        return base + self._wobble(min(t, self.crossing_s))
