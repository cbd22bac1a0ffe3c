"""Exact POMDPs: the model, the belief filter, P(test | history), a float mirror, a simulator.

Conventions (DESIGN.md): ``T[a][s][s']`` is P(s' | s, a); ``O[a][s'][o]`` is
P(o | a, s'), the observation depending on the action and the *next* state.
The optional ``observation_overrides`` hold the non-standard ``OO:`` rule of
some ``.POMDP`` files: for a listed ``(a, s, s')`` the observation row is
given for that transition alone.  Everything is an exact :class:`Fraction`;
the float mirror (:class:`FloatPOMDP`) is derived, never the other way round.

The one object the rest of the toolkit uses is the *step matrix*
``M_ao[s][s'] = P(s', o | s, a)``: an unnormalised belief (a row vector)
after history ``h = a1 o1 ... ak ok`` is ``b0 M_{a1o1} ... M_{akok}``, its sum
is ``P(h)``, and ``P(t | h) = P(ht) / P(h)``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import overload

import numpy as np

from psrverify import numeric
from psrverify.errors import ModelError, did_you_mean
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
    "FloatPOMDP",
    "Encoded",
    "Trajectory",
    "simulate",
    "from_arrays",
]

Vector = tuple[Fraction, ...]
Matrix = tuple[Vector, ...]
#: A test or history as (action index, observation index) pairs of one model.
Encoded = tuple[tuple[int, int], ...]


def _check_distribution(row: Sequence[Fraction], what: str) -> None:
    # Large models are mostly zeros: skip them, and test signs on numerators
    # (an attribute read) rather than with Fraction comparisons.
    nonzero = [value for value in row if value]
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
    transition: tuple[Matrix, ...]
    observation: tuple[Matrix, ...]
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
        checked: set[int] = set()  # ids of rows already checked (alive during this call)
        for a, name in enumerate(self.actions):
            t, o = self.transition[a], self.observation[a]
            if len(t) != n_s or any(len(row) != n_s for row in t):
                raise ModelError(f"task {task!r}: T[{name}] is not {n_s}x{n_s}")
            if len(o) != n_s or any(len(row) != n_o for row in o):
                raise ModelError(f"task {task!r}: O[{name}] is not {n_s}x{n_o}")
            for s in range(n_s):
                # Readers share one tuple between identical rows: check each object once.
                if id(t[s]) not in checked:
                    _check_distribution(t[s], f"task {task!r}: T[{name}] row {self.states[s]!r}")
                    checked.add(id(t[s]))
                if id(o[s]) not in checked:
                    _check_distribution(o[s], f"task {task!r}: O[{name}] row {self.states[s]!r}")
                    checked.add(id(o[s]))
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
        """P(. | a, s, s'): the O row of s', or the ``OO:`` override for this transition."""
        return self._overrides.get((a, s, s2), self.observation[a][s2])

    @cached_property
    def _overrides(self) -> dict[tuple[int, int, int], Vector]:
        return dict(self.observation_overrides)

    @cached_property
    def step_matrices(self) -> tuple[tuple[Matrix, ...], ...]:
        """``step_matrices[a][o][s][s'] = P(s', o | s, a)``, exact."""
        n_s = self.n_states
        out = []
        for a in range(self.n_actions):
            t = self.transition[a]
            per_o = []
            for o in range(self.n_observations):
                per_o.append(
                    tuple(
                        tuple(
                            t[s][s2] * self.observation_row(a, s, s2)[o] if t[s][s2] else Fraction(0)
                            for s2 in range(n_s)
                        )
                        for s in range(n_s)
                    )
                )
            out.append(tuple(per_o))
        return tuple(out)

    @cached_property
    def _sparse_steps(self) -> tuple[tuple[tuple[tuple[tuple[int, Fraction], ...], ...], ...], ...]:
        return tuple(
            tuple(
                tuple(tuple((j, v) for j, v in enumerate(row) if v) for row in matrix)
                for matrix in per_o
            )
            for per_o in self.step_matrices
        )

    def step_entries(self, action: int, observation: int) -> tuple[tuple[int, int, Fraction], ...]:
        """The nonzero entries ``(s, s', P(s', o | s, a))`` of one step matrix."""
        return tuple(
            (s, s2, v) for s, row in enumerate(self._sparse_steps[action][observation]) for s2, v in row
        )

    # --------------------------------------------------------- exact filtering
    def advance(self, belief: Sequence[Fraction], steps: Encoded) -> Vector:
        """The unnormalised belief ``b M_{a1o1} ... M_{akok}`` (its sum is P(steps | b))."""
        vector = list(belief)
        n_s = self.n_states
        for a, o in steps:
            rows = self._sparse_steps[a][o]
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
        """u_t = M_{a1o1} ... M_{akok} 1, so that P(t | b) = b · u_t."""
        vector = [Fraction(1)] * self.n_states
        for a, o in reversed(test):
            matrix = self.step_matrices[a][o]
            vector = [sum((p * vector[j] for j, p in enumerate(row) if p), Fraction(0)) for row in matrix]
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
        """``T[a, s, s'] = P(s' | s, a)`` as a float64 array of shape (|A|, |S|, |S|) (a new copy)."""
        return self._float_arrays[0].copy()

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
        t = np.array([[[float(v) for v in row] for row in m] for m in self.transition], dtype=np.float64)
        o = np.array([[[float(v) for v in row] for row in m] for m in self.observation], dtype=np.float64)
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
            "T": [[a, s, s2, q(v)] for a, m in enumerate(self.transition) for s, row in enumerate(m) for s2, v in enumerate(row) if v],
            "O": [[a, s, o, q(v)] for a, m in enumerate(self.observation) for s, row in enumerate(m) for o, v in enumerate(row) if v],
            "OO": sorted([[a, s, s2, [q(v) for v in row]] for (a, s, s2), row in self.observation_overrides]),
            "start": [q(v) for v in self.start],
        }
        text = json.dumps(canonical, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(text.encode("ascii")).hexdigest()

    # ----------------------------------------------------------- float mirror
    def to_float(self) -> FloatPOMDP:
        """The float64 mirror: rounding each exact entry once, nothing else (cached)."""
        return self._float_mirror

    @cached_property
    def _float_mirror(self) -> FloatPOMDP:
        steps = np.array(
            [[[[float(v) for v in row] for row in m] for m in per_o] for per_o in self.step_matrices],
            dtype=np.float64,
        )
        return FloatPOMDP(
            steps=steps,
            start=np.array([float(v) for v in self.start], dtype=np.float64),
        )


@dataclass(frozen=True, eq=False)
class FloatPOMDP:
    """float64 mirror of a :class:`POMDP`: ``steps[a, o, s, s'] = P(s', o | s, a)``."""

    steps: np.ndarray
    start: np.ndarray

    @property
    def n_states(self) -> int:
        return self.start.shape[0]

    @property
    def n_actions(self) -> int:
        return self.steps.shape[0]

    @property
    def n_observations(self) -> int:
        return self.steps.shape[1]

    def advance(self, belief: np.ndarray, steps: Encoded) -> np.ndarray:
        vector = np.asarray(belief, dtype=np.float64)
        for a, o in steps:
            vector = vector @ self.steps[a, o]
        return vector

    def probability(self, test: Encoded, history: Encoded = ()) -> float:
        after = self.advance(self.start, history)
        total = after.sum()
        if total <= 0:
            raise ModelError("history has probability 0 (float mirror)")
        return float(self.advance(after / total, test).sum())

    @cached_property
    def joint_cdf(self) -> np.ndarray:
        """Cumulative P(s', o | s, a) over the flattened (s', o) axis, per (a, s)."""
        joint = np.transpose(self.steps, (0, 2, 3, 1)).reshape(self.n_actions, self.n_states, -1)
        cdf = np.cumsum(joint, axis=2)
        cdf[:, :, -1] = 1.0  # guard against rounding: the last bin closes the row
        return cdf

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
    transition: Iterable[Iterable[Iterable[Fraction]]],
    observation: Iterable[Iterable[Iterable[Fraction]]],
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
    """Build a :class:`POMDP` from nested sequences, naming things by index when unnamed
    (``rewards`` may also be old sparse ``((a, s, s', o), value)`` entries)."""
    t = tuple(tuple(tuple(Fraction(v) for v in row) for row in m) for m in transition)
    o = tuple(tuple(tuple(Fraction(v) for v in row) for row in m) for m in observation)
    b = tuple(Fraction(v) for v in start)
    n_s = len(b)
    n_a = len(t)
    n_o = len(o[0][0]) if o and o[0] else 0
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

