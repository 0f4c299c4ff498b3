"""``impctl bench``: how fast the lockstep rig runs on each Z-80 core."""

from __future__ import annotations

import time
from pathlib import Path

from impctl.firmware.build import DEFAULT_RATE_HZ, cached
from impctl.reference.scenarios import figure3


def bench(rate_hz: int = DEFAULT_RATE_HZ, seconds: float = 1.0, cores: tuple[str, ...] = ("z80",
          "z80-python"), exact: bool = False) -> dict:
    """Run figure3 on the rig (three armed axis boards exchanging their shares of the force,
    the bus, the supervisor, the plant) for ``seconds`` of simulated time on each core; report
    simulated seconds per wall second and T-states per wall second (all three boards). At a
    rate whose firmware accepts less, figure3's stiffness and damping come inside its limits
    (``supervisor.fit_command``). ``exact``: the rig's exact lockstep (``Rig.exact``), the
    reference a faster rig is held to."""
    from dataclasses import replace

    from .scenario_runner import run_rig
    from .supervisor import fit_command

    sc = figure3()
    sc = replace(sc, command=fit_command(sc.command, rate_hz))

    out: dict = {"rate_hz": rate_hz, "simulated_s": seconds, "exact": exact, "cores": {}}
    cached("axis", rate_hz)  # assembled before the clock starts: the rig is timed, not the build
    for core in cores:
        start = time.perf_counter()
        r = run_rig(sc, rate_hz=rate_hz, duration_s=seconds, core=core, exact=exact)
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
        # the cores skip halted time at almost no cost: the limit is the T-states run
        run_t = sum(b.core.t - b.core.halted_now for b in r.rig.boards.values())
        raw = raw_core_speed(core, rate_hz)
        out["cores"][core]["busy_fraction"] = run_t / (len(r.rig.boards) * r.rig.t)
        out["cores"][core]["raw_t_states_per_s"] = raw
        out["cores"][core]["ceiling_real_time_factor"] = raw * sim / run_t
    return out


def raw_core_speed(core: str, rate_hz: int = DEFAULT_RATE_HZ, t_states: int = 2_000_000) -> float:
    """T-states per wall second of ``core`` on the firmware's own arithmetic with no Python
    around it (an estimate of the rig's physical limit on that core, for this instruction
    mix): a loop in RAM that calls the axis
    firmware's ``mul16s`` and ``sin17`` on changing operands, run for ``t_states`` (the C++
    core in 50 000-T runs; z80-python, a Python core, in its own step loop)."""
    from impctl.firmware import hardware as hw
    from impctl.firmware.assembler import Assembler

    fw = cached("axis", rate_hz)
    sym = fw.image.symbols
    loop = hw.RAM_START + 0x100
    code = Assembler().assemble_text(f"""
        ORG {loop}
loop:   ld hl, (var)
        inc hl
        ld (var), hl
        ld de, 1234h
        call {sym["mul16s"]}            ; mul16s
        ld hl, (var)
        call {sym["sin17"]}             ; sin17
        jr loop
var:    DW 0
""", "raw_core_speed").binary(loop)
    if core == "z80":
        import z80

        m = z80.Z80Machine()
        m.set_memory_block(0, fw.rom)
        m.set_memory_block(loop, code)
        m.pc, m.sp = loop, hw.STACK_TOP
        done = 0
        start = time.perf_counter()
        while done < t_states:
            before = m.frame_tick
            m.ticks_to_stop = 50_000
            m.run()
            done += (m.frame_tick - before) % 100_000 or 50_000  # the frame counter wraps
        return done / (time.perf_counter() - start)
    from z80_python import Z80CPU

    mem = bytearray(0x10000)
    mem[: len(fw.rom)] = fw.rom
    mem[loop : loop + len(code)] = code
    cpu = Z80CPU(mem.__getitem__, mem.__setitem__)
    cpu.pc, cpu.sp = loop, hw.STACK_TOP
    done = 0
    step = cpu.step
    start = time.perf_counter()
    while done < t_states:
        done += step()
    return done / (time.perf_counter() - start)


def format_bench(r: dict) -> str:
    mode = ", exact lockstep" if r.get("exact") else ""
    lines = [f"the rig (three armed axis boards, bus, supervisor, plant{mode}) running figure3 "
             f"at {r['rate_hz']} Hz for {r['simulated_s']:g} s simulated"]
    for core, c in r["cores"].items():
        lines.append(f"  {core:<11} {c['real_time_factor']:6.2f}x real time  "
                     f"{c['t_states_per_s'] / 1e6:6.1f} M T-states/s  "
                     f"({c['overruns']} overruns); the core alone "
                     f"{c['raw_t_states_per_s'] / 1e6:.1f} M T-states/s on the firmware's "
                     f"arithmetic: about {c['ceiling_real_time_factor']:.1f}x for three "
                     f"boards busy {100 * c['busy_fraction']:.0f} % of the time")
    return "\n".join(lines)


def _rss_mb() -> float:
    """Resident memory of this process now, MB (Linux: /proc/self/status)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def soak(seconds: float, rate_hz: int = DEFAULT_RATE_HZ, log: Path | None = None) -> dict:
    """The live rig (``live.serve``) in lockstep, as fast as it runs, for ``seconds`` of
    simulated time on an in-process bus: resident memory after its first simulated second and
    at the end, and the length of every history it keeps (bounded: ``live.LIVE_HISTORY``)."""
    import uuid

    import can

    from . import live

    bus = can.Bus(interface="virtual", channel=f"soak-{uuid.uuid4().hex[:8]}")
    seen: dict = {}
    per_s = int(rate_hz)

    def on_tick(rig) -> None:
        k = seen["ticks"] = seen.get("ticks", 0) + 1
        if k == per_s:
            seen["rss_start_mb"] = _rss_mb()
        seen["sizes"] = {"bus_frames": len(rig.bus.frames),
                         **{f"board{n}_{name}": len(getattr(b, name))
                            for n, b in rig.boards.items()
                            for name in ("dac_history", "sent", "ticks", "faults")}}

    start = time.perf_counter()
    try:
        r = live.serve(bus, rate_hz=rate_hz, duration_s=seconds, realtime=False, log=log,
                       on_tick=on_tick)
    finally:
        bus.shutdown()
    wall = time.perf_counter() - start
    end = _rss_mb()
    return {"simulated_s": seconds, "rate_hz": rate_hz, "wall_s": wall,
            "real_time_factor": seconds / wall, "ticks": r.ticks,
            "rss_start_mb": seen.get("rss_start_mb", end), "rss_end_mb": end,
            "rss_growth_mb": end - seen.get("rss_start_mb", end),
            "history_limit": live.LIVE_HISTORY, "history_sizes": seen.get("sizes", {}),
            "overruns": r.overruns}


def format_soak(r: dict) -> str:
    return (f"impctl bench --soak {r['simulated_s']:g}: the live rig in lockstep at "
            f"{r['rate_hz']} Hz, {r['ticks']} ticks in {r['wall_s']:.0f} s "
            f"({r['real_time_factor']:.1f}× real time), {r['overruns']} overruns\n"
            f"  resident memory {r['rss_start_mb']:.1f} MB after 1 s, {r['rss_end_mb']:.1f} MB "
            f"at the end ({r['rss_growth_mb']:+.1f} MB)\n"
            f"  longest history {max(r['history_sizes'].values(), default=0)} entries "
            f"(limit {r['history_limit']})")
