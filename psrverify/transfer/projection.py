"""Projections of tests onto tasks (paper sec. 4.3): chi^K(t, h) = m_t · P^K(Q^K | h).

A test is given by *names* (``(action, observation)`` pairs) and encoded in each
task's own indices, so one set of tests can be projected onto every task that
knows the names.  Source core tests are encoded in the source's indices; they
are mapped to the target through their names (:func:`core_test_projection_matrix`).

Row-vector convention (as in :mod:`psrverify.psr.model`): a prediction vector
``p`` is a row, and a *projection matrix* ``M_T`` has one column ``m_t`` per
test, so ``chi^K(T, h) = p @ M_T``.  The paper writes the same thing with
column vectors as ``M^K_T P^K(Q|h)``.

>>> from fractions import Fraction as F
>>> from psrverify.pomdp import from_arrays
>>> from psrverify.psr.build import build_psr
>>> coin = from_arrays("coin", [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]],
...                    [[[1, 0], [0, 1]]], [1, 0], actions=["flip"], observations=["h", "t"])
>>> psr = build_psr(coin).to_float()
>>> tests = [(("flip", "h"),), (("flip", "h"), ("flip", "h"))]
>>> projection(psr.initial, projection_matrix(psr, encode_tests(coin, tests))).round(3).tolist()
[0.5, 0.25]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from psrverify.errors import ModelError
from psrverify.notation import Steps
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.model import FloatPSR, LinearPSR

__all__ = [
    "encode_tests",
    "projection_matrix",
    "exact_projection_matrix",
    "projection",
    "core_test_projection_matrix",
    "validating_matrix",
    "correlation",
    "action_map",
]


def encode_tests(pomdp: POMDP, tests: Sequence[Steps], *, what: str = "test") -> tuple[Encoded, ...]:
    """Encode tests given by names in ``pomdp``'s indices; an unknown name is a :class:`ModelError`
    that says which test and which task."""
    out = []
    for i, test in enumerate(tests):
        try:
            out.append(pomdp.encode(test))
        except ModelError as error:
            raise ModelError(
                f"{what} {i + 1} cannot be projected onto task {pomdp.name!r}: {error.what}",
                where=error.where,
            ) from None
    return tuple(out)


def projection_matrix(psr: FloatPSR, tests: Sequence[Encoded]) -> np.ndarray:
    """``[r, len(tests)]``: column j is ``m_{t_j}`` of Eq. (2) in this task (float64)."""
    if not tests:
        return np.zeros((psr.rank, 0))
    return np.stack([psr.m_test(tuple(t)) for t in tests], axis=1)


def exact_projection_matrix(psr: LinearPSR, tests: Sequence[Encoded]) -> np.ndarray:
    """As :func:`projection_matrix` but each ``m_t`` computed exactly (Eq. (2) in Fractions),
    rounded once at the end."""
    if not tests:
        return np.zeros((psr.rank, 0))
    return np.array([[float(x) for x in psr.m_test(tuple(t))] for t in tests]).T.copy()


def projection(prediction: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """chi^K(T, h) = P^K(Q|h) @ M^K_T for one prediction vector ``[r]`` or a batch ``[N, r]``."""
    return np.asarray(prediction, dtype=np.float64) @ matrix


def core_test_projection_matrix(
    source: POMDP,
    source_psr: LinearPSR,
    target: POMDP,
    target_psr: LinearPSR | FloatPSR,
) -> np.ndarray:
    """M^T_{Q^S} (paper sec. 4.3.1): ``[r_T, r_S]``, column i is ``m_{q_i}`` of the source's
    i-th core test computed in the *target's* PSR by Eq. (2).

    The core tests are encoded in the source's indices; they are named with the
    source's action/observation names and re-encoded in the target's.  With an
    exact ``target_psr`` the columns are exact until the final rounding.
    """
    named = tuple(source.names(q) for q in source_psr.core_tests)
    encoded = encode_tests(target, named, what=f"core test of source {source.name!r}")
    if isinstance(target_psr, LinearPSR):
        return exact_projection_matrix(target_psr, encoded)
    return projection_matrix(target_psr, encoded)


def validating_matrix(pomdp: POMDP, psr: LinearPSR | FloatPSR, tests: Sequence[Steps]) -> np.ndarray:
    """M^K_V (paper sec. 4.3.2): ``[r_K, |V|]``, one column ``m_v`` per validating test."""
    encoded = encode_tests(pomdp, tests, what="validating test")
    if isinstance(psr, LinearPSR):
        return exact_projection_matrix(psr, encoded)
    return projection_matrix(psr, encoded)


def correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation of two projection vectors (the paper's "0.902 / 0.001", DESIGN gap 3);
    ``nan`` when either vector is constant."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    dx, dy = x - x.mean(), y - y.mean()
    denominator = float(np.sqrt((dx @ dx) * (dy @ dy)))
    if denominator == 0.0:
        return float("nan")
    return float(dx @ dy) / denominator


def action_map(source: POMDP, target: POMDP) -> tuple[int, ...] | None:
    """The target's index of each source action, matched by name (None if the indices agree);
    a source action the target lacks is a :class:`ModelError`."""
    if source.actions == target.actions:
        return None
    out = []
    for name in source.actions:
        if name not in target.actions:
            raise ModelError(
                f"source {source.name!r} has the action {name!r}, which target {target.name!r} lacks"
            )
        out.append(target.actions.index(name))
    return tuple(out)
