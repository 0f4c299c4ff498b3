"""The live rig on a python-can bus, and the commands that talk to it: send, monitor."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from impctl.firmware.build import DEFAULT_RATE_HZ

from .args import (
    UsageError,
    bus_flags,
    cli_bus,
    parse_floats,
    positive,
    stiffness_matrix,
    within,
)


def cmd_rig(args: argparse.Namespace) -> int:
    from impctl.host.rig import live

    bus = cli_bus(args)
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
    from impctl.host.rig import live
    from impctl.protocol.codec import CommandError, validate
    from impctl.reference.command import ImpedanceCommand, isotropic
    from impctl.reference.impedance import Obstacle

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
    bus = cli_bus(args)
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

    from impctl.host.bus.buses import receive
    from impctl.host.bus.recorder import stop_on_signals
    from impctl.host.rig import live

    bus = cli_bus(args)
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


def add_rig(sub) -> None:
    """The ``rig`` command's flags."""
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


def add_send(sub) -> None:
    """The ``send`` command's flags."""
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


def add_monitor(sub) -> None:
    """The ``monitor`` command's flags."""
    mo = sub.add_parser("monitor", help="show live axis status from the bus")
    bus_flags(mo)
    mo.add_argument("--duration", type=positive(float, "--duration", 0, 86400), default=None)
    mo.add_argument("--json", action="store_true", help="print a summary at the end")
    mo.add_argument("--jsonl", action="store_true",
                    help="one JSON object per update (5 a second) instead of the status line")
    mo.set_defaults(func=cmd_monitor)
