"""Writing a model as .POMDP text and reading it back gives the same model, exactly."""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

from hypothesis import given
from hypothesis import strategies as st

from psrverify.cassandra import dumps, loads
from psrverify.pomdp import POMDP
from psrverify.rewards import Rewards
from psrverify.strategies import distributions, pomdps

# Names Cassandra's lexer cannot take as they are: keywords, digits first, signs, spaces,
# colons, '#', non-ASCII, empty, or an index that is not its own position.
AWKWARD = ["T", "O", "R", "OO", "uniform", "reset", "start", "2-1", "2+10", "0-1", "a b", "x:y", "#c", "é", "", "1"]
names = st.one_of(
    st.sampled_from(AWKWARD),
    st.from_regex(r"[A-Za-z][A-Za-z0-9_-]{0,5}", fullmatch=True),
    st.text(max_size=4),
)
exact_values = st.one_of(
    st.fractions(min_value=-1000, max_value=1000, max_denominator=12),
    st.decimals(min_value=-1000, max_value=1000, places=3, allow_nan=False).map(Fraction),
)


def name_set(size: int) -> st.SearchStrategy[tuple[str, ...] | None]:
    """None keeps the strategy's own names; else indices as names, or any distinct names."""
    return st.one_of(
        st.none(),
        st.just(tuple(str(i) for i in range(size))),
        st.lists(names, min_size=size, max_size=size, unique=True).map(tuple),
    )


@st.composite
def exportable_models(draw: st.DrawFn) -> POMDP:
    """Random models with everything the format carries: names, OO overrides, rewards,
    discount and values; probabilities are fractions such as 3/7 as well as decimals."""
    model = draw(pomdps(max_states=4, max_actions=3, max_observations=3))
    n_s, n_a, n_o = model.n_states, model.n_actions, model.n_observations
    changes: dict[str, object] = {}
    for field, size in (("states", n_s), ("actions", n_a), ("observations", n_o)):
        chosen = draw(name_set(size))
        if chosen is not None:
            changes[field] = chosen
    keys = st.tuples(st.integers(0, n_a - 1), st.integers(0, n_s - 1), st.integers(0, n_s - 1))
    overrides = draw(st.dictionaries(keys, distributions(n_o, max_denominator=8), max_size=3))
    reward_keys = st.tuples(
        st.integers(0, n_a - 1), st.integers(0, n_s - 1), st.integers(0, n_s - 1), st.integers(0, n_o - 1)
    )
    rewards = draw(st.dictionaries(reward_keys, exact_values, max_size=8))
    if draw(st.booleans()):  # a value shared by a whole range, as wildcard lines produce
        value = draw(exact_values)
        a = draw(st.integers(0, n_a - 1))
        rewards.update({(a, s, s2, o): value for s in range(n_s) for s2 in range(n_s) for o in range(n_o)})
    return replace(
        model,
        observation_overrides=tuple(sorted(overrides.items())),
        rewards=Rewards.from_entries(rewards),
        discount=draw(st.one_of(st.none(), st.fractions(min_value=0, max_value=1, max_denominator=100))),
        values=draw(st.sampled_from(["reward", "cost"])),
        **changes,  # type: ignore[arg-type]
    )


def without_header(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith("# "))


@given(exportable_models())
def test_write_then_read_is_exact(model: POMDP) -> None:
    text = dumps(model, keep_extensions=True)
    back = loads(text, name=model.name)
    assert back.name == model.name
    assert back.states == model.states
    assert back.actions == model.actions
    assert back.observations == model.observations
    assert back.transition == model.transition
    assert back.observation == model.observation
    assert back.start == model.start
    assert dict(back.observation_overrides) == dict(model.observation_overrides)
    sizes = (model.n_actions, model.n_states, model.n_observations)
    assert back.rewards.entries(*sizes) == model.rewards.entries(*sizes)
    assert back.discount == model.discount
    assert back.values == model.values
    assert all(isinstance(v, Fraction) for m in back.transition for row in m for v in row)
    assert without_header(dumps(back, keep_extensions=True)) == without_header(text)  # writing is stable


@given(exportable_models(), st.data())
def test_read_model_predicts_what_the_written_one_did(model: POMDP, data: st.DataObject) -> None:
    back = loads(dumps(model, keep_extensions=True))
    steps = data.draw(
        st.lists(st.tuples(st.integers(0, model.n_actions - 1), st.integers(0, model.n_observations - 1)), max_size=3)
    )
    assert back.history_probability(tuple(steps)) == model.history_probability(tuple(steps))
