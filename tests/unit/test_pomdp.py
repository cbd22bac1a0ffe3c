from fractions import Fraction as F

import numpy as np
import pytest

from psrverify.errors import ModelError
from psrverify.pomdp import from_arrays, simulate

HALF = F(1, 2)
UNIFORM = [[HALF, HALF], [HALF, HALF]]


def tiger():
    return from_arrays(
        "tiger",
        [[[1, 0], [0, 1]], UNIFORM, UNIFORM],
        [[[F("0.85"), F("0.15")], [F("0.15"), F("0.85")]], UNIFORM, UNIFORM],
        [HALF, HALF],
        states=["tiger-left", "tiger-right"],
        actions=["listen", "open-left", "open-right"],
        observations=["tiger-left", "tiger-right"],
    )


def test_tiger_by_hand():
    model = tiger()
    listen_left = model.encode((("listen", "tiger-left"),))
    assert model.probability(listen_left) == F(1, 2)
    expected = (F("0.85") ** 2 / 2 + F("0.15") ** 2 / 2) / F(1, 2)
    assert model.probability(listen_left, listen_left) == expected == F(149, 200)
    assert model.belief_after(listen_left) == (F("0.85"), F("0.15"))
    assert model.history_probability(listen_left * 2) == F(1, 2) * expected


def test_zero_probability_history_is_an_error():
    model = from_arrays("det", [[[1, 0], [0, 1]]], [[[1, 0], [0, 1]]], [1, 0])
    impossible = ((0, 1),)
    assert model.history_probability(impossible) == 0
    with pytest.raises(ModelError, match="probability 0"):
        model.probability(((0, 0),), impossible)


@pytest.mark.parametrize(
    ("transition", "start", "message"),
    [
        ([[[F(1, 3), F(1, 3)], [0, 1]]], [1, 0], "T\\[a0\\] row 's0' sums to 2/3"),
        ([[[F(3, 2), F(-1, 2)], [0, 1]]], [1, 0], "negative probability -1/2"),
        ([[[1, 0], [0, 1]]], [F(999999, 1000000), 0], "start belief sums to 999999/1000000"),
    ],
)
def test_rows_must_sum_to_exactly_one(transition, start, message):
    with pytest.raises(ModelError, match=message):
        from_arrays("bad", transition, [[[1], [1]]], start)


def test_unknown_names_suggest():
    with pytest.raises(ModelError, match="did you mean 'listen'"):
        tiger().encode((("lisen", "tiger-left"),))


def test_encode_accepts_indices_and_describe_falls_back_to_pairs():
    model = tiger()
    assert model.encode((("0", "1"),)) == ((0, 1),)
    assert model.describe(((0, 1),)) == "listen:tiger-right"


def test_outcome_vector_matches_probability():
    model = tiger()
    test = model.encode((("listen", "tiger-left"), ("listen", "tiger-left")))
    u = model.outcome_vector(test)
    assert sum(b * x for b, x in zip(model.start, u)) == model.probability(test)


def test_float_mirror_and_simulator_are_seeded():
    model = tiger()
    assert model.to_float().probability(((0, 0),)) == pytest.approx(0.5)
    a = simulate(model, 20, np.random.default_rng(7))
    b = simulate(model, 20, np.random.default_rng(7))
    assert a == b
    assert len(a.steps) == 20 and len(a.states) == 21


def test_numpy_accessors_have_the_documented_shapes_and_values():
    model = tiger()
    t, o = model.T, model.O
    assert t.shape == (3, 2, 2) and o.shape == (3, 2, 2)
    assert t.dtype == o.dtype == np.float64
    assert t[0].tolist() == [[1.0, 0.0], [0.0, 1.0]]
    assert o[0, 0].tolist() == [0.85, 0.15]  # P(o | listen, s' = tiger-left)
    assert np.allclose(t.sum(axis=2), 1) and np.allclose(o.sum(axis=2), 1)
    t[0, 0, 0] = 5.0  # a copy: the model is not changed
    assert model.T[0, 0, 0] == 1.0


def test_expected_reward_sums_over_next_states_and_observations():
    # tiger: listening costs 1; opening the tiger's door costs 100, the other door pays 10
    rewards = {(0, s, s2, o): F(-1) for s in range(2) for s2 in range(2) for o in range(2)}
    for s2 in range(2):
        for o in range(2):
            rewards[(1, 0, s2, o)] = F(-100)  # open-left with the tiger left
            rewards[(1, 1, s2, o)] = F(10)
            rewards[(2, 0, s2, o)] = F(10)
            rewards[(2, 1, s2, o)] = F(-100)
    base = tiger()
    model = from_arrays(
        "tiger", base.transition, base.observation, base.start,
        states=base.states, actions=base.actions, observations=base.observations,
        rewards=tuple(sorted(rewards.items())),
    )
    assert model.exact_R == ((F(-1), F(-1)), (F(-100), F(10)), (F(10), F(-100)))
    assert model.R.tolist() == [[-1.0, -1.0], [-100.0, 10.0], [10.0, -100.0]]
    assert tiger().R.tolist() == [[0.0, 0.0]] * 3  # no rewards given: 0


def test_expected_reward_weighs_each_transition():
    # one action, from s0 to s0 or s1 with 1/4, 3/4; reward 8 only on reaching s1 and seeing o1 (prob 1/2)
    model = from_arrays(
        "w", [[[F(1, 4), F(3, 4)], [0, 1]]], [[[1, 0], [HALF, HALF]]], [1, 0],
        rewards=(((0, 0, 1, 1), F(8)),),
    )
    assert model.exact_R == ((F(3), F(0)),)


def test_fingerprint_is_exact_and_ignores_names_that_change_no_probability():
    a, b = tiger(), tiger()
    assert a.fingerprint() == b.fingerprint()
    assert len(a.fingerprint()) == 64 and int(a.fingerprint(), 16) >= 0
    renamed = from_arrays(
        "another name", a.transition, a.observation, a.start,
        states=a.states, actions=a.actions, observations=a.observations, origin="elsewhere",
    )
    assert renamed.fingerprint() == a.fingerprint()
    eps = F(1, 10**40)  # invisible to float64, not to the fingerprint
    changed = from_arrays(
        "tiger", [[[1, 0], [0, 1]], UNIFORM, UNIFORM],
        [[[F("0.85") + eps, F("0.15") - eps], [F("0.15"), F("0.85")]], UNIFORM, UNIFORM],
        [HALF, HALF],
        states=a.states, actions=a.actions, observations=a.observations,
    )
    assert changed.fingerprint() != a.fingerprint()
    swapped = from_arrays(
        "tiger", a.transition, a.observation, a.start,
        states=a.states, actions=a.actions, observations=("tiger-right", "tiger-left"),
    )
    assert swapped.fingerprint() != a.fingerprint()
