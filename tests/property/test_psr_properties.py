"""Random rational POMDPs: the discovered PSR predicts exactly what the POMDP predicts."""

from fractions import Fraction

from hypothesis import given
from hypothesis import strategies as st

from psrverify.pomdp import POMDP
from psrverify.psr.build import build_psr
from psrverify.psr.discovery.closure import discover
from psrverify.strategies import histories_for, pomdps, steps_for


@given(st.data())
def test_psr_predictions_equal_pomdp_predictions(data):
    model = data.draw(pomdps())
    psr = build_psr(model)
    history = data.draw(histories_for(model, max_length=4))
    test = data.draw(steps_for(model, max_length=4))
    assert psr.predict(test, history) == model.probability(test, history)


@given(st.data())
def test_psr_update_tracks_the_pomdp_core_test_predictions(data):
    model = data.draw(pomdps())
    psr = build_psr(model)
    history = data.draw(histories_for(model, max_length=4))
    prediction = psr.prediction_after(history)
    assert prediction == tuple(model.probability(q, history) for q in psr.core_tests)


@given(st.data())
def test_predictions_are_probabilities(data):
    model = data.draw(pomdps())
    psr = build_psr(model)
    history = data.draw(histories_for(model))
    for a in range(model.n_actions):
        one_step = [psr.predict(((a, o),), history) for o in range(model.n_observations)]
        assert all(0 <= p <= 1 for p in one_step)
        assert sum(one_step) == 1
    test = data.draw(steps_for(model))
    assert 0 <= psr.predict(test, history) <= 1


@given(pomdps())
def test_rank_at_most_states(model):
    assert 1 <= discover(model).rank <= model.n_states


def _permuted(model: POMDP, perm: list[int]) -> POMDP:
    inv = {new: old for new, old in enumerate(perm)}
    n = model.n_states
    return POMDP(
        name="permuted",
        states=tuple(model.states[inv[i]] for i in range(n)),
        actions=model.actions,
        observations=model.observations,
        transition=tuple(tuple(tuple(t[inv[i]][inv[j]] for j in range(n)) for i in range(n)) for t in model.transition),
        observation=tuple(tuple(o[inv[i]] for i in range(n)) for o in model.observation),
        start=tuple(model.start[inv[i]] for i in range(n)),
    )


def _duplicated(model: POMDP, s: int) -> POMDP:
    """Split state s into two copies that share its dynamics and its incoming mass."""
    n = model.n_states
    half = Fraction(1, 2)

    transition = []
    for t in model.transition:
        rows = [list(t[i]) for i in range(n)]
        new_rows = []
        for r in rows:
            r = list(r)
            moved = r[s] * half
            r[s] -= moved
            new_rows.append(tuple(r) + (moved,))
        new_rows.append(new_rows[s])
        transition.append(tuple(new_rows))
    start = list(model.start)
    moved = start[s] * half
    start[s] -= moved
    return POMDP(
        name="duplicated",
        states=model.states + ("copy",),
        actions=model.actions,
        observations=model.observations,
        transition=tuple(transition),
        observation=tuple(o + (o[s],) for o in model.observation),
        start=tuple(start) + (moved,),
    )


@given(st.data())
def test_rank_unchanged_by_permuting_or_duplicating_states(data):
    model = data.draw(pomdps(max_states=3))
    rank = discover(model).rank
    perm = data.draw(st.permutations(range(model.n_states)))
    assert discover(_permuted(model, list(perm))).rank == rank
    s = data.draw(st.integers(0, model.n_states - 1))
    assert discover(_duplicated(model, s)).rank == rank


@given(st.data())
def test_the_table_checks_flint_predictions_equal_the_fraction_updates(data):
    from psrverify.checks.table import _pomdp_prediction, _psr_prediction

    model = data.draw(pomdps())
    psr = build_psr(model)
    history = data.draw(histories_for(model, max_length=4))
    test = data.draw(steps_for(model, max_length=3))
    assert _pomdp_prediction(model, test, history) == model.probability(test, history)
    assert _psr_prediction(psr, test, history) == psr.predict(test, history)
