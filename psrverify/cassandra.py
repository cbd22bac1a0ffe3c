"""Read and write Cassandra's ``.POMDP`` text format (pomdp.org, pomdp-solve), exactly.

Reading (:func:`load`, :func:`loads`) follows pomdp-solve's grammar: a preamble
(``discount:``, ``values:``, ``states:``, ``actions:``, ``observations:``, in any
order), an optional ``start``, then ``T:``, ``O:`` and ``R:`` lines in their
entry, row and matrix forms, with names or indices, ``*`` wildcards and the
keywords ``uniform``, ``identity`` and ``reset``; ``#`` starts a comment;
newlines are ordinary white space; a later line overrides an earlier one (last
one wins), entry by entry.  Every number is read from its text as a
:class:`~fractions.Fraction` (``0.95`` is exactly 19/20), never through a float.

Semantics worth knowing:

- A row never set is all zeros, and every row must sum to *exactly* 1:
  ``0.333333 0.333333 0.333333`` sums to 0.999999 and is rejected, naming the
  row, its sum and the line that last set it.  ``renormalise=True`` (the CLI's
  ``--renormalise``) divides every row of T, O, ``OO:`` and the start vector by
  its exact sum instead, so that row becomes exactly 1/3 each; the POMDP's
  ``origin`` then says how many rows were changed.  Rows summing to 0 are
  errors either way; negative entries and entries above 1 always are.
- ``start:`` takes a vector, ``uniform``, one state (a name, or an index as in
  ``floatreset.pomdp``'s ``start: 0``), or ``start include:`` /
  ``start exclude:`` and a list of states (uniform over the included ones).
  Without a ``start`` the start belief is uniform, as in pomdp-solve.
- ``T: a : s reset`` sets the row to the start belief (pomdp-solve semantics).
  ``uniform`` is exactly ``1/n``.  ``O: a identity`` is accepted when
  ``|S| = |O|`` (an extension; pomdp-solve allows ``identity`` for ``T:`` only).
- ``R:`` takes ``R: a : s : s' : o v`` (one value), ``R: a : s : s'`` and a row
  over observations, or ``R: a : s`` and a ``|S| x |O|`` matrix (rows ``s'``).
  Rewards land in :attr:`POMDP.rewards`, expanded to ``(a, s, s', o)`` entries,
  zeros dropped.  ``discount:`` must lie in [0, 1]; a missing one is ``None``,
  a missing ``values:`` is ``reward``.  ``states:``, ``actions:`` and
  ``observations:`` are required; declared by count, their names are
  ``"0" .. "n-1"``.  A keyword (``T``, ``uniform``, ``start`` ...) cannot be a
  name, as in pomdp-solve, whose lexer reserves them.
- Every problem is a :class:`~psrverify.errors.CassandraError` whose ``where``
  is ``source:line``.  Sizes are bounded (``MAX_SIZE`` per set, ``MAX_CELLS``
  T/O entries, ``MAX_REWARDS`` expanded rewards) so that no input exhausts memory.

Extensions (pomdp-solve and SARSOP do not read them; :func:`dumps` uses them
only when a model needs them):

- ``OO: a : s : s'`` and a row over observations, or ``OO: a : s : s' : o p``
  (the rule of ``floatreset.pomdp``): the observation distribution for that one
  transition ``s -> s'`` under ``a``, replacing ``O: a : s'`` there, so the
  observation may depend on the previous state too.  It maps onto
  :attr:`POMDP.observation_overrides`.  A key's row starts from all zeros when
  first mentioned and must sum to 1 like any other row.
- Exact fractions ``p/q`` wherever a number may stand: ``1/3``.
- A comment ``#!psrverify observations: ["2-1", "2+10"]`` (a JSON list) names
  what was declared by count, for names that are not Cassandra tokens.

Writing (:func:`dumps`, :func:`dump`) is exact, so ``loads(dumps(m))`` gives
back ``m``: every name, entry, override, reward, the discount and ``values``.
The number policy: a Fraction whose decimal expansion terminates is written as
that decimal (``0.95``, ``0.125``, ``-100``), which every reader of the format
understands; any other (``1/3``) is written as the exact fraction ``1/3``,
which only this reader accepts, and the file's header says so.  Pass
``decimals=k`` to round those values to ``k`` places instead, for pomdp-solve
or SARSOP: the file is then no longer exact (its rows may miss 1 by about
``10**-k``; load it back with ``renormalise=True``).  Names that are tokens
(``[A-Za-z][A-Za-z0-9_-]*`` and no keyword) are written as names; otherwise
(Pocman's ``2-1``, ``2+10``) the set is written as a count plus a
``#!psrverify`` comment with the names, and lines refer to indices.  Matrices
with more than ``DENSE_LIMIT`` states are written as sparse entry lines;
rewards are written with ``*`` where a whole range shares one value.  A model
without a discount is written without a ``discount:`` line (pomdp-solve needs
one); ``state_labels`` and ``origin`` are not part of the format.

>>> m = loads("discount: 0.95  states: 2  actions: a  observations: o  "
...           "start: 1/3 2/3  T: a identity  O: a uniform")
>>> m.start, m.discount
((Fraction(1, 3), Fraction(2, 3)), Fraction(19, 20))
>>> print(dumps(m).split("start:")[1].split()[0:2])
['1/3', '2/3']
>>> loads(dumps(m)).start == m.start
True
"""

from __future__ import annotations

import itertools
import json
import os
import re
import tempfile
from collections.abc import Iterable, Sequence
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

from psrverify.errors import CassandraError, ModelError, did_you_mean
from psrverify.pomdp import POMDP

__all__ = ["load", "loads", "dumps", "dump", "DENSE_LIMIT", "MAX_CELLS", "MAX_SIZE", "MAX_REWARDS"]

#: Above this many states, :func:`dumps` writes T and O as sparse entry lines.
DENSE_LIMIT = 32
#: The reader refuses models whose dense exact tables T and O would exceed this
#: many entries: psrverify keeps every entry as a Fraction.
MAX_CELLS = 10_000_000
#: Most states, actions or observations a file may declare.
MAX_SIZE = 100_000
#: Most expanded ``(a, s, s', o)`` reward entries a file may define.
MAX_REWARDS = 5_000_000
#: Largest decimal exponent accepted in a number (``1e-400`` is fine, ``1e99999`` is not).
MAX_EXPONENT = 1000

_ZERO = Fraction(0)
_ONE = Fraction(1)

_TOKEN = re.compile(
    r"""
      (?P<space>[ \t\r\f\v]+)
    | (?P<num>[+-]?(?:[0-9]+/[0-9]+|(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][+-]?[0-9]+)?))
    | (?P<name>[A-Za-z][A-Za-z0-9_-]*)
    | (?P<colon>:)
    | (?P<star>\*)
    | (?P<bad>.)
    """,
    re.VERBOSE,
)
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")
_PRAGMA = re.compile(r"#!psrverify\b\s*(?P<key>[A-Za-z]*)\s*(?P<colon>:?)\s*(?P<value>.*?)\s*\Z")

_PREAMBLE = ("discount", "values", "states", "actions", "observations")
_SECTIONS = ("T", "O", "R", "OO")
_STATEMENTS = frozenset(_PREAMBLE + ("start",) + _SECTIONS)
#: Words a written name must avoid: pomdp-solve's lexer makes them keywords.
_RESERVED = frozenset(
    _PREAMBLE + _SECTIONS + ("start", "include", "exclude", "uniform", "identity", "reset", "reward", "cost")
)
_WHAT = {"states": "state", "actions": "action", "observations": "observation"}


class _Tok(NamedTuple):
    kind: str  # "num", "name", "colon", "star"
    text: str
    line: int


def _short(text: str, *, quote: bool = True) -> str:
    """A token as messages show it: quoted (names) or bare (numbers), cut if very long."""
    if len(text) > 40:
        return f"{text[:24]}... ({len(text)} characters)"
    return repr(text) if quote else text


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def _show(tok: _Tok | None) -> str:
    return "the end of the file" if tok is None else _short(tok.text)


# ----------------------------------------------------------------------------- reader
class _Reader:
    """One pass over the tokens of one file; builds the exact tables as it goes."""

    def __init__(self, text: str, source: str, renormalise: bool) -> None:
        self.source = source
        self.renormalise = renormalise
        self.toks: list[_Tok] = []
        self.pragmas: dict[str, tuple[list[str], int]] = {}
        self.last_line = 1
        self._tokenize(text)
        self.pos = 0
        self.numbers: dict[str, Fraction] = {}
        # preamble
        self.decl: dict[str, tuple[list[str] | int, int]] = {}
        self.discount: Fraction | None = None
        self.values = "reward"
        self.start: list[Fraction] | None = None
        self.start_line = 0
        self.sections_open = False
        # filled when the first section begins
        self.n: dict[str, int] = {}
        self.index: dict[str, dict[str, int]] = {}
        self.T: list[list[list[Fraction]]] = []
        self.T_line: list[list[int]] = []
        self.O: list[list[list[Fraction]]] = []
        self.O_line: list[list[int]] = []
        self.OO: dict[tuple[int, int, int], tuple[list[Fraction], int]] = {}
        self.R: dict[tuple[int, int, int, int], Fraction] = {}

    # ------------------------------------------------------------ errors, tokens
    def error(self, what: str, line: int | None) -> CassandraError:
        return CassandraError(what, where=f"{self.source}:{line if line else self.last_line}")

    def _tokenize(self, text: str) -> None:
        append = self.toks.append
        lines = text.split("\n")
        self.last_line = max(1, len(lines) - (1 if text.endswith("\n") else 0))
        for number, raw in enumerate(lines, start=1):
            body, hash_, comment = raw.partition("#")
            if hash_ and comment.startswith("!psrverify"):
                self._pragma("#" + comment, number)
            for match in _TOKEN.finditer(body):
                kind = match.lastgroup
                if kind == "space":
                    continue
                if kind == "bad":
                    char = match.group()
                    raise self.error(
                        f"unexpected character {char!r} (U+{ord(char):04X}): a .POMDP file holds "
                        "names, numbers, ':', '*' and '#' comments",
                        number,
                    )
                append(_Tok(kind, match.group(), number))  # type: ignore[arg-type]

    def _pragma(self, comment: str, line: int) -> None:
        match = _PRAGMA.match(comment)
        key = match.group("key") if match else ""
        if match is None or key not in _WHAT or not match.group("colon"):
            raise self.error(
                "a '#!psrverify' comment must read '#!psrverify states: [...]' (or actions:, "
                "observations:) with a JSON list of names",
                line,
            )
        try:
            names = json.loads(match.group("value"))
        except (ValueError, RecursionError) as exc:
            raise self.error(f"#!psrverify {key}: is not a JSON list of strings ({exc})", line) from None
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise self.error(f"#!psrverify {key}: expected a JSON list of strings", line)
        if key in self.pragmas:
            raise self.error(f"#!psrverify {key}: given twice (first on line {self.pragmas[key][1]})", line)
        self.pragmas[key] = (names, line)

    def peek(self, offset: int = 0) -> _Tok | None:
        i = self.pos + offset
        return self.toks[i] if i < len(self.toks) else None

    def take(self, expected: str, key: str) -> _Tok:
        tok = self.peek()
        if tok is None:
            raise self.error(f"{key}: expected {expected}, found the end of the file", None)
        self.pos += 1
        return tok

    def at_statement(self, offset: int = 0) -> bool:
        """Whether a statement (``keyword :`` or ``start include/exclude :``) begins here."""
        tok = self.peek(offset)
        if tok is None or tok.kind != "name" or tok.text not in _STATEMENTS:
            return False
        nxt = self.peek(offset + 1)
        if nxt is None:
            return False
        if nxt.kind == "colon":
            return True
        if tok.text == "start" and nxt.kind == "name" and nxt.text in ("include", "exclude"):
            after = self.peek(offset + 2)
            return after is not None and after.kind == "colon"
        return False

    def numbers_here(self) -> list[_Tok]:
        """All consecutive number tokens from here on (a row, matrix or vector)."""
        start = self.pos
        toks = self.toks
        end = start
        while end < len(toks) and toks[end].kind == "num":
            end += 1
        self.pos = end
        return toks[start:end]

    def value(self, tok: _Tok, key: str, *, probability: bool) -> Fraction:
        cached = self.numbers.get(tok.text)
        if cached is None:
            cached = self._parse_number(tok, key)
            self.numbers[tok.text] = cached
        if probability:
            if cached < 0:
                raise self.error(f"{key}: negative probability {_short(tok.text, quote=False)}", tok.line)
            if cached > 1:
                raise self.error(f"{key}: probability {_short(tok.text, quote=False)} is greater than 1", tok.line)
        return cached

    def _parse_number(self, tok: _Tok, key: str) -> Fraction:
        text = tok.text
        _, e, exponent = text.lower().partition("e")
        if e and (len(exponent.lstrip("+-")) > 6 or abs(int(exponent)) > MAX_EXPONENT):
            raise self.error(f"{key}: the exponent of {_short(text, quote=False)} is beyond +-{MAX_EXPONENT}", tok.line)
        if len(text) > 4000:
            raise self.error(f"{key}: a number of {len(text)} characters is too long", tok.line)
        try:
            return Fraction(text)
        except ZeroDivisionError:
            raise self.error(f"{key}: {_short(text, quote=False)} divides by zero", tok.line) from None
        except (ValueError, OverflowError):
            raise self.error(f"{key}: {_short(text)} is not a number", tok.line) from None

    def integer(self, tok: _Tok, key: str) -> int:
        if tok.kind != "num" or not tok.text.isdigit():
            raise self.error(f"{key}: expected a whole number, found {_short(tok.text)}", tok.line)
        if len(tok.text) > 9:
            raise self.error(f"{key}: {_short(tok.text, quote=False)} is too large", tok.line)
        return int(tok.text)

    # ------------------------------------------------------------ main loop
    def parse(self) -> None:
        while self.pos < len(self.toks):
            tok = self.toks[self.pos]
            if not self.at_statement():
                raise self.error(self._not_a_statement(tok), tok.line)
            word = tok.text
            if word == "start":
                self.parse_start(tok)
            elif word in _PREAMBLE:
                self.parse_preamble(tok)
            else:
                self.open_sections(tok.line)
                self.pos += 2
                if word == "T":
                    self.parse_T(tok)
                elif word == "O":
                    self.parse_O(tok)
                elif word == "R":
                    self.parse_R(tok)
                else:
                    self.parse_OO(tok)
        self.open_sections(None)

    def _not_a_statement(self, tok: _Tok, after: str | None = None) -> str:
        nxt = self.peek(1) if self.toks[self.pos] is tok else None
        if tok.kind == "name" and tok.text in _STATEMENTS:
            return f"expected ':' after {tok.text!r}, found {_show(nxt)}"
        if tok.kind == "name" and nxt is not None and nxt.kind == "colon":
            return f"unknown section {tok.text + ':'!r}" + did_you_mean(tok.text, sorted(_STATEMENTS))
        if after is None and self.pos:
            after = repr(self.toks[self.pos - 1].text)
        return (
            f"unexpected {_short(tok.text)}{' after ' + after if after else ''}: expected a section such as "
            "'T:', 'O:', 'R:', 'start:' or a preamble line such as 'states:'"
        )

    # ------------------------------------------------------------ preamble
    def parse_preamble(self, head: _Tok) -> None:
        word = head.text
        if self.sections_open:
            raise self.error(f"{word}: must come before the first T:, O:, R: or OO: line", head.line)
        if word in self.decl:
            first = self.decl[word][1]
            raise self.error(f"{word}: is declared twice (first on line {first})", head.line)
        self.pos += 2
        key = word
        if word == "discount":
            tok = self.take("a number", key)
            if tok.kind != "num":
                raise self.error(f"discount: expected a number, found {_short(tok.text)}", tok.line)
            value = self.value(tok, key, probability=False)
            if not 0 <= value <= 1:
                raise self.error(f"discount: {tok.text} is not in [0, 1]", tok.line)
            self.discount = value
            self.decl[word] = (0, head.line)
        elif word == "values":
            tok = self.take("'reward' or 'cost'", key)
            if tok.text not in ("reward", "cost"):
                raise self.error(
                    f"values: expected 'reward' or 'cost', found {_short(tok.text)}"
                    + did_you_mean(tok.text, ("reward", "cost")),
                    tok.line,
                )
            self.values = tok.text
            self.decl[word] = (0, head.line)
        else:
            self.decl[word] = (self.parse_names(word, key, head), head.line)

    def parse_names(self, word: str, key: str, head: _Tok) -> list[str] | int:
        what = _WHAT[word]
        tok = self.peek()
        if tok is not None and tok.kind == "num":
            self.pos += 1
            count = self.integer(tok, key)
            if count < 1:
                raise self.error(f"{key}: needs at least one {what}, found {tok.text}", tok.line)
            if count > MAX_SIZE:
                raise self.error(f"{key}: {count} {word} is more than psrverify handles ({MAX_SIZE})", tok.line)
            return count
        names: list[str] = []
        seen: set[str] = set()
        while (tok := self.peek()) is not None and not self.at_statement():
            if tok.kind != "name":
                raise self.error(
                    f"{key}: expected {what} names (starting with a letter) or a count, found {_short(tok.text)}",
                    tok.line,
                )
            nxt = self.peek(1)
            if nxt is not None and nxt.kind == "colon":
                raise self.error(
                    f"unknown section {tok.text + ':'!r}" + did_you_mean(tok.text, sorted(_STATEMENTS)),
                    tok.line,
                )
            if tok.text in _RESERVED:
                raise self.error(
                    f"{key}: {tok.text!r} is a keyword of the format and cannot be {_a(what)} name"
                    + (" (is a ':' missing after it?)" if tok.text in _STATEMENTS else ""),
                    tok.line,
                )
            if tok.text in seen:
                raise self.error(f"{key}: the {what} name {_short(tok.text)} is listed twice", tok.line)
            seen.add(tok.text)
            names.append(tok.text)
            self.pos += 1
        if not names:
            raise self.error(f"{key}: expected a count or a list of {what} names, found {_show(tok)}", head.line)
        return names

    def size(self, word: str) -> int:
        value = self.decl[word][0]
        return value if isinstance(value, int) else len(value)

    def ensure_declared(self, words: Iterable[str], line: int | None, before: str) -> None:
        missing = [w for w in words if w not in self.decl]
        if missing:
            listed = ", ".join(f"{w}:" for w in missing)
            raise self.error(
                f"missing preamble: {listed} must be declared {before} "
                "(a .POMDP file starts with discount:, values:, states:, actions: and observations:)",
                line,
            )

    def build_index(self, word: str) -> None:
        if word in self.index:
            return
        value = self.decl[word][0]
        self.n[word] = self.size(word)
        self.index[word] = {} if isinstance(value, int) else {n: i for i, n in enumerate(value)}

    # ------------------------------------------------------------ start
    def parse_start(self, head: _Tok) -> None:
        if self.sections_open:
            raise self.error("start: must come before the first T:, O:, R: or OO: line", head.line)
        if self.start is not None:
            raise self.error(f"start: is given twice (first on line {self.start_line})", head.line)
        self.ensure_declared(("states",), head.line, "before start:")
        self.build_index("states")
        n = self.n["states"]
        mode = self.toks[self.pos + 1]  # ':' or include/exclude (see at_statement)
        if mode.kind == "name":  # start include: / start exclude:
            self.pos += 3
            key = f"start {mode.text}"
            chosen: set[int] = set()
            while (tok := self.peek()) is not None and not self.at_statement():
                chosen.update(self.ref("states", key))
            if not chosen:
                raise self.error(f"{key}: expected a list of states, found {_show(self.peek())}", head.line)
            if mode.text == "exclude":
                chosen = set(range(n)) - chosen
                if not chosen:
                    raise self.error(f"{key}: excludes every state", head.line)
            weight = Fraction(1, len(chosen))
            self.start = [weight if s in chosen else _ZERO for s in range(n)]
            self.start_line = head.line
            return
        self.pos += 2
        key = "start"
        tok = self.peek()
        if tok is None or (tok.kind == "name" and self.at_statement()):
            raise self.error("start: expected a vector, 'uniform' or a state", head.line)
        self.start_line = tok.line
        if tok.kind == "name" and tok.text == "uniform":
            self.pos += 1
            self.start = [Fraction(1, n)] * n
            return
        if tok.kind != "num":
            if tok.kind != "name":
                raise self.error(f"start: expected a vector, 'uniform' or a state, found {_show(tok)}", tok.line)
            (s,) = self.ref("states", key)
            self.start = [_ONE if i == s else _ZERO for i in range(n)]
            return
        toks = self.numbers_here()
        if len(toks) == 1 and toks[0].text.isdigit() and (n > 1 or toks[0].text.strip("0") == ""):
            # A single index (floatreset.pomdp's 'start: 0'): pomdp-solve reads it for MDPs only.
            self.pos -= 1
            (s,) = self.ref("states", key)
            self.start = [_ONE if i == s else _ZERO for i in range(n)]
            return
        if len(toks) != n:
            raise self.error(
                f"start: expected {n} probabilities (one per state), found {len(toks)}",
                toks[n].line if len(toks) > n else toks[-1].line,
            )
        self.start = [self.value(t, key, probability=True) for t in toks]

    # ------------------------------------------------------------ sections
    def open_sections(self, line: int | None) -> None:
        if self.sections_open:
            return
        before = "before the first T:, O:, R: or OO: line" if line else "in the file"
        self.ensure_declared(("states", "actions", "observations"), line, before)
        for word in ("states", "actions", "observations"):
            self.build_index(word)
        n_s, n_a, n_o = self.n["states"], self.n["actions"], self.n["observations"]
        if n_a * n_s * (n_s + n_o) > MAX_CELLS:
            raise self.error(
                f"{n_s} states x {n_a} actions x {n_o} observations is too large for exact dense "
                f"tables (limit {MAX_CELLS} entries)",
                self.decl["states"][1],
            )
        if self.start is None:
            self.start = [Fraction(1, n_s)] * n_s
        self.T = [[[_ZERO] * n_s for _ in range(n_s)] for _ in range(n_a)]
        self.T_line = [[0] * n_s for _ in range(n_a)]
        self.O = [[[_ZERO] * n_o for _ in range(n_s)] for _ in range(n_a)]
        self.O_line = [[0] * n_s for _ in range(n_a)]
        self.sections_open = True

    def ref(self, word: str, key: str) -> Sequence[int]:
        """One state/action/observation position: a name, an index or ``*``."""
        what = _WHAT[word]
        n = self.n[word]
        if self.at_statement():
            nxt = self.toks[self.pos]
            raise self.error(
                f"{key}: expected {_a(what)} (a name, an index or '*'), found the next section {nxt.text + ':'!r}",
                nxt.line,
            )
        tok = self.take(f"{_a(what)} (a name, an index or '*')", key)
        if tok.kind == "star":
            return range(n)
        if tok.kind == "num":
            if not tok.text.isdigit():
                raise self.error(f"{key}: expected {_a(what)} name, index or '*', found {_short(tok.text)}", tok.line)
            i = int(tok.text) if len(tok.text) < 10 else n
            if i >= n:
                raise self.error(
                    f"{key}: {what} index {_short(tok.text, quote=False)} is out of range "
                    f"(the file declares {n} {word}: 0..{n - 1})",
                    tok.line,
                )
            return (i,)
        if tok.kind == "name":
            i = self.index[word].get(tok.text)
            if i is None:
                names = self.decl[word][0]
                known = names if isinstance(names, list) else []
                listing = (
                    f"the file names {len(known)}: {', '.join(known[:8])}{', ...' if len(known) > 8 else ''}"
                    if known
                    else f"the file declares {n} {word} by count, so use 0..{n - 1}"
                )
                raise self.error(
                    f"{key}: unknown {what} {_short(tok.text)} ({listing})" + did_you_mean(tok.text, known),
                    tok.line,
                )
            return (i,)
        raise self.error(f"{key}: expected {_a(what)} (a name, an index or '*'), found {_short(tok.text)}", tok.line)

    def refs(self, head: _Tok, words: Sequence[str]) -> tuple[list[Sequence[int]], str, bool]:
        """Read ``a : s : ...`` (at most ``len(words)`` positions); return the index
        ranges, the key as written (``T: listen : tiger-left``) and whether every
        position was given (if not, a row or a matrix follows)."""
        texts: list[str] = []
        got: list[Sequence[int]] = []
        for i, word in enumerate(words):
            tok = self.peek()
            got.append(self.ref(word, self._key(head, texts)))
            texts.append(tok.text if tok else "")
            if i + 1 < len(words):
                nxt = self.peek()
                if nxt is None or nxt.kind != "colon":
                    return got, self._key(head, texts), False
                self.pos += 1
        return got, self._key(head, texts), True

    @staticmethod
    def _key(head: _Tok, texts: list[str]) -> str:
        return f"{head.text}: " + " : ".join(texts) if texts else head.text

    def expect_values(self, key: str, count: int, shape: str, line: int) -> list[_Tok]:
        toks = self.numbers_here()
        if len(toks) != count:
            where = toks[count].line if len(toks) > count else (toks[-1].line if toks else line)
            found = f"found {len(toks)}" if toks else f"found {_show(self.peek())}"
            raise self.error(f"{key}: expected {shape}, {found}", where)
        return toks

    def keyword(self) -> str | None:
        """Consume ``uniform``, ``identity`` or ``reset`` if one stands here; the caller
        decides whether this form allows it."""
        tok = self.peek()
        if tok is not None and tok.kind == "name" and tok.text in ("uniform", "identity", "reset"):
            self.pos += 1
            return tok.text
        return None

    def _bad_keyword(self, key: str, word: str, allowed: Sequence[str], line: int) -> CassandraError:
        listed = " or ".join(repr(a) for a in allowed) if allowed else "no keyword"
        return self.error(f"{key}: {word!r} cannot be used here (this form takes {listed} or numbers)", line)

    def _check_end(self, key: str, line: int) -> None:
        tok = self.peek()
        if tok is not None and not self.at_statement():
            raise self.error(self._not_a_statement(tok, f"{key} (line {line})"), tok.line)

    def parse_T(self, head: _Tok) -> None:
        # T: a : s : s' p | T: a : s + row, uniform or reset | T: a + matrix, uniform or identity
        self._parse_table(head, self.T, self.T_line, "states", ("uniform", "reset"), "next state")

    def parse_O(self, head: _Tok) -> None:
        # O: a : s' : o p | O: a : s' + row or uniform | O: a + matrix, uniform or identity
        self._parse_table(head, self.O, self.O_line, "observations", ("uniform",), "observation")

    def _parse_table(
        self,
        head: _Tok,
        table: list[list[list[Fraction]]],
        table_line: list[list[int]],
        columns: str,
        row_keywords: tuple[str, ...],
        column: str,
    ) -> None:
        """One ``T:`` or ``O:`` line.  ``table[a][s]`` is a row over ``columns`` (each
        ``column``), set by one entry, one row (which may be one of ``row_keywords``)
        or a whole matrix; ``table_line`` keeps the line that last set each row."""
        n_s, n_c = self.n["states"], self.n[columns]
        (acts, *rest), key, complete = self.refs(head, ("actions", "states", columns))
        if complete:  # x: a : s : c p
            p, line = self._one_probability(key, head.line)
            for a in acts:
                for s in rest[0]:
                    row = table[a][s]
                    for c in rest[1]:
                        row[c] = p
                    table_line[a][s] = line
        elif rest:  # x: a : s  + row
            row, line = self._row(key, head.line, n_c, row_keywords, column)
            for a in acts:
                for s in rest[0]:
                    table[a][s] = list(row)
                    table_line[a][s] = line
        else:  # x: a  + matrix | uniform | identity
            here = self.peek()
            word = self.keyword()
            if word == "reset":
                raise self._bad_keyword(key, word, ("uniform", "identity"), here.line if here else head.line)
            rows = self._square_rows(key, word, n_s, n_c, head.line, here)
            for a in acts:
                for s, (row, line) in enumerate(rows):
                    table[a][s] = list(row)
                    table_line[a][s] = line
        self._check_end(key, head.line)

    def _one_probability(self, key: str, line: int) -> tuple[Fraction, int]:
        """The probability ending an entry line (``T: a : s : s' p``), and its line."""
        (tok,) = self.expect_values(key, 1, "one probability", line)
        return self.value(tok, key, probability=True), tok.line

    def _row(
        self, key: str, line: int, n: int, allowed: tuple[str, ...], column: str
    ) -> tuple[list[Fraction], int]:
        """The row after ``T: a : s``, ``O: a : s'`` or ``OO: a : s : s'``: ``n``
        probabilities (one per ``column``) or one of the ``allowed`` keywords; and its line."""
        here = self.peek()
        word = self.keyword()
        if word is not None and word not in allowed:
            raise self._bad_keyword(key, word, allowed, here.line if here else line)
        if word == "uniform":
            return [Fraction(1, n)] * n, here.line  # type: ignore[union-attr]
        if word == "reset":  # pomdp-solve: the row becomes the start belief
            return list(self.start or ()), here.line  # type: ignore[union-attr]
        toks = self.expect_values(key, n, f"{n} probabilities (one per {column})", line)
        return [self.value(t, key, probability=True) for t in toks], toks[0].line

    def _square_rows(
        self, key: str, word: str | None, n_rows: int, n_cols: int, line: int, here: _Tok | None
    ) -> list[tuple[list[Fraction], int]]:
        if word == "uniform":
            row = [Fraction(1, n_cols)] * n_cols
            return [(row, here.line)] * n_rows  # type: ignore[union-attr]
        if word == "identity":
            if n_rows != n_cols:
                raise self.error(
                    f"{key}: 'identity' needs as many observations as states ({n_rows} states, {n_cols} observations)",
                    here.line,  # type: ignore[union-attr]
                )
            return [([_ONE if i == j else _ZERO for j in range(n_cols)], here.line) for i in range(n_rows)]  # type: ignore[union-attr]
        toks = self.expect_values(
            key, n_rows * n_cols, f"a {n_rows}x{n_cols} matrix ({n_rows * n_cols} probabilities)", line
        )
        out = []
        for r in range(n_rows):
            chunk = toks[r * n_cols : (r + 1) * n_cols]
            row_key = f"{key} (row {self.label('states', r)})"
            out.append(([self.value(t, row_key, probability=True) for t in chunk], chunk[0].line))
        return out

    def label(self, word: str, i: int) -> str:
        """How the file itself calls element ``i`` (its name, else its index)."""
        value = self.decl[word][0]
        return str(i) if isinstance(value, int) else value[i]

    def parse_OO(self, head: _Tok) -> None:
        n_o = self.n["observations"]
        got, key, complete = self.refs(head, ("actions", "states", "states", "observations"))
        if len(got) < 3:
            raise self.error(
                f"{key}: expected 'OO: action : state : next-state' and a row, "
                "or 'OO: action : state : next-state : observation' and one probability",
                head.line,
            )
        acts, states, nexts = got[0], got[1], got[2]
        if complete:  # OO: a : s : s' : o p
            p, line = self._one_probability(key, head.line)
            for a in acts:
                for s in states:
                    for s2 in nexts:
                        row = self.OO.get((a, s, s2), ([_ZERO] * n_o, 0))[0]
                        for o in got[3]:
                            row[o] = p
                        self.OO[(a, s, s2)] = (row, line)
        else:  # OO: a : s : s'  + row | uniform
            row, line = self._row(key, head.line, n_o, ("uniform",), "observation")
            for a in acts:
                for s in states:
                    for s2 in nexts:
                        self.OO[(a, s, s2)] = (list(row), line)
        self._check_end(key, head.line)

    def parse_R(self, head: _Tok) -> None:
        n_s, n_o = self.n["states"], self.n["observations"]
        got, key, complete = self.refs(head, ("actions", "states", "states", "observations"))
        if len(got) < 2:
            raise self.error(
                f"{key}: expected at least 'R: action : state' (R: a : s : s' : o v, "
                "R: a : s : s' and a row, or R: a : s and a matrix; 'R: a' alone is for MDPs)",
                head.line,
            )
        acts, states = got[0], got[1]
        if complete:
            (tok,) = self.expect_values(key, 1, "one value", head.line)
            v = self.value(tok, key, probability=False)
            nexts, obs = got[2], got[3]
            self._grow_rewards(key, head.line, len(acts) * len(states) * len(nexts) * len(obs))
            for a in acts:
                for s in states:
                    for s2 in nexts:
                        for o in obs:
                            self.R[(a, s, s2, o)] = v
        elif len(got) == 3:  # R: a : s : s'  + row over observations
            toks = self.expect_values(key, n_o, f"{n_o} values (one per observation)", head.line)
            row = [self.value(t, key, probability=False) for t in toks]
            self._grow_rewards(key, head.line, len(acts) * len(states) * len(got[2]) * n_o)
            for a in acts:
                for s in states:
                    for s2 in got[2]:
                        for o, v in enumerate(row):
                            self.R[(a, s, s2, o)] = v
        else:  # R: a : s  + matrix (rows s', columns o)
            toks = self.expect_values(
                key, n_s * n_o, f"a {n_s}x{n_o} matrix ({n_s * n_o} values, rows are next states)", head.line
            )
            values = [self.value(t, key, probability=False) for t in toks]
            self._grow_rewards(key, head.line, len(acts) * len(states) * n_s * n_o)
            for a in acts:
                for s in states:
                    for i, v in enumerate(values):
                        self.R[(a, s, i // n_o, i % n_o)] = v
        self._check_end(key, head.line)

    def _grow_rewards(self, key: str, line: int, count: int) -> None:
        if len(self.R) + count > MAX_REWARDS:
            raise self.error(
                f"{key}: the rewards would expand to more than {MAX_REWARDS} (a, s, s', o) entries",
                line,
            )

    # ------------------------------------------------------------ rows and result
    def close_rows(self) -> int:
        """Check (or, with renormalise, rescale) every distribution; return how many changed."""
        bad: list[tuple[str, Fraction, int]] = []
        changed = 0
        states = [self.label("states", i) for i in range(self.n["states"])]
        actions = [self.label("actions", i) for i in range(self.n["actions"])]

        def close(row: list[Fraction], what: str, line: int) -> list[Fraction]:
            nonlocal changed
            total = sum((v for v in row if v), _ZERO)
            if total == 1:
                return row
            if self.renormalise and total > 0:
                changed += 1
                return [v / total for v in row]
            bad.append((what, total, line))
            return row

        assert self.start is not None
        self.start = close(self.start, "the start vector (start:)", self.start_line)
        for a, act in enumerate(actions):
            for s, state in enumerate(states):
                self.T[a][s] = close(self.T[a][s], f"T: {act} : {state}", self.T_line[a][s])
        for a, act in enumerate(actions):
            for s, state in enumerate(states):
                self.O[a][s] = close(self.O[a][s], f"O: {act} : {state}", self.O_line[a][s])
        for (a, s, s2), (row, line) in sorted(self.OO.items()):
            what = f"OO: {actions[a]} : {states[s]} : {states[s2]}"
            self.OO[(a, s, s2)] = (close(row, what, line), line)
        if bad:
            what, total, line = bad[0]
            if line == 0:
                message = f"{what} is never set (all its entries are 0)"
            elif total == 0:
                message = f"{what} is all zeros (last set on line {line})"
            else:
                message = (
                    f"{what} sums to {total} ({float(total):.9g}), not exactly 1 (row last set on line "
                    f"{line}); fix the file, or load it with renormalise=True (CLI: --renormalise) to "
                    "divide each row by its exact sum"
                )
            if len(bad) > 1:
                others = ", ".join(b[0] for b in bad[1:4])
                message += f" [{len(bad) - 1} more row(s) do not sum to 1: {others}{', ...' if len(bad) > 4 else ''}]"
            raise self.error(message, line or None)
        return changed

    def names(self, word: str) -> tuple[str, ...]:
        value = self.decl[word][0]
        if word in self.pragmas:
            names, line = self.pragmas[word]
            if not isinstance(value, int):
                raise self.error(f"#!psrverify {word}: names a set the file already lists by name", line)
            if len(names) != value:
                raise self.error(f"#!psrverify {word}: lists {len(names)} names for {value} {word}", line)
            if len(set(names)) != len(names):
                dup = next(n for n in names if names.count(n) > 1)
                raise self.error(f"#!psrverify {word}: the name {dup!r} is listed twice", line)
            return tuple(names)
        return tuple(str(i) for i in range(value)) if isinstance(value, int) else tuple(value)

    def model(self, name: str) -> POMDP:
        states, actions, observations = (self.names(w) for w in ("states", "actions", "observations"))
        changed = self.close_rows()
        origin = self.source + (f" (renormalised {changed} row(s) to sum to 1)" if changed else "")
        assert self.start is not None
        try:
            return POMDP(
                name=name,
                states=states,
                actions=actions,
                observations=observations,
                transition=tuple(tuple(tuple(row) for row in m) for m in self.T),
                observation=tuple(tuple(tuple(row) for row in m) for m in self.O),
                start=tuple(self.start),
                observation_overrides=tuple((k, tuple(row)) for k, (row, _) in sorted(self.OO.items())),
                rewards=tuple(sorted((k, v) for k, v in self.R.items() if v)),
                discount=self.discount,
                values=self.values,
                origin=origin,
            )
        except ModelError as exc:  # the checks above should make this unreachable
            raise CassandraError(exc.what, where=self.source) from None


def loads(text: str, *, source: str = "<string>", name: str = "pomdp", renormalise: bool = False) -> POMDP:
    """Parse the text of a ``.POMDP`` file into an exact :class:`POMDP`.

    ``source`` names the text in error messages (``where`` is ``source:line``);
    ``name`` becomes the task name.  With ``renormalise`` every probability row
    is divided by its exact sum instead of being rejected when it misses 1.
    Every problem raises :class:`CassandraError`.
    """
    if not isinstance(text, str):
        raise CassandraError(f"loads: text must be a str, got {type(text).__name__}", where=source)
    if not isinstance(renormalise, bool):
        raise CassandraError(f"loads: renormalise must be True or False, got {renormalise!r}", where=source)
    if text.startswith("\ufeff"):
        text = text[1:]
    reader = _Reader(text, source, renormalise)
    reader.parse()
    return reader.model(name)


def load(path: str | os.PathLike[str], *, renormalise: bool = False) -> POMDP:
    """Read a ``.POMDP`` file; the task is named after the file's stem (``tiger.aaai``)."""
    file = Path(path)
    try:
        data = file.read_bytes()
    except (OSError, ValueError) as exc:
        raise CassandraError(f"cannot read the file: {getattr(exc, 'strerror', None) or exc}", where=str(path)) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise CassandraError(
            f"the file is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})",
            where=f"{path}:{line}",
        ) from None
    return loads(text, source=str(path), name=file.stem, renormalise=renormalise)


# ----------------------------------------------------------------------------- writer
def _is_token(name: str) -> bool:
    return bool(_NAME.match(name)) and name not in _RESERVED


class _Numbers:
    """Formats exact numbers; remembers whether a fraction or a rounding was needed."""

    def __init__(self, decimals: int | None) -> None:
        self.decimals = decimals
        self.fractions = 0
        self.rounded = 0
        self.cache: dict[Fraction, str] = {}

    def __call__(self, x: Fraction) -> str:
        out = self.cache.get(x)
        if out is None:
            out = self.cache[x] = self._format(x)
        return out

    def _format(self, x: Fraction) -> str:
        x = Fraction(x)
        if x.denominator == 1:
            return str(x.numerator)
        rest, twos, fives = x.denominator, 0, 0
        while rest % 2 == 0:
            rest //= 2
            twos += 1
        while rest % 5 == 0:
            rest //= 5
            fives += 1
        if rest != 1:
            if self.decimals is None:
                self.fractions += 1
                return f"{x.numerator}/{x.denominator}"
            self.rounded += 1
            x = Fraction(round(x, self.decimals))
            if x.denominator == 1:
                return str(x.numerator)
            return self._format(x)
        places = max(twos, fives)
        scaled = x.numerator * 10**places // x.denominator  # exact: 10**places is a multiple
        digits = str(abs(scaled)).rjust(places + 1, "0")
        return f"{'-' if scaled < 0 else ''}{digits[:-places]}.{digits[-places:]}"


def _names_lines(word: str, names: tuple[str, ...]) -> tuple[list[str], bool]:
    """The preamble line(s) for one set, and whether later lines may use the names."""
    if names == tuple(str(i) for i in range(len(names))):
        return [f"{word}: {len(names)}"], False
    if all(_is_token(n) for n in names):
        chunks = [" ".join(names[i : i + 12]) for i in range(0, len(names), 12)]
        return [f"{word}: " + "\n    ".join(chunks)], True
    return [f"{word}: {len(names)}", f"#!psrverify {word}: {json.dumps(list(names))}"], False


def _compress_rewards(
    rewards: dict[tuple[int, int, int, int], Fraction], sizes: tuple[int, int, int, int]
) -> list[tuple[tuple[int | None, ...], Fraction]]:
    """Cover the nonzero rewards with few ``R:`` lines, using ``*`` (None) greedily.

    A line with ``*`` is written only when every entry it expands to has that
    same value, so lines never conflict and their order does not matter.  Each
    entry is looked at a bounded number of times per wildcard pattern.
    """
    by_value: dict[Fraction, set[tuple[int, int, int, int]]] = {}
    for k, v in rewards.items():
        if v:
            by_value.setdefault(v, set()).add(k)
    masks = sorted((tuple(bool(m >> i & 1) for i in range(4)) for m in range(16)), key=lambda m: (-sum(m), m))
    out: list[tuple[tuple[int | None, ...], Fraction]] = []
    for value in sorted(by_value):
        keys = by_value[value]
        covered: set[tuple[int, int, int, int]] = set()
        for mask in masks:
            if len(covered) == len(keys):
                break
            span = 1
            for i in range(4):
                span *= sizes[i] if mask[i] else 1
            if span > len(keys):
                continue
            projections = {tuple(None if mask[i] else k[i] for i in range(4)) for k in keys - covered}
            for proj in projections:
                ranges = [range(sizes[i]) if proj[i] is None else (proj[i],) for i in range(4)]
                if all(k in keys for k in itertools.product(*ranges)):
                    out.append((proj, value))
                    covered.update(itertools.product(*ranges))  # type: ignore[arg-type]
    out.sort(key=lambda item: tuple(-1 if x is None else x for x in item[0]))
    return out


def dumps(model: POMDP, *, decimals: int | None = None) -> str:
    """Write ``model`` as ``.POMDP`` text that :func:`loads` reads back exactly.

    Numbers that are finite decimals are written as decimals, others as exact
    fractions ``p/q`` (a psrverify extension); with ``decimals=k`` those others
    are rounded to ``k`` places instead, for pomdp-solve or SARSOP, at the cost
    of exactness.  See the module docstring for names and ``OO:`` lines.
    """
    if not isinstance(model, POMDP):
        raise CassandraError(f"dumps: model must be a psrverify.pomdp.POMDP, got {type(model).__name__}")
    if decimals is not None and (isinstance(decimals, bool) or not isinstance(decimals, int) or decimals < 1):
        raise CassandraError(f"dumps: decimals must be None or an integer >= 1, got {decimals!r}")
    if model.values not in ("reward", "cost"):
        raise CassandraError(f"dumps: values must be 'reward' or 'cost', got {model.values!r}")
    fmt = _Numbers(decimals)
    n_s, n_a, n_o = model.n_states, model.n_actions, model.n_observations
    body: list[str] = []
    if model.discount is not None:
        if not 0 <= model.discount <= 1:
            raise CassandraError(f"dumps: the discount {model.discount} is not in [0, 1]")
        body.append(f"discount: {fmt(model.discount)}")
    body.append(f"values: {model.values}")
    refs: dict[str, tuple[str, ...]] = {}
    for word, names in (("states", model.states), ("actions", model.actions), ("observations", model.observations)):
        lines, use_names = _names_lines(word, names)
        body.extend(lines)
        refs[word] = names if use_names else tuple(str(i) for i in range(len(names)))
    S, A, Obs = refs["states"], refs["actions"], refs["observations"]

    body += ["", "start:", " ".join(fmt(v) for v in model.start)]

    def matrices(keyword: str, tables: tuple, cols: tuple[str, ...], ncols: int) -> None:
        same = n_a > 1 and all(t == tables[0] for t in tables[1:])
        targets = [("*", tables[0])] if same else [(A[a], tables[a]) for a in range(n_a)]
        for act, table in targets:
            body.append("")
            if n_s <= DENSE_LIMIT:
                body.append(f"{keyword}: {act}")
                body.extend(" ".join(fmt(v) for v in row) for row in table)
            else:
                for s, row in enumerate(table):
                    for j, v in enumerate(row):
                        if v:
                            body.append(f"{keyword}: {act} : {S[s]} : {cols[j]} {fmt(v)}")

    matrices("T", model.transition, S, n_s)
    matrices("O", model.observation, Obs, n_o)
    if model.observation_overrides:
        body.append("")
        for (a, s, s2), row in model.observation_overrides:
            body.append(f"OO: {A[a]} : {S[s]} : {S[s2]}")
            body.append(" ".join(fmt(v) for v in row))
    reward_lines = _compress_rewards(dict(model.rewards), (n_a, n_s, n_s, n_o))
    if reward_lines:
        body.append("")
        pos = (A, S, S, Obs)
        for proj, value in reward_lines:
            where = " : ".join("*" if x is None else pos[i][x] for i, x in enumerate(proj))
            body.append(f"R: {where} {fmt(value)}")

    header = [f"# {_one_line(model.name)}: written by psrverify"]
    if model.origin:
        header.append(f"# from {_one_line(model.origin)}")
    if fmt.fractions:
        header.append(
            "# values that are not finite decimals (such as 1/3) are written as exact fractions p/q,"
            " which only psrverify reads"
        )
    if fmt.rounded:
        header.append(
            f"# values that are not finite decimals were rounded to {decimals} decimal places: this file"
            " is NOT exact (psrverify reads it back with renormalise=True)"
        )
    if model.observation_overrides:
        header.append("# OO: lines (observation depends on the previous state too) are a psrverify extension")
    if model.discount is None:
        header.append("# the model has no discount; pomdp-solve needs a 'discount:' line")
    return "\n".join(header + [""] + body) + "\n"


def _one_line(text: str) -> str:
    return " ".join(text.split())


def dump(model: POMDP, path: str | os.PathLike[str], *, decimals: int | None = None) -> None:
    """Write :func:`dumps` output to ``path`` atomically (a temporary file beside it, then rename)."""
    text = dumps(model, decimals=decimals)
    target = Path(path)
    tmp_name: str | None = None
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
        tmp_name = None
    except OSError as exc:
        raise CassandraError(f"cannot write the file: {exc.strerror or exc}", where=str(path)) from None
    finally:
        if tmp_name is not None:
            try:
                os.unlink(tmp_name)
            except OSError:
                pass
