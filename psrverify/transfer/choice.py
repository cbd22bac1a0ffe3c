"""Validating tests chosen automatically (paper sec. 6: "ways to automatically find a good set
of validating tests given the source tasks").

Algorithm 3 picks, per source, the history offset whose projection onto the validating tests V
is most like the target's, then acts as the source's policy does there.  That can only work if
V tells apart the source states where the source's policy acts differently: two source states
``s, s'`` whose optimal action sets are disjoint must have different projections, or the
offset search cannot prefer the one whose action is right.  The ``separation`` criterion
chooses V for exactly that, from what transfer may know: the sources' models and their exact
optimal actions, and the target's model (its reachable beliefs), never the target's actions.

Criterion ``separation`` (exact, deterministic):

- candidates: every test of 1 to ``max_length`` steps (letters: the target's (action,
  observation) names, action-major) that has positive probability from at least one source
  state; a test of probability 0 from every source state is pruned with every extension of it
  (``P(ao t | s) = Σ T_ao(s, s') P(t | s')``).  Order: shorter first, then lexicographic in the
  target's letter indices;
- the separation of a pair of states by a set V is ``max_{v in V} |P(v|s) - P(v|s')|`` (the
  L-inf distance of their projection vectors); the pairs that must be separated are the pairs
  of source states (of one source or of two) whose optimal action sets are disjoint (states
  without optimal actions, the pellet, take no part); pairs that no candidate separates are
  dropped and counted;
- greedy forward selection, ``count`` times: add the candidate that maximises the sorted
  vector of the pairs' separations, compared lexicographically (leximin: first the smallest
  separation, then the next, ...); among equals, the one that maximises the same leximin over
  the pairs of distinct target beliefs reachable in ``target_length`` steps (the target's
  states must be told apart too); among equals, the first in candidate order.

Criterion ``margin`` (the same candidates, order and greedy): matched to Algorithm 3 with the
``product`` fitness and belief offsets, whose decision is the source state maximising
``P(V|s) · chi^T`` (:mod:`psrverify.transfer.belief_offsets`).  When the target looks exactly
like source state s (``chi^T = P(V|s)``), s must beat every state s' with disjoint optimal
actions: the retrieval margin ``P(V|s) · (P(V|s) - P(V|s'))`` of every ordered pair (s, s'),
a sum over the tests, is what the leximin maximises (the target's beliefs break ties as above).

Criterion ``oracle`` (a yardstick, never the method): the pairs that must be separated are the
pairs of *target* states with disjoint exact optimal actions (P(v|s) in the target), the
sources' pairs break ties.  It uses what transfer cannot know and is reported only beside
the honest choice.

All probabilities are exact: every step matrix is written over one common denominator ``D``,
so a test of length k is an integer vector over ``D^k`` (numpy int64 while ``D^max_length``
fits, Python integers otherwise) and every comparison is exact.  Complexity: ``C`` candidates
(at most ``Σ_k |letters|^k``; pruning keeps 13,980 of SET-2's 33,824 up to length 3) cost
``O(C · |S|²)`` to enumerate (one integer matrix product per letter and level, |S| the states
of all tasks), and each of ``count`` greedy steps ``O(C · P)`` for ``P`` pairs (the smallest
value first), plus ``O(T · P log P)`` for the T candidates tied on it and ``O(T · P_T)`` for the
target's ``P_T`` belief pairs where those tie too.  SET-2, length 3, 4 tests: about 0.2 s
(``separation``), 0.45 s (``margin``, Python integers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.notation import Steps
from psrverify.pocman import Maze, PocmanParams
from psrverify.pocman.mdp import solve_mdp
from psrverify.pomdp import POMDP, Encoded
from psrverify.validation import check_int, check_one_of

__all__ = [
    "CRITERIA",
    "ORACLE_LABEL",
    "ChoiceSource",
    "ChosenTest",
    "ValidatingChoice",
    "choose_validating_tests",
    "maze_optimal_actions",
    "smallest_separation",
    "source_bound",
]

#: ``separation`` and ``margin``: the honest criteria (module docstring); ``oracle``: the
#: yardstick that uses the target's optimal actions.
CRITERIA = ("separation", "margin", "oracle")

#: How reports name the oracle criterion.
ORACLE_LABEL = "oracle (uses the target's optimal actions: not available to transfer)"

#: Integers below this bound are kept in numpy int64 (sums of two stay exact).
_INT64_BOUND = 2**62


def maze_optimal_actions(maze: Maze, params: PocmanParams) -> tuple[tuple[str, ...], ...]:
    """Every optimal action (exact maze MDP) of each state of the maze's POMDP, in state order;
    ``()`` for the pellet and for cells that cannot reach it."""
    mdp = solve_mdp(maze, params)
    return tuple(mdp.optimal(cell) if cell in mdp.q else () for cell in maze.cells)


@dataclass(frozen=True, eq=False)
class ChoiceSource:
    """A task as the chooser sees it: its exact POMDP and the optimal actions (names) of each
    of its states (``()``: none, e.g. the pellet)."""

    name: str
    pomdp: POMDP
    optimal: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        if len(self.optimal) != self.pomdp.n_states:
            raise InvalidArgument(
                f"ChoiceSource {self.name!r}: optimal has {len(self.optimal)} entries, the model {self.pomdp.n_states} states"
            )
        for actions in self.optimal:
            for a in actions:
                if a not in self.pomdp.actions:
                    raise InvalidArgument(f"ChoiceSource {self.name!r}: unknown optimal action {a!r}")


@dataclass(frozen=True)
class ChosenTest:
    """One chosen test: ``bound`` = max over the source states of P(v | s) (at ``state``,
    ``"task:state"``); ``separation`` = the criterion's value (the smallest separation, or
    margin, of its pairs) once it is in, ``gain`` what it added to it; ``raised``: how many
    pairs it improves."""

    test: Steps
    text: str
    bound: Fraction
    state: str
    separation: Fraction
    gain: Fraction
    raised: int


@dataclass(frozen=True)
class ValidatingChoice:
    """The validating tests a criterion chose (module docstring).

    Attributes:
        criterion: ``separation`` or ``oracle`` (:attr:`is_oracle`).
        max_length, count, target_length: the choice's parameters.
        tests: the chosen tests (name pairs in the target's letters, as
            ``Spec.validating_tests``); texts: the same in the paper's notation.
        chosen: each test's bound, separation and gain, in the order chosen.
        objective: the smallest separation (``margin``: margin) of the pairs that must be
            separated (None: none).
        secondary: the smallest separation of the tie-breaking pairs (None: none).
        pairs: the pairs that must be separated and that some candidate separates;
        unseparable: those no candidate separates (left out of the objective).
        candidates: how many candidate tests were scored.
    """

    criterion: str
    max_length: int
    count: int
    target_length: int
    tests: tuple[Steps, ...]
    texts: tuple[str, ...]
    chosen: tuple[ChosenTest, ...]
    objective: Fraction | None
    secondary: Fraction | None
    pairs: int
    unseparable: int
    candidates: int

    @property
    def is_oracle(self) -> bool:
        return self.criterion == "oracle"

    @property
    def label(self) -> str:
        return ORACLE_LABEL if self.is_oracle else self.criterion


@dataclass(frozen=True)
class _Term:
    """One term of the objective: ``values[c, p]`` what candidate c gives pair p, combined over a
    set by ``max`` (separations) or ``sum`` (margins), as integers over ``scale``."""

    values: np.ndarray
    combine: str
    scale: int

    def join(self, current: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return np.maximum(current, rows) if self.combine == "max" else current + rows

    def empty(self) -> np.ndarray:
        return np.zeros(self.values.shape[1], dtype=self.values.dtype)


@dataclass(frozen=True)
class _Candidates:
    """Every candidate test as letter indices (candidate order) and its exact probabilities from
    every state of every task, as integers over ``scale`` (``values[c, column]``)."""

    tests: tuple[tuple[int, ...], ...]
    values: np.ndarray
    scale: int


def choose_validating_tests(
    sources: Sequence[ChoiceSource],
    target: POMDP,
    *,
    max_length: int = 3,
    count: int = 4,
    criterion: str = "separation",
    target_length: int = 1,
    target_optimal: tuple[tuple[str, ...], ...] | None = None,
) -> ValidatingChoice:
    """Choose ``count`` validating tests of at most ``max_length`` steps (module docstring).

    ``target_optimal`` (the target's optimal actions per state) is read only by
    ``criterion="oracle"``, which needs it."""
    max_length = check_int("max_length", max_length, min_value=1, max_value=8)
    count = check_int("count", count, min_value=1)
    target_length = check_int("target_length", target_length, min_value=0, max_value=4)
    check_one_of("criterion", criterion, CRITERIA)
    if not sources:
        raise InvalidArgument("choose_validating_tests needs at least one source")
    if criterion == "oracle":
        if target_optimal is None:
            raise InvalidArgument("criterion='oracle' needs target_optimal (the target's optimal actions)")
        ChoiceSource("target", target, target_optimal)  # validates it
    tasks = (*(s.pomdp for s in sources), target)
    n_source = sum(s.pomdp.n_states for s in sources)
    cands = _enumerate(tasks, target, target.pairs, max_length, n_source)
    if not cands.tests:
        raise ModelError(f"no test of at most {max_length} steps has positive probability from any source state")
    source_optimal = tuple(a for s in sources for a in s.optimal)
    source_values = cands.values[:, :n_source]
    if criterion == "oracle":
        assert target_optimal is not None
        pairs = _disjoint_pairs(target_optimal)
        primary = _Term(_pair_differences(cands.values[:, n_source:], pairs), "max", cands.scale)
        secondary = _Term(_pair_differences(source_values, _disjoint_pairs(source_optimal)), "max", cands.scale)
    elif criterion == "margin":
        primary = _margins(source_values, _disjoint_pairs(source_optimal), cands.scale)
        secondary = _target_belief_differences(target, cands, n_source, target_length)
    else:
        primary = _Term(_pair_differences(source_values, _disjoint_pairs(source_optimal)), "max", cands.scale)
        secondary = _target_belief_differences(target, cands, n_source, target_length)
    # pairs every candidate leaves exactly as they are cannot be told apart: left out
    moved = np.any(primary.values != 0, axis=0) if primary.values.shape[1] else np.zeros(0, dtype=bool)
    unseparable = int((~moved).sum())
    primary = _Term(primary.values[:, moved], primary.combine, primary.scale)
    picks = _greedy(primary, secondary, min(count, len(cands.tests)))
    return _result(criterion, (max_length, count, target_length), target, sources, cands, picks, (primary, secondary), unseparable)


def _enumerate(tasks: Sequence[POMDP], target: POMDP, letters: Sequence[tuple[int, int]], max_length: int, n_source: int) -> _Candidates:
    """Every test possible from some source state (module docstring), with its probabilities
    from every state of every task (source states first, target's last)."""
    names = [(target.actions[a], target.observations[o]) for a, o in letters]
    denominator = 1
    per_task = []
    for task in tasks:
        encoded = []
        for action, obs in names:
            if action in task.actions and obs in task.observations:
                a, o = task.actions.index(action), task.observations.index(obs)
                entries, d = task.integer_step_entries(a, o)
                denominator = math.lcm(denominator, d)
                encoded.append((entries, d))
            else:
                encoded.append(((), 1))
        per_task.append(encoded)
    scale = denominator**max_length
    dtype: type = np.int64 if scale < _INT64_BOUND else object
    n = sum(t.n_states for t in tasks)
    steps = []
    for i in range(len(letters)):
        matrix: np.ndarray = np.zeros((n, n), dtype=dtype)
        base = 0
        for task, encoded in zip(tasks, per_task):
            entries, d = encoded[i]
            for s, s2, num in entries:
                matrix[base + s, base + s2] = num * (denominator // d)
            base += task.n_states
        steps.append(matrix)
    level_tests: list[tuple[int, ...]] = [()]
    level: np.ndarray = np.ones((1, n), dtype=dtype)
    tests: list[tuple[int, ...]] = []
    blocks: list[np.ndarray] = []
    for k in range(1, max_length + 1):
        new_tests: list[tuple[int, ...]] = []
        new_rows: list[np.ndarray] = []
        for i, matrix in enumerate(steps):
            values = level @ matrix.T  # u_{l t} = T_l u_t for every t of the level
            alive = np.flatnonzero(np.any(values[:, :n_source] != 0, axis=1))
            new_tests.extend((i, *level_tests[j]) for j in alive)
            new_rows.append(values[alive])
        order = sorted(range(len(new_tests)), key=lambda j: new_tests[j])
        level_tests = [new_tests[j] for j in order]
        level = np.concatenate(new_rows)[order] if new_tests else np.zeros((0, n), dtype=dtype)
        tests.extend(level_tests)
        blocks.append(level * denominator ** (max_length - k))
        if not level_tests:
            break
    values = np.concatenate(blocks) if tests else np.zeros((0, n), dtype=dtype)
    return _Candidates(tuple(tests), values, scale)


def _disjoint_pairs(optimal: Sequence[tuple[str, ...]]) -> tuple[tuple[int, int], ...]:
    """The pairs of states (i < j) whose optimal action sets are both non-empty and disjoint."""
    return tuple(
        (i, j)
        for i in range(len(optimal))
        for j in range(i + 1, len(optimal))
        if optimal[i] and optimal[j] and not set(optimal[i]) & set(optimal[j])
    )


def _pair_differences(values: np.ndarray, pairs: Sequence[tuple[int, int]]) -> np.ndarray:
    """``|values[:, i] - values[:, j]|`` for every pair, ``[C, P]``."""
    if not pairs:
        return np.zeros((values.shape[0], 0), dtype=values.dtype)
    i = np.array([p[0] for p in pairs])
    j = np.array([p[1] for p in pairs])
    return np.abs(values[:, i] - values[:, j])


def _target_beliefs(target: POMDP, length: int) -> list[tuple[Fraction, ...]]:
    """The distinct target beliefs after every possible history of at most ``length`` steps
    (first appearance order: by length, then letters)."""
    frontier = [tuple(target.start)]
    seen = {frontier[0]: None}
    for _ in range(length):
        nxt = []
        for belief in frontier:
            for a, o in target.pairs:
                unnorm = target.advance(belief, ((a, o),))
                total = sum(unnorm, Fraction(0))
                if total:
                    b = tuple(x / total for x in unnorm)
                    if b not in seen:
                        seen[b] = None
                        nxt.append(b)
        frontier = nxt
    return list(seen)


def _target_belief_differences(target: POMDP, cands: _Candidates, n_source: int, length: int) -> _Term:
    """The separations of every pair of distinct reachable target beliefs
    (chi^T(v | b) = b · u_v, which the target's PSR predicts exactly)."""
    beliefs = _target_beliefs(target, length)
    common = math.lcm(*(x.denominator for b in beliefs for x in b))
    bound = common * cands.scale
    dtype: type = np.int64 if bound < _INT64_BOUND and cands.values.dtype == np.int64 else object
    weights: np.ndarray = np.array([[int(x * common) for x in b] for b in beliefs], dtype=dtype)
    chi = cands.values[:, n_source:].astype(dtype) @ weights.T  # [C, beliefs]
    pairs = tuple((i, j) for i in range(len(beliefs)) for j in range(i + 1, len(beliefs)))
    return _Term(_pair_differences(chi, pairs), "max", bound)


def _margins(values: np.ndarray, pairs: Sequence[tuple[int, int]], scale: int) -> _Term:
    """The retrieval margins of criterion ``margin``: for each pair both ways (s, s'),
    ``u_v(s) (u_v(s) - u_v(s'))`` per candidate v, summed over a set."""
    ordered = [*pairs, *((j, i) for i, j in pairs)]
    if not ordered:
        return _Term(np.zeros((values.shape[0], 0), dtype=values.dtype), "sum", scale * scale)
    dtype: type = np.int64 if scale * scale < _INT64_BOUND // 64 and values.dtype == np.int64 else object
    own: np.ndarray = values[:, [p[0] for p in ordered]].astype(dtype)
    other: np.ndarray = values[:, [p[1] for p in ordered]].astype(dtype)
    return _Term(own * (own - other), "sum", scale * scale)


def _leximax_rows(keys: np.ndarray) -> np.ndarray:
    """The rows (ascending) whose sorted vectors are lexicographically largest: first the
    largest minimum (cheap, over all rows), then full sorting among the rows tied on it."""
    if not keys.shape[1]:
        return np.arange(keys.shape[0])
    low = keys.min(axis=1)
    alive = np.flatnonzero(low == low.max())
    if alive.size == 1:
        return alive
    ordered = np.sort(keys[alive], axis=1)
    rows = np.arange(alive.size)
    for column in range(1, ordered.shape[1]):
        col = ordered[rows, column]
        rows = rows[col == col.max()]
        if rows.size == 1:
            break
    return alive[rows]


def _greedy(primary: _Term, secondary: _Term, count: int) -> list[int]:
    """Greedy forward selection (module docstring): the candidates chosen, in order."""
    current, current2 = primary.empty(), secondary.empty()
    chosen: list[int] = []
    free = np.ones(primary.values.shape[0], dtype=bool)
    for _ in range(count):
        avail = np.flatnonzero(free)
        best = _leximax_rows(primary.join(current[None, :], primary.values[avail]))
        if best.size > 1 and secondary.values.shape[1]:
            best = best[_leximax_rows(secondary.join(current2[None, :], secondary.values[avail[best]]))]
        pick = int(avail[best[0]])
        chosen.append(pick)
        free[pick] = False
        current = primary.join(current, primary.values[pick])
        current2 = secondary.join(current2, secondary.values[pick])
    return chosen


def _result(
    criterion: str,
    sizes: tuple[int, int, int],
    target: POMDP,
    sources: Sequence[ChoiceSource],
    cands: _Candidates,
    picks: Sequence[int],
    terms: tuple[_Term, _Term],
    unseparable: int,
) -> ValidatingChoice:
    """The :class:`ValidatingChoice` of the greedy's picks, with every number as a Fraction."""
    primary, secondary = terms
    states = [f"{s.name}:{st}" for s in sources for st in s.pomdp.states]
    n_source = len(states)
    current, current2 = primary.empty(), secondary.empty()
    chosen = []
    for pick in picks:
        before = Fraction(int(current.min()), primary.scale) if current.size else Fraction(0)
        after = primary.join(current, primary.values[pick])
        raised = int((after > current).sum())
        current = after
        current2 = secondary.join(current2, secondary.values[pick])
        value = Fraction(int(current.min()), primary.scale) if current.size else Fraction(0)
        row = cands.values[pick, :n_source]
        top = int(np.argmax(row))
        encoded: Encoded = tuple(target.pairs[i] for i in cands.tests[pick])
        chosen.append(
            ChosenTest(
                test=target.names(encoded),
                text=target.describe(encoded),
                bound=Fraction(int(row[top]), cands.scale),
                state=states[top],
                separation=value,
                gain=value - before,
                raised=raised,
            )
        )
    return ValidatingChoice(
        criterion=criterion,
        max_length=sizes[0],
        count=sizes[1],
        target_length=sizes[2],
        tests=tuple(c.test for c in chosen),
        texts=tuple(c.text for c in chosen),
        chosen=tuple(chosen),
        objective=Fraction(int(current.min()), primary.scale) if current.size else None,
        secondary=Fraction(int(current2.min()), secondary.scale) if current2.size else None,
        pairs=int(primary.values.shape[1]),
        unseparable=unseparable,
        candidates=len(cands.tests),
    )


def _probabilities(source: ChoiceSource, test: Steps) -> tuple[Fraction, ...]:
    """P(test | s) for every state of ``source`` (0 where it lacks a letter of the test)."""
    model = source.pomdp
    if any(a not in model.actions or o not in model.observations for a, o in test):
        return (Fraction(0),) * model.n_states
    return model.outcome_vector(model.encode(test))


def source_bound(sources: Sequence[ChoiceSource], test: Steps) -> tuple[Fraction, str]:
    """max over every source state of P(test | s), exactly, and the first state (``task:state``)
    where it is reached: the test's discriminability bound."""
    best, where = Fraction(-1), ""
    for source in sources:
        for state, p in zip(source.pomdp.states, _probabilities(source, test)):
            if p > best:
                best, where = p, f"{source.name}:{state}"
    return best, where


def smallest_separation(sources: Sequence[ChoiceSource], tests: Sequence[Steps]) -> Fraction | None:
    """The ``separation`` criterion's value of any set of tests, from the models directly:
    min over the pairs of source states with disjoint optimal actions of
    ``max_v |P(v|s) - P(v|s')|`` (None: no such pair).  Unlike
    :attr:`ValidatingChoice.objective` it keeps the pairs no test can separate."""
    columns = [[_probabilities(s, t) for t in tests] for s in sources]
    states = [(k, i) for k, s in enumerate(sources) for i in range(s.pomdp.n_states)]
    optimal = [sources[k].optimal[i] for k, i in states]
    pairs = _disjoint_pairs(optimal)
    if not pairs:
        return None
    return min(
        max((abs(columns[states[x][0]][v][states[x][1]] - columns[states[y][0]][v][states[y][1]]) for v in range(len(tests))),
            default=Fraction(0))
        for x, y in pairs
    )
