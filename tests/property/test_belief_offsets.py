"""Belief-space offsets: the exact optimum over the simplex against brute force on random
rational POMDPs (``product``: the best vertex; ``distance``: the exact KKT conditions), and
never worse than a history offset (a history's belief lies in the simplex)."""

from __future__ import annotations

from fractions import Fraction
from itertools import product as cartesian

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from psrverify.errors import InvalidArgument
from psrverify.pomdp import POMDP, Encoded, from_arrays
from psrverify.psr.build import build_psr
from psrverify.strategies import distributions, pomdps, steps_for
from psrverify.transfer.belief_offsets import (
    BeliefOffset,
    BeliefOffsetProblem,
    belief_offset,
    distance_belief_offset,
    optimality_holds,
    product_belief_offset,
    product_belief_states,
)

F = Fraction


@st.composite
def cases(draw: st.DrawFn) -> tuple[POMDP, BeliefOffsetProblem, tuple[Fraction, ...], list[tuple[Fraction, ...]]]:
    """A random source, 1-3 validating tests of length 1-2, an exact target projection in
    [0, 1]^|V| and up to 4 random beliefs over the source's states."""
    model = draw(pomdps(max_states=5, max_observations=2))
    tests = draw(st.lists(steps_for(model, max_length=2).filter(bool), min_size=1, max_size=3))
    chi = tuple(draw(st.lists(st.fractions(0, 1, max_denominator=12), min_size=len(tests), max_size=len(tests))))
    beliefs = draw(st.lists(distributions(model.n_states, max_denominator=9), max_size=4))
    return model, BeliefOffsetProblem.create(model, (), tests), chi, beliefs


def _sq(x: tuple[Fraction, ...], c: tuple[Fraction, ...]) -> Fraction:
    return sum(((a - b) ** 2 for a, b in zip(x, c)), F(0))


def _dot(x: tuple[Fraction, ...], c: tuple[Fraction, ...]) -> Fraction:
    return sum((a * b for a, b in zip(x, c)), F(0))


def _histories(model: POMDP, length: int) -> list[tuple[Fraction, tuple[Fraction, ...]]]:
    """``(P(h), b(h))`` of every possible history up to ``length`` steps, exactly."""
    out = []
    for k in range(length + 1):
        for h in cartesian(model.pairs, repeat=k):
            p = model.history_probability(tuple(h))
            if p > 0:
                out.append((p, model.belief_after(tuple(h))))
    return out


@given(cases())
def test_product_is_the_best_vertex(case) -> None:
    model, problem, chi, beliefs = case
    got = product_belief_offset(problem, chi)
    vertices = [_dot(row, chi) for row in problem.state_projection]
    assert got.value == max(vertices)  # the exhaustive optimum over the simplex's vertices
    assert got.belief.count(F(1)) == 1 and sum(got.belief) == 1
    assert got.value == _dot(problem.projection(got.belief), chi)
    assert optimality_holds(problem, chi, got)
    for b in beliefs:  # interior beliefs are no better
        assert _dot(problem.projection(b), chi) <= got.value
    for p, b in _histories(model, 2):  # nor is any history offset (fitness P(h) · chi^S · chi^T)
        assert p * _dot(problem.projection(b), chi) <= got.value


@given(cases())
def test_distance_satisfies_kkt_exactly(case) -> None:
    model, problem, chi, beliefs = case
    got = distance_belief_offset(problem, chi)
    assert optimality_holds(problem, chi, got)
    assert got.value == _sq(got.projection, chi)
    assert all(x >= 0 for x in got.belief) and sum(got.belief) == 1
    assert got.value <= min(_sq(row, chi) for row in problem.state_projection)
    for b in beliefs:
        assert _sq(problem.projection(b), chi) >= got.value
    best = 1.0 / (1.0 + float(got.value) ** 0.5)
    for p, b in _histories(model, 2):  # history fitness P(h) / (1 + ||chi^S - chi^T||)
        assert _sq(problem.projection(b), chi) >= got.value
        assert float(p) / (1.0 + float(_sq(problem.projection(b), chi)) ** 0.5) <= best + 1e-15


@given(cases())
def test_a_planted_suboptimal_offset_is_rejected(case) -> None:
    _, problem, chi, _ = case
    got = distance_belief_offset(problem, chi)
    for s in range(problem.n_states):  # a vertex is optimal only if it is as near as the optimum
        vertex = tuple(F(int(i == s)) for i in range(problem.n_states))
        planted = BeliefOffset(
            "distance", vertex, problem.prediction(vertex), problem.projection(vertex),
            _sq(problem.projection(vertex), chi), 0.0,
        )
        assert optimality_holds(problem, chi, planted) == (planted.value == got.value)
    worst = min(range(problem.n_states), key=lambda s: _dot(problem.state_projection[s], chi))
    best = product_belief_offset(problem, chi)
    vertex = tuple(F(int(i == worst)) for i in range(problem.n_states))
    planted = BeliefOffset(
        "product", vertex, problem.prediction(vertex), problem.projection(vertex),
        _dot(problem.projection(vertex), chi), 0.0,
    )
    assert optimality_holds(problem, chi, planted) == (planted.value == best.value)


@given(cases())
def test_float_decision_matches_the_exact_optimum(case) -> None:
    _, problem, chi, _ = case
    exact = product_belief_offset(problem, chi)
    state, fitness = product_belief_states(problem, np.array([[float(c) for c in chi]] * 2))
    assert fitness.tolist() == pytest.approx([float(exact.value)] * 2, abs=1e-12)
    # the float argmax is a vertex whose exact value is the optimum (up to float ties)
    assert float(_dot(problem.state_projection[int(state[0])], chi)) == pytest.approx(float(exact.value), abs=1e-12)
    np.testing.assert_array_equal(
        problem.float_core_outcomes[int(state[0])], [float(x) for x in problem.core_outcomes[int(state[0])]]
    )


@given(pomdps(max_states=4, max_observations=2))
def test_prediction_of_the_start_belief_is_the_psr_initial(model) -> None:
    psr = build_psr(model)
    problem = BeliefOffsetProblem.create(model, psr.core_tests, [((0, 0),)])
    assert problem.prediction(model.start) == psr.initial


def _two_states() -> BeliefOffsetProblem:
    # state 0 never sees o1, state 1 always; the validating tests are "a o1" and "a o0"
    model = from_arrays(
        "two", [[[1, 0], [0, 1]]], [[[1, 0], [0, 1]]], [F(1, 2), F(1, 2)], actions=["a"], observations=["o0", "o1"]
    )
    return BeliefOffsetProblem.create(model, ((((0, 0),)), ((0, 1),)), [((0, 1),), ((0, 0),)])


def test_hand_computed_offsets() -> None:
    problem = _two_states()
    assert problem.state_projection == ((F(0), F(1)), (F(1), F(0)))
    # product: w = (1/4, 1/3): state 1
    got = product_belief_offset(problem, (F(1, 3), F(1, 4)))
    assert got.belief == (F(0), F(1)) and got.value == F(1, 3) and got.prediction == (F(0), F(1))
    # paper (1 / dot): the least similar state, 0
    assert belief_offset(problem, (F(1, 3), F(1, 4)), "paper").belief == (F(1), F(0))
    # distance: the nearest point of the segment (0, 1)-(1, 0) to (1/3, 2/3) is itself: b = (2/3, 1/3)
    got = distance_belief_offset(problem, (F(1, 3), F(2, 3)))
    assert got.belief == (F(2, 3), F(1, 3)) and got.value == 0 and got.fitness == 1.0
    # to (1, 1): the segment's midpoint, squared distance 1/2
    got = distance_belief_offset(problem, (F(1), F(1)))
    assert got.belief == (F(1, 2), F(1, 2)) and got.value == F(1, 2)
    assert optimality_holds(problem, (F(1), F(1)), got)
    assert got.prediction == (F(1, 2), F(1, 2))


def test_arguments_are_checked() -> None:
    problem = _two_states()
    with pytest.raises(InvalidArgument, match="exact"):
        product_belief_offset(problem, (0.5, 0.5))  # type: ignore[arg-type]
    with pytest.raises(InvalidArgument, match="2 validating tests"):
        distance_belief_offset(problem, (F(1),))
    with pytest.raises(InvalidArgument, match="variant='cosine'"):
        belief_offset(problem, (F(1), F(0)), "cosine")
