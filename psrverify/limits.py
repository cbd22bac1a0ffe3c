"""Resource limits: every input size that could make a run slow or huge has one.

A valid request beyond a limit is refused up front with :class:`LimitExceeded`,
whose message names the limit, the value asked for and the command-line flag
that raises it.  The limits in force are a :class:`Limits` value held in a
context variable: library calls use :func:`current`, the CLI sets them from its
flags with :func:`using`.

>>> with using(Limits(max_digits=10)):
...     current().max_digits
10
>>> current().max_digits
1000
"""

from __future__ import annotations

import contextvars
import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from psrverify.errors import InvalidArgument, LimitExceeded
from psrverify.validation import check_int

__all__ = ["Limits", "FLAGS", "current", "using", "require"]


@dataclass(frozen=True)
class Limits:
    """Upper bounds on what one run may be asked to do (each has a CLI flag, see :data:`FLAGS`)."""

    #: Decimal digits in one exact number's numerator, denominator or exponent text.
    max_digits: int = 1000
    #: Magnitude of a decimal exponent (``1e999`` has exponent 999).
    max_exponent: int = 400
    #: Exact entries a model's T and O store: their nonzero entries (sparse rows), the
    #: dense size only where a dense table is formed (YAML matrices, dense step arrays).
    max_entries: int = 20_000_000
    #: Steps (a, o) in one test or history, after ``^k`` repeats are expanded.
    max_length: int = 200
    #: Exact probabilities a bounded table or a sampled check may compute.
    max_predictions: int = 400_000

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            check_int(f"Limits.{field.name}", getattr(self, field.name), min_value=1)


#: The command-line flag that sets each limit.
FLAGS: dict[str, str] = {
    "max_digits": "--max-digits",
    "max_exponent": "--max-exponent",
    "max_entries": "--max-entries",
    "max_length": "--max-length",
    "max_predictions": "--max-predictions",
}

_CURRENT: contextvars.ContextVar[Limits] = contextvars.ContextVar("psrverify_limits", default=Limits())


def current() -> Limits:
    """The limits in force in this context."""
    return _CURRENT.get()


@contextmanager
def using(limits: Limits) -> Iterator[Limits]:
    """Run a block with other limits (the CLI wraps each command in this)."""
    token = _CURRENT.set(limits)
    try:
        yield limits
    finally:
        _CURRENT.reset(token)


def require(limit: str, value: int, what: str, *, where: str | None = None) -> None:
    """Raise :class:`LimitExceeded` if ``value`` exceeds the limit named ``limit``.

    >>> require("max_length", 5, "a test of 5 steps")
    >>> require("max_length", 10**6, "a test of 1000000 steps")
    Traceback (most recent call last):
    ...
    psrverify.errors.LimitExceeded: a test of 1000000 steps exceeds the limit max_length = 200 (raise it with --max-length)
    """
    if limit not in FLAGS:
        raise InvalidArgument(f"unknown limit {limit!r} (limits: {', '.join(FLAGS)})")
    bound = getattr(current(), limit)
    if value > bound:
        raise LimitExceeded(f"{what} exceeds the limit {limit} = {bound} (raise it with {FLAGS[limit]})", where=where)
