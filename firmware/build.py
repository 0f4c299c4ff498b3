"""Build a firmware: generate ``impctl.inc``, assemble, and describe the result."""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from impctl.protocol.limits import DEFAULT_RATE_HZ

from . import generate, golden, hardware
from .assembler import Assembler, Image
from .outputs import symbols_json, write_all

FIRMWARE_DIR = Path(__file__).parent
SOURCES = {"bringup": "bringup.asm", "axis": "axis.asm"}
WAIT_PHASES: dict[str, str | None] = {
    "tick_wait": "state_wait", "tick_fresh": None,
    "tick_pwait": "partial_wait", "tick_sum": None, "tick_ptimeout": None,
}
"""Labels of the axis firmware that open (a phase name) and close (None) the tick's busy-wait
loops, so that a probe can tell waiting from working inside ``tick``."""


@dataclass
class Build:
    name: str
    image: Image
    rom: bytes
    routines: dict[int, str]
    """Routine entry points (CALL targets and interrupt handlers) by address."""
    paths: dict[str, Path]
    rate_hz: int = DEFAULT_RATE_HZ
    local_n: int = 0
    """Corrections per tick of its fast local loop (golden.AxisConstants.local_n)."""

    @property
    def size(self) -> int:
        """Bytes of code and data in ROM."""
        return sum(1 for a in self.image.memory if a < hardware.ROM_SIZE)

    def symbol(self, name: str) -> int:
        return self.image.symbols[name]

    @property
    def phases(self) -> dict[int, str | None]:
        """:data:`WAIT_PHASES` by address (empty for a firmware without those labels)."""
        sym = self.image.symbols
        return {sym[k]: v for k, v in WAIT_PHASES.items() if k in sym}


def routine_entries(image: Image) -> dict[int, str]:
    """CALL targets and the handlers named in the IM 2 vector table, with their label names."""
    names: dict[int, str] = {}
    for name in sorted(image.labels):
        names.setdefault(image.symbols[name], name)
    entries: set[int] = set()
    for st in image.statements:
        if st.op == "call" and len(st.data) == 3:
            entries.add(st.data[1] | st.data[2] << 8)
    base = hardware.VECTOR_PAGE * 256
    for vec in hardware.VECTORS.values():
        a = base + vec
        if a in image.memory and a + 1 in image.memory:
            entries.add(image.memory[a] | image.memory[a + 1] << 8)
    return {a: names.get(a, f"sub_{a:04X}") for a in sorted(entries)}


@lru_cache(maxsize=16)
def cached(name: str = "bringup", rate_hz: int = DEFAULT_RATE_HZ,
           deadline_period_t: int | None = None, local_n: int | None = None) -> Build:
    """A build without outputs on disk, kept per (firmware, rate, deadline period, local
    corrections per tick: None, the rate's default design)."""
    return build(name, None, rate_hz, deadline_period_t, local_n)


def build(name: str = "bringup", out_dir: Path | None = None,
          rate_hz: int = DEFAULT_RATE_HZ, deadline_period_t: int | None = None,
          local_n: int | None = None) -> Build:
    """Assemble firmware ``name`` for a control rate; with ``out_dir``, write the
    .bin/.hex/.lst/.sym/.sym.json (and the generated .inc files). ``deadline_period_t``
    (golden.AxisConstants) only for measuring ticks longer than the rate's period."""
    return build_source(FIRMWARE_DIR / SOURCES[name], out_dir, rate_hz, name, deadline_period_t,
                        local_n)


def user_firmware(source: str | Path, rate_hz: int = DEFAULT_RATE_HZ) -> Build:
    """A user's own axis firmware for the rig (``impctl run/cycles --firmware FILE.asm``):
    assembled like the project's, with the generated includes for ``rate_hz`` and the
    project's sources (``INCLUDE "law.asm"`` …) on the include path. The board contract it
    must keep is docs/board.md. Raises AsmError (``file:line: message``) or FileNotFoundError."""
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"{source}: no such firmware source")
    return _user_build(str(path.resolve()), path.stat().st_mtime_ns, int(rate_hz))


@lru_cache(maxsize=8)
def _user_build(path: str, mtime_ns: int, rate_hz: int) -> Build:
    return build_source(Path(path), None, rate_hz)  # (a changed file has a new mtime)


def build_source(source: Path, out_dir: Path | None = None, rate_hz: int = DEFAULT_RATE_HZ,
                 name: str | None = None, deadline_period_t: int | None = None,
                 local_n: int | None = None) -> Build:
    """Assemble any source with the generated includes (and the project's sources) on the
    include path. Outputs (and a copy of the generated includes) are written to ``out_dir``
    only when assembly succeeds."""
    name = name or Path(source).stem
    c = golden.AxisConstants(rate_hz=int(rate_hz), deadline_period_t=deadline_period_t,
                             local_n=local_n)
    extra = golden.constants_for_include(c)
    with tempfile.TemporaryDirectory() as tmp:
        generate.write(Path(tmp), extra, int(rate_hz))
        image = Assembler(include_dirs=[Path(tmp), FIRMWARE_DIR]).assemble_file(source)
        paths: dict[str, Path] = {}
        if out_dir is not None:
            paths = write_all(image, Path(out_dir), name, hardware.ROM_SIZE)
            for inc in ("impctl.inc", "tables.inc"):
                shutil.copy(Path(tmp) / inc, Path(out_dir) / inc)
            paths["inc"] = Path(out_dir) / "impctl.inc"
    routines = routine_entries(image)
    if "json" in paths:
        data = symbols_json(image)
        data["routines"] = {f"{a:#06x}": n for a, n in routines.items()}
        paths["json"].write_text(json.dumps(data, indent=1) + "\n")
    return Build(name, image, image.binary(0, hardware.ROM_SIZE), routines, paths, int(rate_hz),
                 c.local_n)
