"""Argument checks in the style of Hypothesis' ``internal/validation.py``: the one place
that says what counts as an integer, a number or an exact number.

Each ``check_*`` helper checks one argument, returns it in its plain type (``int``,
``float``, ``Fraction``) and raises :class:`~psrverify.errors.InvalidArgument` with a
message naming the argument, the value given and what was expected.  A numpy integer is
an integer, a bool is not.  The ``is_*`` predicates answer the same questions for a
caller that raises its own error (a spec or file error naming the line it came from):

>>> check_int("tilings", 8, min_value=1)
8
>>> check_int("tilings", 0, min_value=1)
Traceback (most recent call last):
...
psrverify.errors.InvalidArgument: tilings=0 must be at least 1
>>> check_float("alpha", 0.0, min_value=0, max_value=1, exclude_min=True)
Traceback (most recent call last):
...
psrverify.errors.InvalidArgument: alpha=0.0 must be greater than 0 (in (0, 1])
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection
from fractions import Fraction
from typing import TypeGuard

from psrverify.errors import InvalidArgument, did_you_mean

__all__ = [
    "shown",
    "SEED_BOUND",
    "check_bool",
    "check_int",
    "check_float",
    "check_fraction",
    "check_one_of",
    "check_seed",
    "check_type",
    "is_integer",
    "is_number",
    "is_exact",
]

#: Seeds are 63-bit non-negative integers (numpy's SeedSequence takes any
#: non-negative int; the bound keeps them portable to JSON and to other tools).
SEED_BOUND = 2**63


def is_integer(value: object) -> TypeGuard[int]:
    """An ``int`` or a numpy integer, not a ``bool`` (typed ``int``: a numpy integer acts as one)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value: object) -> TypeGuard[int | float | Fraction]:
    """A real number (int, float, ``Fraction``, numpy scalar), not a ``bool``."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_exact(value: object) -> TypeGuard[int | Fraction]:
    """An exact number: an integer (as :func:`is_integer`) or a ``Fraction``, never a float."""
    return is_integer(value) or isinstance(value, Fraction)


def shown(value: object) -> str:
    """``repr(value)`` for a message, cut to about 60 characters (a value read from a file may be huge)."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:40]}...{text[-8:]} ({len(text)} characters)"


def check_type(name: str, value: object, types: type | tuple[type, ...], expected: str) -> None:
    """``value`` is an instance of ``types`` (``expected`` says so in words)."""
    if not isinstance(value, types):
        raise InvalidArgument(f"{name}={shown(value)} must be {expected}, got {type(value).__name__}")


def check_bool(name: str, value: object) -> bool:
    """``value`` is ``True`` or ``False``."""
    if not isinstance(value, bool):
        raise InvalidArgument(f"{name}={shown(value)} must be True or False, got {type(value).__name__}")
    return value


def _interval(min_value: object, max_value: object, exclude_min: bool, exclude_max: bool) -> str:
    low = "(-inf" if min_value is None else ("(" if exclude_min else "[") + str(min_value)
    high = "inf)" if max_value is None else str(max_value) + (")" if exclude_max else "]")
    return f"{low}, {high}"


_Bound = int | float | Fraction


def _check_bounds(
    name: str,
    value: _Bound,
    min_value: _Bound | None,
    max_value: _Bound | None,
    exclude_min: bool,
    exclude_max: bool,
) -> None:
    both = min_value is not None and max_value is not None
    interval = f" (in {_interval(min_value, max_value, exclude_min, exclude_max)})" if both else ""
    if min_value is not None:
        if exclude_min and not value > min_value:
            raise InvalidArgument(f"{name}={shown(value)} must be greater than {min_value}{interval}")
        if not exclude_min and not value >= min_value:
            raise InvalidArgument(f"{name}={shown(value)} must be at least {min_value}{interval}")
    if max_value is not None:
        if exclude_max and not value < max_value:
            raise InvalidArgument(f"{name}={shown(value)} must be less than {max_value}{interval}")
        if not exclude_max and not value <= max_value:
            raise InvalidArgument(f"{name}={shown(value)} must be at most {max_value}{interval}")


def check_int(name: str, value: object, *, min_value: int | None = None, max_value: int | None = None) -> int:
    """``value`` is an integer (not a bool; a numpy integer is one) in ``[min_value, max_value]``;
    returns it as an ``int``."""
    if not is_integer(value):
        raise InvalidArgument(f"{name}={shown(value)} must be an integer, got {type(value).__name__}")
    _check_bounds(name, int(value), min_value, max_value, False, False)
    return int(value)


def check_seed(name: str, value: object) -> int:
    """``value`` is a seed: an integer in ``[0, SEED_BOUND)``; returns it as an ``int``."""
    seed = check_int(name, value, min_value=0)
    if seed >= SEED_BOUND:
        raise InvalidArgument(f"{name}={shown(value)} must be below 2**63 (in [0, 2**63))")
    return seed


def check_float(
    name: str,
    value: object,
    *,
    min_value: float | int | Fraction | None = None,
    max_value: float | int | Fraction | None = None,
    exclude_min: bool = False,
    exclude_max: bool = False,
) -> float:
    """``value`` is a finite float or int (not a bool, not a ``Fraction``) within the bounds;
    returns it as a ``float``.

    ``exclude_min`` / ``exclude_max`` make the interval open at that end.
    """
    exact_non_integer = isinstance(value, numbers.Rational) and not isinstance(value, numbers.Integral)
    if not is_number(value) or exact_non_integer:
        raise InvalidArgument(f"{name}={shown(value)} must be a float or an int, got {type(value).__name__}")
    if not math.isfinite(value):
        raise InvalidArgument(f"{name}={shown(value)} must be a finite number")
    _check_bounds(name, value, min_value, max_value, exclude_min, exclude_max)
    return float(value)


def check_fraction(
    name: str,
    value: object,
    *,
    min_value: int | Fraction | None = None,
    max_value: int | Fraction | None = None,
    exclude_min: bool = False,
    exclude_max: bool = False,
) -> Fraction:
    """``value`` is an exact number (int or ``Fraction``, never a float) within the bounds;
    returns it as a ``Fraction``."""
    if not is_exact(value):
        raise InvalidArgument(
            f"{name}={shown(value)} must be an exact number (int or Fraction, e.g. Fraction('0.95')), "
            f"got {type(value).__name__}"
        )
    _check_bounds(name, value, min_value, max_value, exclude_min, exclude_max)
    return Fraction(value)


def check_one_of(name: str, value: object, choices: Collection[str]) -> None:
    """``value`` is one of ``choices`` (with a "did you mean" when it is close to one)."""
    if value not in choices:
        raise InvalidArgument(
            f"{name}={shown(value)} must be one of {', '.join(choices)}" + did_you_mean(str(value), choices)
        )
