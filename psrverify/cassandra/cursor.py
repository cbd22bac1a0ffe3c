"""A position in a ``.POMDP`` file's tokens: looking ahead, numbers, references, errors.

Every number goes through :func:`psrverify.numeric.parse_exact` (so ``1e999``
and 5000-digit ratios are refused naming the limit and its flag), each distinct
text once.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

from psrverify.cassandra.lexer import STATEMENTS, WHAT, Lexed, Tok, short
from psrverify.cassandra.tables import ZERO
from psrverify.errors import CassandraError, did_you_mean
from psrverify.numeric import parse_exact

__all__ = ["Cursor", "article"]


def article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def show(tok: Tok | None) -> str:
    return "the end of the file" if tok is None else short(tok.text)


class Cursor:
    """The tokens of one file and the position of the next one to read.

    Longer than a screen because it is the whole reading vocabulary (peek, take,
    numbers, keywords, statement ends); each method is a few lines.
    """

    def __init__(self, lexed: Lexed, source: str) -> None:
        self.toks = lexed.toks
        self.last_line = lexed.last_line
        self.source = source
        self.pos = 0
        self._numbers: dict[str, Fraction] = {}

    def error(self, what: str, line: int | None) -> CassandraError:
        return CassandraError(what, where=f"{self.source}:{line if line else self.last_line}")

    def peek(self, offset: int = 0) -> Tok | None:
        i = self.pos + offset
        return self.toks[i] if i < len(self.toks) else None

    def take(self, expected: str, key: str) -> Tok:
        tok = self.peek()
        if tok is None:
            raise self.error(f"{key}: expected {expected}, found the end of the file", None)
        self.pos += 1
        return tok

    def at_statement(self, offset: int = 0) -> bool:
        """Whether a statement (``keyword :`` or ``start include/exclude :``) begins here."""
        tok = self.peek(offset)
        if tok is None or tok.kind != "name" or tok.text not in STATEMENTS:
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

    def numbers_here(self) -> list[Tok]:
        """All consecutive number tokens from here on (a row, matrix or vector)."""
        start = end = self.pos
        toks = self.toks
        while end < len(toks) and toks[end].kind == "num":
            end += 1
        self.pos = end
        return toks[start:end]

    def expect_values(self, key: str, count: int, shape: str, line: int) -> list[Tok]:
        """Exactly ``count`` numbers (after checking each is a valid number)."""
        toks = self.numbers_here()
        for tok in toks[: count + 1]:
            self.number(tok, key)  # a malformed number is named before any count
        if len(toks) != count:
            where = toks[count].line if len(toks) > count else (toks[-1].line if toks else line)
            found = f"found {len(toks)}" if toks else f"found {show(self.peek())}"
            raise self.error(f"{key}: expected {shape}, {found}", where)
        return toks

    def number(self, tok: Tok, key: str) -> Fraction:
        cached = self._numbers.get(tok.text)
        if cached is None:
            try:
                cached = parse_exact(tok.text, where=f"{self.source}:{tok.line}", error=CassandraError)
            except CassandraError as exc:
                raise CassandraError(f"{key}: {exc.what}", where=exc.where) from None
            if not cached:
                cached = ZERO
            self._numbers[tok.text] = cached
        return cached

    def value(self, tok: Tok, key: str, *, probability: bool) -> Fraction:
        value = self.number(tok, key)
        if probability:
            if value < 0:
                raise self.error(f"{key}: negative probability {short(tok.text, quote=False)}", tok.line)
            if value > 1:
                raise self.error(f"{key}: probability {short(tok.text, quote=False)} is greater than 1", tok.line)
        return value

    def integer(self, tok: Tok, key: str) -> int:
        if tok.kind != "num" or not tok.text.isdigit():
            raise self.error(f"{key}: expected a whole number, found {short(tok.text)}", tok.line)
        if len(tok.text) > 9:
            raise self.error(f"{key}: {short(tok.text, quote=False)} is too large", tok.line)
        return int(tok.text)

    def keyword(self) -> str | None:
        """Consume ``uniform``, ``identity`` or ``reset`` if one stands here."""
        tok = self.peek()
        if tok is not None and tok.kind == "name" and tok.text in ("uniform", "identity", "reset"):
            self.pos += 1
            return tok.text
        return None

    def not_a_statement(self, tok: Tok, after: str | None = None) -> str:
        """The message for a token where a statement should begin."""
        nxt = self.peek(1) if self.peek() is tok else None
        if tok.kind == "name" and tok.text in STATEMENTS:
            return f"expected ':' after {tok.text!r}, found {show(nxt)}"
        close = did_you_mean(tok.text, sorted(STATEMENTS)) if len(tok.text) <= 40 else ""
        if self.pos == 0 and not close:  # perhaps not a .POMDP file at all: never echo its content
            return (
                "not a .POMDP file: expected a preamble line such as 'discount:' or 'states:', or a section "
                f"such as 'T:', first; found {len(tok.text)} other character(s)"
            )
        if tok.kind == "name" and nxt is not None and nxt.kind == "colon":
            return f"unknown section {short(tok.text + ':')}" + close
        if after is None and self.pos:
            after = repr(self.toks[self.pos - 1].text)
        return (
            f"unexpected {short(tok.text)}{' after ' + after if after else ''}: expected a section such as "
            "'T:', 'O:', 'R:', 'start:' or a preamble line such as 'states:'"
        )

    def check_end(self, key: str, line: int) -> None:
        """The statement ``key`` ends here: the next token must begin a statement."""
        tok = self.peek()
        if tok is not None and not self.at_statement():
            raise self.error(self.not_a_statement(tok, f"{key} (line {line})"), tok.line)


class Refs:
    """Resolves ``a : s : ...`` positions (a name, an index or ``*``) against the declared sets."""

    def __init__(self, cur: Cursor, declared: dict[str, list[str] | int]) -> None:
        self.cur = cur
        self.declared = declared
        self.n = {w: v if isinstance(v, int) else len(v) for w, v in declared.items()}
        self.index = {w: {} if isinstance(v, int) else {x: i for i, x in enumerate(v)} for w, v in declared.items()}

    def ref(self, word: str, key: str) -> int | None:
        """One position: its index, or ``None`` for ``*``."""
        cur, what, n = self.cur, WHAT[word], self.n[word]
        if cur.at_statement():
            nxt = cur.toks[cur.pos]
            raise cur.error(
                f"{key}: expected {article(what)} (a name, an index or '*'), found the next section {nxt.text + ':'!r}",
                nxt.line,
            )
        tok = cur.take(f"{article(what)} (a name, an index or '*')", key)
        if tok.kind == "star":
            return None
        if tok.kind == "num":
            if not tok.text.isdigit():
                raise cur.error(f"{key}: expected {article(what)} name, index or '*', found {short(tok.text)}", tok.line)
            i = int(tok.text) if len(tok.text) < 10 else n
            if i >= n:
                raise cur.error(
                    f"{key}: {what} index {short(tok.text, quote=False)} is out of range "
                    f"(the file declares {n} {word}: 0..{n - 1})",
                    tok.line,
                )
            return i
        if tok.kind == "name" and tok.text in self.index[word]:
            return self.index[word][tok.text]
        if tok.kind == "name":
            raise cur.error(self._unknown(word, key, tok.text), tok.line)
        raise cur.error(f"{key}: expected {article(what)} (a name, an index or '*'), found {short(tok.text)}", tok.line)

    def _unknown(self, word: str, key: str, text: str) -> str:
        names = self.declared[word]
        known = names if isinstance(names, list) else []
        n = self.n[word]
        listing = (
            f"the file names {len(known)}: {', '.join(known[:8])}{', ...' if len(known) > 8 else ''}"
            if known
            else f"the file declares {n} {word} by count, so use 0..{n - 1}"
        )
        return f"{key}: unknown {WHAT[word]} {short(text)} ({listing})" + did_you_mean(text, known)

    def span(self, word: str, i: int | None) -> Sequence[int]:
        return range(self.n[word]) if i is None else (i,)

    def refs(self, head: Tok, words: Sequence[str]) -> tuple[list[int | None], str, bool]:
        """Read ``a : s : ...`` (at most ``len(words)`` positions); return the positions,
        the key as written (``T: listen : tiger-left``) and whether every position was
        given (if not, a row or a matrix follows)."""
        cur = self.cur
        texts: list[str] = []
        got: list[int | None] = []
        for i, word in enumerate(words):
            tok = cur.peek()
            got.append(self.ref(word, _key(head, texts)))
            texts.append(tok.text if tok else "")
            if i + 1 < len(words):
                nxt = cur.peek()
                if nxt is None or nxt.kind != "colon":
                    return got, _key(head, texts), False
                cur.pos += 1
        return got, _key(head, texts), True

    def label(self, word: str, i: int) -> str:
        """How the file itself calls element ``i`` (its name, else its index)."""
        value = self.declared[word]
        return str(i) if isinstance(value, int) else value[i]


def _key(head: Tok, texts: list[str]) -> str:
    return f"{head.text}: " + " : ".join(texts) if texts else head.text
