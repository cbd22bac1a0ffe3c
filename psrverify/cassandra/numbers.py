"""How the writer prints exact numbers: exact decimals, ``p/q``, or rounded rows that still sum to 1.

pomdp-solve's parser (``parser.y``: ``#define EPSILON 0.00001 /* tolerance for
sum of probs == 1 */``) and SARSOP's, which derives from it, accept a row whose
float sum is within 1e-5 of 1.  psrverify does better than that: a rounded row
is printed so that its *decimal* sum is exactly 1 (the rounding excess is taken
from the largest entries, never below 0), and by default with
``6 + digits(n)`` places for rows of ``n`` entries, so that every entry is
within ``0.5e-(6 + digits(n))`` of the exact value and even the unadjusted
rounded row would miss 1 by less than 5e-7, twenty times inside that tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

__all__ = ["is_terminating", "decimal_text", "Numbers", "default_places"]

_ZERO = Fraction(0)


def is_terminating(x: Fraction) -> bool:
    """Whether ``x`` has a finite decimal expansion (its denominator is 2^i 5^j)."""
    d = x.denominator
    while d % 2 == 0:
        d //= 2
    while d % 5 == 0:
        d //= 5
    return d == 1


def decimal_text(x: Fraction) -> str:
    """The exact decimal of a terminating ``x``: ``0.95``, ``-100``, ``0.125``."""
    if x.denominator == 1:
        return str(x.numerator)
    places = 0
    while (x * 10**places).denominator != 1:
        places += 1
    scaled = x.numerator * 10**places // x.denominator
    digits = str(abs(scaled)).rjust(places + 1, "0")
    return f"{'-' if scaled < 0 else ''}{digits[:-places]}.{digits[-places:]}"


def default_places(longest_row: int) -> int:
    """Places used when a value has no finite decimal and none were asked for (see module doc)."""
    return 6 + len(str(max(1, longest_row)))


def _rounded(x: Fraction, places: int) -> Fraction:
    return Fraction(round(x * 10**places), 10**places)


class Numbers:
    """Formats one file's numbers and counts what was not written exactly.

    ``fractions=True`` (psrverify's exact dialect) writes ``p/q`` for values without a
    finite decimal; otherwise they are rounded to ``places``.  ``forced`` rounds every
    value to ``places`` (``--decimals N``).
    """

    def __init__(self, *, places: int, forced: bool, fractions: bool) -> None:
        self.places, self.forced, self.fractions = places, forced, fractions
        self.written_fractions = 0
        self.rounded = 0
        self.zeroed = 0

    def exact_ok(self, x: Fraction) -> bool:
        """Whether ``x`` is written exactly (no rounding)."""
        if self.forced:
            return _rounded(x, self.places) == x
        return is_terminating(x) or self.fractions

    def scalar(self, x: Fraction) -> str:
        """A discount or a reward."""
        if self.exact_ok(x):
            return self._exact(x)
        self.rounded += 1
        return decimal_text(_rounded(x, self.places))

    def row(self, row: Sequence[Fraction]) -> list[str]:
        """A probability row: exact where possible, else rounded so that it sums to exactly 1."""
        if all(self.exact_ok(v) for v in row):
            return [self._exact(v) for v in row]
        self.rounded += 1
        fixed = fix_row(row, self.places)
        self.zeroed += sum(1 for v, w in zip(row, fixed) if v and not w)
        return [decimal_text(v) for v in fixed]

    def _exact(self, x: Fraction) -> str:
        if is_terminating(x):
            return decimal_text(x)
        self.written_fractions += 1
        return f"{x.numerator}/{x.denominator}"


def fix_row(row: Sequence[Fraction], places: int) -> list[Fraction]:
    """Round each entry to ``places`` and move the excess onto the largest entries so that
    the rounded row sums to exactly 1 with no negative entry (``row`` sums to 1)."""
    out = [_rounded(v, places) for v in row]
    excess = sum(out, _ZERO) - 1
    for i in sorted(range(len(out)), key=lambda j: (-out[j], j)):
        if excess == 0:
            break
        take = min(excess, out[i]) if excess > 0 else excess
        out[i] -= take
        excess -= take
    return out
