"""The assembler: every documented form, hand-checked encodings, expressions, directives, errors."""

import re
import shutil
import subprocess

import pytest
import z80
from hypothesis import given
from hypothesis import strategies as st
from impctl.firmware import hardware
from impctl.firmware.assembler import AsmError, Assembler
from impctl.firmware.expr import evaluate
from intelhex import IntelHex

from tests.z80_forms import documented_forms


def asm(text: str, name: str = "t.asm") -> bytes:
    img = Assembler().assemble_text(text, name)
    return img.binary(img.start)


def _norm(text: str, addr: int = 0) -> str:
    """Canonical text: lower case, no tag letters, numbers in decimal, no spaces."""
    mnem, _, ops = text.strip().partition(" ")
    mnem = re.sub(r"^[A-Z]", "", mnem)  # a tag before the mnemonic (e.g. L for block ops)
    ops = re.sub(r"\b[A-Z](?=[a-z0-9($])", "", ops)  # the disassembler's operand tags
    ops = ops.replace("$", str(addr))
    ops = re.sub(r"0x[0-9a-fA-F]+|\d+", lambda m: str(int(m.group(0), 0)), ops)
    ops = ops.replace(" ", "").lower()
    # evaluate simple sums the disassembler writes for relative targets and displacements
    ops = re.sub(r"(?<![\w(])(\d+)([+-]\d+)(?=[,)]|$)",
                 lambda m: str(int(m.group(1)) + int(m.group(2))), ops)
    ops = re.sub(r"\((i[xy])\+-(\d+)\)", r"(\1-\2)", ops)
    return f"{mnem.lower()} {ops}".strip()


FORMS = documented_forms()


def test_form_count_covers_the_manual():
    assert len(FORMS) > 600


@pytest.mark.parametrize("line", FORMS)
def test_every_documented_form_round_trips_through_the_z80_disassembler(line):
    code = asm(f"  org 0x100\n  {line}\n")
    text, size = z80.Z80Machine._disasm(code + b"\0\0\0")
    assert size == len(code)
    assert _norm(text, 0x100) == _norm(line, 0x100), (line, code.hex(), text)


HAND_CHECKED = [  # from the Zilog Z80 CPU User Manual (UM0080), instruction by instruction
    ("ld b,c", "41"), ("ld a,(hl)", "7e"), ("ld (ix+5),a", "dd7705"),
    ("ld (iy-3),0x44", "fd36fd44"), ("ld hl,0x1234", "213412"), ("ld (0x8000),hl", "220080"),
    ("ld (0x8000),de", "ed530080"), ("ld sp,ix", "ddf9"), ("push af", "f5"),
    ("ex (sp),iy", "fde3"), ("ldir", "edb0"), ("add a,(ix+0x10)", "dd8610"),
    ("sbc hl,de", "ed52"), ("adc hl,sp", "ed7a"), ("add iy,iy", "fd29"), ("neg", "ed44"),
    ("im 2", "ed5e"), ("rlc (iy+2)", "fdcb0206"), ("bit 7,(hl)", "cb7e"),
    ("set 0,(ix-1)", "ddcbffc6"), ("res 3,a", "cb9f"), ("jp nz,0x1234", "c23412"),
    ("jr $", "18fe"), ("djnz $", "10fe"), ("call c,0x0038", "dc3800"), ("ret pe", "e8"),
    ("reti", "ed4d"), ("retn", "ed45"), ("rst 0x38", "ff"), ("in a,(0xfe)", "dbfe"),
    ("out (c),h", "ed61"), ("otir", "edb3"), ("ld a,i", "ed57"), ("ld r,a", "ed4f"),
    ("ex af,af'", "08"), ("srl (hl)", "cb3e"), ("cpl", "2f"), ("daa", "27"),
]


@pytest.mark.parametrize("line, hexbytes", HAND_CHECKED)
def test_hand_checked_encodings(line, hexbytes):
    assert asm(f"  {line}").hex() == hexbytes


def test_literals_and_operators():
    lookup = {"five": 5}.__getitem__
    cases = {
        "0x1F": 31, "$1F": 31, "#1F": 31, "1Fh": 31, "0FFh": 255, "0b101": 5, "%101": 5,
        "101b": 5, "'A'": 65, "1+2*3": 7, "(1+2)*3": 9, "-five": -5, "~0": -1,
        "1<<4|1": 17, "0xF0&0x3C^0x0F": 0x3F, "7/2": 3, "-7/2": -3, "7%3": 1, "-7%3": -1,
        "five*2-1": 9, "$+2": 0x102, "100>>2": 25,
    }
    for text, value in cases.items():
        assert evaluate(text, lookup, 0x100) == value, text


small = st.integers(-50, 50)


@st.composite
def expressions(draw, depth=0):
    if depth > 3 or draw(st.booleans()):
        v = draw(small)
        return f"({v})" if v < 0 else str(v)
    op = draw(st.sampled_from(["+", "-", "*", "&", "|", "^"]))
    return f"({draw(expressions(depth + 1))} {op} {draw(expressions(depth + 1))})"


@given(expressions())
def test_expressions_agree_with_python(text):
    assert evaluate(text, {}.__getitem__) == eval(text)  # same precedence for these operators


def test_directives(tmp_path):
    (tmp_path / "inc.asm").write_text("INCVAL equ 0x42\n  db INCVAL\n")
    (tmp_path / "main.asm").write_text(
        "  org 0x10\nstart:\n  db 1, 'A', \"hi\", -1\n  dw start, 0x1234\n"
        "  defs 3, 0xAA\n  ds 2\n  include \"inc.asm\"\nhere equ $\n  defb here\n  end\n"
        "  db 0x99 ; after END: ignored\n"
    )
    img = Assembler().assemble_file(tmp_path / "main.asm")
    assert img.binary(0x10) == bytes(
        [1, 0x41, 0x68, 0x69, 0xFF, 0x10, 0, 0x34, 0x12, 0xAA, 0xAA, 0xAA, 0, 0, 0x42, 0x1F]
    )
    assert img.symbols["start"] == 0x10 and img.symbols["INCVAL"] == 0x42
    assert img.symbols["here"] == 0x1F


@pytest.mark.parametrize(
    "source, line, message",
    [
        ("  nop\n  ld a, nowhere\n", 2, "undefined symbol 'nowhere'"),
        ("  ld q, 1\n", 1, "undefined symbol 'q'"),
        ("  ld hl, bc\n", 1, "bad operands for LD"),
        ("  ex hl, de\n", 1, "bad operands for EX"),
        ("  ld a, 256\n", 1, "out of range"),
        ("  ld bc, 0x10000\n", 1, "out of range"),
        ("  db 300\n", 1, "does not fit a byte"),
        ("  ld (ix+128), a\n", 1, "displacement out of range"),
        ("  jr far\n  ds 130\nfar: nop\n", 1, "JR target out of reach"),
        ("  djnz back\n", 1, "undefined symbol 'back'"),
        ("back: ds 200\n  djnz back\n", 2, "DJNZ target out of reach"),
        ("  im 3\n", 1, "bad operands for IM"),
        ("  rst 0x39\n", 1, "bad operands for RST"),
        ("  lx a, 1\n", 1, "unknown instruction, directive or macro 'lx'"),
        ("  ld a, (hl\n", 1, "unbalanced parentheses"),
        ("x: nop\nx: nop\n", 2, "'x' is defined twice"),
        ("  org later\nlater:\n", 1, "ORG needs a value known in the first pass"),
        ("  ld a, 1 +\n", 1, "expression ends early"),
        ("  db 'abc\n", 1, "unterminated string"),
        ("  REPT 2\n  nop\n", 1, "REPT without ENDM"),
        ("  ENDM\n", 1, "ENDM without MACRO or REPT"),
        ("m MACRO v\n  ld a, v\n  ENDM\n  m 1, 2\n", 4, "macro 'm' takes 1 argument(s), got 2"),
        ("  REPT later\n  nop\n  ENDM\nlater EQU 2\n", 1, "REPT needs a count known where it"),
        ("  REPT -1\n  nop\n  ENDM\n", 1, "REPT count -1 is outside 0..4096"),
        ("m MACRO\n  ENDM\nm MACRO\n  ENDM\n", 3, "macro 'm' is defined twice"),
        ("  MACRO\n  ENDM\n", 1, "MACRO needs a name"),
        ("  LOCAL x\n", 1, "LOCAL outside a MACRO or REPT body"),
        ("ld MACRO\n  ENDM\n", 1, "'ld' is an instruction or directive"),
        ("m MACRO add\n  nop\n  ENDM\n", 1, "macro parameter 'add' is an instruction or"),
        ("m MACRO hl\n  nop\n  ENDM\n", 1, "macro parameter 'hl' is an instruction or"),
        ("neg: nop\n", 1, "'neg' is an instruction or register name, not a symbol"),
        ("  nop\nPE EQU 3\n", 2, "'PE' is an instruction or register name, not a symbol"),
        ("m MACRO\n  LOCAL done, neg\nneg: nop\n  ENDM\n  m\n", 2,
         "LOCAL name 'neg' is an instruction or register name"),
    ],
)
def test_errors_name_file_and_line(source, line, message):
    with pytest.raises(AsmError) as e:
        Assembler().assemble_text(source, "prog.asm")
    assert e.value.messages[0].startswith(f"prog.asm:{line}: ")
    assert message in e.value.messages[0]


def test_error_inside_include_names_the_included_file(tmp_path):
    (tmp_path / "bad.inc").write_text("  nop\n  ld a, (ix+999)\n")
    (tmp_path / "top.asm").write_text("  nop\n  include \"bad.inc\"\n")
    with pytest.raises(AsmError) as e:
        Assembler().assemble_file(tmp_path / "top.asm")
    assert e.value.messages[0].startswith(f"{tmp_path / 'bad.inc'}:2: ")


def test_missing_include(tmp_path):
    (tmp_path / "top.asm").write_text("  include \"gone.asm\"\n")
    with pytest.raises(AsmError, match=r"top.asm:1: cannot read"):
        Assembler().assemble_file(tmp_path / "top.asm")


def test_cli_build_typo_writes_nothing(tmp_path, capsys):
    from impctl.host.cli import main

    src = tmp_path / "typo.asm"
    src.write_text("start: nop\n  jp strat\n")
    out = tmp_path / "out"
    assert main(["build", "--source", str(src), "--out", str(out)]) == 1
    assert f"{src}:2: undefined symbol 'strat'" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_build_outputs(tmp_path):
    from impctl.firmware.build import build

    b = build("bringup", tmp_path)
    rom = (tmp_path / "bringup.bin").read_bytes()
    assert len(rom) == hardware.ROM_SIZE and rom == b.rom
    ih = IntelHex(str(tmp_path / "bringup.hex"))
    assert all(ih[a] == v for a, v in b.image.memory.items())
    lst = (tmp_path / "bringup.lst").read_text()
    assert re.search(r"^0000  F3\s+4\s+di", lst, re.M)
    assert re.search(r"^\w{4}  20 \w\w\s+7/12\s+jr nz", lst, re.M)
    sym = (tmp_path / "bringup.sym").read_text()
    assert f"tick EQU 0x{b.symbol('tick'):04X}" in sym
    assert "can_send" in (tmp_path / "bringup.sym.json").read_text()


def test_generated_include_is_written_from_definitions(tmp_path):
    from impctl.firmware import hardware
    from impctl.firmware.build import build
    from impctl.protocol import dbc

    build("bringup", tmp_path)
    inc = (tmp_path / "impctl.inc").read_text()
    assert "GENERATED" in inc
    assert re.search(rf"^PORT_TICK_DONE\s+EQU {hardware.PORTS['PORT_TICK_DONE']}$", inc, re.M)
    assert re.search(rf"^ID_PING\s+EQU {dbc.message('PING').frame_id}$", inc, re.M)


@pytest.mark.skipif(shutil.which("pasmo") is None,
                    reason="pasmo is not installed (apt-get install pasmo) — cross-check skipped")
def test_pasmo_assembles_the_firmware_to_the_same_bytes(tmp_path):
    from impctl.firmware.build import FIRMWARE_DIR, SOURCES, build

    for name, source in SOURCES.items():
        b = build(name, tmp_path)
        hexfile = tmp_path / f"{name}.pasmo.hex"
        subprocess.run(
            ["pasmo", "--hex", "-I", str(tmp_path), "-I", str(FIRMWARE_DIR),
             str(FIRMWARE_DIR / source), str(hexfile)],
            check=True, capture_output=True, cwd=tmp_path,
        )
        theirs = IntelHex(str(hexfile)).todict()
        for a, v in b.image.memory.items():
            assert theirs.get(a) == v, f"{name}: byte at {a:#06x}"
        # pasmo fills the gaps between ORG blocks with zeros; it adds nothing else.
        assert all(v == 0 for a, v in theirs.items() if a not in b.image.memory)


# -- macros and repeats ----------------------------------------------------------------------
def test_rept_repeats_a_block_and_takes_an_equ_count():
    assert asm("N EQU 3\n  REPT N\n  inc hl\n  ENDM\n  nop\n") == bytes([0x23] * 3 + [0x00])
    assert asm("  REPT 2\n  REPT 2\n  nop\n  ENDR\n  inc a\n  ENDM\n") == \
        bytes([0, 0, 0x3C, 0, 0, 0x3C])
    assert asm("  REPT 0\n  nop\n  ENDM\n  halt\n") == bytes([0x76])


def test_a_macro_substitutes_its_parameters_as_whole_words():
    src = ("add16 MACRO rp, v\n  ld rp, v\n  add hl, rp\n  ENDM\n"
           "  add16 de, 0x1234\n  add16 bc, rpv\nrpv EQU 7\n")
    assert asm(src) == bytes([0x11, 0x34, 0x12, 0x19, 0x01, 0x07, 0x00, 0x09])


def test_local_labels_are_new_at_each_expansion_and_the_use_can_carry_a_label():
    src = ("wait MACRO\n  LOCAL again\nagain:\n  dec b\n  jr nz, again\n  ENDM\n"
           "first: wait\n  wait\n  jr first\n")
    img = Assembler().assemble_text(src)
    assert img.binary(0) == bytes([0x05, 0x20, 0xFD, 0x05, 0x20, 0xFD, 0x18, 0xF8])
    assert img.symbols["first"] == 0
    locals_ = sorted(k for k in img.symbols if k.startswith("again."))
    assert [img.symbols[k] for k in locals_] == [0, 3]


def test_macros_nest_and_a_comment_keeps_its_words():
    src = ("one MACRO reg\n  inc reg ; reg counts up\n  ENDM\n"
           "two MACRO reg\n  one reg\n  one reg\n  ENDM\n  two c\n")
    assert asm(src) == bytes([0x0C, 0x0C])
    img = Assembler().assemble_text(src)
    assert any("reg counts up" in s.line.text for s in img.statements)


def test_an_indented_label_with_a_colon_is_a_label():
    assert asm("  ld b, 2\n  loop: djnz loop\n") == bytes([0x06, 0x02, 0x10, 0xFE])


def test_an_error_inside_an_expansion_names_the_body_line_and_the_use():
    src = "bad MACRO\n  ld q, 1\n  ENDM\n  nop\n  bad\n"
    with pytest.raises(AsmError) as e:
        Assembler().assemble_text(src, "m.asm")
    assert e.value.messages[0].startswith("m.asm:2 (in the expansion at m.asm:5): ")


def test_macros_nested_without_end_are_refused():
    with pytest.raises(AsmError, match="nested deeper than 16"):
        Assembler().assemble_text("r MACRO\n  r\n  ENDM\n  r\n")
