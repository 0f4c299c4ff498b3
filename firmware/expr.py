"""Expressions of the Zilog assembler dialect that pasmo and sjasmplus also accept.

Literals: decimal ``42``; hex ``0x2A``, ``$2A``, ``#2A``, ``2Ah``; binary ``0b101010``,
``%101010``, ``101010b``; characters ``'*'``; ``$`` alone is the current address.
Operators, loosest first: ``|``, ``^``, ``&``, ``<< >>``, ``+ -``, ``* / %``, unary ``- + ~``;
parentheses group. Arithmetic is on Python integers; ``/`` and ``%`` truncate toward zero as in C.
"""

from __future__ import annotations

import re
from collections.abc import Callable

_TOKEN = re.compile(
    r"\s*(?:"
    r"(?P<char>'(?:[^'\\]|\\.)')"
    r"|(?P<num>\$[0-9A-Fa-f]+|#[0-9A-Fa-f]+|%[01]+|[0-9][0-9A-Za-z_]*)"
    r"|(?P<name>[A-Za-z_.][A-Za-z0-9_.]*)"
    r"|(?P<op><<|>>|[-+*/%&|^~()$])"
    r")"
)

_BINARY: dict[str, tuple[int, Callable[[int, int], int]]] = {
    "|": (1, lambda a, b: a | b),
    "^": (2, lambda a, b: a ^ b),
    "&": (3, lambda a, b: a & b),
    "<<": (4, lambda a, b: a << b),
    ">>": (4, lambda a, b: a >> b),
    "+": (5, lambda a, b: a + b),
    "-": (5, lambda a, b: a - b),
    "*": (6, lambda a, b: a * b),
    "/": (6, lambda a, b: _cdiv(a, b)),
    "%": (6, lambda a, b: a - b * _cdiv(a, b)),
}


class ExprError(ValueError):
    """A malformed expression or an unknown symbol."""


class Undefined(ExprError):
    """An expression names a symbol that has no value (yet)."""

    def __init__(self, name: str) -> None:
        super().__init__(f"undefined symbol '{name}'")
        self.name = name


def _cdiv(a: int, b: int) -> int:
    if b == 0:
        raise ExprError("division by zero")
    q = abs(a) // abs(b)
    return q if (a < 0) == (b < 0) else -q


def parse_number(text: str) -> int:
    """The value of one numeric literal."""
    t = text.lower()
    try:
        if t.startswith(("$", "#")):
            return int(t[1:], 16)
        if t.startswith("%"):
            return int(t[1:], 2)
        if t.startswith(("0x", "0b")) and not t.endswith("h"):
            return int(t, 0)
        if t.endswith("h"):
            return int(t[:-1], 16)
        if t.endswith("b") and set(t[:-1]) <= {"0", "1"}:
            return int(t[:-1], 2)
        return int(t, 10)
    except ValueError:
        raise ExprError(f"bad number '{text}'") from None


def tokenize(text: str) -> list[tuple[str, str]]:
    """(kind, text) pairs; kind is char, num, name or op."""
    out: list[tuple[str, str]] = []
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise ExprError(f"unexpected character '{text[pos:].strip()[:1]}'")
        kind = m.lastgroup
        assert kind is not None
        out.append((kind, m.group(kind)))
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text: str, lookup: Callable[[str], int], here: int | None) -> None:
        self.toks = tokenize(text)
        self.i = 0
        self.lookup = lookup
        self.here = here
        self.text = text

    def peek(self) -> tuple[str, str] | None:
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self) -> tuple[str, str]:
        tok = self.peek()
        if tok is None:
            raise ExprError(f"expression ends early: '{self.text.strip()}'")
        self.i += 1
        return tok

    def expression(self, min_prec: int = 1) -> int:
        left = self.unary()
        while True:
            tok = self.peek()
            if tok is None or tok[0] != "op" or tok[1] not in _BINARY:
                return left
            prec, fn = _BINARY[tok[1]]
            if prec < min_prec:
                return left
            self.take()
            left = fn(left, self.expression(prec + 1))

    def unary(self) -> int:
        kind, text = self.take()
        if kind == "op" and text == "-":
            return -self.unary()
        if kind == "op" and text == "+":
            return self.unary()
        if kind == "op" and text == "~":
            return ~self.unary()
        if kind == "op" and text == "(":
            v = self.expression()
            if self.take() != ("op", ")"):
                raise ExprError("')' expected")
            return v
        if kind == "op" and text == "$":
            if self.here is None:
                raise ExprError("'$' has no value here")
            return self.here
        if kind == "num":
            return parse_number(text)
        if kind == "char":
            body = text[1:-1]
            return ord(body[1]) if body.startswith("\\") else ord(body)
        if kind == "name":
            return self.lookup(text)
        raise ExprError(f"unexpected '{text}'")


def evaluate(text: str, lookup: Callable[[str], int], here: int | None = None) -> int:
    """Evaluate ``text``; ``lookup`` gives a symbol's value or raises :class:`Undefined`."""
    if not text.strip():
        raise ExprError("expression expected")
    p = _Parser(text, lookup, here)
    v = p.expression()
    if p.peek() is not None:
        raise ExprError(f"unexpected '{p.peek()[1]}' in '{text.strip()}'")
    return v
