"""Tokens of a ``.POMDP`` file and its ``#!psrverify`` naming comments.

A number token is taken greedily (``0.5.5`` and ``0x1`` are one token each) so
that a malformed number is reported as a bad number at its line, not as a
wrong count of numbers; :mod:`psrverify.numeric` then decides what it is.
"""

from __future__ import annotations

import json
import re
from typing import NamedTuple

from psrverify.errors import CassandraError

__all__ = [
    "Tok",
    "Lexed",
    "tokenize",
    "is_token",
    "short",
    "PREAMBLE",
    "SECTIONS",
    "STATEMENTS",
    "RESERVED",
    "WHAT",
]

_TOKEN = re.compile(
    r"""
      (?P<space>[ \t\r\f\v]+)
    | (?P<num>[+-]?(?=\.?[0-9])(?:[0-9A-Za-z_./]|(?<=[eE])[+-])+)
    | (?P<name>[A-Za-z][A-Za-z0-9_-]*)
    | (?P<colon>:)
    | (?P<star>\*)
    | (?P<bad>.)
    """,
    re.VERBOSE,
)
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")
_PRAGMA = re.compile(r"#!psrverify\b\s*(?P<key>[A-Za-z]*)\s*(?P<colon>:?)\s*(?P<value>.*?)\s*\Z")

PREAMBLE = ("discount", "values", "states", "actions", "observations")
SECTIONS = ("T", "O", "R", "OO")
STATEMENTS = frozenset(PREAMBLE + ("start",) + SECTIONS)
#: Words a written name must avoid: pomdp-solve's lexer makes them keywords.
RESERVED = frozenset(
    PREAMBLE + SECTIONS + ("start", "include", "exclude", "uniform", "identity", "reset", "reward", "cost")
)
WHAT = {"states": "state", "actions": "action", "observations": "observation"}


class Tok(NamedTuple):
    """One token: ``kind`` is ``num``, ``name``, ``colon`` or ``star``."""

    kind: str
    text: str
    line: int


class Lexed(NamedTuple):
    """A file's tokens, its ``#!psrverify`` name lists (with their lines) and its last line."""

    toks: list[Tok]
    pragmas: dict[str, tuple[list[str], int]]
    last_line: int


def is_token(name: str) -> bool:
    """Whether ``name`` can be written as a name in a ``.POMDP`` file."""
    return bool(_NAME.match(name)) and name not in RESERVED


def short(text: str, *, quote: bool = True) -> str:
    """A token as messages show it: quoted (names) or bare (numbers), cut if very long."""
    if len(text) > 40:
        return f"{text[:24]}... ({len(text)} characters)"
    return repr(text) if quote else text


def tokenize(text: str, source: str) -> Lexed:
    """Split ``text`` into tokens (comments dropped, ``#!psrverify`` comments read)."""
    toks: list[Tok] = []
    pragmas: dict[str, tuple[list[str], int]] = {}
    lines = text.split("\n")
    last_line = max(1, len(lines) - (1 if text.endswith("\n") else 0))
    append = toks.append
    for number, raw in enumerate(lines, start=1):
        body, hash_, comment = raw.partition("#")
        if hash_ and comment.startswith("!psrverify"):
            _pragma("#" + comment, number, source, pragmas)
        for match in _TOKEN.finditer(body):
            kind = match.lastgroup
            assert kind is not None  # every alternative of _TOKEN is a named group
            if kind == "space":
                continue
            if kind == "bad":
                char = match.group()
                raise CassandraError(
                    f"unexpected character {char!r} (U+{ord(char):04X}): a .POMDP file holds "
                    "names, numbers, ':', '*' and '#' comments",
                    where=f"{source}:{number}",
                )
            append(Tok(kind, match.group(), number))
    return Lexed(toks, pragmas, last_line)


def _pragma(comment: str, line: int, source: str, pragmas: dict[str, tuple[list[str], int]]) -> None:
    where = f"{source}:{line}"
    match = _PRAGMA.match(comment)
    key = match.group("key") if match else ""
    if match is None or key not in WHAT or not match.group("colon"):
        raise CassandraError(
            "a '#!psrverify' comment must read '#!psrverify states: [...]' (or actions:, "
            "observations:) with a JSON list of names",
            where=where,
        )
    try:
        names = json.loads(match.group("value"))
    except (ValueError, RecursionError) as exc:
        raise CassandraError(f"#!psrverify {key}: is not a JSON list of strings ({exc})", where=where) from None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise CassandraError(f"#!psrverify {key}: expected a JSON list of strings", where=where)
    if key in pragmas:
        raise CassandraError(f"#!psrverify {key}: given twice (first on line {pragmas[key][1]})", where=where)
    pragmas[key] = (names, line)
