"""Read and write Cassandra's ``.POMDP`` text format (pomdp.org, pomdp-solve), exactly.

Reading (:func:`load`, :func:`loads`) follows pomdp-solve's grammar: a preamble
(``discount:``, ``values:``, ``states:``, ``actions:``, ``observations:``, in any
order), an optional ``start``, then ``T:``, ``O:`` and ``R:`` lines in their
entry, row and matrix forms, with names or indices, ``*`` wildcards and the
keywords ``uniform``, ``identity`` and ``reset``; ``#`` starts a comment;
newlines are ordinary white space; a later line overrides an earlier one (last
one wins), entry by entry.  Every number is read from its text by
:func:`psrverify.numeric.parse_exact` (``0.95`` is exactly 19/20, never a
float; ``0.5.5`` or ``0x1`` is a bad number at its line; ``1e999`` or a
5000-digit ratio is refused naming the limit and its flag).

Semantics worth knowing:

- A row never set is all zeros, and every row must sum to *exactly* 1:
  ``0.333333 0.333333 0.333333`` sums to 0.999999 and is rejected, naming the
  row, its sum and the line that last set it.  ``renormalise=True`` (the CLI's
  ``--renormalise``) divides every row of T, O, ``OO:`` and the start vector by
  its exact sum instead; the POMDP's ``origin`` then says how many rows were
  changed.  Rows summing to 0 are errors either way; negative entries and
  entries above 1 always are.
- ``start:`` takes a vector, ``uniform``, one state (a name, or an index as in
  ``floatreset.pomdp``'s ``start: 0``), or ``start include:`` /
  ``start exclude:`` and a list of states.  Without a ``start`` the start
  belief is uniform, as in pomdp-solve.
- ``T: a : s reset`` sets the row to the start belief (pomdp-solve semantics).
  ``uniform`` is exactly ``1/n``.  ``O: a identity`` is accepted when
  ``|S| = |O|`` (an extension).
- ``R:`` takes ``R: a : s : s' : o v``, ``R: a : s : s'`` and a row over
  observations, or ``R: a : s`` and a ``|S| x |O|`` matrix.  Rewards land in
  :attr:`POMDP.rewards` as a :class:`psrverify.rewards.Rewards` of ordered rules
  (later wins), never expanded: ``R: * : * : * : * 0`` costs nothing.
- Sizes: the ``max_entries`` limit (flag ``--max-entries``) counts the nonzero
  exact entries T, O and ``OO:`` rows store (a row shared by several places counts
  once per place), not the dense ``|A|·|S|² + |A|·|S|·|O|``: ``T: * identity`` over
  3000 states is 3000 entries an action.  The least the declared sizes need
  (``2·|A|·|S|``, one nonzero a row) is checked as soon as the preamble declares
  the three sets, and the running count while each line fills rows, so a line
  that would store too many is refused at that line, not after building them.
- Every problem is a :class:`~psrverify.errors.CassandraError` (or a
  :class:`~psrverify.errors.LimitExceeded`) whose ``where`` is ``source:line``.

Extensions (pomdp-solve and SARSOP do not read them): ``OO: a : s : s'`` rows
(the observation depends on the previous state too, :attr:`POMDP.observation_overrides`),
exact fractions ``p/q``, and the comment ``#!psrverify observations: [...]``
naming sets declared by count.

Writing: :func:`export` / :func:`dumps` / :func:`dump`, see :mod:`.writer`.

>>> m = loads("discount: 0.95  states: 2  actions: a  observations: o  "
...           "start: 1/3 2/3  T: a identity  O: a uniform")
>>> m.start, m.discount
((Fraction(1, 3), Fraction(2, 3)), Fraction(19, 20))
>>> loads(dumps(m, keep_extensions=True)).start == m.start
True
>>> dumps(m).split("start:")[1].split()[0:2]
['0.3333333', '0.6666667']
"""

from __future__ import annotations

import os
from pathlib import Path

from psrverify.cassandra.lexer import tokenize
from psrverify.cassandra.parser import parse
from psrverify.cassandra.writer import DEFAULT_DISCOUNT, DENSE_LIMIT, Export, dump, dumps, export, model_rewards
from psrverify.errors import CassandraError, PsrVerifyError
from psrverify.io import MAX_POMDP_BYTES, read_bounded
from psrverify.validation import check_bool
from psrverify.pomdp import POMDP

__all__ = ["load", "loads", "dumps", "dump", "export", "Export", "model_rewards", "DENSE_LIMIT", "DEFAULT_DISCOUNT"]


def loads(text: str, *, source: str = "<string>", name: str = "pomdp", renormalise: bool = False) -> POMDP:
    """Parse the text of a ``.POMDP`` file into an exact :class:`POMDP`.

    ``source`` names the text in error messages (``where`` is ``source:line``);
    ``name`` becomes the task name.  With ``renormalise`` every probability row
    is divided by its exact sum instead of being rejected when it misses 1.
    """
    if not isinstance(text, str):
        raise CassandraError(f"loads: text must be a str, got {type(text).__name__}", where=source)
    check_bool("loads: renormalise", renormalise)
    if text.startswith("\ufeff"):
        text = text[1:]
    return parse(tokenize(text, source), source, name=name, renormalise=renormalise)


def load(path: str | os.PathLike[str], *, renormalise: bool = False) -> POMDP:
    """Read a ``.POMDP`` file; the task is named after the file's stem (``tiger.aaai``)."""
    file = Path(path)
    try:
        data = read_bounded(file, limit=MAX_POMDP_BYTES)  # a regular file, bounded, never a FIFO's block
    except PsrVerifyError as exc:
        raise CassandraError(f"cannot read the file: {exc.what.removeprefix('cannot read: ')}", where=str(path)) from None
    except ValueError as exc:  # a NUL in the path
        raise CassandraError(f"cannot read the file: {exc}", where=str(path)) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise CassandraError(
            f"the file is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})",
            where=f"{path}:{line}",
        ) from None
    return loads(text, source=str(path), name=file.stem, renormalise=renormalise)
