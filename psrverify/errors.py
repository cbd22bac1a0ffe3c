"""The one error hierarchy of psrverify.

Every error a user can cause (a bad spec, a broken ``.POMDP`` file, a test in
the wrong notation) is a :class:`PsrVerifyError`.  The command line turns it
into one line and exit status 2; anything else escaping is a bug.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "PsrVerifyError",
    "SpecError",
    "NotationError",
    "ModelError",
    "CassandraError",
    "DiscoveryError",
    "InvalidArgument",
    "NumericalError",
    "LimitExceeded",
    "LinalgError",
    "SingularMatrixError",
    "did_you_mean",
]


class PsrVerifyError(Exception):
    """Base class: an input or model problem the user can fix.

    ``where`` names the place (``file:line`` or a key path), ``what`` the
    problem.  ``str()`` gives the one line the CLI prints.
    """

    def __init__(self, what: str, *, where: str | None = None) -> None:
        self.what = what
        self.where = where
        super().__init__(f"{where}: {what}" if where else what)


class SpecError(PsrVerifyError):
    """A YAML spec is malformed, has unknown keys or invalid values."""


class NotationError(PsrVerifyError):
    """A test or history string is not in the paper's notation (or a:o pairs)."""


class ModelError(PsrVerifyError):
    """A POMDP is invalid: rows that do not sum to exactly 1, negative entries..."""


class CassandraError(PsrVerifyError):
    """A ``.POMDP`` file cannot be read."""


class DiscoveryError(PsrVerifyError):
    """PSR discovery could not certify its result."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


class InvalidArgument(PsrVerifyError):
    """An API function was called with an invalid argument (a bug in the caller)."""


class NumericalError(PsrVerifyError):
    """A float computation cannot represent a valid exact model (overflow, probability <= 0)."""


class LimitExceeded(PsrVerifyError):
    """A valid request is larger than a configured limit; the message names the flag that raises it."""


class LinalgError(InvalidArgument, ValueError):
    """An exact-matrix operation was given an argument it cannot take (an unknown backend,
    a modulus out of range); a ``ValueError`` too, as numpy's and flint's are."""


class SingularMatrixError(LinalgError, ZeroDivisionError):
    """A solve or inverse needs an invertible matrix; a ``ZeroDivisionError`` too, as flint's is."""
