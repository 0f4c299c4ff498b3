"""One closed-loop experiment on the rig (or its float twin), and the rig's speed."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.host.bus.buses import INTERFACES
from impctl.reference.scenarios import SCENARIOS

from .args import (
    CORES,
    UsageError,
    exact_on_rig,
    out_dir,
    parse_floats,
    positive,
    stiffness_matrix,
    user_firmware,
    within,
)


def cmd_bench(args: argparse.Namespace) -> int:
    from impctl.host.rig import bench

    if args.soak is not None:
        r = bench.soak(args.soak, args.rate, log=Path(args.log) if args.log else None)
        print(json.dumps(r, indent=2) if args.json else bench.format_soak(r))
        return 0
    r = bench.bench(args.rate, args.seconds, tuple(args.core or ("z80", "z80-python")),
                    exact=args.exact)
    print(json.dumps(r, indent=2) if args.json else bench.format_bench(r))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from impctl.host.rig import experiments
    from impctl.host.rig.faults import FAULTS, format_fault, run_fault
    from impctl.reference.scenarios import SCENARIOS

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
    exact_on_rig(args)
    if args.firmware is not None:
        if args.scenario not in SCENARIOS or args.engine != "rig":
            raise UsageError("--firmware runs on the rig a scenario (figure3, contact, free; "
                             "--engine rig)")
        user_firmware(args.firmware, args.rate)  # its assembler errors, before anything runs
    if args.out:
        out_dir(args.out)
    if getattr(args, "vcd", None):
        out_dir(str(Path(args.vcd).parent))
    opts = experiments.RunOptions.of(args)
    if args.scenario == "compare":
        report = experiments.compare(opts)
        text = experiments.format_compare
    elif args.scenario in FAULTS:
        from impctl.host.rig.faults import BASE_K
        from impctl.protocol.codec import CommandError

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


def add_bench(sub) -> None:
    """The ``bench`` command's flags."""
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


def add_run(sub) -> None:
    """The ``run`` command's flags."""
    r = sub.add_parser("run", help="run one of the paper's experiments closed-loop")

    from impctl.host.rig.faults import FAULTS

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
