"""Closed-loop experiments and their reports."""

from __future__ import annotations

import csv
import functools
import json
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from impctl.firmware.build import user_firmware
from impctl.protocol.codec import held_command
from impctl.protocol.limits import DEFAULT_RATE_HZ
from impctl.reference import closedloop, scenarios

from ..bus.buses import open_bus
from ..bus.recorder import HEADER, Recorder, stop_on_signals, trajectory_row
from .twins import GoldenLaw, replay


@dataclass(frozen=True)
class RunOptions:
    """One run of a scenario: what :func:`run` and :func:`compare` need (the CLI's ``run``
    flags, in physical units)."""

    scenario: str
    seed: int = 0
    rate: int = DEFAULT_RATE_HZ
    engine: str = "rig"
    duration: float | None = None
    stiffness: np.ndarray | None = None
    """3×3 stiffness, N/m (None: the scenario's)."""
    damping: float | None = None
    """Isotropic damping, N·s/m (None: the scenario's)."""
    error_limit: float | None = None
    """The error clamp, m (None: the scenario's): a stiff K may pull only so hard."""
    out: str | None = None
    interface: str | None = None
    channel: str | None = None
    vcd: str | None = None
    vcd_from: float = 0.0
    vcd_to: float | None = None
    firmware: str | None = None
    """A user's own axis firmware source for the rig (None: the project's)."""
    exact: bool = False
    """Frames delivered at their very end on the wire (``Rig.exact``)."""

    @classmethod
    def of(cls, ns: object) -> RunOptions:
        """The options an object with the same attribute names carries (argparse's)."""
        return cls(**{f.name: getattr(ns, f.name) for f in fields(cls) if hasattr(ns, f.name)})


def run(args: RunOptions) -> dict:
    """Run ``args.scenario`` on the rig (three emulated axis boards, the CAN bus and the
    plant, with the float twin beside it) or on the float twin alone, summarise it, and write
    the run's files into ``args.out`` if given."""
    sc = with_impedance(scenarios.SCENARIOS[args.scenario](seed=args.seed),
                        args.stiffness, args.damping, int(args.rate), args.error_limit)
    out = Path(args.out) if args.out else None
    extra: dict = {}
    twin_traj = None
    rig = None
    if args.engine == "rig":
        from impctl.host.rig.scenario_runner import run_rig

        fw = user_firmware(args.firmware, int(args.rate)) if args.firmware else None
        mirror = open_bus(args.interface, args.channel) if args.interface else None
        rec = Recorder(out) if out is not None else None
        vcd = args.vcd
        scope: dict = {}
        on_rig = None
        if vcd or out is not None:
            on_rig = functools.partial(_record, scope, args.vcd_from, args.vcd_to)
        try:
            with stop_on_signals() as sig:
                r = run_rig(sc, rate_hz=int(args.rate), duration_s=args.duration,
                            mirror=mirror, progress=progress_bar(f"impctl run {sc.name}"),
                            on_period=rec.period if rec else None,
                            stop=lambda: sig["signal"] is not None, on_rig=on_rig,
                            firmware=fw, exact=args.exact)
        finally:
            if mirror is not None:
                mirror.shutdown()
            if rec is not None:
                rec.close()
        waves = scope.get("waves")
        if waves is not None:
            waves.stop()
            if vcd:
                logic, full = waves.write_vcd(Path(vcd))  # the one-bit signals; all of them
                extra["vcd"], extra["vcd_full"] = str(logic), str(full)
        interrupted = sig["signal"]
        traj, rig = r.traj, r.rig
        # The twin sees what the boards see: encoder differences for rates, each axis's new
        # torque taking effect when the rig's plant took it up (the slice after the write), and
        # each command from the tick the axes held it (they accept commands between ticks).
        # They run on the boards' period (a whole number of T-states, Rig.period_hz) and
        # integrate the plant on the rig's slices, or they drift from the rig.
        latency = rig.dac_latency(len(traj.t))
        if rig.fw.local_n:  # every write of the local loop too, in its order (twins.replay)
            twin = replay(sc, rig, r.held, traj.tau[0], "float")
            gold = replay(sc, rig, r.held, traj.tau[0], "golden")
        else:
            same = dict(rate_hz=rig.period_hz, duration_s=len(traj.t) / rig.period_hz,
                        latency=latency, differenced_rates=True,
                        tau0=traj.tau[0], grid=rig.slice_grid())
            # the float law on each command as the boards hold it (twins._FloatAxes)
            held = [None if c is None else held_command(c, int(args.rate)) for c in r.held]
            twin = closedloop.run_float(sc, **same, commands=held)
            # ... and the golden integer law on the same plant: the rig, to the bit
            gold = closedloop.run_float(sc, **same, commands=r.held,
                                        controller=GoldenLaw(int(args.rate)))
        dev = np.linalg.norm(np.array(traj.x) - np.array(twin.x), axis=1)
        twin_traj = twin
        dev_golden = np.linalg.norm(np.array(traj.x) - np.array(gold.x), axis=1)
        boards = rig.boards.values()
        extra = {
            "firmware": args.firmware or "axis",
            "max_deviation_from_float_m": float(dev.max()),
            "max_deviation_from_golden_m": float(dev_golden.max()),
            "bus_load": rig.bus.busy_t / rig.t,
            "bitrate": rig.bitrate,
            "frames": len(rig.bus.frames),
            "exact": bool(args.exact),
            "late_deliveries": rig.bus.late_deliveries,
            "late_t_max": rig.bus.late_t_max,
            "overruns": sum(b.overruns for b in boards),
            "rx_lost": sum(b.can.lost for b in boards),
            "twin_latency": {"min": float(latency.min()), "max": float(latency.max())},
            "cycles": rig_cycles(rig),
            "interrupted": interrupted,
            **extra,
        }
    else:
        traj = closedloop.run_float(sc, rate_hz=args.rate, duration_s=args.duration)
    s = closedloop.summarize(sc, traj)
    report = {
        "scenario": sc.name,
        "engine": args.engine,
        "rate_hz": args.rate,
        "duration_s": len(traj.t) / args.rate,
        "seed": args.seed,
        "final_error_m": s.final_error_m,
        "min_clearance_m": None if np.isinf(s.min_clearance_m) else s.min_clearance_m,
        "collisions": s.collisions,
        "time_to_target_s": s.time_to_target_s,
        "peak_speed_mps": peak_speed(traj),
    }
    if sc.wall is not None:
        report.update(
            contact_force_n=s.contact_force_n,
            expected_force_n=s.expected_force_n,
            force_error=s.force_error,
        )
        if twin_traj is not None:  # what the float law presses on the same plant and wall
            f = closedloop.summarize(sc, twin_traj).contact_force_n
            report.update(float_contact_force_n=f,
                          force_error_vs_float=abs(s.contact_force_n - f) / max(abs(f), 1e-9))
    report.update(extra)
    if out is not None:
        report["files"] = write_outputs(out, sc, traj, rig, report, scope.get("waves"))
    return report


def _record(scope: dict, from_s: float, to_s: float | None, rig) -> None:
    """Put a waveform recorder on ``rig`` for the window ``from_s``..``to_s`` (s from
    power-on), into ``scope["waves"]``."""
    from impctl.emulator.waves import Waves

    to_t = None if to_s is None else round(to_s * rig.clock_hz)
    scope["waves"] = Waves(rig, round(from_s * rig.clock_hz), to_t)


def with_impedance(sc: scenarios.Scenario, k: np.ndarray | None, b: float | None,
                   rate_hz: int, error_limit: float | None = None) -> scenarios.Scenario:
    """``sc`` with stiffness ``k`` (3×3, N/m), isotropic damping ``b`` (N·s/m) and the error
    clamp ``error_limit`` (m) where given, validated as the firmware built for ``rate_hz``
    accepts commands (CommandError naming the limit otherwise)."""
    from dataclasses import replace

    from impctl.protocol.codec import validate
    from impctl.reference.command import isotropic

    cmd = sc.command
    if k is not None:
        cmd = replace(cmd, k=np.asarray(k, float))
    if b is not None:
        cmd = replace(cmd, b=isotropic(b))
    if error_limit is not None:
        cmd = replace(cmd, error_limit=float(error_limit))
    if cmd is not sc.command:
        validate(cmd, rate_hz)
    return replace(sc, command=cmd)


def compare(args: RunOptions) -> dict:
    """figure3 and contact, each with the impedance controller (on ``args.engine``) and with
    the conventional one (IK of a straight-line path + joint PD, float, same plant, same
    rate and latency), side by side."""
    from impctl.reference.conventional import JointPD

    sides: dict[str, dict] = {"impedance": {}, "conventional": {}}
    for name in ("figure3", "contact"):
        imp = run(replace(args, scenario=name, out=None))
        sc = scenarios.SCENARIOS[name](seed=args.seed)
        latency = imp.get("twin_latency", {}).get("max", 0.5)
        traj = closedloop.run_float(sc, rate_hz=args.rate, duration_s=args.duration,
                                    latency=latency, differenced_rates=True,
                                    controller=JointPD())
        s = closedloop.summarize(sc, traj)
        conv = {"scenario": name, "engine": "float", "final_error_m": s.final_error_m,
                "min_clearance_m": None if np.isinf(s.min_clearance_m) else s.min_clearance_m,
                "collisions": s.collisions, "time_to_target_s": s.time_to_target_s,
                "peak_speed_mps": peak_speed(traj)}
        if sc.wall is not None:
            conv.update(contact_force_n=s.contact_force_n, expected_force_n=s.expected_force_n,
                        force_error=s.force_error)
        sides["impedance"][name] = imp
        sides["conventional"][name] = conv
    for side in sides.values():
        side["collisions"] = side["figure3"]["collisions"]
        side["min_clearance_m"] = side["figure3"]["min_clearance_m"]
        side["contact_force_n"] = side["contact"]["contact_force_n"]
        side["expected_force_n"] = side["contact"]["expected_force_n"]
    report = {"scenario": "compare", "engine": args.engine, "rate_hz": args.rate,
              "seed": args.seed, **sides}
    imp_fig3 = sides["impedance"]["figure3"]
    if "bus_load" in imp_fig3:
        report["bus_load"] = imp_fig3["bus_load"]
        report["cycles"] = imp_fig3["cycles"]
    return report


def format_compare(r: dict) -> str:
    imp, conv = r["impedance"], r["conventional"]

    def mm(v):
        return "-" if v is None else f"{v * 1000:.1f} mm"

    rows = [("figure3 collisions (ticks)", imp["collisions"], conv["collisions"]),
            ("figure3 min clearance", mm(imp["min_clearance_m"]), mm(conv["min_clearance_m"])),
            ("figure3 final error", mm(imp["figure3"]["final_error_m"]),
             mm(conv["figure3"]["final_error_m"])),
            ("contact force", f"{imp['contact_force_n']:.2f} N",
             f"{conv['contact_force_n']:.2f} N"),
            ("K·penetration", f"{imp['expected_force_n']:.2f} N",
             f"{conv['expected_force_n']:.2f} N")]
    lines = [f"impctl run compare ({r['engine']} vs conventional float, {r['rate_hz']:g} Hz, "
             f"seed {r['seed']})",
             f"  {'':28s}{'impedance':>14s}{'IK + joint PD':>16s}"]
    lines += [f"  {name:28s}{a!s:>14s}{b!s:>16s}" for name, a, b in rows]
    return "\n".join(lines)


def peak_speed(traj: closedloop.Trajectory) -> float:
    """The largest end-point speed between samples, m/s."""
    x, t = np.array(traj.x), np.array(traj.t)
    if len(t) < 2:
        return 0.0
    return float(np.max(np.linalg.norm(np.diff(x, axis=0), axis=1) / np.diff(t)))


def rig_cycles(rig) -> dict:
    """The cycle report of a run: busy T-states per tick of each board, from its tick records."""
    from ..bus.bringup import busy_summary

    axes = []
    for node, board in rig.boards.items():
        busy = [t.busy_t for t in board.ticks if t.busy_t is not None]
        axes.append({"axis": node, "ticks": len(busy), "busy_t": busy_summary(busy),
                     "utilization": max(busy, default=0) / rig.budget_t,
                     "overruns": board.overruns})
    return {"clock_hz": rig.clock_hz, "rate_hz": rig.rate_hz, "budget_t": rig.budget_t,
            "axes": axes}


def write_outputs(out: Path, sc, traj: closedloop.Trajectory, rig, report: dict,
                  waves=None) -> list[str]:
    """trajectory.csv, and for the rig bus.log (candump), cycles.json and timeline.png (the
    longest tick the waveforms hold); figure3.png for the figure-3 scenario; report.json
    last."""
    from ..reports import figures, timeline

    out.mkdir(parents=True, exist_ok=True)
    files = [out / "trajectory.csv"]
    if rig is None:  # the rig's run streamed its trajectory and bus log as it went
        write_trajectory(files[0], traj)
    else:
        (out / "cycles.json").write_text(json.dumps(report["cycles"], indent=2) + "\n")
        files += [out / "bus.log", out / "cycles.json"]
        tick = None if waves is None else timeline.longest_tick(
            rig.boards, waves.t_from, waves.t_to if waves.t_to is not None else rig.t)
        if tick is not None:
            edge, node = tick
            view = timeline.tick_view(
                waves, edge, f"impctl run {sc.name}: the longest tick (axis {node}, "
                f"edge at {edge / rig.clock_hz:.3f} s)")
            files.append(timeline.plot([view], out / "timeline.png", rig.clock_hz))
    if sc.invader is not None:
        files.append(figures.figure3_plot(traj, sc, out / "figure3.png"))
    if report.get("vcd"):
        files += [Path(report["vcd"]), Path(report["vcd_full"])]
    files.append(out / "report.json")
    names = [str(f) for f in files]
    (out / "report.json").write_text(json.dumps({**report, "files": names}, indent=2) + "\n")
    return names


def progress_bar(label: str):
    """A tqdm bar on stderr (items done, rate, time left) fed as ``show(done, total)``; None,
    and so silent, when stderr is not a terminal."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar: dict = {}

    def show(done: int, total: int) -> None:
        if "t" not in bar:
            bar["t"] = tqdm(total=total, desc=label, leave=True)
        bar["t"].update(done - bar["t"].n)
        if done >= total:
            bar["t"].close()

    return show


def write_trajectory(path: Path, traj: closedloop.Trajectory) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        for t, q, x, tau, inv in zip(traj.t, traj.q, traj.x, traj.tau, traj.invader,
                                     strict=True):
            w.writerow(trajectory_row(t, q, x, tau, inv))


def format_report(r: dict) -> str:
    lines = [f"impctl run {r['scenario']} ({r['engine']}, {r['rate_hz']:g} Hz, "
             f"{r['duration_s']:.2f} s, seed {r['seed']})"]
    lines.append(f"  final error        {r['final_error_m'] * 1000:9.3f} mm")
    if r.get("min_clearance_m") is not None:
        lines.append(f"  min clearance      {r['min_clearance_m'] * 1000:9.1f} mm")
        lines.append(f"  collisions         {r['collisions']:9d} ticks")
    if r.get("time_to_target_s") is not None:
        lines.append(f"  time to target     {r['time_to_target_s']:9.3f} s (within 5 mm)")
    lines.append(f"  peak speed         {r['peak_speed_mps']:9.3f} m/s")
    if "bus_load" in r:
        lines.append(f"  vs float twin      {r['max_deviation_from_float_m'] * 1000:9.2f} mm max")
        if "max_deviation_from_golden_m" in r:
            gold = r["max_deviation_from_golden_m"] * 1000
            same = ": the same trajectory, bit for bit" if gold == 0 else ""
            lines.append(f"  vs golden twin     {gold:9.2g} mm max  (integer law off the "
                         f"boards{same})")
        lines.append(f"  bus load           {r['bus_load'] * 100:9.2f} % of {r['bitrate'] / 1e6:g}"
                     f" Mbit/s ({r['frames']} frames, {r['rx_lost']} lost)")
        if r.get("exact"):
            lines.append(f"  late deliveries    {r['late_deliveries']:9d} (--exact: every frame at"
                         " its end on the wire)")
        elif "late_deliveries" in r:
            lines.append(f"  late deliveries    {r['late_deliveries']:9d} (a board past the frame's"
                         f" end, by up to {r['late_t_max']} T: the lockstep's slices)")
        cy = r["cycles"]
        lines.append(f"  busy T per tick    budget {cy['budget_t']} T at {cy['rate_hz']} Hz")
        for a in cy["axes"]:
            b = a["busy_t"]
            lines.append(f"    axis {a['axis']}: median {b['median']:6d}  max {b['max']:6d}  "
                         f"({100 * a['utilization']:.1f} %), {a['overruns']} overruns")
    if "contact_force_n" in r:
        lines.append(f"  contact force      {r['contact_force_n']:9.3f} N")
        lines.append(f"  K·penetration      {r['expected_force_n']:9.3f} N")
        lines.append(f"  relative error     {r['force_error'] * 100:9.2f} %")
        if "float_contact_force_n" in r:
            lines.append(f"  the float law's    {r['float_contact_force_n']:9.3f} N  (the rig "
                         f"{r['force_error_vs_float'] * 100:.2f} % from it; the wall's own "
                         f"stiffness is in series with K)")
    if r.get("interrupted"):
        lines.append(f"  interrupted by {r['interrupted']} after {r['duration_s']:.2f} s")
    for f in r.get("files", []) or ([r["vcd"], r["vcd_full"]] if r.get("vcd") else []):
        lines.append(f"  wrote {f}")
    return "\n".join(lines)
