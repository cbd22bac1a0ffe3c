"""The equivalence proof on known models: planted differences, split states, file round trips."""

from __future__ import annotations

import dataclasses
import itertools
from fractions import Fraction

import pytest

from psrverify import cassandra
from psrverify.errors import PsrVerifyError
from psrverify.pomdp import POMDP, from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.equivalence import equivalent
from psrverify.psr.model import LinearPSR

F = Fraction


def _split_state(model: POMDP, s: int, share: Fraction = F(1, 3)) -> POMDP:
    """State s split into two copies with its dynamics; incoming mass divided share : 1 - share."""
    transition = []
    for t in model.transition:
        rows = []
        for row in t:
            moved = row[s] * share
            rows.append(tuple(row[:s]) + (row[s] - moved,) + tuple(row[s + 1 :]) + (moved,))
        rows.append(rows[s])
        transition.append(tuple(rows))
    start = list(model.start)
    moved = start[s] * share
    start[s] -= moved
    return dataclasses.replace(
        model,
        name=f"{model.name}-split",
        states=model.states + ("copy",),
        transition=tuple(transition),
        observation=tuple(o + (o[s],) for o in model.observation),
        start=tuple(start) + (moved,),
        observation_overrides=(),
        rewards=(),
        state_labels=(),
    )


def _perturbed(psr: LinearPSR, a: int, o: int, i: int, j: int, epsilon: Fraction) -> LinearPSR:
    M = [[list(map(list, mat)) for mat in per_o] for per_o in psr.M]
    M[a][o][i][j] += epsilon
    return dataclasses.replace(psr, M=tuple(tuple(tuple(map(tuple, mat)) for mat in per_o) for per_o in M))


def _words(model: POMDP, length: int):
    letters = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    for k in range(length + 1):
        yield from itertools.product(letters, repeat=k)


@pytest.fixture(scope="module")
def tiger(pomdp_files) -> POMDP:
    return cassandra.load(pomdp_files / "tiger.aaai.POMDP")


def test_a_model_and_its_psr_are_proven_equivalent(tiger):
    result = equivalent(tiger, build_psr(tiger))
    assert result.equivalent and result.proof and result.counterexample is None
    assert result.letters == tiger.n_actions * tiger.n_observations
    assert 1 <= result.dimension <= tiger.n_states + build_psr(tiger).rank + 1


@pytest.mark.parametrize("entry", [(0, 0, 0, 0), (0, 1, 1, 0), (1, 0, 0, 1), (2, 1, 1, 1)])
def test_a_planted_difference_is_found_with_a_pair_whose_probabilities_really_differ(tiger, entry):
    psr = build_psr(tiger)
    wrong = _perturbed(psr, *entry, F(1, 10**9))
    result = equivalent(tiger, wrong)
    assert not result.equivalent and result.proof
    found = result.counterexample
    assert found is not None
    # Independently, by the POMDP's belief filter and the PSR's Eq. (1)/(2) predictions:
    assert tiger.history_probability(found.history) > 0
    assert found.p_a == tiger.probability(found.test, found.history)
    assert found.p_b == wrong.predict(found.test, found.history)
    assert found.p_a != found.p_b
    # ... and it is a shortest distinguishing word: every shorter word agrees.
    length = len(found.history) + len(found.test)
    for word in _words(tiger, length - 1):
        assert tiger.probability(word) == wrong.predict(word)


def test_a_changed_normaliser_is_found_too(tiger):
    psr = build_psr(tiger)
    m = [list(per_o) for per_o in psr.m]
    m[0][0] = tuple(x + F(1, 7) if i == 0 else x for i, x in enumerate(m[0][0]))
    wrong = dataclasses.replace(psr, m=tuple(tuple(per_o) for per_o in m))
    result = equivalent(wrong, tiger)
    assert not result.equivalent
    found = result.counterexample
    assert found.p_a == wrong.predict(found.test, found.history) != found.p_b == tiger.probability(found.test, found.history)


def test_equivalent_models_that_are_not_identical(tiger):
    for s in range(tiger.n_states):
        split = _split_state(tiger, s)
        assert split.n_states == tiger.n_states + 1
        assert equivalent(tiger, split).equivalent
        assert equivalent(build_psr(split), tiger).equivalent


def test_a_changed_model_is_not_equivalent(tiger):
    # Listening right becomes 80% instead of 85%: a one-step test after the empty history.
    observation = list(tiger.observation)
    listen = tiger.actions.index("listen")
    rows = [list(r) for r in observation[listen]]
    rows[0] = [F(4, 5), F(1, 5)] if rows[0][0] > rows[0][1] else [F(1, 5), F(4, 5)]
    observation[listen] = tuple(tuple(r) for r in rows)
    changed = dataclasses.replace(tiger, observation=tuple(observation))
    result = equivalent(tiger, changed)
    assert not result.equivalent
    found = result.counterexample
    assert found.history == () and len(found.test) == 1
    assert found.p_a == tiger.probability(found.test) and found.p_b == changed.probability(found.test)


@pytest.mark.parametrize("name", ["tiger.aaai.POMDP", "shuttle.95.POMDP", "cheese.95.POMDP", "4x3.95.POMDP", "network.POMDP"])
def test_a_model_and_its_pomdp_round_trip_are_equivalent(pomdp_files, name):
    model = cassandra.load(pomdp_files / name)
    again = cassandra.loads(cassandra.dumps(model), name="again")
    assert equivalent(model, again).equivalent


def test_actions_are_matched_by_name():
    t = [[[F(1, 2), F(1, 2)], [0, 1]], [[1, 0], [F(1, 3), F(2, 3)]]]
    o = [[[F(1, 4), F(3, 4)], [1, 0]], [[F(1, 2), F(1, 2)], [0, 1]]]
    a = from_arrays("a", t, o, [1, 0], actions=["left", "right"])
    b = from_arrays("b", t[::-1], o[::-1], [1, 0], actions=["right", "left"])
    assert equivalent(a, b).equivalent
    c = from_arrays("c", t, o, [1, 0], actions=["right", "left"])  # same matrices, names swapped
    assert not equivalent(a, c).equivalent


def test_different_alphabets_are_refused_naming_what_differs():
    t = [[[1]]]
    a = from_arrays("a", t, [[[F(1, 2), F(1, 2)]]], [1], observations=["hot", "cold"])
    b = from_arrays("b", t, [[[F(1, 2), F(1, 2)]]], [1], observations=["hot", "warm"])
    with pytest.raises(PsrVerifyError, match="observations differ.*only in A: cold.*only in B: warm"):
        equivalent(a, b)
    c = from_arrays("c", t, [[[F(1, 2), F(1, 2)]]], [1], actions=["go"], observations=["hot", "cold"])
    with pytest.raises(PsrVerifyError, match="actions differ"):
        equivalent(a, c)
    with pytest.raises(PsrVerifyError, match="expected a POMDP or a LinearPSR"):
        equivalent(a, "a")  # type: ignore[arg-type]


def test_observation_overrides_are_part_of_the_automaton(pomdp_files):
    # An OO: rule changes the step matrices; the model without it must differ.
    model = from_arrays(
        "oo",
        [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]],
        [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]],
        [1, 0],
        observation_overrides=(((0, 0, 1), (F(1), F(0))),),
    )
    plain = dataclasses.replace(model, observation_overrides=())
    result = equivalent(model, plain)
    assert not result.equivalent
    found = result.counterexample
    assert found.p_a == model.probability(found.test, found.history)
    assert found.p_b == plain.probability(found.test, found.history)


@pytest.mark.parametrize("entry", [(0, 0, 0, 0), (0, 1, 1, 0), (1, 0, 0, 1), (2, 1, 1, 1)])
def test_the_exact_certificate_rejects_a_wrong_psr_even_when_the_modular_search_is_fooled(tiger, entry):
    # Hand the certificate the basis the search chose for the right PSR, as an unlucky
    # prime would: closure or orthogonality must fail exactly.
    from psrverify.linalg import SMALL_PRIMES
    from psrverify.psr.automaton import automaton_of
    from psrverify.psr.certify import equivalence as eq

    psr = build_psr(tiger)
    pairs = [(a, o) for a in range(tiger.n_actions) for o in range(tiger.n_observations)]
    letters = list(range(len(pairs)))
    search = eq.search_mod_p(automaton_of(tiger), automaton_of(psr), pairs, letters, SMALL_PRIMES[0])
    assert search is not None and search.differing is None
    assert eq.certify(automaton_of(tiger), automaton_of(psr), search.words, search.pivots, letters)
    wrong = _perturbed(psr, *entry, F(1, 10**9))
    assert not eq.certify(automaton_of(tiger), automaton_of(wrong), search.words, search.pivots, letters)
    # The general kernel path: A's vectors alone are dependent, so pivots reach into B.
    coin = from_arrays("coin", [[[1]]], [[[F(1, 2), F(1, 2)]]], [1])
    half = [F(1, 2), F(1, 2)]
    split = from_arrays("split", [[half, half]], [[half, half]], [F(1, 3), F(2, 3)])
    pairs, letters = [(0, 0), (0, 1)], [0, 1]
    search = eq.search_mod_p(automaton_of(coin), automaton_of(split), pairs, letters, SMALL_PRIMES[0])
    assert search is not None and search.differing is None and any(j >= 1 for j in search.pivots)
    assert eq.certify(automaton_of(coin), automaton_of(split), search.words, search.pivots, letters)
    skewed = from_arrays("skewed", [[half, half]], [[half, [F(1, 3), F(2, 3)]]], [F(1, 3), F(2, 3)])
    assert not eq.certify(automaton_of(coin), automaton_of(skewed), search.words, search.pivots, letters)
