"""Public hypothesis strategies: random rational POMDPs, and tests/histories for them.

Needs hypothesis (``pip install "psrverify[test]"``); without it, importing this
module raises an ImportError that says so.

>>> from hypothesis import given
>>> @given(pomdps(max_states=3))
... def test(model): assert sum(model.start) == 1
"""

from __future__ import annotations

from fractions import Fraction

try:
    from hypothesis import strategies as st
except ImportError as exc:  # hypothesis is the test extra, not a dependency of the toolkit
    raise ImportError(
        'psrverify.strategies needs hypothesis, which psrverify installs only for testing: '
        'pip install "psrverify[test]"'
    ) from exc

from psrverify.errors import InvalidArgument
from psrverify.pomdp import POMDP, Encoded, SparseRows

__all__ = ["distributions", "pomdps", "steps_for", "histories_for"]


@st.composite
def distributions(draw: st.DrawFn, size: int, *, max_denominator: int = 20, sparse: bool = True) -> tuple[Fraction, ...]:
    """A probability vector of ``size`` exact fractions summing to exactly 1.

    Drawn as integer weights over a common denominator, so zero entries
    (``sparse``) and deterministic rows occur, as in real models.
    """
    if size < 1:
        raise InvalidArgument(f"size must be >= 1, got {size}")
    low = 0 if sparse else 1
    weights = draw(st.lists(st.integers(low, max_denominator), min_size=size, max_size=size))
    if sum(weights) == 0:
        weights[draw(st.integers(0, size - 1))] = 1
    total = sum(weights)
    return tuple(Fraction(w, total) for w in weights)


@st.composite
def pomdps(
    draw: st.DrawFn,
    *,
    min_states: int = 1,
    max_states: int = 4,
    max_actions: int = 2,
    max_observations: int = 3,
    max_denominator: int = 10,
) -> POMDP:
    """A random POMDP with exact rational T, O and start belief."""
    n_s = draw(st.integers(min_states, max_states))
    n_a = draw(st.integers(1, max_actions))
    n_o = draw(st.integers(1, max_observations))
    dist = lambda k: distributions(k, max_denominator=max_denominator)  # noqa: E731
    transition = tuple(tuple(draw(dist(n_s)) for _ in range(n_s)) for _ in range(n_a))
    observation = tuple(tuple(draw(dist(n_o)) for _ in range(n_s)) for _ in range(n_a))
    start = draw(dist(n_s))
    return POMDP(
        name="random",
        states=tuple(f"s{i}" for i in range(n_s)),
        actions=tuple(f"a{i}" for i in range(n_a)),
        observations=tuple(f"o{i}" for i in range(n_o)),
        transition=tuple(SparseRows.from_dense(m) for m in transition),
        observation=tuple(SparseRows.from_dense(m) for m in observation),
        start=start,
    )


@st.composite
def steps_for(draw: st.DrawFn, model: POMDP, *, max_length: int = 3) -> Encoded:
    """Any (action, observation) sequence of the model, of probability zero or not."""
    return tuple(
        draw(
            st.lists(
                st.tuples(st.integers(0, model.n_actions - 1), st.integers(0, model.n_observations - 1)),
                max_size=max_length,
            )
        )
    )


@st.composite
def histories_for(draw: st.DrawFn, model: POMDP, *, max_length: int = 3) -> Encoded:
    """A history of nonzero probability, grown one step at a time from the start."""
    length = draw(st.integers(0, max_length))
    history: Encoded = ()
    belief = model.start
    for _ in range(length):
        action = draw(st.integers(0, model.n_actions - 1))
        possible = [
            o for o in range(model.n_observations)
            if sum(model.advance(belief, ((action, o),))) > 0
        ]
        obs = draw(st.sampled_from(possible))
        history += ((action, obs),)
        belief = model.belief_update(belief, action, obs)
    return history
