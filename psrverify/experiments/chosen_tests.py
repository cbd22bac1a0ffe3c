"""The validating tests chosen automatically beside the hand-coded ones (``check``): each test's
discriminability bound (max over the source states of P(v | s)), the ``separation``
criterion's value of both sets, and the oracle's choice as a yardstick
(:mod:`psrverify.transfer.choice`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from fractions import Fraction

from psrverify.errors import SpecError
from psrverify.experiments.setup import TransferSetup, choose_tests
from psrverify.experiments.similarity import ValidatingBound
from psrverify.transfer.choice import ChoiceSource, ValidatingChoice, smallest_separation, source_bound

__all__ = ["ChoiceComparison", "compare_choice"]


@dataclass(frozen=True)
class ChoiceComparison:
    """The chosen validating tests next to the hand-coded ones.

    Attributes:
        in_use: ``"auto"`` when the run's tests are the chosen ones, ``"spec"`` when they are
            the hand-coded ones.
        chosen: the honest choice (criterion ``separation``); seconds: what it cost.
        hand_coded: each hand-coded test's bound (max over the source states of P(v | s)).
        hand_coded_separation, chosen_separation: the criterion's smallest separation of each
            set over every pair of source states with disjoint optimal actions (None: no pair).
        oracle: the oracle's choice (it reads the target's optimal actions: a yardstick only).
    """

    in_use: str
    chosen: ValidatingChoice
    seconds: float
    hand_coded: tuple[ValidatingBound, ...]
    hand_coded_separation: Fraction | None
    chosen_separation: Fraction | None
    oracle: ValidatingChoice


def compare_choice(setup: TransferSetup) -> ChoiceComparison | None:
    """The comparison for ``setup`` (None when a task has no maze, so no exactly solved policy)."""
    try:
        sources = tuple(ChoiceSource(s.name, s.pomdp, s.optimal_actions) for s in setup.sources)
        oracle = choose_tests(setup, oracle=True)
    except SpecError:
        return None
    chosen, seconds = setup.validating_choice, setup.choice_seconds
    if chosen is None:
        start = time.perf_counter()
        chosen = choose_tests(setup)
        seconds = time.perf_counter() - start
    hand_coded = []
    for test, text in zip(setup.hand_coded_tests, setup.hand_coded_texts):
        bound, state = source_bound(sources, test)
        hand_coded.append(ValidatingBound(text, bound, state))
    return ChoiceComparison(
        in_use="auto" if setup.validating_choice is not None else "spec",
        chosen=chosen,
        seconds=seconds,
        hand_coded=tuple(hand_coded),
        hand_coded_separation=smallest_separation(sources, setup.hand_coded_tests) if setup.hand_coded_tests else None,
        chosen_separation=smallest_separation(sources, chosen.tests),
        oracle=oracle,
    )
