"""The ``impctl`` command line: one module per job (args.py the shared flags and values; paper,
firmware, campaigns, live and run the commands), assembled here in the order of the help."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from . import campaigns, firmware, live, paper, run
from .args import UsageError, parse_seeds  # noqa: F401  (the CLI's shared names, re-exported)

COMMANDS = (
    (paper, "mobility"), (paper, "figure"), (firmware, "build"), (firmware, "board"),
    (campaigns, "accuracy"), (firmware, "cycles"), (campaigns, "zwidth"), (run, "bench"),
    (live, "rig"), (live, "send"), (live, "monitor"), (campaigns, "fuzz"),
    (campaigns, "sweep"), (run, "run"))
"""Each command's module and name, in the order ``impctl --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="impctl", description="Hogan's impedance controller on emulated Z-80 axis boards."
    )
    sub = p.add_subparsers(dest="command", required=True)
    for module, name in COMMANDS:
        getattr(module, "add_" + name)(sub)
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
    from impctl.host.campaigns.campaign import SchedulerError

    try:
        return args.func(args)
    except (UsageError, SchedulerError) as e:
        print(f"impctl {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        sys.stderr.close()
        return 0
