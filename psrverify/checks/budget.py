"""The budget of the bounded checks, in *exact work*: a prediction counts once per 64-bit word
of the numbers it involves (:func:`table_cost`, :func:`sample_cost`), and the lengths that fit
``limits.max_predictions`` are chosen here (:func:`choose_lengths`, :func:`fit_samples`)."""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from psrverify import limits
from psrverify.errors import LimitExceeded
from psrverify.pomdp import POMDP
from psrverify.psr.automaton import LinearAutomaton, automaton_of
from psrverify.psr.model import LinearPSR

__all__ = [
    "DEFAULT_BUDGET",
    "LENGTH_CAP",
    "MAX_SUPPORTS",
    "count_sequences",
    "possible_histories",
    "table_cost",
    "choose_lengths",
    "sample_cost",
    "fit_samples",
]

#: The default budget of the exhaustive table (``limits.Limits().max_predictions``).
DEFAULT_BUDGET = limits.Limits().max_predictions

#: Longest history or test the automatic table lengths grow to.
LENGTH_CAP = 8


def count_sequences(pairs: int, length: int) -> int:
    """How many sequences of 1 to ``length`` steps ``pairs`` letters make."""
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
    predictions = possible_histories(model, history_length) * count_sequences(pairs, test_length)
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
