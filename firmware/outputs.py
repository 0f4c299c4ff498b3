"""The four outputs of a build: ROM image, Intel HEX, listing, symbols (text and JSON)."""

from __future__ import annotations

import json
from pathlib import Path

from intelhex import IntelHex

from .assembler import Image
from .timing import format_tstates


def listing(image: Image) -> str:
    """Address, bytes, T-states and source, one row per source line (long data wraps)."""
    rows = ["ADDR  BYTES        T      SOURCE"]
    for st in image.statements:
        data = st.data
        first = data[:4]
        addr = f"{st.addr:04X}" if (data or st.label) else "    "
        if st.op == "equ" and st.label:
            value = {k.lower(): v for k, v in image.symbols.items()}[st.label.lower()]
            addr = f"={value & 0xFFFF:04X}"
        t = format_tstates(st.tstates)
        rows.append(f"{addr}  {first.hex(' ').upper():<11}  {t:<5}  {st.line.text}")
        if st.op not in ("ds", "defs"):
            for off in range(4, len(data), 4):
                chunk = data[off : off + 4]
                rows.append(f"{st.addr + off:04X}  {chunk.hex(' ').upper():<11}")
        elif len(data) > 4:
            rows.append(f"{st.addr + 4:04X}  ... ({len(data)} bytes)")
    return "\n".join(rows) + "\n"


def symbols_text(image: Image) -> str:
    """``NAME EQU 0xXXXX`` lines, sorted by value then name (includable by pasmo/sjasmplus)."""
    items = sorted(image.symbols.items(), key=lambda kv: (kv[1], kv[0].lower()))
    return "".join(f"{name} EQU 0x{value & 0xFFFF:04X}\n" for name, value in items)


def symbols_json(image: Image) -> dict:
    return {
        "symbols": dict(sorted(image.symbols.items())),
        "labels": sorted(image.labels),
        "start": image.start,
        "end": image.end,
    }


def write_all(image: Image, out_dir: Path, stem: str, rom_size: int) -> dict[str, Path]:
    """Write ``stem``.bin/.hex/.lst/.sym/.sym.json into ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {k: out_dir / f"{stem}.{k}" for k in ("bin", "hex", "lst", "sym")}
    paths["json"] = out_dir / f"{stem}.sym.json"
    paths["bin"].write_bytes(image.binary(0, rom_size))
    ih = IntelHex()
    for a, v in image.memory.items():
        ih[a] = v
    with paths["hex"].open("w") as fh:
        ih.write_hex_file(fh)
    paths["lst"].write_text(listing(image))
    paths["sym"].write_text(symbols_text(image))
    paths["json"].write_text(json.dumps(symbols_json(image), indent=1) + "\n")
    return paths
