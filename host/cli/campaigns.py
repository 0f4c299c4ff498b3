"""The campaigns over many independent runs: accuracy, Z-width, fuzz, sweep."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.protocol import limits
from impctl.protocol.limits import K_DRAW_MAX, K_MAX
from impctl.reference.scenarios import SCENARIOS

from .args import (
    CORES,
    UsageError,
    add_campaign_args,
    exact_on_rig,
    out_dir,
    parse_floats,
    parse_seeds,
    positive,
    progress,
    within,
)


def cmd_accuracy(args: argparse.Namespace) -> int:
    from impctl.host.campaigns import fixedpoint

    r = fixedpoint.accuracy(args.samples, args.seed, rate_hz=args.rate, core=args.core,
                            progress=progress("accuracy"), workers=args.workers,
                            scheduler=args.scheduler, k_max=args.k_max)
    print(json.dumps(r, indent=2) if args.json else fixedpoint.format_accuracy(r))
    return 0 if r["mismatches_vs_golden"] == 0 else 1


def cmd_zwidth(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from impctl.firmware import domain
    from impctl.host.campaigns import zwidth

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
                       scheduler=args.scheduler, progress=progress("zwidth"), trials=old,
                       field_every=args.field_every, latency=args.latency, local=local,
                       k_shape=k_shape, cases=cases, only_rate=args.only_rate)
    trials = r.pop("trials")
    r["files"] = []
    if args.write_limits:  # first: the plot draws what the firmware then accepts
        cmd = f"impctl zwidth --rate {args.rate} --engine rig --write-limits"
        previous = json.loads(domain.RENDER_LIMITS_PATH.read_text()) \
            if domain.RENDER_LIMITS_PATH.exists() else None
        table = zwidth.limits_table(r, domain.RENDER_MARGIN, cmd, trials, previous)
        domain.RENDER_LIMITS_PATH.write_text(json.dumps(table, indent=1) + "\n")
        limits.reload()
        r["files"].append(str(domain.RENDER_LIMITS_PATH))
        # the scenarios' own commands must still be accepted: say which no longer are
        r["scenarios_refused"] = zwidth.scenarios_refused(table, DEFAULT_RATE_HZ)
        for line in r["scenarios_refused"]:
            print(f"impctl zwidth: warning: the new limits refuse {line}", file=sys.stderr)
    if args.out:
        r["files"] = [str(p) for p in zwidth.write(trials, out_dir(args.out))] + r["files"]
    r["trials"] = [asdict(t) for t in trials] if args.json else len(trials)
    print(json.dumps(r, indent=2) if args.json else zwidth.format_report(r))
    return 0


def cmd_fuzz(args: argparse.Namespace) -> int:
    from impctl.host.campaigns import fuzz

    r = fuzz.fuzz(args.frames, seed=args.seed, core=args.core,
                  progress=progress("fuzz"), workers=args.workers,
                  scheduler=args.scheduler, rate_hz=args.rate)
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


def cmd_sweep(args: argparse.Namespace) -> int:
    from impctl.host.campaigns import sweep

    ks = parse_floats(args.stiffness, "--stiffness") if args.stiffness else [None]
    bs = parse_floats(args.damping, "--damping") if args.damping else [None]
    if any(v is not None and v < 0 for v in ks + bs):
        raise UsageError("--stiffness and --damping: stiffness and damping are ≥ 0")
    exact_on_rig(args)
    out = out_dir(args.out) if args.out else None
    r = sweep.sweep(args.scenario, parse_seeds(args.seeds), ks, bs, rate_hz=args.rate,
                    engine=args.engine, duration_s=args.duration, workers=args.workers,
                    scheduler=args.scheduler, progress=progress("sweep"), exact=args.exact)
    if out is not None:
        r["files"] = [str(p) for p in sweep.write(r, out)]
    print(json.dumps(r) if args.json else sweep.format_summary(r))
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


def add_accuracy(sub) -> None:
    """The ``accuracy`` command's flags."""
    a = sub.add_parser("accuracy", help="firmware vs golden model vs float law, whole ticks")
    a.add_argument("--samples", type=positive(int, "--samples", 0, 10_000_000), default=2000)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ,
                   help="control rate the ROM is built for, Hz")
    a.add_argument("--core", choices=CORES, default="z80")
    a.add_argument("--k-max", type=positive(float, "--k-max", 0, K_MAX), default=None,
                   metavar="N/m",
                   help="draw the stiffness's row sums and the hills' gains (their steepest "
                        f"gradient) up to this (default: row sums up to {K_DRAW_MAX:g}, hills "
                        "of any gain up to their largest peak force)")
    a.add_argument("--json", action="store_true")
    add_campaign_args(a)
    a.set_defaults(func=cmd_accuracy)


def add_zwidth(sub) -> None:
    """The ``zwidth`` command's flags."""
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


def add_fuzz(sub) -> None:
    """The ``fuzz`` command's flags."""
    fz = sub.add_parser("fuzz", help="random and mutated frames to an axis board, checked")
    fz.add_argument("--frames", type=positive(int, "--frames", 0, 100_000_000), default=10_000)
    fz.add_argument("--seed", type=int, default=0)
    fz.add_argument("--rate", type=positive(int, "--rate", 0, 300), default=DEFAULT_RATE_HZ,
                    help="the control rate the firmware is built for (its design: at 25 Hz "
                         "the local loop)")
    fz.add_argument("--core", choices=CORES, default="z80")
    fz.add_argument("--json", action="store_true")
    add_campaign_args(fz)
    fz.set_defaults(func=cmd_fuzz)


def add_sweep(sub) -> None:
    """The ``sweep`` command's flags."""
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
