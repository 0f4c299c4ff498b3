"""``impctl build`` and ``impctl board``: the toolchain and one board with the bring-up firmware."""

from __future__ import annotations

import os
from pathlib import Path

import can
import numpy as np
from impctl.emulator.board import Board, BoardConfig
from impctl.emulator.bus_link import BusLink
from impctl.emulator.profiler import Profiler
from impctl.firmware.build import build, build_source
from impctl.firmware.hardware import CLOCK_HZ
from impctl.protocol import dbc


def build_outputs(out: Path, name: str = "bringup") -> dict:
    b = build(name, out)
    return {
        "firmware": name,
        "size_bytes": b.size,
        "symbols": len(b.image.symbols),
        "routines": len(b.routines),
        "outputs": {k: str(p) for k, p in sorted(b.paths.items())},
    }


def assemble_source(source: Path, out: Path) -> dict:
    """Assemble any source file with the generated includes available; outputs on success."""
    b = build_source(source, out)
    return {
        "firmware": str(source),
        "size_bytes": b.size,
        "symbols": len(b.image.symbols),
        "routines": len(b.routines),
        "outputs": {k: str(p) for k, p in sorted(b.paths.items())},
    }


def busy_summary(busy: list[int]) -> dict[str, int]:
    if not busy:
        return {"min": 0, "median": 0, "p99": 0, "max": 0}
    a = np.array(busy)
    return {
        "min": int(a.min()),
        "median": int(np.median(a)),
        "p99": int(np.percentile(a, 99, method="higher")),
        "max": int(a.max()),
    }


def run_board(ticks: int, rate_hz: float, core: str, node_id: int = 1,
              ping_every: int = 100, clock_hz: int = CLOCK_HZ) -> dict:
    """Run the bring-up firmware for ``ticks`` control ticks on an in-process virtual bus,
    with a tester node that pings the board every ``ping_every`` ticks."""
    fw = build("bringup")
    channel = f"impctl-board-{os.getpid()}-{id(fw)}"
    cfg = BoardConfig(node_id=node_id, clock_hz=clock_hz, rate_hz=rate_hz, core=core)
    board = Board(fw.rom, cfg)
    prof = Profiler(fw.routines, board.core)
    ping = dbc.message("PING")
    pong_id = dbc.family_base("PONG") + node_id
    state_id = dbc.family_base("JOINT_STATE") + node_id
    pongs = states = 0
    with can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as b_bus, \
            can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as tester:
        link = BusLink(board, b_bus)
        for k in range(ticks):
            board.encoder = (board.encoder + 5) & 0xFFFF
            if ping_every and k % ping_every == ping_every // 2:
                tester.send(can.Message(arbitration_id=ping.frame_id, is_extended_id=False,
                                        data=ping.encode({"TARGET": node_id})))
            link.poll()
            board.run_ticks(1)
            while (msg := tester.recv(timeout=0)) is not None:
                pongs += msg.arbitration_id == pong_id
                states += msg.arbitration_id == state_id
        # The N-th timer edge falls at the end of the last period: let that tick finish too.
        board.run_until(board.t + cfg.budget_t - 1)
        while (msg := tester.recv(timeout=0)) is not None:
            pongs += msg.arbitration_id == pong_id
            states += msg.arbitration_id == state_id
    done = [t.busy_t for t in board.ticks[:ticks] if t.busy_t is not None]
    return {
        "clock_hz": clock_hz,
        "rate_hz": rate_hz,
        "budget_t": cfg.budget_t,
        "core": core,
        "ticks": len(done),
        "busy_t": busy_summary(done),
        "overruns": board.overruns,
        "routines": {name: s["max_t"] for name, s in prof.report().items()},
        "routine_detail": prof.report(),
        "frames": {"joint_state": states, "pong": pongs, "rx_lost": board.can.lost},
        "faults": [{"t": f.t, "kind": f.kind, "detail": f.detail} for f in board.faults],
    }


def format_board(r: dict) -> str:
    b = r["busy_t"]
    lines = [
        f"bring-up board on core {r['core']}: {r['ticks']} ticks at {r['rate_hz']:g} Hz, "
        f"{r['clock_hz'] / 1e6:g} MHz, budget {r['budget_t']} T",
        f"  busy T-states  min {b['min']}  median {b['median']}  p99 {b['p99']}  max {b['max']}"
        f"  ({100 * b['max'] / r['budget_t']:.1f} % of budget at worst)",
        f"  overruns {r['overruns']}   frames: {r['frames']['joint_state']} joint states, "
        f"{r['frames']['pong']} pongs, {r['frames']['rx_lost']} RX lost",
        "  routine                 calls    min T    max T   mean T",
    ]
    for name, d in r["routine_detail"].items():
        lines.append(f"  {name:<22}{d['calls']:7d}{d['min_t']:9d}{d['max_t']:9d}{d['mean_t']:9d}")
    for f in r["faults"]:
        lines.append(f"  FAULT at T={f['t']}: {f['kind']}: {f['detail']}")
    return "\n".join(lines)
