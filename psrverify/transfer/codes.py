"""History offsets as integer codes: the genetic operators of :mod:`psrverify.transfer.operators`
on one int64 per history instead of a padded row of ``L`` step indices.

A padded history ``s_0 .. s_{L-1}`` (step indices ``a |O| + o``, padded with the identity step
``pad = |A||O|``) is the number ``sum_t s_t K^(L-1-t)`` with ``K = |A||O| + 1``: its first ``d``
steps are ``code // K^(L-d)``, which is also the row of :attr:`OffsetGroup.prefixes
<psrverify.transfer.offsets.OffsetGroup.prefixes>` that holds their prediction vector.
Crossover, mutation and appending become a few integer operations per history (no
``[N, L]`` gathers), and give exactly the children the row operators give for the same
uniforms (``tests/unit/test_codes.py`` checks it), so the search is the same either way.
Codes are used when ``K^L`` fits in 62 bits (:func:`codes_fit`); the rows otherwise.
"""

from __future__ import annotations

import numpy as np

from psrverify.params import GeneticParams
from psrverify.transfer.offsets import OffsetGroup

__all__ = ["codes_fit", "powers", "encode_rows", "decode_rows", "crossover_codes", "mutate_codes"]

_CODE_LIMIT = 1 << 62


def codes_fit(group: OffsetGroup) -> bool:
    """Whether every padded history of ``group`` has an int64 code (``K^L <= 2^62``)."""
    return group.length > 0 and (group.n_pairs + 1) ** group.length <= _CODE_LIMIT


def powers(group: OffsetGroup) -> np.ndarray:
    """``[L + 1]``: ``K^j`` for ``j = 0..L``."""
    return (group.n_pairs + 1) ** np.arange(group.length + 1, dtype=np.int64)


def encode_rows(group: OffsetGroup, steps: np.ndarray) -> np.ndarray:
    """The codes of padded rows ``steps [N, L]``."""
    return steps.astype(np.int64) @ powers(group)[::-1][1:]


def decode_rows(group: OffsetGroup, codes: np.ndarray) -> np.ndarray:
    """The padded rows ``[N, L]`` of ``codes``."""
    K, L = group.n_pairs + 1, group.length
    return (np.asarray(codes, dtype=np.int64)[:, None] // powers(group)[::-1][1:][None, :]) % K if L else np.zeros(
        (len(codes), 0), dtype=np.int64
    )


def _splice(x: np.ndarray, lx: np.ndarray, y: np.ndarray, ly: np.ndarray, cut: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x[:c] + y[c:]`` on codes: x's first ``min(c, len x)`` steps, then y's steps from ``c``
    on, then pads (``K^n - 1`` is n pads)."""
    L = P.shape[0] - 1
    head = np.minimum(cut, lx)
    gap = P[cut - head]
    keep = P[L - head]
    return (x // keep) * keep + (y % P[L - cut]) * gap + gap - 1, head + np.maximum(ly - cut, 0)


def crossover_codes(
    group: OffsetGroup,
    x: np.ndarray,
    lx: np.ndarray,
    y: np.ndarray,
    ly: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~psrverify.transfer.operators.crossover` on codes (same uniforms ``u [2, n]``,
    same children)."""
    lo, hi = np.minimum(lx, ly), np.maximum(lx, ly)
    cross = (u[0] < params.crossover) & (hi > 0)
    w = params.short_cut_weight
    v = u[1] * (w * lo + (hi - lo))
    cut = np.where(v < w * lo, np.floor(v / w) + 1, lo + np.floor(v - w * lo) + 1).astype(np.int64)
    cut = np.minimum(np.maximum(cut, 1), np.maximum(hi, 1))
    P = powers(group)
    c1, l1 = _splice(x, lx, y, ly, cut, P)
    c2, l2 = _splice(y, ly, x, lx, cut, P)
    return np.where(cross, c1, x), np.where(cross, l1, lx), np.where(cross, c2, y), np.where(cross, l2, ly)


def mutate_codes(
    group: OffsetGroup,
    codes: np.ndarray,
    lengths: np.ndarray,
    limits: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> None:
    """:func:`~psrverify.transfer.operators.mutate` on codes, in place (same uniforms
    ``u [10, n]``, same results)."""
    L = group.length
    if L == 0:
        return
    P = powers(group)
    K, n_a, n_o = group.n_pairs + 1, group.n_actions, group.n_observations
    mutate = u[0] < params.mutation
    indel = mutate & ((u[1] < params.indel) | (lengths == 0))
    r = np.flatnonzero(mutate & ~indel)
    if r.size:  # one step's action or observation changed to another, uniformly
        length = lengths[r]
        place = P[L - 1 - np.minimum((u[3, r] * length).astype(np.int64), length - 1)]
        pair = (codes[r] // place) % K
        a, o = pair // n_o, pair % n_o
        change_action = u[4, r] < 0.5 if n_a > 1 and n_o > 1 else np.full(r.shape[0], n_a > 1)
        new_a = (a + 1 + (u[5, r] * max(n_a - 1, 1)).astype(np.int64)) % n_a
        new_o = (o + 1 + (u[5, r] * max(n_o - 1, 1)).astype(np.int64)) % n_o
        codes[r] += (np.where(change_action, new_a * n_o + o, a * n_o + new_o) - pair) * place
    r = np.flatnonzero(indel)
    if r.size:  # insert (even odds, or when empty) or delete (when full) one step
        length = lengths[r]
        insert = ((u[2, r] < 0.5) & (length < limits[r])) | (length == 0)
        at = np.minimum((u[3, r] * (length + insert)).astype(np.int64), np.maximum(length - 1 + insert, 0))
        c = codes[r]
        high = (c // P[L - at]) * P[L - at]
        new_pair = (u[6, r] * group.n_pairs).astype(np.int64)
        inserted = high + new_pair * P[L - 1 - at] + (c % P[L - at]) // K
        deleted = high + (c % P[np.maximum(L - 1 - at, 0)]) * K + K - 1
        codes[r] = np.where(insert, inserted, deleted)
        lengths[r] = length + np.where(insert, 1, -1)
    r = np.flatnonzero((u[7] < params.append) & (lengths < limits))
    if r.size:  # append a random step or a copy of the last
        length = lengths[r]
        last = (codes[r] // P[L - np.maximum(length, 1)]) % K
        repeat = (u[8, r] < 0.5) & (length > 0)
        step = np.where(repeat, last, (u[9, r] * group.n_pairs).astype(np.int64))
        codes[r] += (step - group.pad) * P[L - 1 - length]
        lengths[r] = length + 1
