"""The ``impctl`` command line."""

from __future__ import annotations

import argparse
import itertools
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from impctl.emulator import cores as _cores
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.firmware.hardware import CLOCK_HZ

from .buses import INTERFACES

CORES = list(_cores.CORES)  # the Z-80 cores a board can run on


class UsageError(Exception):
    """Bad input from the user: reported as one line naming what is wrong."""


def parse_floats(text: str, what: str, count: int | None = None) -> list[float]:
    """Comma-separated floats, with an error that names the flag."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if count is not None and len(vals) != count:
        raise UsageError(f"{what}: expected {count} values, got {len(vals)}")
    if not all(np.isfinite(vals)):
        raise UsageError(f"{what}: values must be finite, got {text!r}")
    return vals


def cmd_mobility(args: argparse.Namespace) -> int:
    from impctl.reference import mobility

    lengths = parse_floats(args.lengths, "--lengths")
    q = parse_floats(args.q, "--q", len(lengths))
    if any(v <= 0 for v in lengths):
        raise UsageError("--lengths: every link length must be > 0 m")
    if args.density <= 0:
        raise UsageError("--density: must be > 0 kg/m")
    w = mobility.planar_mobility(np.array(lengths), args.density, np.array(q))
    g = mobility.gyration(w)
    result = {
        "W": w.tolist(),
        "eigenvalues": g.eigenvalues.tolist(),
        "eigenvectors": g.eigenvectors.T.tolist(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("W (1/kg):")
        for row in w:
            print("  " + "  ".join(f"{v:+.6f}" for v in row))
        for val, vec in zip(g.eigenvalues, g.eigenvectors.T, strict=True):
            mass = 1 / val if val > 0 else float("inf")
            print(f"  λ = {val:.6f} 1/kg (apparent mass {mass:.3f} kg) along {np.round(vec, 4)}")
    return 0


def cmd_figure(args: argparse.Namespace) -> int:
    from impctl.host import figures

    out = _out_dir(args.out)
    paths = {1: figures.figure1, 2: figures.figure2}[args.number](out)
    for p in paths:
        print(p)
    return 0


def stiffness_matrix(v: list[float]) -> np.ndarray:
    """K from one value (isotropic), three (diagonal) or six (k11 k22 k33 k12 k13 k23)."""
    if len(v) == 1:
        return np.eye(3) * v[0]
    if len(v) == 3:
        return np.diag(v)
    if len(v) == 6:
        k11, k22, k33, k12, k13, k23 = v
        return np.array([[k11, k12, k13], [k12, k22, k23], [k13, k23, k33]])
    raise UsageError(f"--stiffness: one, three or six values, got {len(v)}")


def cmd_run(args: argparse.Namespace) -> int:
    from impctl.host import experiments
    from impctl.reference.scenarios import SCENARIOS

    from .faults import FAULTS, format_fault, run_fault

    if getattr(args, "vcd", None) and (args.engine != "rig" or args.scenario == "compare"
                                       or args.scenario in FAULTS):
        raise UsageError("--vcd records the rig of a scenario run (figure3, contact, free; "
                         "--engine rig)")
    if getattr(args, "vcd_to", None) is not None and args.vcd_to <= args.vcd_from:
        raise UsageError(f"--vcd-to {args.vcd_to} must be after --vcd-from {args.vcd_from}")
    fault_k = None
    if args.scenario in FAULTS and args.stiffness is not None:  # the base move's stiffness
        ks = parse_floats(args.stiffness, "--stiffness")
        if len(ks) != 1 or ks[0] < 0:
            raise UsageError("--stiffness with a fault: one isotropic value ≥ 0, N/m")
        fault_k, args.stiffness = ks[0], None
    if (args.stiffness is not None or args.damping is not None
            or args.error_limit is not None) and args.scenario not in SCENARIOS:
        raise UsageError("--damping/--error-limit apply to figure3, contact and free "
                         "(--stiffness too, and one value to a fault's base move)")
    if args.stiffness is not None:
        args.stiffness = stiffness_matrix(parse_floats(args.stiffness, "--stiffness"))
    _exact_on_rig(args)
    if args.firmware is not None:
        if args.scenario not in SCENARIOS or args.engine != "rig":
            raise UsageError("--firmware runs on the rig a scenario (figure3, contact, free; "
                             "--engine rig)")
        _user_firmware(args.firmware, args.rate)  # its assembler errors, before anything runs
    if args.out:
        _out_dir(args.out)
    if getattr(args, "vcd", None):
        _out_dir(str(Path(args.vcd).parent))
    opts = experiments.RunOptions.of(args)
    if args.scenario == "compare":
        report = experiments.compare(opts)
        text = experiments.format_compare
    elif args.scenario in FAULTS:
        from impctl.protocol.codec import CommandError

        from .faults import BASE_K

        try:
            report = run_fault(args.scenario, rate_hz=args.rate, seed=args.seed,
                               exact=args.exact,
                               stiffness=BASE_K if fault_k is None else fault_k)
        except CommandError as e:
            raise UsageError(str(e)) from None
        text = format_fault
    else:
        from impctl.protocol.codec import CommandError

        try:
            report = experiments.run(opts)
        except CommandError as e:
            raise UsageError(str(e)) from None
        text = experiments.format_report
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(text(report))
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    from impctl.firmware.assembler import AsmError
    from impctl.host import bringup

    try:
        if args.source:
            r = bringup.assemble_source(Path(args.source), _out_dir(args.out))
        else:
            r = bringup.build_outputs(_out_dir(args.out), args.firmware)
    except AsmError as e:
        print(str(e), file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        print(f"{r['firmware']}: {r['size_bytes']} bytes of ROM, {r['symbols']} symbols, "
              f"{r['routines']} routines")
        for kind, path in r["outputs"].items():
            print(f"  {kind:<5} {path}")
    return 0


def cmd_board(args: argparse.Namespace) -> int:
    from impctl.host import bringup

    r = bringup.run_board(args.ticks, args.rate, args.core, node_id=args.node,
                          clock_hz=args.clock)
    if args.json:
        r = {k: v for k, v in r.items() if k != "routine_detail"}
        print(json.dumps(r, indent=2))
    else:
        print(bringup.format_board(r))
    return 0


def _progress(label: str):
    """The progress bar of long reports and campaigns (experiments.progress_bar)."""
    from .experiments import progress_bar

    return progress_bar(f"impctl {label}")


def cmd_accuracy(args: argparse.Namespace) -> int:
    from impctl.host import fixedpoint

    r = fixedpoint.accuracy(args.samples, args.seed, rate_hz=args.rate, core=args.core,
                            progress=_progress("accuracy"), workers=args.workers,
                            scheduler=args.scheduler)
    print(json.dumps(r, indent=2) if args.json else fixedpoint.format_accuracy(r))
    return 0 if r["mismatches_vs_golden"] == 0 else 1


def _user_firmware(source: str | None, rate_hz: int):
    """``--firmware FILE.asm`` built for the rate, or None; a bad source is a usage error
    naming its file and line."""
    if source is None:
        return None
    from impctl.firmware.assembler import AsmError
    from impctl.firmware.build import user_firmware

    try:
        return user_firmware(source, rate_hz)
    except FileNotFoundError as e:
        raise UsageError(f"--firmware: {e}") from None
    except AsmError as e:
        raise UsageError("--firmware: the source does not assemble:\n" + str(e)) from None


def _exact_on_rig(args: argparse.Namespace) -> None:
    """``--exact`` is a mode of the rig: with another engine it is a usage error."""
    if args.exact and args.engine != "rig":
        raise UsageError("--exact is a mode of the rig (--engine rig)")


def cmd_cycles(args: argparse.Namespace) -> int:
    from impctl.host import fixedpoint

    for f in (args.timeline, args.vcd):
        if f:
            _out_dir(str(Path(f).parent))
    recorded: dict | None = {} if (args.timeline or args.vcd or args.profile) else None
    fw = _user_firmware(args.firmware, args.rate)
    r = fixedpoint.cycles(args.rate, args.ticks, core=args.core, recorded=recorded, fw=fw)
    if fw is not None:
        r["firmware"] = args.firmware
    if recorded and (args.timeline or args.vcd):
        r["files"] = fixedpoint.write_recorded(recorded, r, timeline=args.timeline,
                                               vcd=args.vcd)
    if args.profile:
        r["profile"] = fixedpoint.tick_profile(recorded, r)
    text = fixedpoint.format_cycles(r)
    if args.profile:
        text += "\n" + fixedpoint.format_profile(r["profile"])
    print(json.dumps(r, indent=2) if args.json else text)
    return 0


def cmd_zwidth(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from impctl.firmware import domain
    from impctl.host import zwidth

    ks = parse_floats(args.k, "--k") if args.k else zwidth.K_GRID
    bs = parse_floats(args.b, "--b") if args.b else zwidth.B_GRID
    if min(ks) < 0 or min(bs) < 0:
        raise UsageError("--k and --b: stiffness and damping are ≥ 0")
    if args.write_limits and args.engine != "rig":
        raise UsageError("--write-limits derives the acceptance limits from the rig: "
                         "use --engine rig")
    if (args.field_every != 1 or args.latency) and (args.engine != "float" or args.grid):
        raise UsageError("--field-every and --latency shape the float law of a new "
                         "measurement: use --engine float, without --grid")
    local = _local_design(args)
    k_shape = (1.0, 1.0, 1.0)
    if args.k_shape is not None:
        k_shape = tuple(parse_floats(args.k_shape, "--k-shape", 3))
        if min(k_shape) <= 0:
            raise UsageError("--k-shape: each factor must be > 0")
    cases = zwidth.CASES
    if args.cases is not None:
        cases = tuple(c.strip() for c in args.cases.split(","))
        bad = [c for c in cases if c not in zwidth.ALL_CASES]
        if bad or len(set(cases)) != len(cases):
            raise UsageError(f"--cases: choose distinct cases of {', '.join(zwidth.ALL_CASES)},"
                             f" got {args.cases!r}")
    if (args.k_shape or args.cases or args.only_rate) and (args.engine != "float" or args.grid):
        raise UsageError("--k-shape, --cases and --only-rate shape the float trials of a new "
                         "measurement: use --engine float, without --grid")
    if local is not None and args.field_every != 1:
        raise UsageError("--local: the two-rate law's full law is the whole law; drop "
                         "--field-every")
    old = zwidth.load_grid(Path(args.grid)) if args.grid else None
    r = zwidth.measure(args.rate, args.engine, ks, bs, core=args.core, workers=args.workers,
                       scheduler=args.scheduler, progress=_progress("zwidth"), trials=old,
                       field_every=args.field_every, latency=args.latency, local=local,
                       k_shape=k_shape, cases=cases, only_rate=args.only_rate)
    trials = r.pop("trials")
    r["files"] = [str(p) for p in zwidth.write(trials, _out_dir(args.out))] if args.out else []
    if args.write_limits:
        cmd = f"impctl zwidth --rate {args.rate} --engine rig --write-limits"
        previous = json.loads(domain.RENDER_LIMITS_PATH.read_text()) \
            if domain.RENDER_LIMITS_PATH.exists() else None
        table = zwidth.limits_table(r, domain.RENDER_MARGIN, cmd, trials, previous)
        domain.RENDER_LIMITS_PATH.write_text(json.dumps(table, indent=1) + "\n")
        r["files"].append(str(domain.RENDER_LIMITS_PATH))
        # the scenarios' own commands must still be accepted: say which no longer are
        r["scenarios_refused"] = zwidth.scenarios_refused(table, DEFAULT_RATE_HZ)
        for line in r["scenarios_refused"]:
            print(f"impctl zwidth: warning: the new limits refuse {line}", file=sys.stderr)
    r["trials"] = [asdict(t) for t in trials] if args.json else len(trials)
    print(json.dumps(r, indent=2) if args.json else zwidth.format_report(r))
    return 0


def _local_design(args: argparse.Namespace):
    """zwidth's two-rate design from --local and --local-*, or None; a bad flag named."""
    from impctl.reference.locallaw import TERMS, LocalDesign

    given = [f"--{n.replace('_', '-')}" for n in ("local_at", "local_write", "local_window_bits",
                                                 "local_offset_bits", "local_terms",
                                                 "local_velocity", "local_base",
                                                 "local_rate_limit")
             if getattr(args, n) is not None]
    if args.local is None and args.local_at is None:
        if given:
            raise UsageError(f"{given[0]} shapes the two-rate law: give --local N or --local-at")
        return None
    if args.engine != "float" or args.grid:
        raise UsageError("--local measures the two-rate float law: use --engine float, "
                         "without --grid")
    kw: dict = {}
    if args.local_at is not None:
        at = parse_floats(args.local_at, "--local-at")
        if args.local is not None and args.local != len(at):
            raise UsageError(f"--local {args.local} and --local-at's {len(at)} fractions differ")
        if any(not 0 <= a < 1 for a in at) or any(b <= a for a, b in itertools.pairwise(at)):
            raise UsageError(f"--local-at: fractions ascending in [0, 1), got {args.local_at!r}")
        kw["at"] = tuple(at)
    else:
        kw["at"] = tuple(k / args.local for k in range(args.local))
    if args.local_terms is not None:
        terms = tuple(t.strip() for t in args.local_terms.split(",") if t.strip())
        bad = [t for t in terms if t not in TERMS]
        if bad or not terms:
            raise UsageError(f"--local-terms: choose from {', '.join(TERMS)}, got "
                             f"{args.local_terms!r}")
        kw["terms"] = terms
    if args.local_rate_limit is not None:
        lim = parse_floats(args.local_rate_limit, "--local-rate-limit")
        if len(lim) not in (1, 3) or min(lim) <= 0:
            raise UsageError("--local-rate-limit: one value or three, each > 0 (N·m per write)")
        kw["rate_limit"] = tuple(lim * 3 if len(lim) == 1 else lim)
    for flag, name in (("local_write", "write"), ("local_window_bits", "window_bits"),
                       ("local_offset_bits", "offset_bits"), ("local_velocity", "velocity"),
                       ("local_base", "base")):
        if getattr(args, flag) is not None:
            kw[name] = getattr(args, flag)
    return LocalDesign(**kw)


def cmd_bench(args: argparse.Namespace) -> int:
    from impctl.host import bench

    if args.soak is not None:
        r = bench.soak(args.soak, args.rate, log=Path(args.log) if args.log else None)
        print(json.dumps(r, indent=2) if args.json else bench.format_soak(r))
        return 0
    r = bench.bench(args.rate, args.seconds, tuple(args.core or ("z80", "z80-python")),
                    exact=args.exact)
    print(json.dumps(r, indent=2) if args.json else bench.format_bench(r))
    return 0


def positive(kind: type, name: str, lo: float = 0.0, hi: float = float("inf")):
    """An argparse type that checks lo < value ≤ hi and names the flag in its error."""

    def conv(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number: {text!r}") from None
        if not (lo < v <= hi):
            raise argparse.ArgumentTypeError(f"{name}: {v} out of range ({lo}, {hi}]")
        return v

    return conv


def within(kind: type, name: str, lo: float, hi: float):
    """An argparse type that checks lo ≤ value ≤ hi and names the flag in its error."""

    def conv(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number: {text!r}") from None
        if not (lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"{name}: {v} out of range [{lo}, {hi}]")
        return v

    return conv


def _bus(args: argparse.Namespace):
    from .buses import open_bus

    try:
        return open_bus(args.interface, args.channel)
    except (OSError, ValueError, ImportError) as e:  # no such interface, channel or module
        raise UsageError(f"--interface {args.interface}: cannot open channel "
                         f"{args.channel or 'default'}: {e}") from None


def cmd_rig(args: argparse.Namespace) -> int:
    from . import live

    bus = _bus(args)
    try:
        r = live.serve(bus, rate_hz=args.rate, duration_s=args.duration,
                       start=np.array(parse_floats(args.start, "--start", 3)),
                       hold=not args.limp, realtime=not args.lockstep,
                       log=Path(args.log) if args.log else None,
                       echoes_own=args.interface == "udp_multicast")
    finally:
        bus.shutdown()
    out = r.as_dict()
    if args.json:
        print(json.dumps(out))
    else:
        print(f"impctl rig: {r.ticks} ticks in {r.wall_s:.2f} s wall ({r.late_ticks} late), "
              f"{r.external_frames} command frames from the bus, stopped by {r.stopped_by}")
        print("  end point " + ", ".join(f"{v:+.4f}" for v in r.x_final) + " m; commits "
              + ", ".join(f"axis {n}: {c}" for n, c in r.commits.items()))
    return 0


def cmd_send(args: argparse.Namespace) -> int:
    from impctl.protocol.codec import CommandError, validate
    from impctl.reference.command import ImpedanceCommand, isotropic
    from impctl.reference.impedance import Obstacle

    from . import live

    obstacles = []
    for text in args.obstacle or []:
        x, y, z, radius, strength = parse_floats(text, "--obstacle", 5)
        obstacles.append(Obstacle(np.array([x, y, z]), radius, strength))
    cmd = ImpedanceCommand(
        x0=np.array(parse_floats(args.target, "--target", 3)),
        k=stiffness_matrix(parse_floats(args.stiffness, "--stiffness")),
        b=isotropic(args.damping),
        error_limit=args.error_limit, obstacles=tuple(obstacles),
        force=np.array(parse_floats(args.force, "--force", 3)),
        gravity_compensation=not args.no_gravity)
    try:
        validate(cmd)
    except CommandError as e:
        raise UsageError(str(e)) from None
    bus = _bus(args)
    where = f"{args.interface}:{args.channel or 'default'}"
    try:
        result = live.send_confirmed(bus, cmd, seq=args.seq, arm=args.arm,
                                     timeout_s=args.timeout)
    except live.NoAnswer as e:
        print(f"impctl send: {e}: is a rig running on {where}?", file=sys.stderr)
        return 3
    finally:
        bus.shutdown()
    if args.json:
        print(json.dumps({"seq": result.seq, "frames": len(result.frames), "ok": result.ok,
                          "axes": {n: vars(a) for n, a in result.axes.items()}}, indent=2))
    else:
        print(f"impctl send: set {result.seq} ({len(result.frames)} frames: 10 records + "
              f"COMMIT) on {where}")
        for line in result.lines():
            print(f"  {line}")
    return result.exit_code


def cmd_monitor(args: argparse.Namespace) -> int:
    import time

    from . import live
    from .buses import receive
    from .recorder import stop_on_signals

    bus = _bus(args)
    mon = live.Monitor()
    tty = sys.stdout.isatty()
    t_end = None if args.duration is None else time.monotonic() + args.duration
    last_print = 0.0
    try:
        with stop_on_signals() as stop:  # Ctrl-C or SIGTERM ends it, as it ends impctl rig
            while stop["signal"] is None and (t_end is None or time.monotonic() < t_end):
                msg = receive(bus, 0.05, mon.dropped)
                if msg is not None:
                    mon.feed(msg)
                now = time.monotonic()
                if now - last_print >= 0.2 and mon.frames:
                    if args.jsonl:  # one JSON object per update, for other tools
                        print(json.dumps(mon.as_dict()), flush=True)
                    elif not args.json:  # one line, redrawn on a terminal, appended elsewhere
                        print("\r" + mon.line() if tty else mon.line(),
                              end="" if tty else "\n", flush=True)
                    last_print = now
    finally:
        bus.shutdown()
    if args.json:
        print(json.dumps(mon.as_dict()))
    elif tty and not args.jsonl:
        print()
    return 0


def cmd_fuzz(args: argparse.Namespace) -> int:
    from . import fuzz

    r = fuzz.fuzz(args.frames, seed=args.seed, core=args.core,
                  progress=_progress("fuzz"), workers=args.workers,
                  scheduler=args.scheduler)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"impctl fuzz: {r['frames']} frames to {r['boards']} axis board(s) (seed "
          f"{args.seed}, {r['simulated_s']:.1f} s simulated)")
    for key in ("crashes", "accepted_invalid", "pc_outside_rom", "stack_overflow",
                "mismatches_vs_golden"):
        print(f"  {key:24s}{r[key]:10d}")
    print(f"  valid sets committed    {r['valid_sets_committed']:10d} of {r['valid_sets_sent']}")
    print("  rejected: " + ", ".join(f"{k} {v}" for k, v in r["rejected"].items()))
    return 0


def _out_dir(text: str) -> Path:
    """An --out folder made now, or a one-line UsageError naming why it cannot be."""
    path = Path(text)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".impctl-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UsageError(f"--out: cannot write into {path}: {e.strerror or e}") from None
    return path


def parse_seeds(text: str) -> list[int]:
    """``0-4`` or ``0,3,7`` (or both: ``0-2,9``) as a list of seeds."""
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise UsageError(f"--seeds: {part.strip()!r} is not a seed or a range a-b") from None
        if b < a:
            raise UsageError(f"--seeds: the range {part.strip()} runs backwards")
        out.extend(range(a, b + 1))
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep

    ks = parse_floats(args.stiffness, "--stiffness") if args.stiffness else [None]
    bs = parse_floats(args.damping, "--damping") if args.damping else [None]
    if any(v is not None and v < 0 for v in ks + bs):
        raise UsageError("--stiffness and --damping: stiffness and damping are ≥ 0")
    _exact_on_rig(args)
    out = _out_dir(args.out) if args.out else None
    r = sweep.sweep(args.scenario, parse_seeds(args.seeds), ks, bs, rate_hz=args.rate,
                    engine=args.engine, duration_s=args.duration, workers=args.workers,
                    scheduler=args.scheduler, progress=_progress("sweep"), exact=args.exact)
    if out is not None:
        r["files"] = [str(p) for p in sweep.write(r, out)]
    print(json.dumps(r) if args.json else sweep.format_summary(r))
    return 0


def add_campaign_args(sp: argparse.ArgumentParser) -> None:
    """--workers and --scheduler of a campaign (host/campaign.py): the result is the same
    for any number of workers and on any scheduler."""
    sp.add_argument("--workers", type=positive(int, "--workers", 0, 256), default=None,
                    help="local processes (default: one per core); the result is the same "
                         "for any number")
    sp.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="run the work items on a Dask distributed cluster instead "
                         "(pip install 'impctl[cluster]')")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="impctl", description="Hogan's impedance controller on emulated Z-80 axis boards."
    )
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("mobility", help="end-point mobility W = J M⁻¹ Jᵀ of a planar arm of rods",
                       description="End-point mobility W = J M⁻¹ Jᵀ of a planar arm of rods, "
                                   "its eigenvalues (ascending) and eigenvectors. In --json the "
                                   "eigenvectors are rows: row i is the unit eigenvector of "
                                   "eigenvalue i (reference.mobility.gyration holds them as "
                                   "columns).")
    m.add_argument("--lengths", default="1,2,3", help="link lengths, m")
    m.add_argument("--density", type=float, default=1.0, help="linear density, kg/m")
    m.add_argument("--q", required=True, help="relative joint angles, rad")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_mobility)

    f = sub.add_parser("figure", help="reproduce one of the paper's figures as PNG")
    f.add_argument("number", type=int, choices=[1, 2])
    f.add_argument("--out", default="out", help="output folder")
    f.set_defaults(func=cmd_figure)

    b = sub.add_parser("build", help="assemble a firmware: .bin, .hex, .lst, .sym, .sym.json")
    b.add_argument("--out", default="build", help="output folder")
    b.add_argument("--firmware", default="bringup", choices=["bringup", "axis"])
    b.add_argument("--source", default=None,
                   help="assemble this .asm file instead (impctl.inc is generated beside it)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_build)

    bd = sub.add_parser("board", help="run one axis board with the bring-up firmware")
    bd.add_argument("--ticks", type=positive(int, "--ticks", 0, 10_000_000), default=1000)
    bd.add_argument("--rate", type=positive(float, "--rate", 0, 20_000), default=200.0,
                    help="control rate, Hz")
    bd.add_argument("--clock", type=positive(int, "--clock", 100_000, 50_000_000),
                    default=CLOCK_HZ, help="CPU clock, Hz (default: the board's)")
    bd.add_argument("--core", choices=CORES, default="z80")
    bd.add_argument("--node", type=positive(int, "--node", 0, 3), default=1,
                    help="node-ID jumper setting (1..3)")
    bd.add_argument("--json", action="store_true")
    bd.set_defaults(func=cmd_board)

    a = sub.add_parser("accuracy", help="firmware vs golden model vs float law, whole ticks")
    a.add_argument("--samples", type=positive(int, "--samples", 0, 10_000_000), default=2000)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ,
                   help="control rate the ROM is built for, Hz")
    a.add_argument("--core", choices=CORES, default="z80")
    a.add_argument("--json", action="store_true")
    add_campaign_args(a)
    a.set_defaults(func=cmd_accuracy)

    cy = sub.add_parser("cycles", help="busy T-states per tick of the three axis boards")
    cy.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ,
                    help="control rate, Hz")
    cy.add_argument("--ticks", type=positive(int, "--ticks", 1, 100_000), default=50)
    cy.add_argument("--core", choices=CORES, default="z80")
    cy.add_argument("--firmware", default=None, metavar="FILE.asm",
                    help="measure your own axis firmware (the board contract: docs/board.md)")
    cy.add_argument("--json", action="store_true")
    cy.add_argument("--profile", action="store_true",
                    help="where the longest worst tick goes: each axis's own T per routine")
    cy.add_argument("--timeline", default=None, metavar="FILE.png",
                    help="draw the worst tick and the worst tick with a command arriving")
    cy.add_argument("--vcd", default=None, metavar="FILE.vcd",
                    help="waveforms of the measured ticks: worst in FILE.vcd, the other "
                         "workloads beside it (FILE-command.vcd, FILE-typical.vcd, "
                         "FILE-idle.vcd), each with its .full.vcd (every signal)")
    cy.set_defaults(func=cmd_cycles)

    zw = sub.add_parser("zwidth", help="which (K, b) the rig holds at each rate: the Z-width")
    zw.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=100,
                    help="measure 25, 50 and 100 Hz up to this rate, and this rate")
    zw.add_argument("--engine", choices=["rig", "float"], default="rig",
                    help="rig: the emulated boards and the float law; float: the float law "
                         "alone (at each rate and in continuous time)")
    zw.add_argument("--field-every", type=within(int, "--field-every", 1, 100), default=1,
                    metavar="N", help="float engine: the multi-rate law, its force field "
                    "(all but damping) from every N-th tick's state, a tick late")
    zw.add_argument("--latency", type=within(float, "--latency", 0, 1), default=0.0,
                    metavar="FRACTION", help="float engine: each new torque takes effect "
                    "this fraction of the period after its sample (a board's DAC write)")
    zw.add_argument("--local", type=within(int, "--local", 0, 64), default=None, metavar="N",
                    help="float engine: the two-rate law, N local corrections per tick on "
                    "every axis at the fractions k/N of the period (0: the law alone, its "
                    "encoders quantised and sampled within the tick)")
    zw.add_argument("--local-at", default=None, metavar="F1,F2,...",
                    help="with --local: the corrections' sample times instead, fractions of "
                    "the period ascending in [0, 1)")
    zw.add_argument("--local-write", type=within(float, "--local-write", 0, 1), default=None,
                    metavar="FRACTION", help="with --local: each correction's write, this "
                    "fraction of the period after its sample (default 0.05)")
    zw.add_argument("--local-window-bits", type=int, choices=[8, 16], default=None,
                    help="with --local: the velocity window's encoder difference saturates "
                    "at ±127 (8) or ±32767 counts (16, the default)")
    zw.add_argument("--local-offset-bits", type=int, choices=[8, 16], default=None,
                    help="with --local: the offset from the base sample likewise")
    zw.add_argument("--local-terms", default=None, metavar="TERM,...",
                    help="with --local: the local model's terms, of stiffness, damping, hill "
                    "(default all three)")
    zw.add_argument("--local-velocity", choices=["window", "tick"], default=None,
                    help="with --local: the velocity since the previous sample over its "
                    "window (default), or since the tick's own sample (issue 25's script)")
    zw.add_argument("--local-base", choices=["written", "law"], default=None,
                    help="with --local: a correction corrects the full law's torque as "
                    "written, its limits applied (default), or before them")
    zw.add_argument("--local-rate-limit", default=None, metavar="T[,T,T]",
                    help="with --local: the largest change of torque per write (N·m, N·m, "
                    "N: one value or one per axis)")
    zw.add_argument("--k-shape", default=None, metavar="A,B,C",
                    help="float engine: anisotropic trials, K = k·diag(A, B, C)")
    zw.add_argument("--cases", default=None, metavar="CASE,...",
                    help="the trial cases, of free, wall, hill (free space with a hill of "
                    "half the valley's stiffness on X0); default free,wall")
    zw.add_argument("--only-rate", action="store_true",
                    help="float engine: measure --rate alone (no lower rate, no "
                    "continuous-time reference)")
    zw.add_argument("--k", default=None, help="stiffness grid, N/m (comma-separated)")
    zw.add_argument("--b", default=None, help="damping grid, N·s/m (comma-separated)")
    zw.add_argument("--core", choices=CORES, default="z80")
    add_campaign_args(zw)
    zw.add_argument("--out", default=None, help="folder for zwidth.png, grid.json, grid.csv")
    zw.add_argument("--grid", default=None, metavar="grid.json",
                    help="report (and derive limits from) the trials of an earlier run "
                         "instead of measuring")
    zw.add_argument("--write-limits", action="store_true",
                    help="derive the acceptance limits of every measured rate from the rig's "
                         "held region (protocol/render_limits.json): a rate keeps its box "
                         "while the rig still holds it throughout, else gets the largest "
                         "held box")
    zw.add_argument("--json", action="store_true")
    zw.set_defaults(func=cmd_zwidth)

    be = sub.add_parser("bench", help="real-time factor of the lockstep rig on each core")
    be.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ)
    be.add_argument("--seconds", type=positive(float, "--seconds", 0, 600), default=1.0,
                    help="simulated seconds per core")
    be.add_argument("--core", action="append", choices=CORES,
                    help="a core to measure (repeatable; default both)")
    be.add_argument("--soak", type=positive(float, "--soak", 0, 7 * 86400), default=None,
                    metavar="S", help="instead: the live rig in lockstep for S simulated "
                                      "seconds, resident memory at the start and the end")
    be.add_argument("--log", default=None, help="with --soak: stream the bus log here")
    be.add_argument("--exact", action="store_true",
                    help="time the rig's exact lockstep (every frame on time) instead")
    be.add_argument("--json", action="store_true")
    be.set_defaults(func=cmd_bench)

    def bus_flags(sp, default="virtual"):
        sp.add_argument("--interface", choices=list(INTERFACES), default=default)
        sp.add_argument("--channel", default=None,
                        help="default: impctl (virtual), vcan0 (socketcan), 239.74.163.2 "
                             "(udp_multicast)")

    rg = sub.add_parser("rig", help="run the three axis boards and the arm in real time on a bus")
    bus_flags(rg)
    rg.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ)
    rg.add_argument("--duration", type=positive(float, "--duration", 0, 86400), default=None,
                    help="wall seconds (default: until Ctrl-C)")
    rg.add_argument("--start", default="0.70,0.0,0.80", help="initial end point x,y,z (m)")
    rg.add_argument("--limp", action="store_true",
                    help="no initial hold command (the arm is limp until one is sent)")
    rg.add_argument("--lockstep", action="store_true", help="as fast as possible, not paced")
    rg.add_argument("--log", default=None, help="write the bus traffic (candump) here at exit")
    rg.add_argument("--json", action="store_true")
    rg.set_defaults(func=cmd_rig)

    se = sub.add_parser("send", help="send one impedance command to a running rig and wait for "
                                     "each axis to take it (exit 0) or refuse it (1; 3: no "
                                     "rig answered; 2: bad input)")
    bus_flags(se)
    se.add_argument("--target", required=True, help="equilibrium X0 x,y,z (m)")
    se.add_argument("--stiffness", default="150",
                    help="K, N/m: one value (isotropic), three (the diagonal) or six (k11, k22, "
                         "k33, k12, k13, k23 of a symmetric K); default 150")
    se.add_argument("--damping", type=within(float, "--damping", 0, 100), default=40.0,
                    help="b, N·s/m, isotropic by design: the spherical arm's Jacobian columns "
                         "are orthogonal, so each axis damps its own end-point speed with no "
                         "other axis's rate, and one b serves every direction")
    se.add_argument("--error-limit", type=positive(float, "--error-limit", 0, 0.12),
                    default=0.08, help="clamp of each component of X0 − X, m")
    se.add_argument("--obstacle", action="append",
                    help="x,y,z,radius,strength (m, m, N peak force); up to two")
    se.add_argument("--force", default="0,0,0", help="constant commanded force, N")
    se.add_argument("--no-gravity", action="store_true", help="no gravity compensation")
    se.add_argument("--arm", action="store_true",
                    help="re-arm: take the axes out of their safe state (if nothing is wrong)")
    se.add_argument("--seq", type=int, default=None,
                    help="sequence of the last accepted set (default: ask the axes by PING)")
    se.add_argument("--timeout", type=positive(float, "--timeout", 0, 60), default=2.0,
                    help="seconds to wait for every axis to commit or refuse the set")
    se.add_argument("--json", action="store_true")
    se.set_defaults(func=cmd_send)

    mo = sub.add_parser("monitor", help="show live axis status from the bus")
    bus_flags(mo)
    mo.add_argument("--duration", type=positive(float, "--duration", 0, 86400), default=None)
    mo.add_argument("--json", action="store_true", help="print a summary at the end")
    mo.add_argument("--jsonl", action="store_true",
                    help="one JSON object per update (5 a second) instead of the status line")
    mo.set_defaults(func=cmd_monitor)

    fz = sub.add_parser("fuzz", help="random and mutated frames to an axis board, checked")
    fz.add_argument("--frames", type=positive(int, "--frames", 0, 100_000_000), default=10_000)
    fz.add_argument("--seed", type=int, default=0)
    fz.add_argument("--core", choices=CORES, default="z80")
    fz.add_argument("--json", action="store_true")
    add_campaign_args(fz)
    fz.set_defaults(func=cmd_fuzz)

    from impctl.reference.scenarios import SCENARIOS

    sw = sub.add_parser("sweep", help="a scenario over seeds and a stiffness/damping grid, "
                                      "one row per run, on every core")
    sw.add_argument("scenario", choices=SCENARIOS)
    sw.add_argument("--seeds", default="0-4", help="seeds: 0-4, 0,3,7 or 0-2,9 (default 0-4)")
    sw.add_argument("--stiffness", default=None,
                    help="isotropic stiffness grid, N/m (comma-separated; default the "
                         "scenario's own)")
    sw.add_argument("--damping", default=None,
                    help="damping grid, N·s/m (comma-separated; default the scenario's own)")
    sw.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ)
    sw.add_argument("--engine", choices=["rig", "float"], default="rig")
    sw.add_argument("--duration", type=positive(float, "--duration", 0, 600), default=None,
                    help="seconds per run (default: the scenario's)")
    sw.add_argument("--out", default=None,
                    help="folder for rows.jsonl, rows.csv, summary.json and sweep.png")
    sw.add_argument("--exact", action="store_true",
                    help="every run on the rig's exact lockstep (every frame on time)")
    sw.add_argument("--json", action="store_true")
    add_campaign_args(sw)
    sw.set_defaults(func=cmd_sweep)

    r = sub.add_parser("run", help="run one of the paper's experiments closed-loop")

    from .faults import FAULTS

    r.add_argument("scenario", choices=[*SCENARIOS, "compare", *FAULTS])
    r.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ,
                   help="control rate, Hz (default: the firmware's, which its worst case "
                        "fits at 2 MHz with a margin)")
    r.add_argument("--duration", type=positive(float, "--duration", 0, 600), default=None,
                   help="simulated seconds (default: the scenario's)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--firmware", default=None, metavar="FILE.asm",
                   help="run your own axis firmware on the rig's three boards (assembled with "
                        "the generated includes and the project's sources on the include "
                        "path; the board contract: docs/board.md)")
    r.add_argument("--stiffness", default=None, metavar="K",
                   help="the scenario's stiffness instead, N/m: one value (isotropic), three "
                        "(kx,ky,kz) or the six entries k11,k22,k33,k12,k13,k23 of a symmetric "
                        "K; refused outside what the firmware accepts at the rate")
    r.add_argument("--damping", type=within(float, "--damping", 0, 1000), default=None,
                   metavar="B", help="the scenario's damping instead, N·s/m (isotropic: the "
                                     "axes' Jacobian columns are orthogonal)")
    r.add_argument("--error-limit", type=positive(float, "--error-limit", 0, 2),
                   default=None, metavar="M",
                   help="the scenario's error clamp instead, m (a stiff K may pull 190 N at "
                        "most: row sum × clamp)")
    r.add_argument("--engine", choices=["rig", "float"], default="rig",
                   help="the rig (three emulated Z-80 axis boards on CAN, the float twin "
                        "beside it; default) or the float twin alone")
    r.add_argument("--exact", action="store_true",
                   help="every frame reaches the boards at its very end on the wire (a "
                        "conservative lockstep, about half as fast) instead of up to one "
                        "1 000-T slice late")
    r.add_argument("--interface", choices=list(INTERFACES), default=None,
                   help="also put every frame of the rig's bus on this python-can interface")
    r.add_argument("--channel", default=None,
                   help="channel of --interface (default: impctl, vcan0, 239.74.163.2)")
    r.add_argument("--out", default=None,
                   help="folder for trajectory.csv, bus.log, cycles.json, report.json, plots "
                        "and timeline.png")
    r.add_argument("--vcd", default=None, metavar="FILE.vcd",
                   help="waveforms of the rig: FILE.vcd the one-bit lines (the CAN line bit "
                        "by bit, each board's CPU, interrupts and watchdog; sigrok reads it), "
                        "FILE.full.vcd every signal, the DAC and the routine too")
    r.add_argument("--vcd-from", type=within(float, "--vcd-from", 0, 600), default=0.0,
                   metavar="S", help="start of the waveform window, s from power-on")
    r.add_argument("--vcd-to", type=positive(float, "--vcd-to", 0, 600), default=None,
                   metavar="S", help="end of the waveform window, s from power-on "
                                     "(default: the end of the run)")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_run)
    return p


_NEGATIVE = re.compile(r"-\.?\d[\d.,eE+\-]*")


def negative_values_joined(argv: Sequence[str]) -> list[str]:
    """``--q -0.7,2.1,0.2`` as ``--q=-0.7,2.1,0.2``: argparse takes a token that starts with a
    minus for an option unless it is one plain number, so a list (or a number in exponent form)
    that starts negative would be refused; joined to its flag it is the flag's value."""
    out: list[str] = []
    for tok in argv:
        if out and _NEGATIVE.fullmatch(tok) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(negative_values_joined(sys.argv[1:] if argv is None else argv))
    from .campaign import SchedulerError

    try:
        return args.func(args)
    except (UsageError, SchedulerError) as e:
        print(f"impctl {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
