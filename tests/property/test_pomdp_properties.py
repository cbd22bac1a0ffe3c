"""Random rational POMDPs: the exact filter obeys probability's laws; the simulator agrees."""

import math
from collections import Counter
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify.pomdp import simulate
from psrverify.strategies import histories_for, pomdps, steps_for


@given(st.data())
def test_beliefs_sum_to_one_and_one_step_predictions_sum_to_one(data):
    model = data.draw(pomdps())
    history = data.draw(histories_for(model))
    belief = model.belief_after(history)
    assert sum(belief) == 1 and min(belief) >= 0
    for a in range(model.n_actions):
        assert sum(model.probability(((a, o),), history) for o in range(model.n_observations)) == 1


@given(st.data())
def test_chain_rule(data):
    model = data.draw(pomdps())
    history = data.draw(histories_for(model))
    t1 = data.draw(steps_for(model, max_length=2))
    t2 = data.draw(steps_for(model, max_length=2))
    joint = model.probability(t1 + t2, history)
    first = model.probability(t1, history)
    if first == 0:
        assert joint == 0
    else:
        assert joint == first * model.probability(t2, history + t1)


@settings(max_examples=10)
@given(pomdps(max_states=3, max_observations=2), st.integers(0, 2**32 - 1))
def test_simulator_frequencies_match_exact_probabilities(model, seed):
    # Hoeffding: each frequency of n samples is within eps of its probability
    # except with probability 2 exp(-2 n eps^2); over k outcomes, union bound.
    n, delta = 3000, 1e-6
    rng = np.random.default_rng(seed)
    outcomes = Counter(simulate(model, 2, rng, policy=lambda h, r: 0).steps for _ in range(n))
    k = (model.n_observations) ** 2
    eps = math.sqrt(math.log(2 * k / delta) / (2 * n))
    for o1 in range(model.n_observations):
        for o2 in range(model.n_observations):
            test = ((0, o1), (0, o2))
            exact = model.probability(test)
            assert abs(outcomes[test] / n - float(exact)) <= eps
            if exact == 0:
                assert outcomes[test] == 0


@given(pomdps())
def test_step_matrices_are_joint_distributions(model):
    for a in range(model.n_actions):
        for s in range(model.n_states):
            total = sum(model.step_matrices[a][o][s][s2] for o in range(model.n_observations) for s2 in range(model.n_states))
            assert total == Fraction(1)
