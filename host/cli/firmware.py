"""The firmware and its board: build, one board, the T-states of a tick."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.firmware.hardware import CLOCK_HZ

from .args import (
    CORES,
    out_dir,
    positive,
    user_firmware,
)


def cmd_build(args: argparse.Namespace) -> int:
    from impctl.firmware.assembler import AsmError
    from impctl.host.bus import bringup

    try:
        if args.source:
            r = bringup.assemble_source(Path(args.source), out_dir(args.out))
        else:
            r = bringup.build_outputs(out_dir(args.out), args.firmware)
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
    from impctl.host.bus import bringup

    r = bringup.run_board(args.ticks, args.rate, args.core, node_id=args.node,
                          clock_hz=args.clock)
    if args.json:
        r = {k: v for k, v in r.items() if k != "routine_detail"}
        print(json.dumps(r, indent=2))
    else:
        print(bringup.format_board(r))
    return 0


def cmd_cycles(args: argparse.Namespace) -> int:
    from impctl.host.campaigns import fixedpoint

    for f in (args.timeline, args.vcd):
        if f:
            out_dir(str(Path(f).parent))
    recorded: dict | None = {} if (args.timeline or args.vcd or args.profile) else None
    fw = user_firmware(args.firmware, args.rate)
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


def add_build(sub) -> None:
    """The ``build`` command's flags."""
    b = sub.add_parser("build", help="assemble a firmware: .bin, .hex, .lst, .sym, .sym.json")
    b.add_argument("--out", default="build", help="output folder")
    b.add_argument("--firmware", default="bringup", choices=["bringup", "axis"])
    b.add_argument("--source", default=None,
                   help="assemble this .asm file instead (impctl.inc is generated beside it)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_build)


def add_board(sub) -> None:
    """The ``board`` command's flags."""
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


def add_cycles(sub) -> None:
    """The ``cycles`` command's flags."""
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
