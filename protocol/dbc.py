"""The CAN message set: ``impctl.dbc`` is its single source of truth, loaded with cantools."""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import cantools
from cantools.database import Database, Message

DBC_PATH = Path(__file__).with_name("impctl.dbc")
AXES = (1, 2, 3)


@lru_cache(maxsize=1)
def database() -> Database:
    return cantools.database.load_file(str(DBC_PATH))


def message(name: str) -> Message:
    return database().get_message_by_name(name)


def lsb(message_name: str, signal: str) -> float:
    """The physical value of one count of a signal (its DBC factor): the one place a wire
    scale is written."""
    return float(message(message_name).get_signal_by_name(signal).scale)


def families() -> dict[str, dict[int, Message]]:
    """Per-node messages grouped by name stem: ``{"JOINT_STATE": {1: msg, 2: msg, 3: msg}}``."""
    out: dict[str, dict[int, Message]] = {}
    for m in database().messages:
        match = re.fullmatch(r"(.+)_([1-9])", m.name)
        if match:
            out.setdefault(match.group(1), {})[int(match.group(2))] = m
    return out


def family_base(stem: str) -> int:
    """The identifier of node n's message is base + n; checked for every node."""
    fam = families()[stem]
    bases = {m.frame_id - n for n, m in fam.items()}
    if len(bases) != 1:
        raise ValueError(f"{stem}: identifiers are not base + node ({sorted(bases)})")
    return bases.pop()
