"""Exact numbers at the edges: text -> ``Fraction`` with limits, ``Fraction`` -> float or short text.

Every reader (YAML specs, ``.POMDP`` files, the command line) parses numbers
with :func:`parse_exact`, so ``0.95`` is exactly 19/20, ``1/3`` is a third,
and a number too large to handle (``1e999``, a 5000-digit ratio) is refused
before it is built, naming the limit and its flag (:mod:`psrverify.limits`).
:func:`to_float` never raises ``OverflowError``; :func:`short` keeps error
messages readable when a valid model carries 8,000-character fractions.

>>> parse_exact("0.95")
Fraction(19, 20)
>>> parse_exact("-3/6")
Fraction(-1, 2)
>>> parse_exact("2.5e-1")
Fraction(1, 4)
>>> short(Fraction(1, 3))
'1/3'
"""

from __future__ import annotations

import math
import re
import sys
from fractions import Fraction

from psrverify import limits
from psrverify.errors import NumericalError, PsrVerifyError

__all__ = ["parse_exact", "is_number", "to_float", "short", "NUMBER_SYNTAX"]

_DECIMAL = re.compile(r"(?P<sign>[+-]?)(?P<int>[0-9]*)(?:\.(?P<frac>[0-9]*))?(?:[eE](?P<exp>[+-]?[0-9]+))?\Z")
_RATIO = re.compile(r"(?P<num>[+-]?[0-9]+)/(?P<den>[0-9]+)\Z")

#: What :func:`parse_exact` accepts, for error messages.
NUMBER_SYNTAX = "an integer, a decimal (0.95, 2.5e-3) or a ratio of integers (19/20)"


def is_number(text: str) -> bool:
    """Whether ``text`` has the syntax of an exact number (limits not checked)."""
    m = _DECIMAL.match(text)
    if m and (m["int"] or m["frac"]):
        return True
    return bool(_RATIO.match(text))


def parse_exact(
    text: str,
    *,
    where: str | None = None,
    what: str = "number",
    error: type[PsrVerifyError] = PsrVerifyError,
) -> Fraction:
    """Parse ``text`` exactly, or raise ``error`` (one line: what, where, what was expected).

    Sizes are checked on the text, before any big integer is built: at most
    ``max_digits`` digits in each part and ``|exponent| <= max_exponent``.
    """
    m = _DECIMAL.match(text)
    if m and (m["int"] or m["frac"]):
        digits = len(m["int"] or "") + len(m["frac"] or "")
        exp_text = m["exp"] or "0"
        _require_digits(digits, text, where)
        _require_digits(len(exp_text.lstrip("+-")), text, where)
        exponent = int(exp_text)
        # The magnitude that matters is the exponent of the leading digit.
        magnitude = exponent + len((m["int"] or "").lstrip("0")) - (0 if (m["int"] or "").lstrip("0") else _leading_zeros(m["frac"] or ""))
        if abs(exponent) > limits.current().max_exponent or abs(magnitude) > limits.current().max_exponent:
            limits.require("max_exponent", max(abs(exponent), abs(magnitude)), f"the {what} {_clip(text)!r} (exponent)", where=where)
        mantissa = int((m["int"] or "0") + (m["frac"] or ""))
        scale = exponent - len(m["frac"] or "")
        value = Fraction(mantissa * 10**scale) if scale >= 0 else Fraction(mantissa, 10**-scale)
        return -value if m["sign"] == "-" else value
    r = _RATIO.match(text)
    if r:
        _require_digits(len(r["num"].lstrip("+-")), text, where)
        _require_digits(len(r["den"]), text, where)
        den = int(r["den"])
        if den == 0:
            raise error(f"the {what} {_clip(text)!r} divides by zero; expected {NUMBER_SYNTAX}", where=where)
        return Fraction(int(r["num"]), den)
    raise error(f"{_clip(text)!r} is not a valid {what}; expected {NUMBER_SYNTAX}", where=where)


def _leading_zeros(frac: str) -> int:
    stripped = frac.lstrip("0")
    return len(frac) - len(stripped) + 1 if stripped else 0


def _require_digits(count: int, text: str, where: str | None) -> None:
    limits.require("max_digits", count, f"the number {_clip(text)!r} ({count} digits)", where=where)
    # Python refuses int() of more than 4300 digits by default; a user who raised
    # --max-digits past that has asked for such numbers, so let int() read them.
    cap = sys.get_int_max_str_digits()
    if cap and count > cap:
        sys.set_int_max_str_digits(count)


def _clip(text: str, width: int = 40) -> str:
    return text if len(text) <= width else f"{text[: width // 2]}...{text[-8:]}"


def to_float(x: Fraction | int, *, what: str = "value") -> float:
    """``float(x)`` that raises :class:`NumericalError` instead of ``OverflowError``.

    Values below the smallest float become 0.0 (that is rounding, not an error);
    callers that need a positive float check the result.
    """
    try:
        return float(x)
    except OverflowError:
        raise NumericalError(f"the {what} {short(Fraction(x))} is too large for a float") from None


def _log10(x: Fraction) -> float:
    """log10(|x|) for any nonzero Fraction, without converting x to a float."""
    num, den = abs(x.numerator), x.denominator
    shift = max(num.bit_length(), den.bit_length()) - 60
    if shift > 0:
        num_f = (num >> max(num.bit_length() - 60, 0)) or 1
        den_f = (den >> max(den.bit_length() - 60, 0)) or 1
        return (
            math.log10(num_f)
            + max(num.bit_length() - 60, 0) * math.log10(2)
            - math.log10(den_f)
            - max(den.bit_length() - 60, 0) * math.log10(2)
        )
    return math.log10(num) - math.log10(den)


def _sci(x: Fraction) -> str:
    if x == 0:
        return "0"
    exponent = _log10(x)
    e = math.floor(exponent)
    mantissa = 10 ** (exponent - e)
    sign = "-" if x < 0 else ""
    if -300 < e < 300:
        return f"{float(x):.6g}"
    return f"{sign}{mantissa:.6g}e{e:+d}"


def short(x: Fraction | int, *, width: int = 40) -> str:
    """A readable form of an exact number: itself when short, else a float-like summary.

    >>> short(Fraction(1, 10**50))
    '1/1000...00000000 (51 digits) ~ 1e-50'
    >>> short(1 - Fraction(1, 10**2000))
    '~1 (1 - 1e-2000)'
    """
    x = Fraction(x)
    text = str(x)
    if len(text) <= width:
        return text
    if 0 < x < 1 and _log10(1 - x) < -15:
        return f"~1 (1 - {_sci(1 - x)})"
    num, den = str(x.numerator), str(x.denominator)
    part = lambda s: s if len(s) <= 16 else f"{s[:4]}...{s[-8:]} ({len(s.lstrip('-'))} digits)"  # noqa: E731
    return f"{part(num)}/{part(den)} ~ {_sci(x)}"
