"""Shared helpers: assemble a small test program against the generated include; the CI profile."""

import os
from pathlib import Path

import pytest
from hypothesis import settings
from impctl.firmware import generate, hardware
from impctl.firmware.assembler import Assembler

# In CI the examples are derived from each test's name, so a run is reproducible; locally they
# stay random, to keep finding new cases.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def assemble(tmp_path: Path):
    def _assemble(text: str) -> bytes:
        generate.write(tmp_path)
        src = tmp_path / "prog.asm"
        src.write_text('  include "impctl.inc"\n' + text)
        img = Assembler(include_dirs=[tmp_path]).assemble_file(src)
        return img.binary(0, hardware.ROM_SIZE)

    return _assemble
