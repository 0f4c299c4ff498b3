"""What every command shares: the usage error, the parsers of values and flags, the bus
and campaign flags, the firmware and progress helpers."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from impctl.emulator import cores as _cores
from impctl.host.bus.buses import INTERFACES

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


def progress(label: str):
    """The progress bar of long reports and campaigns (experiments.progress_bar)."""
    from impctl.host.rig.experiments import progress_bar

    return progress_bar(f"impctl {label}")


def user_firmware(source: str | None, rate_hz: int):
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


def exact_on_rig(args: argparse.Namespace) -> None:
    """``--exact`` is a mode of the rig: with another engine it is a usage error."""
    if args.exact and args.engine != "rig":
        raise UsageError("--exact is a mode of the rig (--engine rig)")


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


def cli_bus(args: argparse.Namespace):
    from impctl.host.bus.buses import open_bus

    try:
        return open_bus(args.interface, args.channel)
    except (OSError, ValueError, ImportError) as e:  # no such interface, channel or module
        raise UsageError(f"--interface {args.interface}: cannot open channel "
                         f"{args.channel or 'default'}: {e}") from None


def out_dir(text: str) -> Path:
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


def add_campaign_args(sp: argparse.ArgumentParser) -> None:
    """--workers and --scheduler of a campaign (host/campaigns/campaign.py): the result is the same
    for any number of workers and on any scheduler."""
    sp.add_argument("--workers", type=positive(int, "--workers", 0, 256), default=None,
                    help="local processes (default: one per core); the result is the same "
                         "for any number")
    sp.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="run the work items on a Dask distributed cluster instead "
                         "(pip install 'impctl[cluster]')")


def bus_flags(sp: argparse.ArgumentParser, default: str = "virtual") -> None:
    """--interface and --channel of a command that talks to a python-can bus."""
    sp.add_argument("--interface", choices=list(INTERFACES), default=default)
    sp.add_argument("--channel", default=None,
                    help="default: impctl (virtual), vcan0 (socketcan), 239.74.163.2 "
                         "(udp_multicast)")

