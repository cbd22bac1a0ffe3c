"""An exact, bounded distance between two linear PSRs over the same names.

``d_k(A, B) = max over tests t of length 1..k of |P_A(t | ε) - P_B(t | ε)|``: the largest
difference of the two models' predictions of a test from their start, over every test of
at most ``k`` (action, observation) pairs, letters matched by *name* (relabel A first,
:func:`psrverify.psr.mapping.relabel`, to compare under a mapping).  It is 0 for
equivalent models (and for some that differ only beyond length ``k``), at most 1, and
symmetric.  (Issue 19 will add a full distance; this one is the bounded stand-in that
choosing a mapping needs.)

The tests are enumerated as a tree, each child extending its parent by one letter with
Eq. (2) carried forward: ``u_t = P(Q|ε) M_{a1o1} ... M_{ajoj}`` and
``P(t a o | ε) = u_t · m_ao``; a test both models give probability 0 is not extended
(every extension is 0 too).  More than ``max_tests`` tests is refused.

>>> from fractions import Fraction as F
>>> from psrverify.pomdp import from_arrays
>>> from psrverify.psr.build import build_psr
>>> def coin(p):
...     return build_psr(from_arrays("coin", [[[1]]], [[[p, 1 - p]]], [1], actions=["flip"],
...                                  observations=["h", "t"]))
>>> psr_distance(coin(F(1, 2)), coin(F(1, 3)), length=1).distance   # |1/2 - 1/3| at "h"
Fraction(1, 6)
>>> psr_distance(coin(F(1, 2)), coin(F(1, 3)), length=2).distance   # |1/4 - 4/9| at "t t"
Fraction(7, 36)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

from psrverify.errors import LimitExceeded, PsrVerifyError
from psrverify.notation import Steps
from psrverify.psr.model import LinearPSR, dot, vec_mat
from psrverify.validation import check_int

__all__ = ["DEFAULT_LENGTH", "MAX_TESTS", "Distance", "psr_distance"]

#: The default longest test of :func:`psr_distance`.
DEFAULT_LENGTH = 3
#: The most tests :func:`psr_distance` enumerates before it refuses.
MAX_TESTS = 200_000

Vector = tuple[Fraction, ...]


@dataclass(frozen=True)
class Distance:
    """``distance`` = d_k(A, B) (module docstring) with ``k = length``; ``test`` is the first
    test (in enumeration order: shorter first, then by B's letter order) where it is reached
    (by names, empty when both models agree on every test), ``tests`` the tests compared."""

    distance: Fraction
    length: int
    test: Steps
    tests: int


def _letters(a: LinearPSR, b: LinearPSR) -> list[tuple[str, str, int, int, int, int]]:
    """Every letter in B's order, with its indices in A and in B."""
    if sorted(a.actions) != sorted(b.actions) or sorted(a.observations) != sorted(b.observations):
        raise PsrVerifyError(
            f"a distance needs the same action and observation names: {a.name!r} has "
            f"({', '.join(a.actions)} / {', '.join(a.observations)}), {b.name!r} "
            f"({', '.join(b.actions)} / {', '.join(b.observations)}); relabel one model first"
        )
    return [
        (x, y, a.actions.index(x), a.observations.index(y), i, j)
        for i, x in enumerate(b.actions)
        for j, y in enumerate(b.observations)
    ]


def psr_distance(a: LinearPSR, b: LinearPSR, *, length: int = DEFAULT_LENGTH, max_tests: int = MAX_TESTS) -> Distance:
    """d_k(A, B) exactly (module docstring), ``k = length``; more than ``max_tests`` tests
    is a :class:`~psrverify.errors.LimitExceeded`."""
    check_int("length", length, min_value=1)
    check_int("max_tests", max_tests, min_value=1)
    letters = _letters(a, b)
    level: list[tuple[Steps, Vector, Vector]] = [((), tuple(a.initial), tuple(b.initial))]
    best, tests = Fraction(0), 0
    where: Steps = ()
    for depth in range(length):
        last = depth == length - 1
        nxt: list[tuple[Steps, Vector, Vector]] = []
        for test, ua, ub in level:
            for x, y, ia, oa, ib, ob in letters:
                tests += 1
                if tests > max_tests:
                    raise LimitExceeded(
                        f"the distance of {a.name!r} and {b.name!r} up to length {length} needs more than "
                        f"{max_tests} tests; use a shorter length"
                    )
                pa, pb = dot(ua, a.m[ia][oa]), dot(ub, b.m[ib][ob])
                if pa == 0 and pb == 0:
                    continue
                longer = (*test, (x, y))
                if abs(pa - pb) > best:
                    best, where = abs(pa - pb), longer
                if not last:
                    nxt.append((longer, vec_mat(ua, a.M[ia][oa]), vec_mat(ub, b.M[ib][ob])))
        level = nxt
    return Distance(distance=best, length=length, test=where, tests=tests)
