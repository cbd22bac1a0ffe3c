"""Rates with their confidence intervals: :func:`wilson_interval`, the one function every
reported rate ("converges in k of n designs") takes its interval from.

>>> low, high = wilson_interval(1, 10)
>>> round(low, 4), round(high, 4)
(0.0179, 0.4042)
>>> wilson_interval(0, 10)[0], wilson_interval(10, 10)[1]
(0.0, 1.0)
"""

from __future__ import annotations

import math

from psrverify.validation import check_float, check_int

__all__ = ["Z_95", "wilson_interval"]

#: The two-sided 95% normal quantile, Phi^{-1}(0.975).
Z_95 = 1.959963984540054


def wilson_interval(k: int, n: int, *, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a rate of ``k`` successes in ``n`` trials (95% by default).

    ``(p + z²/2n ∓ z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`` with ``p = k/n``: unlike the
    normal (Wald) interval it stays inside [0, 1] and is not empty at ``k = 0`` or ``k = n``,
    where one end is exactly 0 (``k = 0``) or exactly 1 (``k = n``).  Symmetric: the
    interval of ``n - k`` is one minus that of ``k`` (the upper end is computed as one minus
    the complement's lower end).  ``n = 0`` (no trials: no rate) is refused.
    """
    n = check_int("n", n, min_value=1)
    k = check_int("k", k, min_value=0, max_value=n)
    z = check_float("z", z, min_value=0, exclude_min=True)
    low = _lower(k, n, z)
    high = 1.0 - _lower(n - k, n, z)
    return low, high


def _lower(k: int, n: int, z: float) -> float:
    if k == 0:
        return 0.0
    p = k / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, (centre - half) / (1 + z2 / n))
