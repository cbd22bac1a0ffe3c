"""The discounted L2 distance (psrverify.psr.l2distance) against independent computations: a
hand-derived closed form, brute-force summation word by word with a proven tail bound, the
exact equivalence decision, and the metric axioms, on random small rational POMDPs."""

from fractions import Fraction as F

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify.errors import PsrVerifyError
from psrverify.pomdp import POMDP, from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.equivalence import equivalent
from psrverify.psr.l2distance import brute_force_squared, l2_distance, parse_discount
from psrverify.pomdp.sparse import SparseRows
from psrverify.strategies import distributions



def coin(p, name="coin"):
    return from_arrays(name, [[[1]]], [[[p, 1 - p]]], [1], actions=["flip"], observations=["h", "t"])


def test_a_coin_pair_matches_the_closed_form_derived_by_hand():
    # One state: f(x) = p^#h (1-p)^#t, so G(p, q) = sum_k c^k (pq + (1-p)(1-q))^k = 1 / (1 - c s).
    def gram(p, q, c=F(1, 3)):
        return 1 / (1 - c * (p * q + (1 - p) * (1 - q)))

    p, q = F(1, 2), F(1, 5)
    expected = gram(p, p) - 2 * gram(p, q) + gram(q, q)
    got = l2_distance(coin(p), coin(q), discount=F(1, 3))
    assert got.exact and got.squared == expected
    assert got.by_length[0] == 0 and got.by_length[1] == F(1, 3) * (p - q) ** 2 * 2 / expected


@st.composite
def same_alphabet(draw: st.DrawFn, count: int) -> tuple[POMDP, ...]:
    """``count`` random rational POMDPs over one set of action and observation names (drawn
    by construction, not filtered: each its own states, T, O and start)."""
    n_a, n_o = draw(st.integers(1, 2)), draw(st.integers(1, 2))
    out = []
    for k in range(count):
        n_s = draw(st.integers(1, 3))
        dist = lambda n: distributions(n, max_denominator=6)  # noqa: E731
        out.append(POMDP(
            name=f"m{k}", states=tuple(f"s{i}" for i in range(n_s)), actions=tuple(f"a{i}" for i in range(n_a)),
            observations=tuple(f"o{i}" for i in range(n_o)),
            transition=tuple(SparseRows.from_dense([draw(dist(n_s)) for _ in range(n_s)]) for _ in range(n_a)),
            observation=tuple(SparseRows.from_dense([draw(dist(n_o)) for _ in range(n_s)]) for _ in range(n_a)),
            start=draw(dist(n_s)),
        ))
    return tuple(out)


pairs = same_alphabet(2)


@settings(max_examples=25, deadline=None)
@given(pairs, st.sampled_from([F(1, 2), F(2, 3), F(9, 10)]))
def test_closed_form_is_the_brute_force_sum_plus_a_tail_within_its_bound(ab, lam):
    a, b = ab
    d = l2_distance(a, b, discount=lam, lengths=4)
    k = 4
    partial = brute_force_squared(a, b, lam, k)
    assert 0 <= d.squared - partial <= 2 * lam ** (k + 1) / (1 - lam)
    # Each length's share is that length's brute-force sum, exactly.
    by_length = [brute_force_squared(a, b, lam, j) - (brute_force_squared(a, b, lam, j - 1) if j else 0) for j in range(k)]
    assert [s * d.squared for s in d.by_length] == by_length


@settings(max_examples=25, deadline=None)
@given(pairs)
def test_zero_exactly_when_equivalent_proves_equality_and_symmetric(ab):
    a, b = ab
    d, back = l2_distance(a, b), l2_distance(b, a)
    assert d.squared == back.squared
    assert (d.squared == 0) == equivalent(a, b).equivalent
    assert l2_distance(a, a).squared == 0
    # The PSR of a model is at distance 0 from it, from either side.
    assert l2_distance(build_psr(a), a).squared == 0 == l2_distance(b, build_psr(b)).squared


def _sqrt_le_sum(x, y, z):
    """sqrt(x) <= sqrt(y) + sqrt(z), exactly, for x, y, z >= 0."""
    gap = x - y - z
    return gap <= 0 or gap * gap <= 4 * y * z


@settings(max_examples=20, deadline=None)
@given(same_alphabet(3))
def test_the_triangle_inequality_holds_exactly(abc):
    a, b, c = abc
    ab, bc, ac = (l2_distance(x, y).squared for x, y in ((a, b), (b, c), (a, c)))
    assert _sqrt_le_sum(ac, ab, bc) and _sqrt_le_sum(ab, ac, bc) and _sqrt_le_sum(bc, ab, ac)


@settings(max_examples=15, deadline=None)
@given(pairs)
def test_the_float_path_is_within_its_proven_bound(ab):
    a, b = ab
    exact, floats = l2_distance(a, b), l2_distance(a, b, exact=False)
    assert not floats.exact and floats.error_bound is not None
    # value = sqrt(D^2 in float64): squaring it back costs a few ulps of D^2 beside the bound.
    assert abs(F(floats.value) ** 2 - exact.squared) <= F(floats.error_bound) + 4 * F(2) ** -52 * F(floats.value) ** 2


def test_a_planted_change_is_positive_and_states_permuted_are_zero():
    t = ((F(1, 2), F(1, 2)), (F(1, 4), F(3, 4)))
    o = ((F(1, 3), F(2, 3)), (F(1, 5), F(4, 5)))
    a = from_arrays("a", [t], [o], [F(1, 3), F(2, 3)], actions=["x"], observations=["u", "v"])
    swapped = from_arrays("s", [[t[1][::-1], t[0][::-1]]], [[o[1], o[0]]], [F(2, 3), F(1, 3)], actions=["x"],
                          observations=["u", "v"])
    planted = from_arrays("p", [t], [(o[0], (F(1, 5) + F(1, 100), F(4, 5) - F(1, 100)))], [F(1, 3), F(2, 3)],
                          actions=["x"], observations=["u", "v"])
    assert l2_distance(a, swapped).squared == 0
    assert l2_distance(a, planted).squared > 0


def test_models_over_other_names_and_bad_discounts_are_refused():
    other = from_arrays("o", [[[1]]], [[[F(1, 2), F(1, 2)]]], [1], actions=["flip"], observations=["heads", "tails"])
    with pytest.raises(PsrVerifyError, match="same actions and observations"):
        l2_distance(coin(F(1, 2)), other)
    for text in ("1", "0", "-1/2", "x", "1e400"):
        with pytest.raises(PsrVerifyError, match="0 < λ < 1"):
            parse_discount(text)
    assert parse_discount("0.95") == F(19, 20)
