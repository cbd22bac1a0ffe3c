"""A learned PSR verified against the true model (:mod:`psrverify.psr.learning`): the rank it
recovered against the exact one, its exact discounted L2 distance to the truth
(:mod:`psrverify.psr.l2distance`, on exactly the floats it predicts with), the largest error of
its predictions of the tests of each length from the start, and whether it stays a valid PSR on
them (every prediction in [0, 1], and for every test and action the observations' predictions
summing to the test's own)."""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from psrverify.pomdp import POMDP
from psrverify.psr.automaton import automaton_of_float
from psrverify.psr.l2distance import DEFAULT_DISCOUNT, DivergentSeries, L2Distance, l2_distance
from psrverify.psr.learning import Learned
from psrverify.psr.standalone import FLOAT_TOLERANCE, word_of
from psrverify.validation import check_int

__all__ = ["MAX_WORDS", "LengthErrors", "LearnedCheck", "check_learned"]

#: Most tests of one length enumerated (longer lengths are left out, and said so).
MAX_WORDS = 100_000
#: Slack of the validity check (a float PSR's, as when it is checked on its own).
VALID_TOLERANCE = FLOAT_TOLERANCE


@dataclass(frozen=True)
class LengthErrors:
    """The tests of one length from the start: how many, the largest |P_true - P_learned| and
    the test where it is reached (letters a·|O| + o), the learned predictions' range, and the
    largest |sum_o P(t a o) - P(t)| over the tests t one shorter and actions a."""

    length: int
    tests: int
    max_error: float
    worst: tuple[int, ...]
    min_prediction: float
    max_prediction: float
    normalisation_gap: float


@dataclass(frozen=True)
class LearnedCheck:
    true_rank: int
    learned_rank: int
    distance: L2Distance | None
    divergent: str | None
    lengths: tuple[LengthErrors, ...]
    first_invalid: tuple[int, ...] | None

    @property
    def valid(self) -> bool:
        """Every enumerated prediction in [0, 1] (within :data:`VALID_TOLERANCE`)."""
        return self.first_invalid is None


def _length_rows(truth: POMDP, learned: Learned, max_length: int) -> tuple[list[LengthErrors], tuple[int, ...] | None]:
    fm = truth.to_float()
    steps = fm.steps.reshape(-1, truth.n_states, truth.n_states)
    psr = learned.psr
    n_o = psr.n_observations
    M, m = psr.M.reshape(-1, psr.rank, psr.rank), psr.m.reshape(-1, psr.rank)
    letters = steps.shape[0]
    beliefs = fm.start[None, :]
    states = psr.initial[None, :]
    previous = np.array([float(states[0] @ m[:n_o].sum(axis=0))])  # the learned P(ε)
    rows, first_invalid = [], None
    for k in range(1, max_length + 1):
        if beliefs.shape[0] * letters > MAX_WORDS:
            break
        beliefs = np.einsum("ws,lst->wlt", beliefs, steps).reshape(-1, truth.n_states)
        true_p = beliefs.sum(axis=1)
        learned_p = np.einsum("wr,lr->wl", states, m).reshape(-1)
        states = np.einsum("wr,lrs->wls", states, M).reshape(-1, psr.rank)
        error = np.abs(true_p - learned_p)
        worst = int(np.argmax(error))
        sums = learned_p.reshape(-1, psr.n_actions, n_o).sum(axis=2)
        gap = float(np.max(np.abs(sums - previous[:, None])))
        bad = np.flatnonzero((learned_p < -VALID_TOLERANCE) | (learned_p > 1 + VALID_TOLERANCE))
        if first_invalid is None and bad.size:
            first_invalid = word_of(int(bad[0]), k, letters)
        rows.append(
            LengthErrors(k, int(true_p.size), float(error[worst]), word_of(worst, k, letters), float(learned_p.min()),
                         float(learned_p.max()), gap)
        )
        previous = learned_p
    return rows, first_invalid


def check_learned(
    truth: POMDP,
    learned: Learned,
    *,
    true_rank: int,
    max_length: int = 4,
    discount: Fraction = DEFAULT_DISCOUNT,
) -> LearnedCheck:
    """The verification of module docstring, with tests up to ``max_length`` steps."""
    check_int("max_length", max_length, min_value=1)
    rows, first_invalid = _length_rows(truth, learned, max_length)
    automaton = automaton_of_float(learned.psr, learned.actions, learned.observations)
    try:
        distance, divergent = l2_distance(truth, automaton, discount=discount), None
    except DivergentSeries as err:
        distance, divergent = None, err.what
    return LearnedCheck(true_rank, learned.rank, distance, divergent, tuple(rows), first_invalid)
