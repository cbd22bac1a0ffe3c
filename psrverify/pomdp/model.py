"""The exact POMDP (:class:`POMDP`): the model, validated when built, its step matrices,
the exact belief filter and P(test | history), its names and numpy views.

Conventions (DESIGN.md): ``T[a][s][s']`` is P(s' | s, a); ``O[a][s'][o]`` is
P(o | a, s'), the observation depending on the action and the *next* state.
The optional ``observation_overrides`` hold the non-standard ``OO:`` rule of
some ``.POMDP`` files: for a listed ``(a, s, s')`` the observation row is
given for that transition alone.  Everything is an exact :class:`Fraction`;
the float mirror (:class:`~psrverify.pomdp.floats.FloatPOMDP`, :func:`float_mirror`) is derived,
never the other way round.

The one object the rest of the toolkit uses is the *step matrix*
``T_ao[s][s'] = P(s', o | s, a)``: an unnormalised belief (a row vector)
after history ``h = a1 o1 ... ak ok`` is ``b0 T_{a1o1} ... T_{akok}``, its sum
is ``P(h)``, and ``P(t | h) = P(ht) / P(h)``.

Storage is sparse (:class:`~psrverify.pomdp.sparse.SparseRows`: per row, the nonzero
``(column, Fraction)`` pairs), built so by every reader: the 870-state Tag problem has
4 million T entries of which 13 thousand are nonzero.  ``transition[a][s]`` still gives a
dense row (a costly view, for small models and tests); the phases use
:meth:`POMDP.step_rows` / :meth:`POMDP.step_entries`, which come straight from
the sparse T and O, and never form a dense ``|S| x |S|`` exact matrix.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - scipy is imported where it is used (reading a spec must not load it)
    from scipy import sparse

import numpy as np

from psrverify.errors import ModelError, did_you_mean
from psrverify.notation import (
    Steps,
    format_pairs,
    format_paper,
    is_paper_label,
    split_observation_label,
)
from psrverify.numeric import to_float
from psrverify.pomdp.base import Encoded, Matrix, Pairs, Vector
from psrverify.pomdp.floats import FloatPOMDP
from psrverify.pomdp.sparse import SparseRows
from psrverify.pomdp.steps import StepCache
from psrverify.pomdp.validate import check_distribution, check_pairs, check_unique, sparse_matrices
from psrverify.rewards import Key, Rewards

__all__ = ["POMDP", "Encoded", "DENSE_FLOAT_LIMIT", "float_mirror", "from_arrays"]

_ZERO = Fraction(0)

#: Largest ``|A|·|O|·|S|²`` whose float mirror is a dense array (8 MB per million);
#: larger models get ``scipy.sparse`` step matrices (same values, summed in another order).
DENSE_FLOAT_LIMIT = 4_000_000


@dataclass(frozen=True, eq=False)
class POMDP:
    """An exact POMDP, validated when it is built (every row sums to exactly 1).

    Validation runs when it is built (the checks of :mod:`psrverify.pomdp.validate`); the
    step matrices are built and cached by :class:`psrverify.pomdp.steps.StepCache`; the
    float mirror is :func:`float_mirror`.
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
        _validate(self)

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
        row = self._steps.overrides.get((a, s, s2))
        return row if row is not None else self.observation[a][s2]

    def observation_pairs(self, a: int, s: int, s2: int) -> Pairs:
        """P(. | a, s, s') as nonzero ``(o, value)`` pairs (the ``OO:`` override where one is given)."""
        row = self._steps.override_pairs.get((a, s, s2))
        return row if row is not None else self.observation[a].rows[s2]

    @cached_property
    def _steps(self) -> StepCache:
        return StepCache(self.name, self.transition, self.observation, self.observation_overrides)

    def integer_step_entries(self, action: int, observation: int) -> tuple[tuple[tuple[int, int, int], ...], int]:
        """``(entries, d)``: the nonzero ``(s, s', N)`` of the step matrix with
        ``P(s', o | s, a) = N / d``, in :meth:`step_entries` order, in lowest terms (``d``
        and the ``N`` share no factor: ``d`` is the least common denominator of the step's
        entries).  Made with integer products only: no Fraction is formed."""
        return self._steps.integer(action)[observation]

    def step_rows(self, action: int, observation: int) -> tuple[Pairs, ...]:
        """Row ``s`` of the step matrix ``T_ao`` as its nonzero ``(s', P(s', o | s, a))`` pairs."""
        return self._steps.rows(action)[observation]

    def step_entries(self, action: int, observation: int) -> tuple[tuple[int, int, Fraction], ...]:
        """The nonzero entries ``(s, s', P(s', o | s, a))`` of one step matrix, row by row."""
        return tuple((s, s2, v) for s, row in enumerate(self.step_rows(action, observation)) for s2, v in row)

    @cached_property
    def step_matrices(self) -> tuple[tuple[Matrix, ...], ...]:
        """``step_matrices[a][o][s][s'] = P(s', o | s, a)``, exact and *dense*.

        Costly (|A|·|O|·|S|² Fractions; refused beyond ``max_entries``): for small
        models and tests.  Every phase uses :meth:`step_rows` / :meth:`step_entries`.
        """
        return self._steps.dense()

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
                    _index(self, action, self.actions, "action", where),
                    _index(self, obs, self.observations, "observation", where),
                )
            )
        return tuple(out)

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
        return _fingerprint_of(self)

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


def _validate(model: POMDP) -> None:
    """Check ``model`` and store its T and O as :class:`SparseRows` (the frozen dataclass's
    ``__post_init__``: dense rows are accepted and converted here)."""
    task = model.name
    check_unique(model.states, "states", task)
    check_unique(model.actions, "actions", task)
    check_unique(model.observations, "observations", task)
    n_s, n_a, n_o = len(model.states), len(model.actions), len(model.observations)
    if len(model.transition) != n_a or len(model.observation) != n_a:
        raise ModelError(f"task {task!r}: need one T and one O matrix per action ({n_a})")
    object.__setattr__(model, "transition", sparse_matrices(task, model.actions, "T", model.transition, n_s, n_s))
    object.__setattr__(model, "observation", sparse_matrices(task, model.actions, "O", model.observation, n_s, n_o))
    checked: set[int] = set()  # ids of rows already checked (alive during this call)
    for a, name in enumerate(model.actions):
        for letter, matrix in (("T", model.transition[a]), ("O", model.observation[a])):
            for s, pairs in enumerate(matrix.rows):
                # Readers share one tuple between identical rows: check each object once.
                if id(pairs) not in checked:
                    check_pairs(pairs, f"task {task!r}: {letter}[{name}] row {model.states[s]!r}")
                    checked.add(id(pairs))
    for (a, s, s2), row in model.observation_overrides:
        if not (0 <= a < n_a and 0 <= s < n_s and 0 <= s2 < n_s) or len(row) != n_o:
            raise ModelError(f"task {task!r}: observation override {(a, s, s2)} is out of range")
        check_distribution(
            row,
            f"task {task!r}: OO[{model.actions[a]}][{model.states[s]}][{model.states[s2]}]",
        )
    if len(model.start) != n_s:
        raise ModelError(f"task {task!r}: start belief has {len(model.start)} entries, not {n_s}")
    check_distribution(model.start, f"task {task!r}: start belief")
    if model.state_labels and len(model.state_labels) != n_s:
        raise ModelError(f"task {task!r}: {len(model.state_labels)} state labels for {n_s} states")


def _fingerprint_of(model: POMDP) -> str:
    """:meth:`POMDP.fingerprint`: the names, T, O, the ``OO:`` overrides and the start belief,
    exactly, as canonical JSON hashed with sha256."""
    def q(x: Fraction) -> str:
        return f"{x.numerator}/{x.denominator}"

    canonical = {
        "format": "psrverify-pomdp-fingerprint/1",
        "states": list(model.states),
        "actions": list(model.actions),
        "observations": list(model.observations),
        "T": [[a, s, s2, q(v)] for a, m in enumerate(model.transition) for s, s2, v in m.entries()],
        "O": [[a, s, o, q(v)] for a, m in enumerate(model.observation) for s, o, v in m.entries()],
        "OO": sorted([[a, s, s2, [q(v) for v in row]] for (a, s, s2), row in model.observation_overrides]),
        "start": [q(v) for v in model.start],
    }
    text = json.dumps(canonical, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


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


def _index(model: POMDP, name: str, names: tuple[str, ...], what: str, where: str | None) -> int:
    if name in names:
        return names.index(name)
    if name.isdigit() and int(name) < len(names):
        return int(name)
    raise ModelError(
        f"unknown {what} {name!r} in task {model.name!r} "
        f"(it has {len(names)}: {', '.join(names[:12])}{', ...' if len(names) > 12 else ''})"
        + did_you_mean(name, names),
        where=where,
    )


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
