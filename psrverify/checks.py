"""Named checks of a PSR against its POMDP; each returns a :class:`CheckResult`.

- ``psr_equals_pomdp``: a *proof* that the PSR (Eq. 1 updates, Eq. 2 m_t) and the
  POMDP give every sequence of every length the same probability, hence the same
  P(t|h) for every test and every possible history (:mod:`psrverify.psr.equivalence`):
  first from the belief basis complete discovery certified closed (a few exact
  integer identities per letter, no search: ``method`` "belief_basis"), else by
  Schützenberger / Tzeng's equivalence test, certified exactly (``method``
  "forward_space"), which also gives, on a mismatch, the shortest distinguishing
  (history, test) with both exact probabilities;
- ``psr_equals_pomdp_table``: a second, independent check by enumeration: every
  test after every possible history up to bounded lengths, plus sampled longer
  pairs, exactly (flint matrices batched over histories and tests);
- ``adl_complete``: the paper's ADL found the true dimension;
- ``float_matches_exact``: the float discovery's rank equals the exact rank; the
  float PSR's prediction error by test length and the condition number of
  P(Q|H) are reported beside it.

``rank(D) <= |S|`` is an invariant, not a check: the core histories' beliefs are
``rank`` vectors of R^|S| that complete discovery certifies independent, so no
run can violate it (``tests/property/test_psr_properties.py`` tests it).

The table's size is budgeted in *exact work*, not only predictions
(:func:`table_cost`): a prediction counts once per 64-bit word of the numbers it
involves, so a model whose probabilities have thousands of digits gets a
shorter table, and an explicit length beyond ``limits.max_predictions`` is
refused with the flag that raises it.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from psrverify import limits
from psrverify.errors import LimitExceeded, NumericalError
from psrverify.linalg import (
    ExactMatrix,
    Rational,
    RationalMatrix,
    fraction_of,
    rational,
)
from psrverify.numeric import short
from psrverify.pomdp import POMDP, Encoded, simulate
from psrverify.psr.equivalence import LinearAutomaton, automaton_of, equivalent, psr_matches_pomdp
from psrverify.psr.model import FloatPSR, LinearPSR

__all__ = [
    "CheckResult",
    "PredictionTable",
    "prediction_table",
    "table_cost",
    "possible_histories",
    "choose_lengths",
    "sample_cost",
    "fit_samples",
    "check_psr_equals_pomdp",
    "check_psr_equals_pomdp_table",
    "check_adl_complete",
    "check_float_matches_exact",
    "DEFAULT_BUDGET",
]

#: The default budget of the exhaustive table (``limits.Limits().max_predictions``).
DEFAULT_BUDGET = limits.Limits().max_predictions

#: Longest history or test the automatic table lengths grow to.
LENGTH_CAP = 8


@dataclass(frozen=True)
class CheckResult:
    """A named verdict with the figures it rests on (plain values, for JSON)."""

    name: str
    passed: bool
    detail: str
    figures: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "figures", dict(self.figures))  # a copy: the caller's dict may change

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "passed": self.passed, "detail": self.detail, "figures": dict(self.figures)}


# ------------------------------------------------------------------- the proof
def check_psr_equals_pomdp(
    model: POMDP, psr: LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> CheckResult:
    """Proof that the PSR predicts exactly what the POMDP predicts, for all lengths.

    First from complete discovery's certified belief basis (no search:
    :func:`~psrverify.psr.equivalence.psr_matches_pomdp`); when its identities do not
    hold, by the search of :func:`~psrverify.psr.equivalence.equivalent`, which
    decides either way and finds the shortest distinguishing pair.  ``progress(done,
    total)`` follows the letters checked, then (if it runs) the search's rounds.
    """
    fast = psr_matches_pomdp(model, psr, progress=progress)
    result = fast if fast is not None else equivalent(model, psr, progress=progress)
    figures: dict[str, object] = dict(result.figures())
    if result.method == "belief_basis":
        detail = (
            f"proven for every test after every history, of every length: the belief span that complete "
            f"discovery certified closed (dimension {result.dimension}, {result.letters} letters) maps "
            f"onto the PSR's states, b0 U = P(Q|ε) and B T_ao [U | 1] = B U [M_ao | m_ao] for every "
            f"letter (T_ao: the POMDP's step, U: the core tests' outcome vectors), exactly"
        )
    elif result.equivalent:
        detail = (
            f"proven for every test after every history, of every length: the forward space of the "
            f"POMDP - PSR difference automaton (dimension {result.dimension}, {result.letters} letters, "
            f"{result.rounds} rounds) is closed and orthogonal to the final vectors, certified exactly"
        )
    else:
        found = result.counterexample
        assert found is not None  # an inequivalence always comes with its pair
        figures.update(
            history=model.describe(found.history),
            test=model.describe(found.test),
            p_pomdp=str(found.p_a),
            p_psr=str(found.p_b),
        )
        detail = (
            f"P({model.describe(found.test)} | {model.describe(found.history)}) is {short(found.p_a)} in the "
            f"POMDP but {short(found.p_b)} in the PSR (a shortest distinguishing sequence, "
            f"{len(found.history) + len(found.test)} steps)"
        )
    return CheckResult(name="psr_equals_pomdp", passed=result.equivalent, detail=detail, figures=figures)


# ------------------------------------------------------------ the bounded table
def _count(pairs: int, length: int) -> int:
    return sum(pairs**k for k in range(1, length + 1))


def _step_bits(automaton: LinearAutomaton) -> int:
    """Bits one step adds to an exact number: twice the largest common denominator of a step."""
    return 2 * max((int(d).bit_length() for _, d in automaton.integer_steps), default=1)


#: Distinct belief supports :func:`possible_histories` follows in one layer before it
#: counts every longer history as possible.
MAX_SUPPORTS = 1024

#: Past this many histories the count stops being exact (no table of that size is affordable).
_COUNT_CAP = 1 << 40


@dataclass
class _HistoryCount:
    """The state of the per-support count, extended one layer at a time."""

    steps: list[np.ndarray]
    supports: np.ndarray
    weights: np.ndarray
    counts: list[int]
    exact: bool = True


_HISTORY_COUNTS: weakref.WeakKeyDictionary[POMDP, _HistoryCount] = weakref.WeakKeyDictionary()


def possible_histories(model: POMDP, length: int) -> int:
    """How many histories of at most ``length`` steps have nonzero probability.

    Positivity depends only on the belief's support, so histories are counted per
    distinct support (boolean steps, no exact numbers): exact, until a layer holds
    more than :data:`MAX_SUPPORTS` supports or the count passes 2^40; from there every
    longer history is counted as possible (an upper bound).  Kept per model.
    """
    state = _HISTORY_COUNTS.get(model)
    if state is None:
        n = model.n_states
        steps = []
        for a, o in model.pairs:
            matrix = np.zeros((n, n), dtype=np.float32)
            for s, s2, _ in model.step_entries(a, o):
                matrix[s, s2] = 1.0
            steps.append(matrix)
        start = np.array([[p > 0 for p in model.start]], dtype=np.float32)
        state = _HistoryCount(steps=steps, supports=start, weights=np.ones(1, dtype=np.int64), counts=[1])
        _HISTORY_COUNTS[model] = state
    while len(state.counts) <= length:
        _extend(state)
    return sum(state.counts[: length + 1])


def _extend(state: _HistoryCount) -> None:
    letters = len(state.steps)
    if not state.exact or state.supports.shape[0] > MAX_SUPPORTS or sum(state.counts) > _COUNT_CAP:
        state.exact = False
        state.counts.append(state.counts[-1] * letters)
        return
    children = np.concatenate([(state.supports @ m) > 0 for m in state.steps])
    weights = np.tile(state.weights, letters)
    alive = children.any(axis=1)
    children, weights = children[alive], weights[alive]
    if not children.shape[0]:
        state.supports, state.weights = children.astype(np.float32), weights
        state.counts.append(0)
        return
    unique, inverse = np.unique(children, axis=0, return_inverse=True)
    merged = np.zeros(unique.shape[0], dtype=np.int64)
    np.add.at(merged, inverse.reshape(-1), weights)
    state.supports, state.weights = unique.astype(np.float32), merged
    state.counts.append(int(merged.sum()))


def table_cost(model: POMDP, psr: LinearPSR, history_length: int, test_length: int) -> int:
    """A time-free estimate of the exact work of the table, in 64-bit-word predictions.

    Predictions (possible histories x tests) times the 64-bit words of the
    largest number one involves: a history of length h and a test of length t
    multiply h + t POMDP steps and t PSR steps.
    """
    pairs = model.n_actions * model.n_observations
    predictions = possible_histories(model, history_length) * _count(pairs, test_length)
    bits = (history_length + test_length) * _step_bits(automaton_of(model)) + test_length * _step_bits(automaton_of(psr))
    return predictions * max(1, -(-bits // 64))


def choose_lengths(model: POMDP, psr: LinearPSR, *, budget: int | None = None, cap: int = LENGTH_CAP) -> tuple[int, int]:
    """Longest (history, test) lengths whose table fits ``budget`` (default ``max_predictions``).

    Starts from (0, 1) — the one-step tests from the start — and grows the shorter
    first (histories on a tie), up to ``cap``.
    """
    bound = limits.current().max_predictions if budget is None else budget
    if table_cost(model, psr, 0, 1) > bound:
        raise LimitExceeded(
            f"even the one-step table of task {model.name!r} costs {table_cost(model, psr, 0, 1)} "
            f"word-predictions (its exact numbers are large), more than max_predictions = {bound} "
            f"(raise it with {limits.FLAGS['max_predictions']})"
        )
    h, t = 0, 1
    while True:
        options = [(h + 1, t), (h, t + 1)] if h <= t else [(h, t + 1), (h + 1, t)]
        fitting = [(nh, nt) for nh, nt in options if max(nh, nt) <= cap and table_cost(model, psr, nh, nt) <= bound]
        if not fitting:
            return h, t
        h, t = fitting[0]


@dataclass(frozen=True, eq=False)
class PredictionTable:
    """Every test up to ``test_length`` after every possible history up to ``history_length``.

    ``exact`` and ``psr`` are (histories x tests) exact matrices; ``float_psr``
    the float PSR's.  The PSR rows come from Eq. (1) updates along each
    history and its columns from Eq. (2), never from the POMDP.
    """

    histories: tuple[Encoded, ...]
    tests: tuple[Encoded, ...]
    history_length: int
    test_length: int
    exact: RationalMatrix
    psr: RationalMatrix
    float_psr: np.ndarray
    #: :func:`table_cost` of the table, and the (history, test) lengths asked for.
    cost: int = 0
    requested: tuple[int, int] | None = None


def _normalised(row: Sequence[Rational], weight: Rational) -> list[Rational]:
    return [x / weight for x in row]


def _history_rows(
    model: POMDP, psr: LinearPSR, pairs: Sequence[tuple[int, int]], length: int
) -> tuple[list[Encoded], RationalMatrix, RationalMatrix, np.ndarray]:
    """Possible histories breadth first with the POMDP's normalised belief, the PSR's
    P(Q|h) (by Eq. 1, as ``[p, .]`` rows of its automaton) and the float PSR's."""
    pomdp_auto, psr_auto = automaton_of(model), automaton_of(psr)
    n, r = model.n_states, psr.rank
    fpsr = _float_psr(psr)
    histories: list[Encoded] = [()]
    beliefs: list[list[Rational]] = [ExactMatrix(pomdp_auto.initial).to_list()[0]]
    predictions: list[list[Rational]] = [ExactMatrix(psr_auto.initial).to_list()[0]]
    floats: list[np.ndarray] = [fpsr.initial if fpsr is not None else np.full(r, np.nan)]
    frontier = [0]
    for _ in range(length):
        if not frontier:
            break
        parents_b = ExactMatrix.from_fractions([beliefs[i] for i in frontier], n).rep
        parents_p = ExactMatrix.from_fractions([predictions[i] for i in frontier], r + 1).rep
        new_frontier = []
        for pr in pairs:
            letter = pomdp_auto.letter(*pr)
            # Integer numerators of the steps: rows are normalised below, so the
            # steps' denominators would cancel.
            child_b = ExactMatrix(parents_b * pomdp_auto.integer_steps[letter][0]).to_list()
            child_p = ExactMatrix(parents_p * psr_auto.integer_steps[letter][0]).to_list()
            for j, parent in enumerate(frontier):
                mass = sum(child_b[j], rational(0))
                if mass == 0:
                    continue  # zero probability: P(t|h) is undefined
                histories.append(histories[parent] + (pr,))
                beliefs.append(_normalised(child_b[j], mass))
                weight = child_p[j][r]  # p · m_ao, Eq. (1)'s denominator
                predictions.append(_normalised(child_p[j], weight) if weight != 0 else [rational(0)] * (r + 1))
                fp = floats[parent]
                fden = float(fp @ fpsr.m[pr]) if fpsr is not None else float("nan")
                floats.append((fp @ fpsr.M[pr]) / fden if fpsr is not None and fden > 0 else np.full(r, np.nan))
                new_frontier.append(len(histories) - 1)
        frontier = new_frontier
    return histories, ExactMatrix.from_fractions(beliefs, n).rep, ExactMatrix.from_fractions(predictions, r + 1).rep, np.array(floats)


def _test_columns(
    automaton: LinearAutomaton, pairs: Sequence[tuple[int, int]], length: int
) -> tuple[list[Encoded], RationalMatrix]:
    """Non-empty tests breadth first (by prepending) with their columns ``S_t η``:
    u_t for a POMDP, ``[m_t; 0]`` (Eq. 2) for a PSR."""
    tests: list[Encoded] = [(pr,) for pr in pairs]

    def step(pr: tuple[int, int], columns: RationalMatrix) -> RationalMatrix:
        numerators, den = automaton.integer_steps[automaton.letter(*pr)]
        return (numerators * columns) / den

    blocks = [ExactMatrix.hstack([step(pr, automaton.final) for pr in pairs]).rep]
    layer = blocks[0]
    layer_tests = list(tests)
    for _ in range(length - 1):
        new = [step(pr, layer) for pr in pairs]
        layer_tests = [(pr,) + t for pr in pairs for t in layer_tests]
        layer = ExactMatrix.hstack(new).rep
        blocks.append(layer)
        tests.extend(layer_tests)
    return tests, ExactMatrix.hstack(blocks).rep


def _float_psr(psr: LinearPSR) -> FloatPSR | None:
    """The PSR's float mirror, or None when its numbers do not fit a float (the float
    predictions are then NaN and ``float_matches_exact`` reports an infinite error)."""
    try:
        return psr.to_float()
    except (OverflowError, NumericalError):
        return None


def _float_test_columns(psr: LinearPSR, pairs: Sequence[tuple[int, int]], length: int) -> np.ndarray:
    """The float PSR's m_t (Eq. 2) for the tests of :func:`_test_columns`, in the same order."""
    fpsr = _float_psr(psr)
    if fpsr is None:
        return np.full((psr.rank, _count(len(pairs), length)), np.nan)
    layer = np.stack([fpsr.m[pr] for pr in pairs], axis=1)  # r x |pairs|
    blocks = [layer]
    for _ in range(length - 1):
        layer = np.hstack([fpsr.M[pr] @ layer for pr in pairs])
        blocks.append(layer)
    return np.hstack(blocks)


def prediction_table(
    model: POMDP,
    psr: LinearPSR,
    *,
    history_length: int | None = None,
    test_length: int | None = None,
    strict: bool = True,
) -> PredictionTable:
    """Build the exhaustive table; lengths not given come from :func:`choose_lengths`.

    Given lengths whose :func:`table_cost` exceeds ``max_predictions`` are refused
    (``strict``, for lengths a user typed) or cut down, the longer first, until the
    table fits (a spec's ``check_length``); ``requested`` then keeps what was asked.
    """
    if history_length is None or test_length is None:
        auto_h, auto_t = choose_lengths(model, psr)
        k_h = auto_h if history_length is None else history_length
        k_t = auto_t if test_length is None else test_length
    else:
        k_h, k_t = history_length, test_length
    requested = (k_h, k_t)
    bound = limits.current().max_predictions
    if not strict:
        while table_cost(model, psr, k_h, k_t) > bound and (k_h > 0 or k_t > 1):
            if k_t > 1 and (k_t >= k_h or k_h == 0):
                k_t -= 1
            else:
                k_h -= 1
    cost = table_cost(model, psr, k_h, k_t)
    limits.require(
        "max_predictions",
        cost,
        f"the exhaustive table of task {model.name!r} (histories up to {k_h} steps, tests up to {k_t}: "
        f"{cost} word-predictions)",
    )
    pairs = model.pairs
    histories, beliefs, predictions, floats = _history_rows(model, psr, pairs, k_h)
    tests, outcomes = _test_columns(automaton_of(model), pairs, k_t)
    _, m_columns = _test_columns(automaton_of(psr), pairs, k_t)
    return PredictionTable(
        histories=tuple(histories),
        tests=tuple(tests),
        history_length=k_h,
        test_length=k_t,
        exact=beliefs * outcomes,
        psr=predictions * m_columns,
        float_psr=floats @ _float_test_columns(psr, pairs, k_t),
        cost=cost,
        requested=requested,
    )


def _sampled_pairs(
    model: POMDP, rng: np.random.Generator, samples: int, max_history: int, max_test: int
) -> list[tuple[Encoded, Encoded]]:
    out = []
    for _ in range(samples):
        h_len = int(rng.integers(0, max_history + 1))
        t_len = int(rng.integers(1, max_test + 1))
        run = simulate(model, h_len + t_len, rng)
        out.append((run.steps[:h_len], run.steps[h_len:]))
    return out


def _advance(auto: LinearAutomaton, vector: RationalMatrix, pr: tuple[int, int]) -> RationalMatrix:
    numerators, den = auto.integer_steps[auto.letter(*pr)]
    return (vector * numerators) / den


def _pomdp_prediction(model: POMDP, test: Encoded, history: Encoded) -> Fraction:
    """P(t|h) = b0 M_h M_t 1 / b0 M_h 1 with flint vector-matrix products."""
    auto = automaton_of(model)
    vector = auto.initial
    for pr in history:
        vector = _advance(auto, vector, pr)
    mass = fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0])
    for pr in test:
        vector = _advance(auto, vector, pr)
    return fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) / mass


def _psr_prediction(psr: LinearPSR, test: Encoded, history: Encoded) -> Fraction | None:
    """P(t|h) from the PSR with flint products; None if a step has PSR probability 0.

    Eq. (1) updates telescope: ``P(Q|h) = x0 M_h / f(h)`` with ``f(h)`` the product
    of the updates' denominators, which is the last coordinate of ``[x0, .] S_h``
    (the PSR's automaton, :mod:`psrverify.psr.equivalence`); so the history is
    followed unnormalised, and every prefix's denominator is checked nonzero.
    """
    auto = automaton_of(psr)
    vector = auto.initial
    for pr in history:
        vector = _advance(auto, vector, pr)
        if ExactMatrix(vector * auto.final).to_list()[0][0] == 0:
            return None
    mass = fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) if history else Fraction(1)
    for pr in test:
        vector = _advance(auto, vector, pr)
    return fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) / mass


def sample_cost(model: POMDP, psr: LinearPSR, samples: int, history_length: int, test_length: int) -> int:
    """Word-predictions of the sampled pairs: each pair is computed on its own, so it
    costs its steps times the 64-bit words of its largest number (cf. :func:`table_cost`)."""
    steps = history_length + test_length
    bits = steps * _step_bits(automaton_of(model)) + test_length * _step_bits(automaton_of(psr))
    return samples * steps * max(1, -(-bits // 64))


def fit_samples(
    model: POMDP, psr: LinearPSR, samples: int, history_length: int, test_length: int, *, budget: int | None = None
) -> tuple[int, int, int]:
    """(samples, history length, test length) cut down, histories first, to fit ``max_predictions``."""
    bound = limits.current().max_predictions if budget is None else budget
    while sample_cost(model, psr, samples, history_length, test_length) > bound:
        if history_length > 0:
            history_length //= 2
        elif test_length > 1:
            test_length //= 2
        elif samples > 0:
            samples //= 2
    return samples, history_length, test_length


def check_psr_equals_pomdp_table(
    model: POMDP,
    psr: LinearPSR,
    table: PredictionTable,
    *,
    rng: np.random.Generator,
    samples: int = 30,
    sample_history: int = 10,
    sample_test: int = 4,
    progress: Callable[[int, int], None] | None = None,
) -> CheckResult:
    """PSR predictions equal the POMDP's exactly on the table and on sampled longer pairs.

    The sampled pairs are cut down (:func:`fit_samples`) when their exact numbers
    would be large; the detail says which lengths were sampled.
    """
    asked = (samples, sample_history, sample_test)
    samples, sample_history, sample_test = fit_samples(model, psr, samples, sample_history, sample_test)
    mismatches = 0
    first = ""
    if table.exact != table.psr:
        for i, (row_e, row_p) in enumerate(zip(ExactMatrix(table.exact).to_list(), ExactMatrix(table.psr).to_list())):
            for j, (x, y) in enumerate(zip(row_e, row_p)):
                if x != y:
                    mismatches += 1
                    if not first:
                        first = (
                            f"P({model.describe(table.tests[j])} | {model.describe(table.histories[i])}) "
                            f"is {short(fraction_of(x))} in the POMDP but {short(fraction_of(y))} in the PSR"
                        )
    sampled_bad = 0
    pairs = _sampled_pairs(model, rng, samples, sample_history, sample_test)
    for done, (history, test) in enumerate(pairs, start=1):
        if _psr_prediction(psr, test, history) != _pomdp_prediction(model, test, history):
            sampled_bad += 1
            if not first:
                first = f"sampled P({model.describe(test)} | {model.describe(history)}) differs"
        if progress is not None:
            progress(done, len(pairs))
    n_entries = len(table.histories) * len(table.tests)
    passed = mismatches == 0 and sampled_bad == 0
    detail = (
        f"{n_entries} predictions exact ({len(table.tests)} tests up to length {table.test_length} after "
        f"{len(table.histories)} histories up to length {table.history_length}"
        + (
            ""
            if table.requested in (None, (table.history_length, table.test_length))
            else f"; cut down from {table.requested[0]}/{table.requested[1]} to fit max_predictions"
        )
        + f") and {len(pairs)} sampled "
        f"pairs (histories <= {sample_history}, tests <= {sample_test}"
        + (")" if asked == (samples, sample_history, sample_test) else ", cut down to fit max_predictions)")
        if passed
        else f"{mismatches + sampled_bad} predictions differ; first: {first}"
    )
    return CheckResult(
        name="psr_equals_pomdp_table",
        passed=passed,
        detail=detail,
        figures={
            "predictions": n_entries,
            "tests": len(table.tests),
            "histories": len(table.histories),
            "test_length": table.test_length,
            "history_length": table.history_length,
            "cost": table.cost,
            "sampled_pairs": len(pairs),
            "mismatches": mismatches + sampled_bad,
        },
    )


# ------------------------------------------------------------------ the others
def check_adl_complete(true_rank: int, adl_rank: int, adl_rounds: int) -> CheckResult:
    """The paper's ADL (sec. 4.1) stops at the true dimension, or the check says by how much it fell short."""
    passed = adl_rank == true_rank
    detail = (
        f"ADL found rank {adl_rank} in {adl_rounds} rounds, the true dimension"
        if passed
        else f"ADL stopped at rank {adl_rank} after {adl_rounds} rounds; the true dimension is {true_rank} "
        "(its stopping rule — stop when the rank stops growing — stopped early)"
    )
    return CheckResult(
        name="adl_complete",
        passed=passed,
        detail=detail,
        figures={"adl_rank": adl_rank, "rank": true_rank, "adl_rounds": adl_rounds},
    )


def _core_matrix(model: POMDP, psr: LinearPSR) -> np.ndarray:
    """P(Q|H) of the PSR's core tests and histories in float64, computed exactly with
    flint products (beliefs of H times outcome vectors of Q, sharing prefixes and
    suffixes), each entry rounded once."""
    auto = automaton_of(model)
    beliefs: dict[Encoded, RationalMatrix] = {(): auto.initial}

    def belief(history: Encoded) -> RationalMatrix:
        if history not in beliefs:
            beliefs[history] = _advance(auto, belief(history[:-1]), history[-1])
        return beliefs[history]

    outcomes: dict[Encoded, RationalMatrix] = {(): auto.final}

    def outcome(test: Encoded) -> RationalMatrix:
        if test not in outcomes:
            numerators, den = auto.integer_steps[auto.letter(*test[0])]
            outcomes[test] = (numerators * outcome(test[1:])) / den
        return outcomes[test]

    b = ExactMatrix.from_fractions([ExactMatrix(belief(h)).to_list()[0] for h in psr.core_histories], model.n_states).rep
    unnormalised = ExactMatrix(b * ExactMatrix.hstack([outcome(q) for q in psr.core_tests]).rep).to_list()
    masses = ExactMatrix(b * auto.final).to_list()
    return np.array([[float(x / mass[0]) for x in row] for row, mass in zip(unnormalised, masses)])


def check_float_matches_exact(
    model: POMDP, psr: LinearPSR, table: PredictionTable, float_rank: int, float_tolerance: float
) -> CheckResult:
    """Float rank equals exact rank; float prediction errors by test length; cond P(Q|H)."""
    exact = np.array([float(x) for x in ExactMatrix(table.exact).flat()]).reshape(len(table.histories), len(table.tests))
    error = np.abs(table.float_psr - exact)
    lengths = np.array([len(t) for t in table.tests])
    by_length = {
        int(k): float(np.nanmax(error[:, lengths == k])) if np.isfinite(error[:, lengths == k]).any() else float("inf")
        for k in sorted(set(lengths.tolist()))
    }
    condition = float(np.linalg.cond(_core_matrix(model, psr))) if psr.rank else 1.0
    passed = float_rank == psr.rank
    worst = max(by_length.values()) if by_length else 0.0
    detail = (
        f"float rank {float_rank} vs exact {psr.rank}; max |float - exact| prediction error "
        f"{worst:.2e}; cond P(Q|H) = {condition:.3g}"
    )
    return CheckResult(
        name="float_matches_exact",
        passed=passed,
        detail=detail,
        figures={
            "float_rank": float_rank,
            "rank": psr.rank,
            "float_tolerance": float_tolerance,
            "max_error_by_test_length": by_length,
            "condition_number": condition,
        },
    )

