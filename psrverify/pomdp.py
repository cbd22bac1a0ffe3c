"""Exact POMDPs: the model, the belief filter, P(test | history), a float mirror, a simulator.

Conventions (DESIGN.md): ``T[a][s][s']`` is P(s' | s, a); ``O[a][s'][o]`` is
P(o | a, s'), the observation depending on the action and the *next* state.
The optional ``observation_overrides`` hold the non-standard ``OO:`` rule of
some ``.POMDP`` files: for a listed ``(a, s, s')`` the observation row is
given for that transition alone.  Everything is an exact :class:`Fraction`;
the float mirror (:class:`FloatPOMDP`) is derived, never the other way round.

The one object the rest of the toolkit uses is the *step matrix*
``T_ao[s][s'] = P(s', o | s, a)``: an unnormalised belief (a row vector)
after history ``h = a1 o1 ... ak ok`` is ``b0 T_{a1o1} ... T_{akok}``, its sum
is ``P(h)``, and ``P(t | h) = P(ht) / P(h)``.

Storage is sparse (:class:`SparseRows`: per row, the nonzero ``(column, Fraction)``
pairs), built so by every reader: the 870-state Tag problem has 4 million T
entries of which 13 thousand are nonzero.  ``transition[a][s]`` still gives a
dense row (a costly view, for small models and tests); the phases use
:meth:`POMDP.step_rows` / :meth:`POMDP.step_entries`, which come straight from
the sparse T and O, and never form a dense ``|S| x |S|`` exact matrix.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from math import gcd, lcm
from typing import TYPE_CHECKING, Union, overload

if TYPE_CHECKING:  # pragma: no cover - scipy is imported where it is used (reading a spec must not load it)
    from scipy import sparse

import numpy as np

from psrverify import limits, numeric
from psrverify.errors import InvalidArgument, ModelError, did_you_mean
from psrverify.numeric import to_float
from psrverify.rewards import Key, Rewards
from psrverify.notation import (
    Steps,
    format_pairs,
    format_paper,
    is_paper_label,
    split_observation_label,
)

__all__ = [
    "POMDP",
    "SparseRows",
    "Pairs",
    "FloatPOMDP",
    "float_mirror",
    "DENSE_FLOAT_LIMIT",
    "Encoded",
    "Trajectory",
    "simulate",
    "from_arrays",
]

Vector = tuple[Fraction, ...]
Matrix = tuple[Vector, ...]
#: A test or history as (action index, observation index) pairs of one model.
Encoded = tuple[tuple[int, int], ...]
#: One sparse row: its nonzero ``(column, value)`` pairs, columns increasing.
Pairs = tuple[tuple[int, Fraction], ...]

_ZERO = Fraction(0)
_EMPTY: Pairs = ()

#: Largest ``|A|·|O|·|S|²`` whose float mirror is a dense array (8 MB per million);
#: larger models get ``scipy.sparse`` step matrices (same values, summed in another order).
DENSE_FLOAT_LIMIT = 4_000_000


class SparseRows(Sequence[Vector]):
    """An exact matrix stored by rows of nonzero ``(column, Fraction)`` pairs (immutable).

    ``m.row(i)`` is the sparse row; ``m[i]`` a *dense* tuple of ``n_cols``
    Fractions, built on each call (a costly view, kept so that small-model code
    and tests read ``transition[a][s][s']`` as before).  ``==`` compares with
    another :class:`SparseRows` entry by entry, or with nested sequences densely.
    Identical row objects may be shared between rows (readers share them).

    >>> m = SparseRows.from_dense([[Fraction(1, 2), 0, Fraction(1, 2)], [0, 1, 0]])
    >>> m.row(0), m[1], m.get(0, 2), m.nnz
    (((0, Fraction(1, 2)), (2, Fraction(1, 2))), (Fraction(0, 1), Fraction(1, 1), Fraction(0, 1)), Fraction(1, 2), 3)
    """

    __slots__ = ("rows", "n_cols", "_hash")

    def __init__(self, rows: Sequence[Pairs], n_cols: int) -> None:
        if not isinstance(n_cols, int) or n_cols < 0:
            raise InvalidArgument(f"SparseRows: n_cols must be an int >= 0, got {n_cols!r}")
        checked: set[int] = set()
        for i, row in enumerate(rows):
            if id(row) in checked:
                continue
            if not isinstance(row, tuple):
                raise InvalidArgument(f"SparseRows: row {i} must be a tuple of (column, Fraction) pairs")
            last = -1
            for pair in row:
                j, v = pair
                if not (isinstance(j, int) and last < j < n_cols) or not isinstance(v, Fraction) or not v:
                    raise InvalidArgument(
                        f"SparseRows: row {i} has entry {pair!r}; expected (column, nonzero Fraction) "
                        f"pairs with columns increasing in [0, {n_cols})"
                    )
                last = j
            checked.add(id(row))
        self.rows: tuple[Pairs, ...] = tuple(rows)
        self.n_cols = n_cols
        self._hash: int | None = None

    @classmethod
    def from_dense(cls, rows: Iterable[Iterable[Fraction | int]], n_cols: int | None = None) -> SparseRows:
        """From dense rows of Fractions or ints (a row object repeated stays one shared sparse row)."""
        out: list[Pairs] = []
        seen: dict[int, tuple[object, Pairs]] = {}
        width = n_cols
        for row in rows:
            hit = seen.get(id(row))
            if hit is not None and hit[0] is row:
                out.append(hit[1])
                continue
            values = [v if isinstance(v, Fraction) else Fraction(v) for v in row]
            if width is None:
                width = len(values)
            elif len(values) != width:
                raise ModelError(f"a matrix row has {len(values)} entries, not {width}")
            pairs = tuple((j, v) for j, v in enumerate(values) if v)
            seen[id(row)] = (row, pairs)
            out.append(pairs)
        return cls(out, width or 0)

    @classmethod
    def coerce(cls, matrix: SparseRows | Iterable[Iterable[Fraction | int]], n_cols: int | None = None) -> SparseRows:
        """A :class:`SparseRows` as it is, or one built from dense rows."""
        return matrix if isinstance(matrix, SparseRows) else cls.from_dense(matrix, n_cols)

    def __len__(self) -> int:
        return len(self.rows)

    @overload
    def __getitem__(self, index: int) -> Vector: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[Vector, ...]: ...

    def __getitem__(self, index: int | slice) -> Vector | tuple[Vector, ...]:
        if isinstance(index, slice):
            return tuple(self._dense_row(r) for r in self.rows[index])
        return self._dense_row(self.rows[index])

    def _dense_row(self, pairs: Pairs) -> Vector:
        row = [_ZERO] * self.n_cols
        for j, v in pairs:
            row[j] = v
        return tuple(row)

    def row(self, i: int) -> Pairs:
        """Row ``i`` as its nonzero ``(column, value)`` pairs."""
        return self.rows[i]

    def get(self, i: int, j: int) -> Fraction:
        """Entry ``(i, j)`` (0 where not stored)."""
        for c, v in self.rows[i]:
            if c == j:
                return v
            if c > j:
                break
        return _ZERO

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), self.n_cols

    @property
    def nnz(self) -> int:
        """How many entries are stored (shared rows counted once per use)."""
        return sum(len(r) for r in self.rows)

    def entries(self) -> Iterator[tuple[int, int, Fraction]]:
        """Every nonzero ``(row, column, value)``, row by row."""
        for i, r in enumerate(self.rows):
            for j, v in r:
                yield i, j, v

    def to_dense(self) -> tuple[Vector, ...]:
        """Every row densely (``n_rows · n_cols`` Fractions: for small matrices)."""
        return tuple(self._dense_row(r) for r in self.rows)

    def to_scipy(self) -> sparse.csr_matrix:
        """The float64 ``scipy.sparse`` CSR matrix (each entry rounded once)."""
        from scipy import sparse
        indptr = np.zeros(len(self.rows) + 1, dtype=np.int64)
        np.cumsum([len(r) for r in self.rows], out=indptr[1:])
        cols = np.fromiter((j for r in self.rows for j, _ in r), dtype=np.int64, count=int(indptr[-1]))
        vals = np.fromiter((float(v) for r in self.rows for _, v in r), dtype=np.float64, count=int(indptr[-1]))
        return sparse.csr_matrix((vals, cols, indptr), shape=self.shape)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, SparseRows):
            return self.n_cols == other.n_cols and self.rows == other.rows
        if isinstance(other, Sequence) and not isinstance(other, str):
            if len(other) != len(self.rows):
                return False
            return all(isinstance(o, Sequence) and self._dense_row(r) == tuple(o) for r, o in zip(self.rows, other))
        return NotImplemented

    def __add__(self, other: object) -> tuple[Vector, ...]:
        """``m + rows`` as for a tuple of dense rows (the dense view, concatenated)."""
        if isinstance(other, (tuple, SparseRows)):
            return self.to_dense() + tuple(other)
        return NotImplemented

    def __radd__(self, other: object) -> tuple[Vector, ...]:
        if isinstance(other, tuple):
            return other + self.to_dense()
        return NotImplemented

    def __hash__(self) -> int:
        if self._hash is None:
            self._hash = hash((self.n_cols, self.rows))
        return self._hash

    def __repr__(self) -> str:
        return f"SparseRows({len(self.rows)}x{self.n_cols}, {self.nnz} nonzeros)"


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


@dataclass(frozen=True, eq=False)
class POMDP:
    """An exact POMDP, validated when it is built (every row sums to exactly 1).

    (Longer than a screen on purpose: the one exact model type holds its validation,
    its derived step matrices, its numpy views and its notation helpers; each method is short.)
    """

    name: str
    states: tuple[str, ...]
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    #: ``transition[a]``: the |S| x |S| matrix P(s' | s, a), sparse (dense rows are
    #: accepted and converted when the model is built).
    transition: tuple[SparseRows, ...]
    #: ``observation[a]``: the |S| x |O| matrix P(o | a, s'), sparse likewise.
    observation: tuple[SparseRows, ...]
    start: Vector
    observation_overrides: tuple[tuple[tuple[int, int, int], Vector], ...] = ()
    #: Sparse ``R(a, s, s', o)`` entries kept for export; Pocman rewards live in
    #: the observation names instead.
    rewards: Rewards = Rewards()
    discount: Fraction | None = None
    values: str = "reward"
    #: Free text saying where the model came from (a spec key, a file).
    origin: str = ""
    #: State coordinates or other labels a report may show (Pocman cells).
    state_labels: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        task = self.name
        _unique(self.states, "states", task)
        _unique(self.actions, "actions", task)
        _unique(self.observations, "observations", task)
        n_s, n_a, n_o = len(self.states), len(self.actions), len(self.observations)
        if len(self.transition) != n_a or len(self.observation) != n_a:
            raise ModelError(f"task {task!r}: need one T and one O matrix per action ({n_a})")
        object.__setattr__(self, "transition", self._sparse("T", self.transition, n_s, n_s))
        object.__setattr__(self, "observation", self._sparse("O", self.observation, n_s, n_o))
        checked: set[int] = set()  # ids of rows already checked (alive during this call)
        for a, name in enumerate(self.actions):
            for letter, matrix in (("T", self.transition[a]), ("O", self.observation[a])):
                for s, pairs in enumerate(matrix.rows):
                    # Readers share one tuple between identical rows: check each object once.
                    if id(pairs) not in checked:
                        _check_pairs(pairs, f"task {task!r}: {letter}[{name}] row {self.states[s]!r}")
                        checked.add(id(pairs))
        for (a, s, s2), row in self.observation_overrides:
            if not (0 <= a < n_a and 0 <= s < n_s and 0 <= s2 < n_s) or len(row) != n_o:
                raise ModelError(f"task {task!r}: observation override {(a, s, s2)} is out of range")
            _check_distribution(
                row,
                f"task {task!r}: OO[{self.actions[a]}][{self.states[s]}][{self.states[s2]}]",
            )
        if len(self.start) != n_s:
            raise ModelError(f"task {task!r}: start belief has {len(self.start)} entries, not {n_s}")
        _check_distribution(self.start, f"task {task!r}: start belief")
        if self.state_labels and len(self.state_labels) != n_s:
            raise ModelError(f"task {task!r}: {len(self.state_labels)} state labels for {n_s} states")

    def _sparse(self, letter: str, matrices: Sequence[object], n_rows: int, n_cols: int) -> tuple[SparseRows, ...]:
        out = []
        for a, matrix in enumerate(matrices):
            name = self.actions[a]
            try:
                m = SparseRows.coerce(matrix, n_cols)  # type: ignore[arg-type]
            except (ModelError, TypeError, ValueError):
                raise ModelError(f"task {self.name!r}: {letter}[{name}] is not {n_rows}x{n_cols}") from None
            if m.shape != (n_rows, n_cols):
                raise ModelError(f"task {self.name!r}: {letter}[{name}] is not {n_rows}x{n_cols}")
            out.append(m)
        return tuple(out)

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_observations(self) -> int:
        return len(self.observations)

    @cached_property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """Every step ``(a, o)`` as indices, action-major: the letters of histories and tests."""
        return tuple((a, o) for a in range(self.n_actions) for o in range(self.n_observations))

    # ---------------------------------------------------------- step matrices
    def observation_row(self, a: int, s: int, s2: int) -> Vector:
        """P(. | a, s, s') densely: the O row of s', or the ``OO:`` override for this transition."""
        row = self._overrides.get((a, s, s2))
        return row if row is not None else self.observation[a][s2]

    def observation_pairs(self, a: int, s: int, s2: int) -> Pairs:
        """P(. | a, s, s') as nonzero ``(o, value)`` pairs (the ``OO:`` override where one is given)."""
        row = self._override_pairs.get((a, s, s2))
        return row if row is not None else self.observation[a].rows[s2]

    @cached_property
    def _overrides(self) -> dict[tuple[int, int, int], Vector]:
        return dict(self.observation_overrides)

    @cached_property
    def _override_pairs(self) -> dict[tuple[int, int, int], Pairs]:
        return {key: tuple((o, v) for o, v in enumerate(row) if v) for key, row in self.observation_overrides}

    def _action_steps(self, a: int) -> tuple[tuple[Pairs, ...], ...]:
        """``[o][s]``: the nonzero ``(s', P(s', o | s, a))`` of every step matrix of action ``a``,
        from the sparse T and O rows (cost: the nonzeros of T times those of O)."""
        cache = self._step_cache
        found = cache.get(a)
        if found is None:
            n_s, n_o = self.n_states, self.n_observations
            per_o: list[dict[int, list[tuple[int, Fraction]]]] = [{} for _ in range(n_o)]
            t = self.transition[a]
            overrides = self._override_pairs
            o_rows = self.observation[a].rows
            for s in range(n_s):
                for s2, p in t.rows[s]:
                    pairs = overrides.get((a, s, s2)) if overrides else None
                    for o, q in pairs if pairs is not None else o_rows[s2]:
                        per_o[o].setdefault(s, []).append((s2, p * q))
            found = tuple(
                tuple(tuple(rows[s]) if s in rows else _EMPTY for s in range(n_s)) for rows in per_o
            )
            cache[a] = found
        return found

    @cached_property
    def _step_cache(self) -> dict[int, tuple[tuple[Pairs, ...], ...]]:
        return {}

    def integer_step_entries(self, action: int, observation: int) -> tuple[tuple[tuple[int, int, int], ...], int]:
        """``(entries, d)``: the nonzero ``(s, s', N)`` of the step matrix with
        ``P(s', o | s, a) = N / d``, in :meth:`step_entries` order, in lowest terms (``d``
        and the ``N`` share no factor: ``d`` is the least common denominator of the step's
        entries).  Made with integer products only: no Fraction is formed."""
        return self._integer_action_steps(action)[observation]

    def _integer_action_steps(self, a: int) -> tuple[tuple[tuple[tuple[int, int, int], ...], int], ...]:
        cache = self._integer_step_cache
        found = cache.get(a)
        if found is None:
            t_rows = self.transition[a].rows
            o_rows = self.observation[a].rows
            overrides = {key: row for key, row in self._override_pairs.items() if key[0] == a}
            t_den = lcm(*(p.denominator for row in t_rows for _, p in row))
            o_den = lcm(
                *(q.denominator for row in o_rows for _, q in row),
                *(q.denominator for row in overrides.values() for _, q in row),
            )
            t_int = [[(s2, p.numerator * (t_den // p.denominator)) for s2, p in row] for row in t_rows]
            o_cache: dict[int, list[tuple[int, int]]] = {}

            def o_int(pairs: Pairs) -> list[tuple[int, int]]:
                key = id(pairs)
                got = o_cache.get(key)
                if got is None:
                    got = o_cache[key] = [(o, q.numerator * (o_den // q.denominator)) for o, q in pairs]
                return got

            per_o: list[list[tuple[int, int, int]]] = [[] for _ in range(self.n_observations)]
            for s, row in enumerate(t_int):
                for s2, p in row:
                    pairs = overrides.get((a, s, s2)) if overrides else None
                    for o, q in o_int(pairs if pairs is not None else o_rows[s2]):
                        per_o[o].append((s, s2, p * q))
            out = []
            for entries in per_o:
                den = t_den * o_den
                g = gcd(den, *(x for _, _, x in entries))
                out.append((tuple((s, s2, x // g) for s, s2, x in entries) if g > 1 else tuple(entries), den // g))
            found = cache[a] = tuple(out)
        return found

    @cached_property
    def _integer_step_cache(self) -> dict[int, tuple[tuple[tuple[tuple[int, int, int], ...], int], ...]]:
        return {}

    def step_rows(self, action: int, observation: int) -> tuple[Pairs, ...]:
        """Row ``s`` of the step matrix ``T_ao`` as its nonzero ``(s', P(s', o | s, a))`` pairs."""
        return self._action_steps(action)[observation]

    def step_entries(self, action: int, observation: int) -> tuple[tuple[int, int, Fraction], ...]:
        """The nonzero entries ``(s, s', P(s', o | s, a))`` of one step matrix, row by row."""
        return tuple((s, s2, v) for s, row in enumerate(self.step_rows(action, observation)) for s2, v in row)

    @cached_property
    def step_matrices(self) -> tuple[tuple[Matrix, ...], ...]:
        """``step_matrices[a][o][s][s'] = P(s', o | s, a)``, exact and *dense*.

        Costly (|A|·|O|·|S|² Fractions; refused beyond ``max_entries``): for small
        models and tests.  Every phase uses :meth:`step_rows` / :meth:`step_entries`.
        """
        n_s = self.n_states
        size = self.n_actions * self.n_observations * n_s * n_s
        limits.require("max_entries", size, f"the dense exact step matrices of task {self.name!r} ({size} entries)")
        out = []
        for a in range(self.n_actions):
            per_o = []
            for o in range(self.n_observations):
                per_o.append(SparseRows(self.step_rows(a, o), n_s).to_dense())
            out.append(tuple(per_o))
        return tuple(out)

    # --------------------------------------------------------- exact filtering
    def advance(self, belief: Sequence[Fraction], steps: Encoded) -> Vector:
        """The unnormalised belief ``b T_{a1o1} ... T_{akok}`` (its sum is P(steps | b))."""
        vector = list(belief)
        n_s = self.n_states
        for a, o in steps:
            rows = self.step_rows(a, o)
            nxt = [Fraction(0)] * n_s
            for s, weight in enumerate(vector):
                if weight:
                    for s2, p in rows[s]:
                        nxt[s2] += weight * p
            vector = nxt
        return tuple(vector)

    def belief_after(self, history: Encoded, belief: Sequence[Fraction] | None = None) -> Vector:
        """The normalised belief after ``history``; a zero-probability history is an error."""
        unnorm = self.advance(self.start if belief is None else belief, history)
        total = sum(unnorm, Fraction(0))
        if total == 0:
            raise ModelError(
                f"history {self.describe(history)} has probability 0 in task {self.name!r}"
            )
        return tuple(v / total for v in unnorm)

    def belief_update(self, belief: Sequence[Fraction], action: int, observation: int) -> Vector:
        """Bayes' rule for one step: b'(s') ∝ Σ_s b(s) P(s', o | s, a)."""
        return self.belief_after(((action, observation),), belief)

    def history_probability(self, history: Encoded) -> Fraction:
        """P(h) from the start belief (actions taken as given)."""
        return sum(self.advance(self.start, history), Fraction(0))

    def probability(self, test: Encoded, history: Encoded = ()) -> Fraction:
        """P(test | history) = P(history test) / P(history), exactly."""
        after = self.belief_after(history)
        return sum(self.advance(after, test), Fraction(0))

    def outcome_vector(self, test: Encoded) -> Vector:
        """u_t = T_{a1o1} ... T_{akok} 1, so that P(t | b) = b · u_t."""
        vector = [Fraction(1)] * self.n_states
        for a, o in reversed(test):
            rows = self.step_rows(a, o)
            vector = [sum((p * vector[j] for j, p in row), _ZERO) for row in rows]
        return tuple(vector)

    # --------------------------------------------------------------- names
    def encode(self, steps: Steps, *, where: str | None = None) -> Encoded:
        """Map (action, observation) names, or their indices, to this model's indices."""
        out = []
        for action, obs in steps:
            out.append(
                (
                    self._index(action, self.actions, "action", where),
                    self._index(obs, self.observations, "observation", where),
                )
            )
        return tuple(out)

    def _index(self, name: str, names: tuple[str, ...], what: str, where: str | None) -> int:
        if name in names:
            return names.index(name)
        if name.isdigit() and int(name) < len(names):
            return int(name)
        raise ModelError(
            f"unknown {what} {name!r} in task {self.name!r} "
            f"(it has {len(names)}: {', '.join(names[:12])}{', ...' if len(names) > 12 else ''})"
            + did_you_mean(name, names),
            where=where,
        )

    @cached_property
    def uses_paper_notation(self) -> bool:
        """Whether names fit the paper's notation (``(S2-1)``): actions are letters,
        observations ``<sensor><signed reward>``."""
        return all(a.isalpha() for a in self.actions) and all(
            is_paper_label(o) for o in self.observations
        )

    def names(self, steps: Encoded) -> Steps:
        return tuple((self.actions[a], self.observations[o]) for a, o in steps)

    def describe(self, steps: Encoded) -> str:
        """A test or history in the paper's notation where the names allow, else ``a:o`` pairs."""
        named = self.names(steps)
        return format_paper(named) if self.uses_paper_notation else format_pairs(named)

    def observation_reward(self, o: int) -> int | None:
        """The reward folded into observation ``o`` (Pocman), or None for plain names."""
        label = self.observations[o]
        return split_observation_label(label)[1] if is_paper_label(label) else None

    # ----------------------------------------------------------- numpy views
    @property
    def T(self) -> np.ndarray:
        """``T[a, s, s'] = P(s' | s, a)`` as a dense float64 array of shape (|A|, |S|, |S|)
        (a new copy; |A|·|S|² floats: :meth:`T_sparse` for large models)."""
        return self._float_arrays[0].copy()

    def T_sparse(self, action: int) -> sparse.csr_matrix:
        """``P(s' | s, a)`` of one action as a float64 ``scipy.sparse`` CSR matrix (|S| x |S|)."""
        return self.transition[action].to_scipy()

    def O_sparse(self, action: int) -> sparse.csr_matrix:
        """``P(o | a, s')`` of one action as a float64 ``scipy.sparse`` CSR matrix (|S| x |O|)."""
        return self.observation[action].to_scipy()

    @property
    def O(self) -> np.ndarray:  # noqa: E743 - the standard name of the observation model
        """``O[a, s', o] = P(o | a, s')`` as float64, shape (|A|, |S|, |O|) (a new copy).

        ``OO:`` overrides (``observation_overrides``) are not in it: they apply to
        single transitions; :meth:`to_float`'s step matrices include them.
        """
        return self._float_arrays[1].copy()

    @property
    def R(self) -> np.ndarray:
        """Expected immediate reward ``R[a, s] = Σ_{s', o} P(s', o | s, a) R(a, s, s', o)``
        from the model's ``rewards`` (0 where none is given), float64, shape (|A|, |S|).

        Pocman mazes fold their rewards into observation names
        (:meth:`observation_reward`), not into ``rewards``.
        """
        return np.array([[to_float(x, what="expected reward") for x in row] for row in self.exact_R])

    @cached_property
    def exact_R(self) -> tuple[Vector, ...]:
        """The expected rewards of :attr:`R`, exactly: ``exact_R[a][s]``."""
        rewards = Rewards.coerce(self.rewards)  # old sparse ``((a, s, s', o), value)`` entries too
        return tuple(tuple(rewards.expected(self, a, s) for s in range(self.n_states)) for a in range(self.n_actions))

    @cached_property
    def _float_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.stack([m.to_scipy().toarray() for m in self.transition])
        o = np.stack([m.to_scipy().toarray() for m in self.observation])
        t.flags.writeable = o.flags.writeable = False
        return t, o

    def fingerprint(self) -> str:
        """A sha256 (hex) of the process, serialised canonically and exactly: the state,
        action and observation names, T, O, the ``OO:`` overrides and the start belief.

        Two models with the same fingerprint give every history the same exact
        probability; the task's name, origin, rewards and discount are not part of
        it (they change no probability).
        """
        return self._fingerprint

    @cached_property
    def _fingerprint(self) -> str:
        def q(x: Fraction) -> str:
            return f"{x.numerator}/{x.denominator}"

        canonical = {
            "format": "psrverify-pomdp-fingerprint/1",
            "states": list(self.states),
            "actions": list(self.actions),
            "observations": list(self.observations),
            "T": [[a, s, s2, q(v)] for a, m in enumerate(self.transition) for s, s2, v in m.entries()],
            "O": [[a, s, o, q(v)] for a, m in enumerate(self.observation) for s, o, v in m.entries()],
            "OO": sorted([[a, s, s2, [q(v) for v in row]] for (a, s, s2), row in self.observation_overrides]),
            "start": [q(v) for v in self.start],
        }
        text = json.dumps(canonical, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(text.encode("ascii")).hexdigest()

    # ----------------------------------------------------------- float mirror
    def to_float(self) -> FloatPOMDP:
        """The float64 mirror: rounding each exact entry once, nothing else (cached).

        Dense step arrays up to :data:`DENSE_FLOAT_LIMIT` entries, ``scipy.sparse``
        beyond (the same values; sampling draws the same states either way).
        """
        return self._float_mirror

    @cached_property
    def _float_mirror(self) -> FloatPOMDP:
        size = self.n_actions * self.n_observations * self.n_states**2
        return float_mirror(self, sparse=size > DENSE_FLOAT_LIMIT)


def float_mirror(model: POMDP, *, sparse: bool) -> FloatPOMDP:
    """The float64 mirror of ``model`` with dense (``sparse=False``) or ``scipy.sparse`` step
    matrices; :meth:`POMDP.to_float` chooses by size.  Every entry is ``float(exact)``."""
    n_s = model.n_states
    start = np.array([float(v) for v in model.start], dtype=np.float64)
    if not sparse:
        steps = np.zeros((model.n_actions, model.n_observations, n_s, n_s), dtype=np.float64)
        for a in range(model.n_actions):
            for o in range(model.n_observations):
                for s, row in enumerate(model.step_rows(a, o)):
                    for s2, v in row:
                        steps[a, o, s, s2] = float(v)
        return FloatPOMDP(steps=steps, start=start)
    matrices = tuple(
        tuple(SparseRows(model.step_rows(a, o), n_s).to_scipy() for o in range(model.n_observations))
        for a in range(model.n_actions)
    )
    return FloatPOMDP(steps=matrices, start=start)


FloatSteps = Union[np.ndarray, Sequence[Sequence["sparse.csr_matrix"]]]


class FloatPOMDP:
    """float64 mirror of a :class:`POMDP`: ``step(a, o)[s, s'] = P(s', o | s, a)``.

    Built with ``steps`` either a dense array ``[A, O, S, S]`` or, for large models,
    ``steps[a][o]`` ``scipy.sparse`` CSR matrices (:attr:`is_sparse`).  :attr:`steps`
    is always the dense array (built on demand for a sparse mirror: |A|·|O|·|S|²
    floats); :meth:`step` gives one matrix in the stored form.
    """

    def __init__(self, steps: FloatSteps, start: np.ndarray) -> None:
        from scipy import sparse

        self.start = np.asarray(start, dtype=np.float64)
        if isinstance(steps, np.ndarray):
            self._dense: np.ndarray | None = steps
            self._sparse: tuple[tuple[sparse.csr_matrix, ...], ...] | None = None
        else:
            self._dense = None
            self._sparse = tuple(tuple(sparse.csr_matrix(m) for m in per_o) for per_o in steps)

    @property
    def is_sparse(self) -> bool:
        return self._sparse is not None

    @property
    def n_states(self) -> int:
        return self.start.shape[0]

    @property
    def n_actions(self) -> int:
        return self._dense.shape[0] if self._dense is not None else len(self._sparse or ())

    @property
    def n_observations(self) -> int:
        if self._dense is not None:
            return self._dense.shape[1]
        return len(self._sparse[0]) if self._sparse else 0

    @property
    def steps(self) -> np.ndarray:
        """``steps[a, o, s, s']``, dense (for a sparse mirror built here once, refused beyond
        ``max_entries``)."""
        if self._dense is None:
            size = self.n_actions * self.n_observations * self.n_states**2
            limits.require("max_entries", size, f"a dense float step array ({size} entries)")
            assert self._sparse is not None
            self._dense = np.stack([np.stack([m.toarray() for m in per_o]) for per_o in self._sparse])
        return self._dense

    def step(self, action: int, observation: int) -> np.ndarray | sparse.csr_matrix:
        """``T_ao`` in the stored form: a dense array, or a CSR matrix for a sparse mirror."""
        if self._sparse is not None:
            return self._sparse[action][observation]
        assert self._dense is not None
        return self._dense[action, observation]

    def advance(self, belief: np.ndarray, steps: Encoded) -> np.ndarray:
        vector = np.asarray(belief, dtype=np.float64)
        for a, o in steps:
            vector = vector @ self.step(a, o)
        return vector

    def probability(self, test: Encoded, history: Encoded = ()) -> float:
        after = self.advance(self.start, history)
        total = after.sum()
        if total <= 0:
            raise ModelError("history has probability 0 (float mirror)")
        return float(self.advance(after / total, test).sum())

    @cached_property
    def joint_cdf(self) -> np.ndarray:
        """Cumulative P(s', o | s, a) over the flattened (s', o) axis, per (a, s), dense
        (|A|·|S|²·|O| floats; the samplers of a sparse mirror use :attr:`_sparse_cdf`)."""
        joint = np.transpose(self.steps, (0, 2, 3, 1)).reshape(self.n_actions, self.n_states, -1)
        cdf = np.cumsum(joint, axis=2)
        cdf[:, :, -1] = 1.0  # guard against rounding: the last bin closes the row
        return cdf

    @cached_property
    def _sparse_cdf(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`joint_cdf` stored sparsely: row ``a·|S| + s`` holds the flat ``(s', o)``
        positions where the dense cdf rises, and its values there (the last position
        always present, closed to 1.0).  Sums run in the same order as the dense
        cumsum, and adding 0.0 changes nothing, so the values are bit-identical."""
        assert self._sparse is not None
        n_s, n_o = self.n_states, self.n_observations
        last = n_s * n_o - 1
        indptr = [0]
        positions: list[np.ndarray] = []
        values: list[np.ndarray] = []
        for a in range(self.n_actions):
            per_o = [m.tocsr() for m in self._sparse[a]]
            for s in range(n_s):
                flat_parts = []
                vals_parts = []
                for o, m in enumerate(per_o):
                    lo, hi = m.indptr[s], m.indptr[s + 1]
                    flat_parts.append(m.indices[lo:hi].astype(np.int64) * n_o + o)
                    vals_parts.append(m.data[lo:hi])
                flat = np.concatenate(flat_parts) if flat_parts else np.zeros(0, dtype=np.int64)
                vals = np.concatenate(vals_parts) if vals_parts else np.zeros(0)
                order = np.argsort(flat, kind="stable")
                flat, vals = flat[order], np.cumsum(vals[order])
                if flat.size and flat[-1] == last:
                    vals[-1] = 1.0
                else:
                    flat, vals = np.append(flat, last), np.append(vals, 1.0)
                positions.append(flat)
                values.append(vals)
                indptr.append(indptr[-1] + flat.size)
        return np.array(indptr, dtype=np.int64), np.concatenate(positions), np.concatenate(values)

    def _sparse_flat(self, action: int, state: int, u: float) -> int:
        indptr, positions, values = self._sparse_cdf
        row = action * self.n_states + state
        lo, hi = indptr[row], indptr[row + 1]
        j = int(np.searchsorted(values[lo:hi], u, side="right"))
        return int(positions[lo + min(j, hi - lo - 1)])

    @cached_property
    def start_cdf(self) -> np.ndarray:
        """Cumulative start distribution (scaled by its last entry when drawing)."""
        return np.cumsum(self.start)

    # ------------------------------------------------------------- simulation
    # The one simulation core: every simulator (simulate, the episode runners, the
    # belief-point explorer) draws starts and steps here, one uniform number per draw,
    # so the same seed gives the same trajectories everywhere.
    @overload
    def sample_start(self, rng: np.random.Generator, size: None = None) -> int: ...

    @overload
    def sample_start(self, rng: np.random.Generator, size: int) -> np.ndarray: ...

    def sample_start(self, rng: np.random.Generator, size: int | None = None) -> int | np.ndarray:
        """A start state (one ``rng.random()``), or ``size`` of them (``rng.random(size)``)."""
        cdf = self.start_cdf
        if size is None:
            return min(int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right")), self.n_states - 1)
        draws = np.searchsorted(cdf, rng.random(size) * cdf[-1], side="right")
        return np.minimum(draws, self.n_states - 1).astype(np.int64)

    def sample_step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int]:
        """``(s', o)`` drawn from P(s', o | s, a) with one ``rng.random()``."""
        if self._sparse is not None:
            flat = self._sparse_flat(action, state, rng.random())
        else:
            row = self.joint_cdf[action, state]
            flat = min(int(np.searchsorted(row, rng.random(), side="right")), row.shape[0] - 1)
        s2, o = divmod(flat, self.n_observations)
        return s2, o

    def sample_steps(
        self, states: np.ndarray, actions: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample_step` for ``N`` (state, action) pairs at once, with ``rng.random(N)``:
        next states and observations, ``[N]`` each (the same rule: a batch of one draws what
        one :meth:`sample_step` draws)."""
        states = np.asarray(states, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        u = rng.random(len(states))
        if self._sparse is not None:
            flat = np.array([self._sparse_flat(int(a), int(s), float(x)) for a, s, x in zip(actions, states, u)], dtype=np.int64)
            return np.divmod(flat, self.n_observations)
        rows = self.joint_cdf[actions, states]
        flat = np.minimum((rows <= u[:, None]).sum(axis=1), rows.shape[1] - 1)
        nxt, obs = np.divmod(flat, self.n_observations)
        return nxt, obs


@dataclass(frozen=True)
class Trajectory:
    """A sampled run: states ``s_0..s_k`` and the steps ``(a_i, o_i)`` between them."""

    states: tuple[int, ...]
    steps: Encoded


def simulate(
    model: POMDP | FloatPOMDP,
    length: int,
    rng: np.random.Generator,
    *,
    policy: Callable[[Encoded, np.random.Generator], int] | None = None,
    initial_state: int | None = None,
) -> Trajectory:
    """Sample a trajectory of ``length`` steps; actions uniform unless ``policy`` is given.

    ``policy(history, rng)`` returns an action index.  All randomness comes
    from ``rng``.
    """
    fm = model.to_float() if isinstance(model, POMDP) else model
    state = fm.sample_start(rng) if initial_state is None else initial_state
    states = [state]
    steps: list[tuple[int, int]] = []
    for _ in range(length):
        history = tuple(steps)
        action = int(rng.integers(fm.n_actions)) if policy is None else int(policy(history, rng))
        state, obs = fm.sample_step(state, action, rng)
        states.append(state)
        steps.append((action, obs))
    return Trajectory(states=tuple(states), steps=tuple(steps))


def from_arrays(
    name: str,
    transition: Iterable[SparseRows | Iterable[Iterable[Fraction]]],
    observation: Iterable[SparseRows | Iterable[Iterable[Fraction]]],
    start: Iterable[Fraction],
    *,
    states: Sequence[str] | None = None,
    actions: Sequence[str] | None = None,
    observations: Sequence[str] | None = None,
    observation_overrides: tuple[tuple[tuple[int, int, int], Vector], ...] = (),
    rewards: Rewards | Mapping[Key, Fraction] | Iterable[tuple[Key, Fraction]] = Rewards(),
    discount: Fraction | None = None,
    values: str = "reward",
    origin: str = "",
    state_labels: tuple[str, ...] = (),
) -> POMDP:
    """Build a :class:`POMDP` from nested sequences (dense rows) or :class:`SparseRows`, naming
    things by index when unnamed (``rewards`` may also be old sparse ``((a, s, s', o), value)``
    entries).  Dense and sparse input give the same model (same fingerprint)."""
    t = tuple(SparseRows.coerce(m) for m in transition)
    o = tuple(SparseRows.coerce(m) for m in observation)
    b = tuple(Fraction(v) for v in start)
    n_s = len(b)
    n_a = len(t)
    n_o = o[0].n_cols if o else 0
    return POMDP(
        name=name,
        states=tuple(states) if states else tuple(f"s{i}" for i in range(n_s)),
        actions=tuple(actions) if actions else tuple(f"a{i}" for i in range(n_a)),
        observations=tuple(observations) if observations else tuple(f"o{i}" for i in range(n_o)),
        transition=t,
        observation=o,
        start=b,
        observation_overrides=observation_overrides,
        rewards=Rewards.coerce(rewards),
        discount=discount,
        values=values,
        origin=origin,
        state_labels=state_labels,
    )

