"""The checks a :class:`~psrverify.pomdp.POMDP` runs when it is built: names unique, T and O
of the right shapes, every row (and the start belief) a distribution summing to exactly 1."""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

from psrverify import numeric
from psrverify.errors import ModelError
from psrverify.pomdp.base import Pairs
from psrverify.pomdp.sparse import SparseRows

__all__ = ["sparse_matrices", "check_distribution", "check_pairs", "check_unique"]


def sparse_matrices(
    task: str, actions: tuple[str, ...], letter: str, matrices: Sequence[object], n_rows: int, n_cols: int
) -> tuple[SparseRows, ...]:
    """``matrices`` (one per action, dense rows or :class:`SparseRows`) as :class:`SparseRows`
    of shape ``n_rows x n_cols``, or a :class:`ModelError` naming ``letter[action]``."""
    out = []
    for a, matrix in enumerate(matrices):
        name = actions[a]
        try:
            m = SparseRows.coerce(matrix, n_cols)  # type: ignore[arg-type]
        except (ModelError, TypeError, ValueError):
            raise ModelError(f"task {task!r}: {letter}[{name}] is not {n_rows}x{n_cols}") from None
        if m.shape != (n_rows, n_cols):
            raise ModelError(f"task {task!r}: {letter}[{name}] is not {n_rows}x{n_cols}")
        out.append(m)
    return tuple(out)


def check_distribution(row: Sequence[Fraction], what: str) -> None:
    # Large models are mostly zeros: skip them, and test signs on numerators
    # (an attribute read) rather than with Fraction comparisons.
    _check_nonzero([value for value in row if value], what)


def check_pairs(row: Pairs, what: str) -> None:
    _check_nonzero([value for _, value in row], what)


def _check_nonzero(nonzero: list[Fraction], what: str) -> None:
    for value in nonzero:
        if value.numerator < 0:
            raise ModelError(f"{what} has a negative probability {numeric.short(value)}")
    total = sum(nonzero, Fraction(0))
    if total != 1:
        raise ModelError(f"{what} sums to {numeric.short(total)} ({numeric.to_float(total):.9g}), not exactly 1")


def check_unique(names: Sequence[str], what: str, task: str) -> None:
    if not names:
        raise ModelError(f"task {task!r} has no {what}")
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ModelError(f"task {task!r}: {what[:-1]} name {name!r} is used twice")
        seen.add(name)
