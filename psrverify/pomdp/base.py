"""The type aliases the modules of :mod:`psrverify.pomdp` share."""

from __future__ import annotations

from fractions import Fraction

__all__ = ["Vector", "Matrix", "Pairs", "Encoded"]

Vector = tuple[Fraction, ...]
Matrix = tuple[Vector, ...]
#: One sparse row: its nonzero ``(column, value)`` pairs, columns increasing.
Pairs = tuple[tuple[int, Fraction], ...]
#: A test or history as (action index, observation index) pairs of one model.
Encoded = tuple[tuple[int, int], ...]
