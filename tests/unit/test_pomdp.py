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
