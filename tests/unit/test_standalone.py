"""A PSR checked on its own (psrverify.psr.standalone) against brute force: every prediction
of every test up to a length, exactly, with the shortest invalid test and the first unbalanced
(test, action) found where a planted change puts them."""

import dataclasses
import itertools
from fractions import Fraction as F

import pytest
from hypothesis import given, settings

from psrverify.errors import LimitExceeded
from psrverify.psr.build import build_psr
from psrverify.psr.float_io import float_psr_from_arrays
from psrverify.psr.standalone import check_standalone
from psrverify.spec import load_model
from psrverify.strategies import pomdps


def _tests(psr, k):
    letters = [(a, o) for a in range(len(psr.actions)) for o in range(len(psr.observations))]
    return [t for n in range(1, k + 1) for t in itertools.product(letters, repeat=n)]


@settings(max_examples=20, deadline=None)
@given(pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=6))
def test_a_psr_built_from_a_pomdp_passes_and_its_extremes_are_the_brute_force_ones(model):
    psr = build_psr(model)
    check = check_standalone(psr, length=3)
    predictions = [psr.predict(t) for t in _tests(psr, 3)]
    assert check.passed and check.exact and check.max_gap == 0 and check.tests == len(predictions)
    assert check.min_prediction == float(min(predictions)) and check.max_prediction == float(max(predictions))


def _scaled(psr, letter, factor):
    a0, o0 = letter
    return dataclasses.replace(psr, m=tuple(tuple(tuple(x * factor for x in vec) if (a, o) == (a0, o0) else vec
                                                  for o, vec in enumerate(per)) for a, per in enumerate(psr.m)))


def test_a_planted_change_is_found_at_its_shortest_test():
    tiger = build_psr(load_model("tiger.aaai").tasks[0].pomdp)
    bad = _scaled(tiger, (0, 0), F(5, 2))  # P(listen tiger-left) = 5/4 from the start: out of [0, 1]
    check = check_standalone(bad, length=3)
    # Brute force, independently: the shortest test (in enumeration order) out of [0, 1].
    first = next(t for t in _tests(bad, 3) if not 0 <= bad.predict(t) <= 1)
    assert not check.passed and check.first_invalid == tuple(a * 2 + o for a, o in first) == (0,)
    # Observations of 'listen' at the start no longer add up to 1: (ε, listen) is the first.
    assert check.first_unbalanced == ((), 0) and check.max_gap >= 0.75


def test_a_float_psr_is_checked_within_its_tolerance():
    tiger = build_psr(load_model("tiger.aaai").tasks[0].pomdp).to_float()
    good = check_standalone(tiger, length=4)
    assert good.passed and not good.exact and good.max_gap < 1e-12
    m = tiger.m.copy()
    m[1, 1] *= 1.001  # a 0.1 % error in one letter: unbalanced, within [0, 1]
    names = (("listen", "open-left", "open-right"), ("tiger-left", "tiger-right"))
    off = check_standalone(float_psr_from_arrays(tiger.M, m, tiger.initial, *names), length=2)
    assert not off.passed and off.first_unbalanced == ((), 1) and off.first_invalid is None
    assert 1e-4 < off.max_gap < 1e-2


def test_too_many_tests_are_refused():
    psr = build_psr(load_model("specs/set2.yaml").tasks[-1].pomdp)  # 32 letters
    with pytest.raises(LimitExceeded, match="shorter length"):
        check_standalone(psr, length=5)
