"""The Wilson interval: hand-computed values, the ends at k = 0 and k = n, and its properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psrverify.errors import InvalidArgument
from psrverify.stats import Z_95, wilson_interval


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # by hand: z² = 3.8415, (p + z²/2n ∓ z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)
        (1, 10, 0.0179, 0.4042),
        (5, 10, 0.2366, 0.7634),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (20, 200, 0.0657, 0.1494),
    ],
)
def test_hand_computed(k: int, n: int, low: float, high: float) -> None:
    got = wilson_interval(k, n)
    assert got[0] == pytest.approx(low, abs=5e-5)
    assert got[1] == pytest.approx(high, abs=5e-5)


def test_ends_are_exact() -> None:
    assert wilson_interval(0, 7)[0] == 0.0
    assert wilson_interval(7, 7)[1] == 1.0
    # k = 0: the upper end is z²/n / (1 + z²/n) = z² / (n + z²)
    assert wilson_interval(0, 7)[1] == pytest.approx(Z_95**2 / (7 + Z_95**2), rel=1e-12)


def test_z_is_the_95_percent_quantile() -> None:
    assert 0.5 * math.erfc(-Z_95 / math.sqrt(2)) == pytest.approx(0.975, abs=1e-15)


def test_wider_with_larger_z() -> None:
    narrow, wide = wilson_interval(3, 20, z=1.0), wilson_interval(3, 20, z=3.0)
    assert wide[0] < narrow[0] < 3 / 20 < narrow[1] < wide[1]


@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_properties(kn: tuple[int, int]) -> None:
    k, n = kn
    low, high = wilson_interval(k, n)
    assert 0.0 <= low <= k / n <= high <= 1.0
    assert low < high
    mirror = wilson_interval(n - k, n)
    assert mirror[0] == pytest.approx(1.0 - high, abs=1e-12)
    assert mirror[1] == pytest.approx(1.0 - low, abs=1e-12)


@given(st.integers(2, 2000))
def test_shrinks_with_n(n: int) -> None:
    # the same rate 1/2 from more trials: a narrower interval
    a, b = wilson_interval(n // 2, 2 * (n // 2)), wilson_interval(n, 2 * n)
    assert b[1] - b[0] < a[1] - a[0]


@pytest.mark.parametrize(
    ("k", "n", "z", "word"),
    [(0, 0, Z_95, "n=0"), (3, 2, Z_95, "k=3"), (-1, 5, Z_95, "k=-1"), (1, 5, 0.0, "z=0.0"), (1.0, 5, Z_95, "k=1.0"), (True, 5, Z_95, "k=True")],
)
def test_refused(k: object, n: object, z: float, word: str) -> None:
    with pytest.raises(InvalidArgument, match=word):
        wilson_interval(k, n, z=z)  # type: ignore[arg-type]
