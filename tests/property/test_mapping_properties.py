"""The mapping search against a known answer and against brute force: a random POMDP whose
actions and observations are permuted (data and all) is found equivalent under a mapping
that proves it, and on tiny models a mapping is found exactly when some bijection works."""

from __future__ import annotations

import itertools

from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify.pomdp import POMDP, SparseRows
from psrverify.psr.equivalence import equivalent
from psrverify.psr.mapping import LabelMapping, find_mapping, relabel
from psrverify.strategies import pomdps


def _permuted(model: POMDP, actions: list[int], observations: list[int]) -> POMDP:
    """The model with action a stored at index actions[a] and observation o at observations[o],
    under the same names a0, a1, ... / o0, o1, ... (so the names alone no longer match)."""
    n_a, n_o = model.n_actions, model.n_observations
    back_a = [actions.index(j) for j in range(n_a)]
    back_o = [observations.index(j) for j in range(n_o)]
    transition = [model.transition[back_a[j]] for j in range(n_a)]
    observation = []
    for j in range(n_a):
        rows = model.observation[back_a[j]].rows
        observation.append(SparseRows([tuple(sorted((observations[o], p) for o, p in row)) for row in rows], n_o))
    return POMDP(
        name="permuted", states=model.states, actions=model.actions, observations=model.observations,
        transition=tuple(transition), observation=tuple(observation), start=model.start,
    )


@st.composite
def permuted_pairs(draw: st.DrawFn) -> tuple[POMDP, POMDP, list[int], list[int]]:
    model = draw(pomdps(max_states=3, max_actions=3, max_observations=3))
    actions = draw(st.permutations(range(model.n_actions)))
    observations = draw(st.permutations(range(model.n_observations)))
    return model, _permuted(model, list(actions), list(observations)), list(actions), list(observations)


@settings(max_examples=40, deadline=None)
@given(permuted_pairs())
def test_a_permuted_model_is_found_under_a_mapping_that_proves_it(case):
    model, permuted, actions, observations = case
    planted = LabelMapping(
        actions=tuple((x, model.actions[actions[i]]) for i, x in enumerate(model.actions)),
        observations=tuple((x, model.observations[observations[i]]) for i, x in enumerate(model.observations)),
    )
    assert equivalent(relabel(model, planted), permuted).equivalent  # the planted answer is one
    search = find_mapping(model, permuted)
    assert search.mapping is not None
    assert equivalent(relabel(model, search.mapping), permuted).equivalent


def _every_mapping(a: POMDP, b: POMDP):
    for phi in itertools.permutations(b.actions):
        for psi in itertools.permutations(b.observations):
            yield LabelMapping(actions=tuple(zip(a.actions, phi)), observations=tuple(zip(a.observations, psi)))


@st.composite
def tiny_pairs(draw: st.DrawFn) -> tuple[POMDP, POMDP]:
    """Two small models of the same sizes: independent, or one a permutation of the other
    with one observation row perhaps redrawn (equivalent or nearly)."""
    a = draw(pomdps(max_states=2, max_actions=2, max_observations=3))
    other = pomdps(min_states=1, max_states=2, max_actions=a.n_actions, max_observations=a.n_observations)
    b = draw(other)
    if draw(st.booleans()) or (b.n_actions, b.n_observations) != (a.n_actions, a.n_observations):
        b = _permuted(a, list(draw(st.permutations(range(a.n_actions)))), list(draw(st.permutations(range(a.n_observations)))))
        if draw(st.booleans()):
            b = _permuted(b, list(range(a.n_actions)), list(range(a.n_observations)))
            rows = list(b.observation[0].rows)
            rows[0] = draw(pomdps(min_states=1, max_states=1, max_actions=1, max_observations=a.n_observations)
                           .filter(lambda m: m.n_observations == a.n_observations)).observation[0].rows[0]
            b = POMDP(name="changed", states=b.states, actions=b.actions, observations=b.observations,
                      transition=b.transition, observation=(SparseRows(rows, a.n_observations),) + b.observation[1:],
                      start=b.start)
    return a, b


@settings(max_examples=40, deadline=None)
@given(tiny_pairs())
def test_a_mapping_is_found_exactly_when_brute_force_finds_one(pair):
    a, b = pair
    brute = any(equivalent(relabel(a, m), b).equivalent for m in _every_mapping(a, b))
    search = find_mapping(a, b)
    assert search.found == brute
    if search.mapping is not None:
        assert equivalent(relabel(a, search.mapping), b).equivalent
