"""A :class:`~psrverify.pomdp.POMDP` is validated when it is built: names unique, one T and
one O per action of the right shapes, every row (and the start belief) a distribution
summing to exactly 1."""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import TYPE_CHECKING

from psrverify import numeric
from psrverify.errors import ModelError
from psrverify.pomdp.sparse import Pairs, SparseRows

if TYPE_CHECKING:  # pragma: no cover - the model module imports this one
    from psrverify.pomdp.model import POMDP

__all__ = ["validate"]


def validate(model: POMDP) -> None:
    """Check ``model`` and store its T and O as :class:`SparseRows` (the frozen dataclass's
    ``__post_init__``: dense rows are accepted and converted here)."""
    task = model.name
    _unique(model.states, "states", task)
    _unique(model.actions, "actions", task)
    _unique(model.observations, "observations", task)
    n_s, n_a, n_o = len(model.states), len(model.actions), len(model.observations)
    if len(model.transition) != n_a or len(model.observation) != n_a:
        raise ModelError(f"task {task!r}: need one T and one O matrix per action ({n_a})")
    object.__setattr__(model, "transition", _sparse(model, "T", model.transition, n_s, n_s))
    object.__setattr__(model, "observation", _sparse(model, "O", model.observation, n_s, n_o))
    checked: set[int] = set()  # ids of rows already checked (alive during this call)
    for a, name in enumerate(model.actions):
        for letter, matrix in (("T", model.transition[a]), ("O", model.observation[a])):
            for s, pairs in enumerate(matrix.rows):
                # Readers share one tuple between identical rows: check each object once.
                if id(pairs) not in checked:
                    _check_pairs(pairs, f"task {task!r}: {letter}[{name}] row {model.states[s]!r}")
                    checked.add(id(pairs))
    for (a, s, s2), row in model.observation_overrides:
        if not (0 <= a < n_a and 0 <= s < n_s and 0 <= s2 < n_s) or len(row) != n_o:
            raise ModelError(f"task {task!r}: observation override {(a, s, s2)} is out of range")
        _check_distribution(
            row,
            f"task {task!r}: OO[{model.actions[a]}][{model.states[s]}][{model.states[s2]}]",
        )
    if len(model.start) != n_s:
        raise ModelError(f"task {task!r}: start belief has {len(model.start)} entries, not {n_s}")
    _check_distribution(model.start, f"task {task!r}: start belief")
    if model.state_labels and len(model.state_labels) != n_s:
        raise ModelError(f"task {task!r}: {len(model.state_labels)} state labels for {n_s} states")


def _sparse(model: POMDP, letter: str, matrices: Sequence[object], n_rows: int, n_cols: int) -> tuple[SparseRows, ...]:
    out = []
    for a, matrix in enumerate(matrices):
        name = model.actions[a]
        try:
            m = SparseRows.coerce(matrix, n_cols)  # type: ignore[arg-type]
        except (ModelError, TypeError, ValueError):
            raise ModelError(f"task {model.name!r}: {letter}[{name}] is not {n_rows}x{n_cols}") from None
        if m.shape != (n_rows, n_cols):
            raise ModelError(f"task {model.name!r}: {letter}[{name}] is not {n_rows}x{n_cols}")
        out.append(m)
    return tuple(out)


def _check_distribution(row: Sequence[Fraction], what: str) -> None:
    # Large models are mostly zeros: skip them, and test signs on numerators
    # (an attribute read) rather than with Fraction comparisons.
    _check_nonzero([value for value in row if value], what)


def _check_pairs(row: Pairs, what: str) -> None:
    _check_nonzero([value for _, value in row], what)


def _check_nonzero(nonzero: list[Fraction], what: str) -> None:
    for value in nonzero:
        if value.numerator < 0:
            raise ModelError(f"{what} has a negative probability {numeric.short(value)}")
    total = sum(nonzero, Fraction(0))
    if total != 1:
        raise ModelError(f"{what} sums to {numeric.short(total)} ({numeric.to_float(total):.9g}), not exactly 1")


def _unique(names: Sequence[str], what: str, task: str) -> None:
    if not names:
        raise ModelError(f"task {task!r} has no {what}")
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ModelError(f"task {task!r}: {what[:-1]} name {name!r} is used twice")
        seen.add(name)
