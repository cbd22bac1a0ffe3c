"""The exact tables a ``.POMDP`` file fills: rows, the line that last set each, closing, the POMDP.

``T[a][s]`` and ``O[a][s']`` are sparse rows, never dense: a row set by a
whole-row or matrix form is a shared tuple of its nonzero ``(column, value)``
pairs (``O: * uniform`` over 3000 observations is one tuple, summed once), an
entry line turns that one row into a private ``{column: value}`` dict.  Closing
checks that every row sums to exactly 1 or, with ``renormalise``, divides it by
its exact sum; a row never set is all zeros and an error.  The POMDP is built
from the sparse rows (:class:`psrverify.pomdp.SparseRows`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Union

from psrverify import limits
from psrverify.errors import CassandraError, ModelError
from psrverify.numeric import short
from psrverify.pomdp import POMDP, Pairs, SparseRows
from psrverify.rewards import RewardsBuilder

__all__ = ["Sizes", "Table", "Tables", "EntryBudget", "check_declared_size", "sparse_row", "ZERO"]

#: The one zero every table entry shares (the cursor maps a parsed 0 to it too).
ZERO = _ZERO = Fraction(0)
#: A stored row: shared nonzero pairs, or a private dict once an entry line touched it.
Row = Union[Pairs, dict[int, Fraction]]
_EMPTY: Pairs = ()


def sparse_row(row: Sequence[Fraction]) -> Pairs:
    """The nonzero ``(column, value)`` pairs of a dense row read from the file."""
    return tuple((j, v) for j, v in enumerate(row) if v is not _ZERO and v)


class Sizes:
    """The declared sets: their sizes and how the file itself calls each element."""

    def __init__(self, labels: dict[str, tuple[str, ...]]) -> None:
        self.labels = labels
        self.n = {word: len(names) for word, names in labels.items()}


def check_declared_size(n_s: int, n_a: int, n_o: int, where: str) -> None:
    """Refuse, before any table is built, sizes whose T and O cannot fit ``max_entries``.

    The limit counts the nonzero entries the sparse tables store (:class:`EntryBudget`);
    every row of T and of O sums to 1, so has at least one, and ``2·|A|·|S|`` is the
    least any file of these sizes stores.  The dense size ``|A|·|S|² + |A|·|S|·|O|``
    does not count: ``T: * identity`` over 3000 states stores 3000 entries an action.
    """
    least = 2 * n_a * n_s
    limits.require(
        "max_entries",
        least,
        f"{n_s} states x {n_a} actions x {n_o} observations (T and O rows need at least one "
        f"nonzero entry each: {least} exact entries)",
        where=where,
    )


class EntryBudget:
    """The nonzero exact entries T, O and ``OO:`` rows store, against ``max_entries``.

    Counted as the rows change (a shared row counts once per place it fills, as
    the phases that read it see it), and checked while a statement runs, so a
    wildcard line such as ``T: * : * : * 0.01`` over many states is refused
    after at most ``max_entries`` entries, not after building all of them.
    """

    def __init__(self, source: str) -> None:
        self.source = source
        self.bound = limits.current().max_entries
        self.used = 0

    def add(self, entries: int, line: int) -> None:
        self.used += entries
        if self.used > self.bound:
            limits.require(
                "max_entries",
                self.used,
                f"the T and O rows stored by this line ({self.used} nonzero exact entries)",
                where=f"{self.source}:{line}",
            )


class Table:
    """``rows[a][s]`` over ``n_cols`` columns, sparse, each with the line that last set it (0: never);
    every change of a row's nonzero count goes into ``budget``."""

    def __init__(self, n_a: int, n_s: int, n_cols: int, budget: EntryBudget) -> None:
        self.n_cols = n_cols
        self.budget = budget
        self.rows: list[list[Row]] = [[_EMPTY] * n_s for _ in range(n_a)]
        self.lines: list[list[int]] = [[0] * n_s for _ in range(n_a)]

    def set_entry(self, acts: Sequence[int], states: Sequence[int], cols: Sequence[int], p: Fraction, line: int) -> None:
        budget = self.budget
        for a in acts:
            rows, lines = self.rows[a], self.lines[a]
            for s in states:
                row = rows[s]
                before = len(row)
                if not isinstance(row, dict):  # a shared tuple: copy it before setting entries
                    row = dict(row)
                    rows[s] = row
                if p:
                    for c in cols:
                        row[c] = p
                else:
                    for c in cols:
                        row.pop(c, None)
                lines[s] = line
                budget.add(len(row) - before, line)

    def set_row(self, acts: Sequence[int], states: Sequence[int], row: tuple[Fraction, ...], line: int) -> None:
        pairs = sparse_row(row)
        size = len(pairs)
        for a in acts:
            rows, lines = self.rows[a], self.lines[a]
            change = 0
            for s in states:
                change += size - len(rows[s])
                rows[s] = pairs
                lines[s] = line
            self.budget.add(change, line)

    def set_matrix(self, acts: Sequence[int], matrix: Sequence[tuple[Pairs, int]]) -> None:
        """Every row of the actions ``acts`` from sparse rows (shared row objects stay shared)."""
        for a in acts:
            rows, lines = self.rows[a], self.lines[a]
            change = 0
            for s, (pairs, line) in enumerate(matrix):
                change += len(pairs) - len(rows[s])
                rows[s] = pairs
                lines[s] = line
            if matrix:
                self.budget.add(change, matrix[-1][1])


class _Closer:
    """Checks or renormalises rows, each distinct row object once; collects what is wrong."""

    def __init__(self, renormalise: bool) -> None:
        self.renormalise = renormalise
        self.changed = 0
        self.bad: list[tuple[str, Fraction, int]] = []
        self._done: dict[int, tuple[object, Pairs, Fraction]] = {}

    def close(self, row: Row, what: str, line: int) -> Pairs:
        cached = self._done.get(id(row))
        if cached is not None and cached[0] is row:
            out, total = cached[1], cached[2]
        else:
            pairs = tuple(sorted(row.items())) if isinstance(row, dict) else row
            total = sum((v for _, v in pairs), _ZERO)
            renorm = total != 1 and self.renormalise and total > 0
            out = tuple((j, v / total) for j, v in pairs) if renorm else pairs
            if isinstance(row, tuple):
                self._done[id(row)] = (row, out, total)
        if total != 1:
            if self.renormalise and total > 0:
                self.changed += 1
            else:
                self.bad.append((what, total, line))
        return out

    def close_dense(self, row: Sequence[Fraction], what: str, line: int) -> tuple[Fraction, ...]:
        """:meth:`close` for a dense row (the start vector, ``OO:`` rows over observations)."""
        n = len(row)
        dense = [_ZERO] * n
        for j, v in self.close(sparse_row(row), what, line):
            dense[j] = v
        return tuple(dense)

    def error(self, source: str, last_line: int) -> CassandraError | None:
        if not self.bad:
            return None
        what, total, line = self.bad[0]
        if line == 0:
            message = f"{what} is never set (all its entries are 0)"
        elif total == 0:
            message = f"{what} is all zeros (last set on line {line})"
        else:
            message = (
                f"{what} sums to {short(total)} ({float(total):.9g}), not exactly 1 (row last set on line "
                f"{line}); fix the file, or load it with renormalise=True (CLI: --renormalise) to "
                "divide each row by its exact sum"
            )
        if len(self.bad) > 1:
            others = ", ".join(b[0] for b in self.bad[1:4])
            more = ", ..." if len(self.bad) > 4 else ""
            message += f" [{len(self.bad) - 1} more row(s) do not sum to 1: {others}{more}]"
        return CassandraError(message, where=f"{source}:{line or last_line}")

class Tables:
    """Everything the sections of one file set; :meth:`model` closes the rows and builds the POMDP."""

    def __init__(self, sizes: Sizes, start: tuple[Fraction, ...], start_line: int, *, source: str = "") -> None:
        n_s, n_a, n_o = sizes.n["states"], sizes.n["actions"], sizes.n["observations"]
        self.sizes = sizes
        self.start, self.start_line = start, start_line
        self.budget = EntryBudget(source)
        self.T = Table(n_a, n_s, n_s, self.budget)
        self.O = Table(n_a, n_s, n_o, self.budget)
        self.OO: dict[tuple[int, int, int], tuple[list[Fraction], int]] = {}
        self.rewards = RewardsBuilder()

    def set_oo_entry(self, keys: Iterable[tuple[int, int, int]], obs: Sequence[int], p: Fraction, line: int) -> None:
        n_o = self.sizes.n["observations"]
        for key in keys:
            if key not in self.OO:
                self.budget.add(n_o, line)  # an OO: row is stored dense
            row = self.OO.get(key, ([_ZERO] * n_o, 0))[0]
            for o in obs:
                row[o] = p
            self.OO[key] = (row, line)

    def set_oo_row(self, keys: Iterable[tuple[int, int, int]], row: Sequence[Fraction], line: int) -> None:
        n_o = self.sizes.n["observations"]
        for key in keys:
            if key not in self.OO:
                self.budget.add(n_o, line)
            self.OO[key] = (list(row), line)

    def model(
        self,
        *,
        name: str,
        names: dict[str, tuple[str, ...]],
        discount: Fraction | None,
        values: str,
        source: str,
        last_line: int,
        renormalise: bool,
    ) -> POMDP:
        closer = _Closer(renormalise)
        labels = self.sizes.labels
        states, actions = labels["states"], labels["actions"]
        start = closer.close_dense(self.start, "the start vector (start:)", self.start_line)

        def close_table(letter: str, table: Table) -> tuple[SparseRows, ...]:
            return tuple(
                SparseRows(
                    [
                        closer.close(row, f"{letter}: {actions[a]} : {states[s]}", table.lines[a][s])
                        for s, row in enumerate(table.rows[a])
                    ],
                    table.n_cols,
                )
                for a in range(len(actions))
            )

        transition = close_table("T", self.T)
        observation = close_table("O", self.O)
        overrides = tuple(
            (key, closer.close_dense(row, f"OO: {actions[key[0]]} : {states[key[1]]} : {states[key[2]]}", line))
            for key, (row, line) in sorted(self.OO.items())
        )
        error = closer.error(source, last_line)
        if error is not None:
            raise error
        origin = source + (f" (renormalised {closer.changed} row(s) to sum to 1)" if closer.changed else "")
        try:
            return POMDP(
                name=name,
                states=names["states"],
                actions=names["actions"],
                observations=names["observations"],
                transition=transition,
                observation=observation,
                start=start,
                observation_overrides=overrides,
                rewards=self.rewards.build(),
                discount=discount,
                values=values,
                origin=origin,
            )
        except ModelError as exc:  # the checks above should make this unreachable
            raise CassandraError(exc.what, where=source) from None
