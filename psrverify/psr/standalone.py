"""The checks a PSR gets on its own, with no POMDP to compare with: on every test of up to
``length`` steps from the start, its prediction is in [0, 1], and for every such test ``t``
(and the empty one) and every action ``a``, the observations' predictions add up to the test's
own, ``sum_o P(t a o) = P(t)`` (with ``P(ε) = 1``). An exact PSR is checked exactly (python-flint
rationals, every test of a length in one product per letter); a float PSR in float64, with the
largest violation stated (its rounding makes exact equalities meaningless, so "valid" there means
within :data:`FLOAT_TOLERANCE`). The first failure is the shortest test that shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import flint
import numpy as np

from psrverify.errors import LimitExceeded
from psrverify.psr.model import FloatPSR, LinearPSR
from psrverify.validation import check_int

__all__ = ["FLOAT_TOLERANCE", "MAX_TESTS", "word_of", "StandaloneCheck", "check_standalone"]

#: A float PSR's prediction may leave [0, 1], or its observations' sum miss, by this much.
FLOAT_TOLERANCE = 1e-9
#: Most tests of all lengths enumerated.
MAX_TESTS = 400_000


@dataclass(frozen=True)
class StandaloneCheck:
    """``tests`` enumerated up to ``length`` steps; ``first_invalid``: the shortest test whose
    prediction leaves [0, 1] (letters ``a·|O| + o``), ``first_unbalanced``: the shortest
    (test, action) whose observations' predictions do not add up to the test's; the extreme
    predictions and the largest ``|sum_o P(t a o) - P(t)|`` (0 exactly, for an exact PSR)."""

    exact: bool
    length: int
    tests: int
    min_prediction: float
    max_prediction: float
    max_gap: float
    first_invalid: tuple[int, ...] | None
    first_unbalanced: tuple[tuple[int, ...], int] | None

    @property
    def passed(self) -> bool:
        return self.first_invalid is None and self.first_unbalanced is None


def word_of(index: int, length: int, letters: int) -> tuple[int, ...]:
    """The word of ``length`` letters numbered ``index`` in enumeration order (first letter most significant)."""
    out = []
    for _ in range(length):
        index, letter = divmod(index, letters)
        out.append(letter)
    return tuple(reversed(out))


def _count(letters: int, length: int) -> int:
    return sum(letters**k for k in range(1, length + 1))


def _integer_letters(psr: LinearPSR) -> tuple[list[flint.fmpz_mat], flint.fmpz_mat, int]:
    """Every letter's ``M_σ`` numerators and the ``m_σ`` columns (r x letters), over one common
    denominator ``L`` (the lcm of the letters')."""
    r = psr.rank
    forms = psr.integer_letters  # [[M, m], [0, 0]] per letter, each over its own denominator
    lcm = 1
    for _, d in forms:
        lcm = lcm * int(d) // math.gcd(lcm, int(d))
    steps, columns = [], []
    for numerators, d in forms:
        scale = lcm // int(d)
        table = numerators.table()
        steps.append(flint.fmpz_mat([[int(table[i][j]) * scale for j in range(r)] for i in range(r)]))
        columns.append([int(table[i][r]) * scale for i in range(r)])
    m = flint.fmpz_mat([[columns[l][i] for l in range(len(forms))] for i in range(r)])
    return steps, m, lcm


def _exact(psr: LinearPSR, length: int) -> StandaloneCheck:
    """Integers only: the states of the words of length k are ``S_k / den_k`` (python-flint
    ``fmpz_mat``, rows in letter-major order: row ``σ N + w`` is word ``w`` then ``σ``)."""
    n_a, n_o = len(psr.actions), len(psr.observations)
    letters = n_a * n_o
    steps, m, lcm = _integer_letters(psr)
    den = math.lcm(*(x.denominator for x in psr.initial))
    states = flint.fmpz_mat([[x.numerator * (den // x.denominator) for x in psr.initial]])
    words: list[tuple[int, ...]] = [()]
    previous = [den]  # P(ε) = 1: den over den
    lo, hi, gap = Fraction(1), Fraction(0), Fraction(0)
    invalid: tuple[int, ...] | None = None
    unbalanced: tuple[tuple[int, ...], int] | None = None
    tests = 0
    for k in range(1, length + 1):
        scale = den * lcm  # the predictions' denominator at this length
        nums = [[int(x) for x in row] for row in (states * m).table()]
        tests += len(nums) * letters
        for w, row in enumerate(nums):
            if invalid is None:
                bad = next((sigma for sigma, x in enumerate(row) if not 0 <= x <= scale), None)
                invalid = None if bad is None else words[w] + (bad,)
            for a in range(n_a):
                diff = abs(sum(row[a * n_o : (a + 1) * n_o]) - previous[w] * lcm)
                if diff:
                    gap = max(gap, Fraction(diff, scale))
                    unbalanced = unbalanced if unbalanced is not None else (words[w], a)
        flat = [x for row in nums for x in row]
        lo, hi = min(lo, Fraction(min(flat), scale)), max(hi, Fraction(max(flat), scale))
        if k < length:
            blocks = [(states * step).table() for step in steps]
            states = flint.fmpz_mat([row for block in blocks for row in block])
            previous = [nums[w][sigma] for sigma in range(letters) for w in range(len(words))]
            words = [words[w] + (sigma,) for sigma in range(letters) for w in range(len(words))]
            den = scale
    return StandaloneCheck(True, length, tests, float(lo), float(hi), float(gap), invalid, unbalanced)


def _float(psr: FloatPSR, length: int) -> StandaloneCheck:
    n_a, n_o, r = psr.n_actions, psr.n_observations, psr.rank
    letters = n_a * n_o
    M, m = psr.M.reshape(letters, r, r), psr.m.reshape(letters, r)
    states = psr.initial[None, :]
    previous = np.ones(1)
    lo, hi, gap, invalid, unbalanced, tests = 1.0, 0.0, 0.0, None, None, 0
    for k in range(1, length + 1):
        preds = states @ m.T  # [words, letters]
        flat = preds.reshape(-1)
        tests += flat.size
        lo, hi = min(lo, float(flat.min())), max(hi, float(flat.max()))
        gaps = np.abs(preds.reshape(-1, n_a, n_o).sum(axis=2) - previous[:, None])
        gap = max(gap, float(gaps.max()))
        if invalid is None:
            bad = np.flatnonzero((flat < -FLOAT_TOLERANCE) | (flat > 1 + FLOAT_TOLERANCE))
            invalid = word_of(int(bad[0]), k, letters) if bad.size else None
        if unbalanced is None:
            w = np.argwhere(gaps > FLOAT_TOLERANCE)
            unbalanced = (word_of(int(w[0][0]), k - 1, letters), int(w[0][1])) if w.size else None
        previous = flat
        if k < length:
            states = np.einsum("wr,lrs->wls", states, M).reshape(-1, r)
    return StandaloneCheck(False, length, tests, lo, hi, gap, invalid, unbalanced)


def check_standalone(psr: LinearPSR | FloatPSR, *, length: int = 3) -> StandaloneCheck:
    """The module docstring's checks on every test of up to ``length`` steps (refused past
    :data:`MAX_TESTS` tests: lower ``length``)."""
    check_int("length", length, min_value=1)
    letters = len(psr.actions) * len(psr.observations) if isinstance(psr, LinearPSR) else psr.n_actions * psr.n_observations
    if _count(letters, length) > MAX_TESTS:
        raise LimitExceeded(
            f"checking a PSR alone on tests of up to {length} steps enumerates {_count(letters, length):,} tests "
            f"({letters} letters), more than {MAX_TESTS:,}: ask for a shorter length",
            where="--length",
        )
    return _exact(psr, length) if isinstance(psr, LinearPSR) else _float(psr, length)
