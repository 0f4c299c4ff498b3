"""A two-pass Z-80 assembler for the common Zilog dialect (the subset pasmo and sjasmplus share).

Syntax per line: ``[label[:]] [mnemonic operands] [; comment]``. A label must start in column 0
or end in ``:``. Directives: ``ORG``, ``EQU``, ``DB``/``DEFB``/``DEFM``, ``DW``/``DEFW``,
``DS``/``DEFS`` (size[, fill]), ``INCLUDE "file"``, ``END``. Expressions: see :mod:`expr`.

Macros, as pasmo writes them: ``name MACRO [param, ...]`` … ``ENDM`` defines one (the
parameters are replaced as whole words by the arguments of a use, ``name arg, ...``);
``REPT count`` … ``ENDM`` (or ``ENDR``) repeats a block (the count: a number, or an
expression of EQUs defined above it); ``LOCAL name, ...`` inside either makes those labels
new at each expansion. An error inside an expansion names the body's line and the use.

Encoding is delegated to the ``z80`` package's instruction classes (one encoder for the whole
documented instruction set); parsing, symbols, directives, errors and outputs are ours. Any
error is reported as ``file:line: message`` and no image is produced.
"""

from __future__ import annotations

import contextlib
import re
from dataclasses import dataclass, field
from pathlib import Path

import z80 as zi

from .expr import ExprError, Undefined, evaluate
from .timing import tstates

_MNEMONICS: dict[str, type[zi.Instr]] = {
    name.lower(): getattr(zi, name)
    for name in zi.__all__
    if isinstance(getattr(zi, name), type)
    and issubclass(getattr(zi, name), zi.Instr)
    and getattr(zi, name) is not zi.Instr
    and name not in ("XIM", "XLD", "XNEG", "XNOP", "XPREFIX", "XRETN")
    and name not in ("JumpInstr", "CallInstr", "RetInstr")
}
_REGS: dict[str, object] = {
    "a": zi.A, "b": zi.B, "c": zi.C, "d": zi.D, "e": zi.E, "h": zi.H, "l": zi.L,
    "i": zi.IReg, "r": zi.R, "ixh": zi.IXH, "ixl": zi.IXL, "iyh": zi.IYH, "iyl": zi.IYL,
    "af": zi.AF, "af'": zi.AF2, "bc": zi.BC, "de": zi.DE, "hl": zi.HL, "sp": zi.SP,
    "ix": zi.IX, "iy": zi.IY,
}
_CONDS = {"nz": zi.NZ, "z": zi.Z, "nc": zi.NC, "c": zi.CF, "po": zi.PO, "pe": zi.PE,
          "p": zi.P, "m": zi.M}
_COND_MNEMONICS = {"jp", "jr", "call", "ret"}
_ALU_ONE = {"sub", "and", "or", "xor", "cp"}
_DIRECTIVES = {"org", "equ", "db", "defb", "defm", "dw", "defw", "ds", "defs", "include",
               "end"}
_BLOCKS = {"macro", "rept"}
_BLOCK_ENDS = {"endm", "endr"}
_MAX_DEPTH = 16
_INDEXED = re.compile(r"^(ix|iy)\s*([+-].*)?$", re.IGNORECASE)
_LABEL = re.compile(r"^([A-Za-z_.][A-Za-z0-9_.]*)\s*(:?)")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""A macro parameter or LOCAL name."""


def _reserved(name: str) -> bool:
    """An instruction, register, condition or directive name (lower case): never a symbol, a
    macro parameter or a LOCAL label."""
    return name in _MNEMONICS or name in _REGS or name in _CONDS or name in _DIRECTIVES


class AsmError(Exception):
    """One or more ``file:line: message`` errors; no image was produced."""

    def __init__(self, messages: list[str]) -> None:
        super().__init__("\n".join(messages))
        self.messages = messages


@dataclass(frozen=True)
class Line:
    """One source line."""

    file: str
    number: int
    text: str
    expanded_at: str = ""
    """Where the macro or REPT this line is the body of was used ("" outside one)."""

    def where(self) -> str:
        at = f" (in the expansion at {self.expanded_at})" if self.expanded_at else ""
        return f"{self.file}:{self.number}{at}"


@dataclass(frozen=True)
class Macro:
    """A MACRO's parameters and body lines, as written."""

    name: str
    params: tuple[str, ...]
    body: tuple[Line, ...]


@dataclass
class Statement:
    line: Line
    label: str | None
    op: str | None
    args: list[str]
    addr: int = 0
    data: bytes = b""
    tstates: tuple[int, ...] | None = None


@dataclass
class Image:
    """An assembled program: bytes by address, symbols, and the statements for the listing."""

    memory: dict[int, int]
    symbols: dict[str, int]
    """Every symbol by its name as first spelled (names are case-insensitive)."""
    statements: list[Statement]
    labels: set[str] = field(default_factory=set)
    """The names (as in ``symbols``) that are code/data labels rather than EQUs."""

    @property
    def start(self) -> int:
        return min(self.memory, default=0)

    @property
    def end(self) -> int:
        """One past the highest address written."""
        return max(self.memory, default=-1) + 1

    def binary(self, origin: int = 0, size: int | None = None, fill: int = 0xFF) -> bytes:
        """The bytes from ``origin`` to ``origin + size`` (default: to the last byte)."""
        size = self.end - origin if size is None else size
        out = bytearray([fill]) * size
        for a, v in self.memory.items():
            if origin <= a < origin + size:
                out[a - origin] = v
            else:
                raise ValueError(f"byte at {a:#06x} lies outside {origin:#06x}+{size:#x}")
        return bytes(out)


def split_args(text: str) -> list[str]:
    """Split operands at commas outside quotes and parentheses."""
    text = re.sub(r"\baf'", "af\x00", text, flags=re.IGNORECASE)
    out, cur, depth, quote = [], "", 0, ""
    for ch in text:
        if quote:
            cur += ch
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
            cur += ch
        elif ch == "(":
            depth += 1
            cur += ch
        elif ch == ")":
            depth -= 1
            cur += ch
        elif ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if quote:
        raise ExprError("unterminated string")
    if depth:
        raise ExprError("unbalanced parentheses")
    if cur.strip() or out:
        out.append(cur.strip())
    return [a.replace("\x00", "'") for a in out]


def strip_comment(text: str) -> str:
    if "'" not in text and '"' not in text:  # no string: the first ";" starts the comment
        i = text.find(";")
        return text if i < 0 else text[:i]
    quote = ""
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"" and not text[:i].lower().endswith("af"):
            quote = ch
        elif ch == ";":
            return text[:i]
    return text


def _split_comment(text: str) -> tuple[str, str, str]:
    """(code, ";" or "", comment) of a line."""
    code = strip_comment(text)
    return code, text[len(code):len(code) + 1], text[len(code) + 1:]


def _wrapped(text: str) -> bool:
    """True if the whole of ``text`` is one parenthesised group."""
    if not (text.startswith("(") and text.endswith(")")):
        return False
    depth = 0
    for i, ch in enumerate(text):
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0 and i != len(text) - 1:
            return False
    return True


class _Symbols:
    """The symbol table of an assembly: values by lower-cased name, which of them are labels,
    and the names defined so far in the present pass."""

    def __init__(self, defines: dict[str, int]) -> None:
        self.values: dict[str, int] = dict(defines)
        self.labels: set[str] = set()
        self.defined: set[str] = set()

    def lookup(self, name: str) -> int:
        try:
            return self.values[name.lower()]
        except KeyError:
            raise Undefined(name) from None

    def define(self, name: str, value: int | None, pass_no: int, label: bool) -> None:
        """A label (at ``value``) or an EQU (``value`` None: not known yet in the first pass)."""
        key = name.lower()
        if _reserved(key):
            # other Z-80 assemblers (pasmo) refuse it, and an operand naming it is ambiguous
            raise ExprError(f"'{name}' is an instruction or register name, not a symbol")
        if pass_no == 1 and (key in self.defined or (not label and key in self.labels)):
            raise ExprError(f"'{name}' is defined twice")
        if label and pass_no == 1:
            self.labels.add(key)
        self.defined.add(key)
        if value is not None:
            self.values[key] = value


class Assembler:
    """Assemble a file (and its includes) into an :class:`Image`."""

    def __init__(self, defines: dict[str, int] | None = None,
                 include_dirs: list[Path] | None = None) -> None:
        self.defines = dict(defines or {})
        self.include_dirs = [Path(d) for d in include_dirs or []]
        self.macros: dict[str, Macro] = {}
        self._early: dict[str, int] = {k.lower(): v for k, v in self.defines.items()}
        self._expansions = 0

    # -- reading -------------------------------------------------------------------------------
    def _read(self, path: Path, stack: tuple[Path, ...], at: Line | None) -> list[Statement]:
        name = str(path)
        if path.resolve() in stack:
            raise AsmError([f"{at.where() if at else name}: recursive INCLUDE of '{name}'"])
        try:
            text = path.read_text()
        except OSError as e:
            where = at.where() if at else name
            raise AsmError([f"{where}: cannot read '{name}': {e.strerror}"]) from None
        return self._statements(text, name, (path, *stack))

    def _statements(self, text: str, name: str,
                    files: tuple[Path, ...] = ()) -> list[Statement]:
        """The statements of one source text (blank and comment-only lines dropped), its macros
        and REPT blocks expanded and its INCLUDEs read in place (``files``: the file the text
        is, then the files that include it; none for a text without a file)."""
        lines = [Line(name, n, raw) for n, raw in enumerate(text.splitlines(), 1)]
        return self._expand(lines, 0, files)

    @staticmethod
    def _head(line: Line) -> tuple[str | None, str, str]:
        """(label, first word as written, the rest) of a line, the word not checked: a name
        is a label when it ends in ':' or stands in column 0 and is no instruction or
        directive (but ``name MACRO``)."""
        text = strip_comment(line.text).rstrip()
        m = _LABEL.match(text.lstrip())
        label = None
        body = text.strip()
        if m and (m.group(2) or not text[:1].isspace()):
            label, body = m.group(1), text.lstrip()[m.end():].strip()
        parts = body.split(None, 1)
        word = parts[0] if parts else ""
        if label and not m.group(2) and word.lower() != "macro" and \
                label.lower() in (_MNEMONICS.keys() | _DIRECTIVES | _BLOCKS | _BLOCK_ENDS):
            # a mnemonic in column 0 ("nop", "endm"), not a label
            parts = text.split(None, 1)
            label, word = None, parts[0]
        return label, word, parts[1] if len(parts) > 1 else ""

    def _block(self, lines: list[Line], i: int) -> tuple[list[Line], int]:
        """The body of the MACRO or REPT opened at ``lines[i]`` and the index after its end."""
        depth, j = 1, i + 1
        while j < len(lines):
            word = self._head(lines[j])[1].lower()
            depth += word in _BLOCKS
            depth -= word in _BLOCK_ENDS
            if depth == 0:
                return lines[i + 1:j], j + 1
            j += 1
        raise AsmError([f"{lines[i].where()}: {self._head(lines[i])[1].upper()} without ENDM"])

    def _include(self, st: Statement, files: tuple[Path, ...]) -> list[Statement]:
        if not files:
            raise AsmError([f"{st.line.where()}: INCLUDE needs a file, not text"])
        if len(st.args) != 1 or not re.fullmatch(r"[\"'].*[\"']", st.args[0]):
            raise AsmError([f"{st.line.where()}: INCLUDE expects one quoted file name"])
        inc = self._find(files[0].parent, st.args[0][1:-1])
        out = [Statement(st.line, st.label, None, [])] if st.label else []
        return out + self._read(inc, tuple(f.resolve() for f in files), st.line)

    def _expand(self, lines: list[Line], depth: int,
                files: tuple[Path, ...] = ()) -> list[Statement]:
        out: list[Statement] = []
        i = 0
        while i < len(lines):
            line = lines[i]
            label, word, rest = self._head(line)
            word = word.lower()
            try:
                if word == "macro":
                    body, i = self._block(lines, i)
                    self._define(line, label, rest, body)
                    continue
                if word == "rept":
                    body, i = self._block(lines, i)
                    count = self._count(rest)
                    if label:
                        out.append(Statement(line, label, None, []))
                    for _ in range(count):
                        out.extend(self._instance(line, body, {}, depth, files))
                    continue
                if word in _BLOCK_ENDS:
                    raise ExprError(f"{word.upper()} without MACRO or REPT")
                if word == "local":
                    raise ExprError("LOCAL outside a MACRO or REPT body")
                if word in self.macros:
                    mac = self.macros[word]
                    args = split_args(rest) if rest.strip() else []
                    if len(args) != len(mac.params):
                        raise ExprError(f"macro '{mac.name}' takes {len(mac.params)} "
                                        f"argument(s), got {len(args)}")
                    if label:
                        out.append(Statement(line, label, None, []))
                    out.extend(self._instance(line, list(mac.body),
                                              dict(zip(mac.params, args, strict=True)), depth,
                                              files))
                    i += 1
                    continue
                st = self._parse(line)
            except ExprError as e:
                raise AsmError([f"{line.where()}: {e}"]) from None
            i += 1
            if st is None:
                continue
            if st.op == "include":
                out.extend(self._include(st, files))
                continue
            out.append(st)
            if st.op == "equ":
                self._note_equ(st)
            if st.op == "end":  # END ends the source: later lines are not read
                break
        return out

    def _define(self, line: Line, name: str | None, rest: str, body: list[Line]) -> None:
        if not name:
            raise ExprError("MACRO needs a name")
        key = name.lower()
        if key in _MNEMONICS or key in _DIRECTIVES or key in _BLOCKS or key in _BLOCK_ENDS:
            raise ExprError(f"'{name}' is an instruction or directive, not a macro name")
        if key in self.macros:
            raise ExprError(f"macro '{name}' is defined twice")
        params = tuple(p.strip() for p in split_args(rest)) if rest.strip() else ()
        for p in params:
            if not _NAME.fullmatch(p):
                raise ExprError(f"macro parameter '{p}' is not a name")
            if _reserved(p.lower()):
                # it would replace the instruction or register of that name in the body
                raise ExprError(f"macro parameter '{p}' is an instruction or register name")
        self.macros[key] = Macro(name, params, tuple(body))

    def _early_value(self, name: str) -> int:
        """A symbol's value before the passes: the defines and the EQUs known so far."""
        if name.lower() in self._early:
            return self._early[name.lower()]
        raise Undefined(name)

    def _count(self, text: str) -> int:
        try:
            n = evaluate(text.strip(), self._early_value, 0)
        except Undefined as e:
            raise ExprError(f"REPT needs a count known where it stands ({e})") from None
        if not 0 <= n <= 4096:
            raise ExprError(f"REPT count {n} is outside 0..4096")
        return n

    def _note_equ(self, st: Statement) -> None:
        """Keep an EQU's value if it is known already (REPT counts may use it)."""
        with contextlib.suppress(Undefined, ExprError):
            self._early[st.label.lower()] = evaluate(st.args[0], self._early_value, 0)

    def _instance(self, at: Line, body: list[Line], args: dict[str, str], depth: int,
                  files: tuple[Path, ...]) -> list[Statement]:
        """One expansion of ``body`` used at ``at``: parameters replaced, LOCAL labels renamed."""
        if depth >= _MAX_DEPTH:
            raise AsmError([f"{at.where()}: macros nested deeper than {_MAX_DEPTH}"])
        self._expansions += 1
        subst = {k.lower(): v for k, v in args.items()}
        lines: list[Line] = []
        for b in body:
            _, word, rest = self._head(b)
            if word.lower() == "local":
                for name in split_args(rest):
                    if not _NAME.fullmatch(name.strip()):
                        raise AsmError([f"{b.where()}: LOCAL name '{name}' is not a name"])
                    if _reserved(name.strip().lower()):
                        raise AsmError([f"{b.where()}: LOCAL name '{name.strip()}' is an "
                                        "instruction or register name"])
                    subst[name.strip().lower()] = f"{name.strip()}._{self._expansions}"
                continue
            text = b.text
            if subst:
                code, semi, comment = _split_comment(text)
                code = re.sub(r"[A-Za-z_.][A-Za-z0-9_.]*",
                              lambda m: subst.get(m.group(0).lower(), m.group(0)), code)
                text = code + semi + comment
            lines.append(Line(b.file, b.number, text, at.where()))
        return self._expand(lines, depth + 1, files)

    def _find(self, here: Path, name: str) -> Path:
        """An INCLUDE file: beside the including file first, then in the include dirs."""
        for d in (here, *self.include_dirs):
            if (d / name).is_file():
                return d / name
        return here / name

    def _parse(self, line: Line) -> Statement | None:
        if not strip_comment(line.text).strip():
            return None
        label, word, rest = self._head(line)
        if not word:
            return Statement(line, label, None, [])
        op = word.lower()
        args = split_args(rest) if rest else []
        if op not in _MNEMONICS and op not in _DIRECTIVES:
            raise ExprError(f"unknown instruction, directive or macro '{word}'")
        if op == "equ" and label is None:
            raise ExprError("EQU needs a name")
        return Statement(line, label, op, args)

    # -- operands ------------------------------------------------------------------------------
    def _operand(self, text: str, value, allow_cond: bool):
        low = text.strip().lower()
        if allow_cond and low in _CONDS:
            return _CONDS[low]
        if low in _REGS:
            return _REGS[low]
        if _wrapped(low):
            inner = low[1:-1].strip()
            if inner in ("hl", "bc", "de", "sp", "c", "ix", "iy"):
                return zi.At(_REGS[inner])
            m = _INDEXED.match(inner)
            if m:
                disp = value("0" + (m.group(2) or "").strip())
                return zi.At(_REGS[m.group(1).lower()], disp)
            return zi.At(value(text.strip()[1:-1]))
        return value(text)

    def _instruction(self, st: Statement, value) -> zi.Instr:
        cls = _MNEMONICS[st.op]
        args = st.args
        if st.op in _ALU_ONE and len(args) == 2 and args[0].strip().lower() == "a":
            args = args[1:]
        ops = []
        for i, a in enumerate(args):
            cond_slot = st.op in _COND_MNEMONICS and i == 0 and (len(args) == 2 or st.op == "ret")
            ops.append(self._operand(a, value, cond_slot))
        try:
            return cls(*ops)
        except TypeError:
            raise ExprError(f"wrong number of operands for {st.op.upper()}") from None
        except zi.InstrError as e:
            raise ExprError(f"bad operands for {st.op.upper()}: {e.reason}") from None

    # -- data ----------------------------------------------------------------------------------
    @staticmethod
    def _data(st: Statement, value) -> bytes:
        out = bytearray()
        if not st.args:
            raise ExprError(f"{st.op.upper()} needs at least one value")
        for a in st.args:
            if st.op in ("db", "defb", "defm") and len(a) >= 2 and a[0] in "'\"" and a[-1] == a[0]:
                body = a[1:-1]
                if len(body) != 1 or a[0] == '"':
                    out += body.encode("latin-1")
                    continue
            v = int(a) if a.isdigit() else value(a)  # (the generated tables: plain numbers)
            if st.op in ("db", "defb", "defm"):
                if not -0x80 <= v <= 0xFF:
                    raise ExprError(f"value {v} does not fit a byte")
                out.append(v & 0xFF)
            else:
                if not -0x8000 <= v <= 0xFFFF:
                    raise ExprError(f"value {v} does not fit a word")
                out += (v & 0xFFFF).to_bytes(2, "little")
        return bytes(out)

    # -- passes --------------------------------------------------------------------------------
    def assemble_file(self, path: str | Path) -> Image:
        return self.assemble(self._read(Path(path), (), None))

    def assemble_text(self, text: str, name: str = "<text>") -> Image:
        return self.assemble(self._statements(text, name))

    def assemble(self, stmts: list[Statement]) -> Image:
        """Two passes over ``stmts`` (the first sizes every statement and defines the labels,
        the second encodes), then the image."""
        sy = _Symbols(dict(self.defines))
        for pass_no in (1, 2):
            errors = self._pass(stmts, sy, pass_no)
            if errors:
                raise AsmError(errors)
        return self._image(stmts, sy)

    def _pass(self, stmts: list[Statement], sy: _Symbols, pass_no: int) -> list[str]:
        pc = 0
        sy.defined = set()
        errors: list[str] = []
        for st in stmts:
            st.addr = pc
            try:
                pc = self._statement(st, sy, pass_no, pc)
                if pc > 0x10000:
                    raise ExprError("code runs past address 0xFFFF")
            except ExprError as e:
                errors.append(f"{st.line.where()}: {e}")
        return errors

    def _statement(self, st: Statement, sy: _Symbols, pass_no: int, pc: int) -> int:
        """One statement in one pass: its label, then its directive or instruction; returns
        the address after it."""
        unknown: list[str] = []

        def value(text: str) -> int:  # in the first pass an undefined name counts as 0
            try:
                return evaluate(text, sy.lookup, st.addr)
            except Undefined as e:
                if pass_no == 1:
                    unknown.append(e.name)
                    return 0
                raise

        if st.label and st.op != "equ":
            sy.define(st.label, pc, pass_no, label=True)
        if st.op is None or st.op == "end":
            return pc
        if st.op == "equ":
            self._equ(st, sy, pass_no, pc)
            return pc
        if st.op == "org":
            if len(st.args) != 1:
                raise ExprError("ORG expects one address")
            pc = self._known(st.args[0], sy.lookup, pc, "ORG")
            if not 0 <= pc <= 0xFFFF:
                raise ExprError(f"ORG address {pc:#x} is outside 0..0xFFFF")
            st.addr = pc
            return pc
        if st.op in ("ds", "defs"):
            st.data = self._space(st, sy, value, pc)
        elif st.op in ("db", "defb", "defm", "dw", "defw"):
            st.data = self._data(st, value)
        else:
            st.data = self._code(st, value, unknown, pass_no, pc)
        return pc + len(st.data)

    @staticmethod
    def _equ(st: Statement, sy: _Symbols, pass_no: int, pc: int) -> None:
        if len(st.args) != 1:
            raise ExprError("EQU expects one value")
        try:
            v = evaluate(st.args[0], sy.lookup, pc)
        except Undefined:
            if pass_no == 2:
                raise
            v = None  # known in the second pass
        sy.define(st.label, v, pass_no, label=False)

    def _space(self, st: Statement, sy: _Symbols, value, pc: int) -> bytes:
        if not 1 <= len(st.args) <= 2:
            raise ExprError("DS expects a size and an optional fill byte")
        size = self._known(st.args[0], sy.lookup, pc, "DS")
        fill = value(st.args[1]) if len(st.args) == 2 else 0
        if size < 0:
            raise ExprError(f"DS size {size} is negative")
        if not -0x80 <= fill <= 0xFF:
            raise ExprError(f"DS fill {fill} does not fit a byte")
        return bytes([fill & 0xFF]) * size

    def _code(self, st: Statement, value, unknown: list[str], pass_no: int, pc: int) -> bytes:
        try:
            instr = self._instruction(st, value)
        except ExprError:
            if unknown:  # a placeholder made it invalid: name the real cause
                raise Undefined(unknown[0]) from None
            raise
        if pass_no == 1:
            return bytes(instr.size)
        try:
            data = instr.encode(pc)
        except zi.InstrError as e:
            raise ExprError(_reword(st, e.reason)) from None
        st.tstates = tstates(data)
        return data

    def _image(self, stmts: list[Statement], sy: _Symbols) -> Image:
        spelled = {k.lower(): k for k in self.defines}
        for st in stmts:
            if st.label:
                spelled.setdefault(st.label.lower(), st.label)
        memory: dict[int, int] = {}
        for st in stmts:
            for i, b in enumerate(st.data):
                a = st.addr + i
                if a in memory:
                    raise AsmError([f"{st.line.where()}: overwrites address {a:#06x}"])
                memory[a] = b
        named = {spelled[k]: v for k, v in sy.values.items()}
        return Image(memory, named, stmts, {spelled[k] for k in sy.labels})

    @staticmethod
    def _known(text: str, lookup, pc: int, what: str) -> int:
        try:
            return evaluate(text, lookup, pc)
        except Undefined as e:
            raise ExprError(f"{what} needs a value known in the first pass ({e})") from None


def _reword(st: Statement, reason: str) -> str:
    """The encoder's range complaints, in the assembler's words."""
    if "out of range" in reason and st.op in ("jr", "djnz"):
        return f"{st.op.upper()} target out of reach (-128..+127 bytes): {reason}"
    if "displacement" in reason:
        return f"index displacement out of range (-128..127): {reason}"
    if "does not fit" in reason:
        return f"value out of range: {reason}"
    return reason
