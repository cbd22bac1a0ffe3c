"""Random rational POMDPs: the equivalence proofs (the search and the belief-basis identities)
agree with brute force and with the bounded table.

Two automata of dimensions n_A and n_B that differ, differ on a word shorter
than n_A + n_B (Tzeng 1992), so brute force over those lengths is a complete
independent oracle for small models.
"""

from __future__ import annotations

import dataclasses
import itertools
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify import cassandra
from psrverify.checks import check_psr_equals_pomdp, check_psr_equals_pomdp_table, prediction_table
from psrverify.pomdp import POMDP
from psrverify.psr.build import build_psr
from psrverify.psr.equivalence import equivalent, psr_matches_pomdp
from psrverify.psr.model import LinearPSR
from psrverify.strategies import distributions, pomdps


def _letters(model: POMDP) -> list[tuple[int, int]]:
    return [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]


def _first_difference(p, q, letters, longest: int):
    """The first word (breadth first) where the word functions p and q differ, or None."""
    for k in range(longest + 1):
        for word in itertools.product(letters, repeat=k):
            if p(word) != q(word):
                return word
    return None


@st.composite
def same_alphabet(draw: st.DrawFn, model: POMDP) -> POMDP:
    """Another random POMDP with the model's action and observation names."""
    n_s = draw(st.integers(1, 3))
    dist = lambda k: distributions(k, max_denominator=4)  # noqa: E731 - small denominators: coincidences happen
    return dataclasses.replace(
        model,
        name="other",
        states=tuple(f"t{i}" for i in range(n_s)),
        transition=tuple(tuple(draw(dist(n_s)) for _ in range(n_s)) for _ in model.actions),
        observation=tuple(tuple(draw(dist(model.n_observations)) for _ in range(n_s)) for _ in model.actions),
        start=draw(dist(n_s)),
    )


small = pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=4)


@given(st.data())
def test_the_proof_agrees_with_brute_force_on_random_pairs(data):
    a = data.draw(small)
    b = data.draw(same_alphabet(a))
    result = equivalent(a, b)
    witness = _first_difference(a.history_probability, b.history_probability, _letters(a), a.n_states + b.n_states - 1)
    assert result.equivalent == (witness is None)
    if witness is not None:
        found = result.counterexample
        assert len(found.history) + len(found.test) == len(witness)  # shortest
        assert found.p_a == a.probability(found.test, found.history)
        assert found.p_b == b.probability(found.test, found.history)
        assert found.p_a != found.p_b


@given(st.data())
def test_a_model_its_psr_its_split_and_its_round_trip_are_equivalent(data):
    a = data.draw(pomdps(max_states=3))
    psr = build_psr(a)
    assert equivalent(a, psr).equivalent
    assert equivalent(psr, a).equivalent
    assert equivalent(psr, psr).equivalent
    # psrverify's exact dialect always round-trips; the solvers' standard grammar does
    # whenever the writer says the file is exact (else it rounded, and says so).
    again = cassandra.loads(cassandra.dumps(a, keep_extensions=True), name="again")
    assert equivalent(again, psr).equivalent
    standard = cassandra.export(a)
    if standard.exact:
        assert equivalent(cassandra.loads(standard.text, name="standard"), psr).equivalent
    else:
        assert any("not exact" in w.lower() for w in standard.warnings)


def _perturb(psr: LinearPSR, a: int, o: int, i: int, j: int, epsilon: Fraction) -> LinearPSR:
    M = [[list(map(list, mat)) for mat in per_o] for per_o in psr.M]
    M[a][o][i][j] += epsilon
    return dataclasses.replace(psr, M=tuple(tuple(tuple(map(tuple, mat)) for mat in per_o) for per_o in M))


@settings(max_examples=25)
@given(st.data())
def test_a_perturbed_psr_fails_the_proof_and_the_exhaustive_table_agrees(data):
    model = data.draw(pomdps(max_states=3, max_actions=2, max_observations=2))
    psr = build_psr(model)
    a = data.draw(st.integers(0, model.n_actions - 1))
    o = data.draw(st.integers(0, model.n_observations - 1))
    i = data.draw(st.integers(0, psr.rank - 1))
    j = data.draw(st.integers(0, psr.rank - 1))
    wrong = _perturb(psr, a, o, i, j, Fraction(1, data.draw(st.integers(2, 10**6))))
    result = equivalent(model, wrong)
    longest = model.n_states + wrong.rank  # < n_A + n_B with n_B = rank + 1
    witness = _first_difference(model.history_probability, lambda w: wrong.predict(w), _letters(model), longest)
    assert result.equivalent == (witness is None)
    # The bounded table, long enough to hold the witness, reaches the same verdict.  The
    # witness is a test from the empty history: after a zero-probability prefix (which the
    # table skips as a history) a perturbed PSR can still predict something nonzero.
    length = len(witness) if witness is not None else 1
    table = prediction_table(model, wrong, history_length=0, test_length=max(length, 1))
    check = check_psr_equals_pomdp_table(model, wrong, table, rng=np.random.default_rng(0), samples=0)
    assert check.passed == result.equivalent
    if witness is not None:
        found = result.counterexample
        assert len(found.history) + len(found.test) == len(witness)
        assert found.p_a == model.probability(found.test, found.history) != found.p_b
        assert found.p_b == wrong.predict(found.test, found.history)


@given(pomdps(max_states=3, max_actions=2, max_observations=2), st.integers(0, 3))
def test_possible_histories_are_counted_exactly(model, length):
    from psrverify.checks import possible_histories

    letters = _letters(model)
    brute = sum(
        1
        for k in range(length + 1)
        for word in itertools.product(letters, repeat=k)
        if model.history_probability(word) > 0
    )
    assert possible_histories(model, length) == brute


@settings(max_examples=25)
@given(st.data())
def test_the_belief_basis_proof_proves_the_psr_and_never_a_perturbed_or_short_one(data):
    model = data.draw(pomdps(max_states=3, max_actions=2, max_observations=2))
    psr = build_psr(model)
    fast = psr_matches_pomdp(model, psr)
    assert fast is not None and fast.method == "belief_basis" and fast.dimension == equivalent(model, psr).dimension
    a = data.draw(st.integers(0, model.n_actions - 1))
    o = data.draw(st.integers(0, model.n_observations - 1))
    i = data.draw(st.integers(0, psr.rank - 1))
    j = data.draw(st.integers(0, psr.rank - 1))
    wrong = _perturb(psr, a, o, i, j, Fraction(data.draw(st.sampled_from([1, -1])), data.draw(st.integers(2, 10**6))))
    for candidate in (wrong, build_psr(model, discovery="adl")):
        longest = model.n_states + candidate.rank
        witness = _first_difference(model.history_probability, lambda w: candidate.predict(w), _letters(model), longest)
        if psr_matches_pomdp(model, candidate) is not None:
            assert witness is None  # a proof is never wrong
        check = check_psr_equals_pomdp(model, candidate)
        assert check.passed == (witness is None)
        if witness is not None:
            assert check.figures["counterexample_length"] == len(witness)
