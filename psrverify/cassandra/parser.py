"""The statements of a ``.POMDP`` file: preamble, ``start``, then ``T:``, ``O:``, ``OO:``, ``R:``.

One pass over the tokens (:mod:`.lexer`) with a :class:`.cursor.Cursor`; each
statement is one small function writing into :class:`.tables.Tables`.  The
``max_entries`` limit counts the nonzero entries the sparse tables store: the
least the declared sizes need (one a row) is checked as soon as the three sets
are declared, and the running count while each statement fills rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from psrverify import limits
from psrverify.cassandra.cursor import Cursor, Refs, article, show
from psrverify.cassandra.lexer import PREAMBLE, RESERVED, STATEMENTS, WHAT, Lexed, Tok, short
from psrverify.cassandra.tables import ZERO as _ZERO
from psrverify.cassandra.tables import Sizes, Table, Tables, check_declared_size, sparse_row
from psrverify.errors import CassandraError, did_you_mean
from psrverify.pomdp import POMDP, Pairs

__all__ = ["parse"]

_ONE = Fraction(1)
_SETS = ("states", "actions", "observations")


@dataclass
class _File:
    """What the preamble and ``start`` declared, and the tables once sections begin."""

    cur: Cursor
    pragmas: dict[str, tuple[list[str], int]]
    decl: dict[str, tuple[list[str] | int, int]] = field(default_factory=dict)
    discount: Fraction | None = None
    values: str = "reward"
    start: tuple[Fraction, ...] | None = None
    start_line: int = 0
    refs: Refs | None = None
    tables: Tables | None = None


def parse(lexed: Lexed, source: str, *, name: str, renormalise: bool) -> POMDP:
    """Read every statement of a tokenised file and build its POMDP."""
    f = _File(Cursor(lexed, source), lexed.pragmas)
    cur = f.cur
    while cur.pos < len(cur.toks):
        tok = cur.toks[cur.pos]
        if not cur.at_statement():
            raise cur.error(cur.not_a_statement(tok), tok.line)
        if tok.text == "start":
            _start(f, tok)
        elif tok.text in PREAMBLE:
            _preamble(f, tok)
        else:
            tables = _open_sections(f, tok.line)
            cur.pos += 2
            _SECTION[tok.text](f, tables, tok)
    tables = _open_sections(f, None)
    names = {word: _names(f, word) for word in _SETS}
    return tables.model(
        name=name, names=names, discount=f.discount, values=f.values, source=source,
        last_line=cur.last_line, renormalise=renormalise
    )


# ----------------------------------------------------------------- preamble
def _preamble(f: _File, head: Tok) -> None:
    cur, word = f.cur, head.text
    if f.tables is not None:
        raise cur.error(f"{word}: must come before the first T:, O:, R: or OO: line", head.line)
    if word in f.decl:
        raise cur.error(f"{word}: is declared twice (first on line {f.decl[word][1]})", head.line)
    cur.pos += 2
    if word == "discount":
        tok = cur.take("a number", word)
        if tok.kind != "num":
            raise cur.error(f"discount: expected a number, found {short(tok.text)}", tok.line)
        value = cur.value(tok, word, probability=False)
        if not 0 <= value <= 1:
            raise cur.error(f"discount: {short(tok.text, quote=False)} is not in [0, 1]", tok.line)
        f.discount = value
        f.decl[word] = (0, head.line)
    elif word == "values":
        tok = cur.take("'reward' or 'cost'", word)
        if tok.text not in ("reward", "cost"):
            raise cur.error(
                f"values: expected 'reward' or 'cost', found {short(tok.text)}"
                + did_you_mean(tok.text, ("reward", "cost")),
                tok.line,
            )
        f.values = tok.text
        f.decl[word] = (0, head.line)
    else:
        f.decl[word] = (_set(cur, word, head), head.line)
        if all(w in f.decl for w in _SETS):
            n_s, n_a, n_o = (_size(f, w) for w in _SETS)
            check_declared_size(n_s, n_a, n_o, f"{cur.source}:{f.decl['states'][1]}")


def _set(cur: Cursor, word: str, head: Tok) -> list[str] | int:
    """``states: 5`` or ``states: a b c``."""
    what = WHAT[word]
    tok = cur.peek()
    if tok is not None and tok.kind == "num":
        cur.pos += 1
        count = cur.integer(tok, word)
        if count < 1:
            raise cur.error(f"{word}: needs at least one {what}, found {tok.text}", tok.line)
        limits.require("max_entries", count, f"{word}: {count} {word}", where=f"{cur.source}:{tok.line}")
        return count
    names: list[str] = []
    seen: set[str] = set()
    while (tok := cur.peek()) is not None and not cur.at_statement():
        _check_name(cur, tok, word, seen)
        seen.add(tok.text)
        names.append(tok.text)
        cur.pos += 1
    if not names:
        raise cur.error(f"{word}: expected a count or a list of {what} names, found {show(tok)}", head.line)
    limits.require("max_entries", len(names), f"{word}: {len(names)} {word}", where=f"{cur.source}:{head.line}")
    return names


def _check_name(cur: Cursor, tok: Tok, word: str, seen: set[str]) -> None:
    what = WHAT[word]
    if tok.kind != "name":
        raise cur.error(
            f"{word}: expected {what} names (starting with a letter) or a count, found {short(tok.text)}", tok.line
        )
    nxt = cur.peek(1)
    if nxt is not None and nxt.kind == "colon":
        raise cur.error(f"unknown section {tok.text + ':'!r}" + did_you_mean(tok.text, sorted(STATEMENTS)), tok.line)
    if tok.text in RESERVED:
        raise cur.error(
            f"{word}: {tok.text!r} is a keyword of the format and cannot be {article(what)} name"
            + (" (is a ':' missing after it?)" if tok.text in STATEMENTS else ""),
            tok.line,
        )
    if tok.text in seen:
        raise cur.error(f"{word}: the {what} name {short(tok.text)} is listed twice", tok.line)


def _size(f: _File, word: str) -> int:
    value = f.decl[word][0]
    return value if isinstance(value, int) else len(value)


def _ensure_declared(f: _File, words: tuple[str, ...], line: int | None, before: str) -> None:
    missing = [w for w in words if w not in f.decl]
    if missing:
        listed = ", ".join(f"{w}:" for w in missing)
        raise f.cur.error(
            f"missing preamble: {listed} must be declared {before} "
            "(a .POMDP file starts with discount:, values:, states:, actions: and observations:)",
            line,
        )


def _names(f: _File, word: str) -> tuple[str, ...]:
    """The names of a set: listed, from a ``#!psrverify`` comment, or ``"0" .. "n-1"``."""
    value = f.decl[word][0]
    if word not in f.pragmas:
        return tuple(str(i) for i in range(value)) if isinstance(value, int) else tuple(value)
    names, line = f.pragmas[word]
    if not isinstance(value, int):
        raise f.cur.error(f"#!psrverify {word}: names a set the file already lists by name", line)
    if len(names) != value:
        raise f.cur.error(f"#!psrverify {word}: lists {len(names)} names for {value} {word}", line)
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise f.cur.error(f"#!psrverify {word}: the name {short(n)} is listed twice", line)
        seen.add(n)
    return tuple(names)


# ----------------------------------------------------------------- start
def _start(f: _File, head: Tok) -> None:
    cur = f.cur
    if f.tables is not None:
        raise cur.error("start: must come before the first T:, O:, R: or OO: line", head.line)
    if f.start is not None:
        raise cur.error(f"start: is given twice (first on line {f.start_line})", head.line)
    _ensure_declared(f, ("states",), head.line, "before start:")
    refs = Refs(cur, {"states": f.decl["states"][0]})
    n = refs.n["states"]
    mode = cur.toks[cur.pos + 1]  # ':' or include/exclude (see Cursor.at_statement)
    if mode.kind == "name":
        cur.pos += 3
        f.start, f.start_line = _start_set(cur, refs, head, mode.text, n), head.line
        return
    cur.pos += 2
    tok = cur.peek()
    if tok is None or (tok.kind == "name" and cur.at_statement()):
        raise cur.error("start: expected a vector, 'uniform' or a state", head.line)
    f.start_line = tok.line
    if tok.kind == "name" and tok.text == "uniform":
        cur.pos += 1
        f.start = (Fraction(1, n),) * n
        return
    if tok.kind != "num" and tok.kind != "name":
        raise cur.error(f"start: expected a vector, 'uniform' or a state, found {show(tok)}", tok.line)
    toks = cur.numbers_here() if tok.kind == "num" else []
    if tok.kind == "name" or (len(toks) == 1 and toks[0].text.isdigit() and (n > 1 or toks[0].text.strip("0") == "")):
        # One state, by name or index (floatreset.pomdp's 'start: 0'; pomdp-solve reads that for MDPs only).
        cur.pos -= len(toks)
        s = refs.ref("states", "start")
        f.start = tuple(_ONE if i == s else _ZERO for i in range(n))
        return
    for t in toks[: n + 1]:
        cur.number(t, "start")  # a malformed number is named before the count
    if len(toks) != n:
        line = toks[n].line if len(toks) > n else toks[-1].line
        raise cur.error(f"start: expected {n} probabilities (one per state), found {len(toks)}", line)
    f.start = tuple(cur.value(t, "start", probability=True) for t in toks)


def _start_set(cur: Cursor, refs: Refs, head: Tok, mode: str, n: int) -> tuple[Fraction, ...]:
    """``start include: s1 s2`` / ``start exclude: s3``: uniform over the included states."""
    key = f"start {mode}"
    chosen: set[int] = set()
    while cur.peek() is not None and not cur.at_statement():
        chosen.update(refs.span("states", refs.ref("states", key)))
    if not chosen:
        raise cur.error(f"{key}: expected a list of states, found {show(cur.peek())}", head.line)
    if mode == "exclude":
        chosen = set(range(n)) - chosen
        if not chosen:
            raise cur.error(f"{key}: excludes every state", head.line)
    weight = Fraction(1, len(chosen))
    return tuple(weight if s in chosen else _ZERO for s in range(n))


# ----------------------------------------------------------------- sections
def _open_sections(f: _File, line: int | None) -> Tables:
    if f.tables is not None:
        return f.tables
    before = "before the first T:, O:, R: or OO: line" if line else "in the file"
    _ensure_declared(f, _SETS, line, before)
    n_s, n_a, n_o = (_size(f, w) for w in _SETS)
    check_declared_size(n_s, n_a, n_o, f"{f.cur.source}:{f.decl['states'][1]}")
    f.refs = Refs(f.cur, {w: f.decl[w][0] for w in _SETS})
    sizes = Sizes({w: tuple(f.refs.label(w, i) for i in range(f.refs.n[w])) for w in _SETS})
    if f.start is None:
        f.start = (Fraction(1, n_s),) * n_s
    f.tables = Tables(sizes, f.start, f.start_line, source=f.cur.source)
    return f.tables


def _T(f: _File, tables: Tables, head: Tok) -> None:
    # T: a : s : s' p | T: a : s + row, uniform or reset | T: a + matrix, uniform or identity
    _table(f, tables.T, head, "states", ("uniform", "reset"), "next state")


def _O(f: _File, tables: Tables, head: Tok) -> None:
    # O: a : s' : o p | O: a : s' + row or uniform | O: a + matrix, uniform or identity
    _table(f, tables.O, head, "observations", ("uniform",), "observation")


def _table(f: _File, table: Table, head: Tok, columns: str, row_keywords: tuple[str, ...], column: str) -> None:
    """One ``T:`` or ``O:`` statement: an entry, a row or a whole matrix."""
    cur, refs = f.cur, f.refs
    assert refs is not None
    got, key, complete = refs.refs(head, ("actions", "states", columns))
    acts = refs.span("actions", got[0])
    if complete:
        p, line = _one_probability(cur, key, head.line)
        table.set_entry(acts, refs.span("states", got[1]), refs.span(columns, got[2]), p, line)
    elif len(got) == 2:
        row, line = _row(f, key, head.line, refs.n[columns], row_keywords, column)
        table.set_row(acts, refs.span("states", got[1]), row, line)
    else:
        here = cur.peek()
        word = cur.keyword()
        if word == "reset":
            raise _bad_keyword(cur, key, word, ("uniform", "identity"), here.line if here else head.line)
        table.set_matrix(acts, _square_rows(f, key, word, refs.n["states"], refs.n[columns], head.line, here))
    cur.check_end(key, head.line)


def _one_probability(cur: Cursor, key: str, line: int) -> tuple[Fraction, int]:
    """The probability ending an entry line (``T: a : s : s' p``), and its line."""
    (tok,) = cur.expect_values(key, 1, "one probability", line)
    return cur.value(tok, key, probability=True), tok.line


def _bad_keyword(cur: Cursor, key: str, word: str, allowed: tuple[str, ...], line: int) -> CassandraError:
    listed = " or ".join(repr(a) for a in allowed) if allowed else "no keyword"
    return cur.error(f"{key}: {word!r} cannot be used here (this form takes {listed} or numbers)", line)


def _row(
    f: _File, key: str, line: int, n: int, allowed: tuple[str, ...], column: str
) -> tuple[tuple[Fraction, ...], int]:
    """The row after ``T: a : s``, ``O: a : s'`` or ``OO: a : s : s'``: ``n``
    probabilities (one per ``column``) or one of the ``allowed`` keywords; and its line."""
    cur = f.cur
    here = cur.peek()
    word = cur.keyword()
    if word is not None and word not in allowed:
        raise _bad_keyword(cur, key, word, allowed, here.line if here else line)
    if here is not None and word == "uniform":
        return (Fraction(1, n),) * n, here.line
    if here is not None and word == "reset":  # pomdp-solve: the row becomes the start belief
        return tuple(f.start or ()), here.line
    toks = cur.expect_values(key, n, f"{n} probabilities (one per {column})", line)
    return tuple(cur.value(t, key, probability=True) for t in toks), toks[0].line


def _square_rows(
    f: _File, key: str, word: str | None, n_rows: int, n_cols: int, line: int, here: Tok | None
) -> list[tuple[Pairs, int]]:
    """The rows of a whole-matrix form, sparse: ``uniform`` (one shared row), ``identity``
    (one entry a row) or ``n_rows x n_cols`` numbers."""
    cur = f.cur
    if here is not None and word == "uniform":
        row = sparse_row((Fraction(1, n_cols),) * n_cols)
        return [(row, here.line)] * n_rows
    if here is not None and word == "identity":
        if n_rows != n_cols:
            raise cur.error(
                f"{key}: 'identity' needs as many observations as states ({n_rows} states, {n_cols} observations)",
                here.line,
            )
        return [(((i, _ONE),), here.line) for i in range(n_rows)]
    shape = f"a {n_rows}x{n_cols} matrix ({n_rows * n_cols} probabilities)"
    toks = cur.expect_values(key, n_rows * n_cols, shape, line)
    assert f.refs is not None
    rows = []
    for r in range(n_rows):
        chunk = toks[r * n_cols : (r + 1) * n_cols]
        row_key = f"{key} (row {f.refs.label('states', r)})"
        rows.append((sparse_row(tuple(cur.value(t, row_key, probability=True) for t in chunk)), chunk[0].line))
    return rows


def _OO(f: _File, tables: Tables, head: Tok) -> None:
    # OO: a : s : s' + row or uniform | OO: a : s : s' : o p  (a psrverify extension)
    cur, refs = f.cur, f.refs
    assert refs is not None
    got, key, complete = refs.refs(head, ("actions", "states", "states", "observations"))
    if len(got) < 3:
        raise cur.error(
            f"{key}: expected 'OO: action : state : next-state' and a row, "
            "or 'OO: action : state : next-state : observation' and one probability",
            head.line,
        )
    # A generator: a wildcard line is refused while its rows are stored (max_entries), not
    # after listing |A|·|S|² keys.
    keys = (
        (a, s, s2)
        for a in refs.span("actions", got[0])
        for s in refs.span("states", got[1])
        for s2 in refs.span("states", got[2])
    )
    if complete:
        p, line = _one_probability(cur, key, head.line)
        tables.set_oo_entry(keys, refs.span("observations", got[3]), p, line)
    else:
        row, line = _row(f, key, head.line, refs.n["observations"], ("uniform",), "observation")
        tables.set_oo_row(keys, row, line)
    cur.check_end(key, head.line)


def _R(f: _File, tables: Tables, head: Tok) -> None:
    # R: a : s : s' : o v | R: a : s : s' + row over o | R: a : s + matrix (rows s', columns o)
    cur, refs = f.cur, f.refs
    assert refs is not None
    n_s, n_o = refs.n["states"], refs.n["observations"]
    got, key, complete = refs.refs(head, ("actions", "states", "states", "observations"))
    if len(got) < 2:
        raise cur.error(
            f"{key}: expected at least 'R: action : state' (R: a : s : s' : o v, "
            "R: a : s : s' and a row, or R: a : s and a matrix; 'R: a' alone is for MDPs)",
            head.line,
        )
    a, s = got[0], got[1]
    if complete:
        (tok,) = cur.expect_values(key, 1, "one value", head.line)
        tables.rewards.set((a, s, got[2], got[3]), cur.value(tok, key, probability=False))
    elif len(got) == 3:
        toks = cur.expect_values(key, n_o, f"{n_o} values (one per observation)", head.line)
        for o, t in enumerate(toks):
            tables.rewards.set((a, s, got[2], o), cur.value(t, key, probability=False))
    else:
        shape = f"a {n_s}x{n_o} matrix ({n_s * n_o} values, rows are next states)"
        toks = cur.expect_values(key, n_s * n_o, shape, head.line)
        for i, t in enumerate(toks):
            tables.rewards.set((a, s, i // n_o, i % n_o), cur.value(t, key, probability=False))
    cur.check_end(key, head.line)


_SECTION = {"T": _T, "O": _O, "OO": _OO, "R": _R}
