"""``impctl bench``: how fast the lockstep rig runs on each Z-80 core."""

from __future__ import annotations

import time

from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.reference.scenarios import figure3


def bench(rate_hz: int = DEFAULT_RATE_HZ, seconds: float = 1.0, cores: tuple[str, ...] = ("z80",
          "z80-python")) -> dict:
    """Run figure3 on the rig (three armed axis boards exchanging their shares of the force,
    the bus, the supervisor, the plant) for ``seconds`` of simulated time on each core; report
    simulated seconds per wall second and T-states per wall second (all three boards). At a
    rate whose firmware accepts less, figure3's stiffness and damping come inside its limits
    (``supervisor.fit_command``)."""
    from dataclasses import replace

    from .supervisor import fit_command, run_rig

    sc = figure3()
    sc = replace(sc, command=fit_command(sc.command, rate_hz))

    out: dict = {"rate_hz": rate_hz, "simulated_s": seconds, "cores": {}}
    for core in cores:
        start = time.perf_counter()
        r = run_rig(sc, rate_hz=rate_hz, duration_s=seconds, core=core)
        wall = time.perf_counter() - start
        sim = r.rig.t / r.rig.clock_hz  # boot included: it runs the same boards
        out["cores"][core] = {
            "real_time_factor": sim / wall,
            "t_states_per_s": 3 * r.rig.t / wall,
            "wall_s": wall,
            "overruns": sum(b.overruns for b in r.rig.boards.values()),
            "armed_at_end": all(not b.read_ram(r.rig.fw.image.symbols["safe"], 1)[0]
                                for b in r.rig.boards.values()),
        }
    return out
