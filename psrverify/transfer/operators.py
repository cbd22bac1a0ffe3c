"""The genetic operators of the offset search (paper sec. 4.3.2): random histories sampled
from the source, crossover and mutation, each vectorised over a whole batch of padded histories
(steps (1) and (2b)-(2d) of :mod:`psrverify.transfer.genetic`)."""

from __future__ import annotations

import numpy as np

from psrverify.params import GeneticParams
from psrverify.transfer import kernels
from psrverify.transfer.offsets import OffsetGroup, OffsetProblem

__all__ = ["sample_histories", "random_histories", "crossover", "mutate"]


def sample_histories(
    group: OffsetGroup, groups: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One random history per entry of ``groups``: length uniform in ``0..L_g``, actions
    uniform, observations drawn from P(o | h, a) of the source's float PSR.  When every
    prefix a history can have is a row of :attr:`OffsetGroup.prefixes` (``L <= depth + 1``),
    P(h, a, o) is read from :attr:`OffsetGroup.prefix_pairs` (no matrix products);
    otherwise the prediction vector is carried by Eq. (1)."""
    if group.prefix_pairs is not None and group.length <= group.prefix_depth + 1:
        return _sample_by_prefixes(group, groups, rng, group.prefix_pairs)
    return _sample_by_updates(group, groups, rng)


def _sample_by_updates(
    group: OffsetGroup, groups: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_histories` carrying each history's prediction vector by Eq. (1)."""
    count = groups.shape[0]
    L, n_a, n_o = group.length, group.n_actions, group.n_observations
    lengths = np.floor(rng.random(count) * (group.max_lengths[groups] + 1)).astype(np.int64)
    steps = np.full((count, L), group.pad, dtype=np.int64)
    prediction = group.initial[groups]
    rows = np.arange(count)
    for t in range(int(lengths.max(initial=0))):
        actions = rng.integers(n_a, size=count)
        probs = np.maximum(np.einsum("nr,nor->no", prediction, group.m[groups, actions]), 0.0)
        cdf = np.cumsum(probs, axis=1)
        draw = rng.random(count) * cdf[:, -1]
        obs = np.minimum((cdf <= draw[:, None]).sum(axis=1), n_o - 1)
        step_p = probs[rows, obs]
        live = (lengths > t) & (step_p > 0)
        lengths = np.where((lengths > t) & ~live, t, lengths)  # a dead end (float noise) stops there
        steps[:, t] = np.where(live, actions * n_o + obs, group.pad)
        nxt = np.matmul(prediction[:, None, :], group.M[groups, actions, obs])[:, 0, :]
        prediction = np.where(live[:, None], nxt / np.where(live, step_p, 1.0)[:, None], prediction)
    return steps, lengths


def _sample_by_prefixes(
    group: OffsetGroup, groups: np.ndarray, rng: np.random.Generator, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_histories` with P(h, a, o) of each history's prefix row read from
    ``pairs`` (the same draws: P(o | h, a) is P(h, a, o) up to the row's factor P(h))."""
    count = groups.shape[0]
    L, n_a, n_o, depth = group.length, group.n_actions, group.n_observations, group.prefix_depth
    K = group.n_pairs + 1
    lengths = np.floor(rng.random(count) * (group.max_lengths[groups] + 1)).astype(np.int64)
    steps = np.full((count, L), group.pad, dtype=np.int64)
    if kernels.compiled():  # the same draws, in the same order; the loop compiled
        T = int(lengths.max(initial=0))
        drawn_actions, draws = np.empty((T, count), dtype=np.int64), np.empty((T, count))
        for t in range(T):
            drawn_actions[t], draws[t] = rng.integers(n_a, size=count), rng.random(count)
        kernels.sample_by_prefixes(groups, lengths, drawn_actions, draws, pairs, n_o, depth, K, steps)
        return steps, lengths
    flat = pairs.reshape(-1)
    row = groups * K**depth + (K**depth - 1)  # the empty history: all pads
    rows = np.arange(count)
    columns = np.arange(n_o)[None, :]
    for t in range(int(lengths.max(initial=0))):
        actions = rng.integers(n_a, size=count)
        probs = np.maximum(flat[(row * group.n_pairs + actions * n_o)[:, None] + columns], 0.0)
        cdf = np.cumsum(probs, axis=1)
        draw = rng.random(count) * cdf[:, -1]
        obs = np.minimum((cdf <= draw[:, None]).sum(axis=1), n_o - 1)
        step_p = probs[rows, obs]
        live = (lengths > t) & (step_p > 0)
        lengths = np.where((lengths > t) & ~live, t, lengths)  # a dead end (float noise) stops there
        pair = actions * n_o + obs
        steps[:, t] = np.where(live, pair, group.pad)
        if t < depth:  # the next step's prefix row (L <= depth + 1: every prefix has one)
            row = np.where(live, row + (pair - group.pad) * K ** (depth - 1 - t), row)
    return steps, lengths


def random_histories(
    problem: OffsetProblem, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` histories sampled from the source: length uniform in ``0..L``, actions
    uniform, each observation drawn from P(o | h, a) of the float PSR (so all are possible).
    Returns ``(steps [count, L], lengths [count])``."""
    return sample_histories(problem.group, np.zeros(count, dtype=np.int64), rng)


def _splice(
    x: np.ndarray,
    lx: np.ndarray,
    y: np.ndarray,
    ly: np.ndarray,
    cut: np.ndarray,
    pad: int,
    rows: np.ndarray,
    k: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise ``x[:c] + y[c:]`` of padded histories: ``(steps, lengths)``."""
    head = np.minimum(cut, lx)
    length = head + np.maximum(ly - cut, 0)
    source = np.minimum(np.maximum(k - head[:, None] + cut[:, None], 0), x.shape[1] - 1)
    out = np.where(k < head[:, None], x, y[rows, source])
    out[k >= length[:, None]] = pad
    return out, length


def crossover(
    group: OffsetGroup,
    x: np.ndarray,
    lx: np.ndarray,
    y: np.ndarray,
    ly: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Crossover of pairs ``(x, y)`` with uniforms ``u [2, n]``: children ``(c1, l1, c2, l2)``."""
    n, L = x.shape
    lo, hi = np.minimum(lx, ly), np.maximum(lx, ly)
    cross = (u[0] < params.crossover) & (hi > 0)
    w = params.short_cut_weight
    v = u[1] * (w * lo + (hi - lo))
    cut = np.where(v < w * lo, np.floor(v / w) + 1, lo + np.floor(v - w * lo) + 1).astype(np.int64)
    cut = np.minimum(np.maximum(cut, 1), np.maximum(hi, 1))
    rows, k = np.arange(n)[:, None], np.arange(L)[None, :]
    c1, l1 = _splice(x, lx, y, ly, cut, group.pad, rows, k)
    c2, l2 = _splice(y, ly, x, lx, cut, group.pad, rows, k)
    keep = ~cross
    c1[keep], l1[keep] = x[keep], lx[keep]
    c2[keep], l2[keep] = y[keep], ly[keep]
    return c1, l1, c2, l2


def mutate(
    group: OffsetGroup,
    steps: np.ndarray,
    lengths: np.ndarray,
    limits: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> None:
    """Mutation and appending (in place) with uniforms ``u [10, n]``; ``limits`` are the max lengths."""
    n, L = steps.shape
    if L == 0:
        return
    n_a, n_o = group.n_actions, group.n_observations
    mutate = u[0] < params.mutation
    indel = mutate & ((u[1] < params.indel) | (lengths == 0))
    tweak = np.flatnonzero(mutate & ~indel)
    if tweak.size:
        r = tweak
        pos = np.minimum((u[3, r] * lengths[r]).astype(np.int64), lengths[r] - 1)
        pair = steps[r, pos]
        a, o = pair // n_o, pair % n_o
        if n_a > 1 and n_o > 1:
            change_action = u[4, r] < 0.5
        else:
            change_action = np.full(r.shape[0], n_a > 1)
        # Another value, uniformly: add 1..n-1 modulo n.
        new_a = (a + 1 + (u[5, r] * max(n_a - 1, 1)).astype(np.int64)) % n_a
        new_o = (o + 1 + (u[5, r] * max(n_o - 1, 1)).astype(np.int64)) % n_o
        steps[r, pos] = np.where(change_action, new_a * n_o + o, a * n_o + new_o)
    r = np.flatnonzero(indel)
    if r.size:
        # Insert (even odds, or when empty) or delete (when full) one step.
        length = lengths[r]
        insert = ((u[2, r] < 0.5) & (length < limits[r])) | (length == 0)
        pos = np.minimum((u[3, r] * (length + insert)).astype(np.int64), np.maximum(length - 1 + insert, 0))
        k = np.arange(L)[None, :]
        at = pos[:, None]
        src = np.where(insert[:, None], k - (k > at), k + (k >= at))
        new = steps[r[:, None], np.minimum(np.maximum(src, 0), L - 1)]
        new_len = length + np.where(insert, 1, -1)
        new[insert[:, None] & (k == at)] = (u[6, r[insert]] * group.n_pairs).astype(np.int64)
        new[k >= new_len[:, None]] = group.pad
        steps[r] = new
        lengths[r] = new_len
    grow = np.flatnonzero((u[7] < params.append) & (lengths < limits))
    if grow.size:
        r = grow
        length = lengths[r]
        last = steps[r, np.maximum(length - 1, 0)]
        repeat = (u[8, r] < 0.5) & (length > 0)
        steps[r, length] = np.where(repeat, last, (u[9, r] * group.n_pairs).astype(np.int64))
        lengths[r] = length + 1
