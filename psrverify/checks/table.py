"""``psr_equals_pomdp_table``: an independent check by enumeration: every test after every
possible history up to bounded lengths (:func:`prediction_table`), plus sampled longer pairs,
exactly (flint matrices batched over histories and tests)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from psrverify import limits
from psrverify.checks.budget import choose_lengths, count_sequences, fit_samples, table_cost
from psrverify.checks.result import CheckResult
from psrverify.errors import NumericalError
from psrverify.linalg import (
    ExactMatrix,
    Rational,
    RationalMatrix,
    fraction_of,
    rational,
)
from psrverify.numeric import short
from psrverify.pomdp import POMDP, Encoded, simulate
from psrverify.psr.automaton import LinearAutomaton, automaton_of
from psrverify.psr.model import FloatPSR, LinearPSR

__all__ = ["PredictionTable", "prediction_table", "check_psr_equals_pomdp_table", "advance"]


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
        return np.full((psr.rank, count_sequences(len(pairs), length)), np.nan)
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


def advance(auto: LinearAutomaton, vector: RationalMatrix, pr: tuple[int, int]) -> RationalMatrix:
    """``vector S_ao`` with the automaton's step of letter ``pr``, exactly."""
    numerators, den = auto.integer_steps[auto.letter(*pr)]
    return (vector * numerators) / den


def _pomdp_prediction(model: POMDP, test: Encoded, history: Encoded) -> Fraction:
    """P(t|h) = b0 T_h T_t 1 / b0 T_h 1 with flint vector-matrix products."""
    auto = automaton_of(model)
    vector = auto.initial
    for pr in history:
        vector = advance(auto, vector, pr)
    mass = fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0])
    for pr in test:
        vector = advance(auto, vector, pr)
    return fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) / mass


def _psr_prediction(psr: LinearPSR, test: Encoded, history: Encoded) -> Fraction | None:
    """P(t|h) from the PSR with flint products; None if a step has PSR probability 0.

    Eq. (1) updates telescope: ``P(Q|h) = x0 M_h / f(h)`` with ``f(h)`` the product
    of the updates' denominators, which is the last coordinate of ``[x0, .] S_h``
    (the PSR's automaton, :mod:`psrverify.psr.automaton`); so the history is
    followed unnormalised, and every prefix's denominator is checked nonzero.
    """
    auto = automaton_of(psr)
    vector = auto.initial
    for pr in history:
        vector = advance(auto, vector, pr)
        if ExactMatrix(vector * auto.final).to_list()[0][0] == 0:
            return None
    mass = fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) if history else Fraction(1)
    for pr in test:
        vector = advance(auto, vector, pr)
    return fraction_of(ExactMatrix(vector * auto.final).to_list()[0][0]) / mass



def _table_mismatches(model: POMDP, table: PredictionTable) -> tuple[int, str]:
    """How many entries of the table differ between POMDP and PSR, and the first, in words."""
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
    return mismatches, first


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
    mismatches, first = _table_mismatches(model, table)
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
