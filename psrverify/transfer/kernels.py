"""The genetic search's generation loop compiled with numba (:func:`start_search`, :func:`run_generations`): the same
algorithm as :func:`psrverify.transfer.genetic.search_offsets` on integer codes
(:mod:`psrverify.transfer.codes`), step by step, on plain arrays.

Every random number is drawn by the caller from its numpy Generator (the same uniforms, in
the same order, as the numpy path) and passed in; the kernels only read them.  Every float
is computed in the numpy path's order (:func:`psrverify.transfer.offsets._advance`,
:func:`psrverify.transfer.fitness.ordered_dot`: products rounded one by one, added left to
right; numba compiles without fast-math, so no fused multiply-add), and the integer code
arithmetic is the same, so for the same uniforms the result is the same, bit for bit
(``tests/unit/test_kernels.py``).

numba is optional at run time: :func:`compiled` is False when it cannot be imported or when
the environment sets ``PSRVERIFY_NO_NUMBA=1``, and the search then runs in numpy.  The
compiled functions are cached next to this module (``cache=True``, in ``__pycache__``); in a
read-only install numba caches them in the user's cache directory (``~/.cache/numba``, or
``NUMBA_CACHE_DIR``), and where it can write neither, they compile once per process (~10-20 s).
"""

from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np

numba: Any
try:
    import numba
except ImportError:  # pragma: no cover - the numpy path runs instead
    numba = None

__all__ = ["VARIANT_CODES", "compiled", "start_search", "run_generations", "sample_by_prefixes", "UNIFORMS_CHUNK"]

#: The fitness variants by the integer the kernels take.
VARIANT_CODES = {"paper": 0, "product": 1, "cosine": 2, "distance": 3}
#: The most uniforms drawn at once (a few generations' worth, kept in cache and reused).
UNIFORMS_CHUNK = 1 << 18
#: :data:`psrverify.transfer.fitness.DOT_FLOOR` (repeated: the kernels take no module globals).
_DOT_FLOOR = 1e-12


def compiled() -> bool:
    """Whether the compiled search is used: numba imports and ``PSRVERIFY_NO_NUMBA`` is not ``1``."""
    return numba is not None and os.environ.get("PSRVERIFY_NO_NUMBA", "") != "1"


def _jit(function: Callable[..., Any], **options: Any) -> Callable[..., Any]:
    """``numba.njit`` with the cache on disk; without it where numba finds no writable cache
    directory (neither next to this module nor the user's cache: it would raise at import)."""
    if numba is None:  # pragma: no cover
        return function
    try:
        return numba.njit(cache=True, nogil=True, **options)(function)
    except RuntimeError:  # pragma: no cover - "cannot cache function ...: no locator available"
        return numba.njit(nogil=True, **options)(function)


def _njit(function: Callable[..., Any]) -> Callable[..., Any]:
    return _jit(function)


def _inline(function: Callable[..., Any]) -> Callable[..., Any]:
    """A helper of the kernels, inlined where it is called (numba IR inlining)."""
    return _jit(function, inline="always")


@_inline
def _fitness(probability: float, out: Any, scale: float, chi: Any, lane: int, variant: int, min_probability: float) -> float:
    """:func:`~psrverify.transfer.fitness.fitness_from_projections` (ordered) of one history whose
    projection is ``out[v] * scale`` (``v < |V|``), against the target ``chi[lane]``."""
    if not probability > min_probability:
        return -np.inf
    n_v = chi.shape[1]
    if variant == 3:  # distance
        square = 0.0
        for v in range(n_v):
            diff = out[v] * scale - chi[lane, v]
            square = diff * diff if v == 0 else square + diff * diff
        return probability / (1.0 + np.sqrt(square))
    dot = 0.0
    for v in range(n_v):
        dot = out[v] * scale * chi[lane, v] if v == 0 else dot + out[v] * scale * chi[lane, v]
    if variant == 1:  # product
        return probability * dot
    if variant == 0:  # paper
        return probability / max(dot, _DOT_FLOOR)
    own, other = 0.0, 0.0  # cosine
    for v in range(n_v):
        x = out[v] * scale
        own = x * x if v == 0 else own + x * x
        other = chi[lane, v] * chi[lane, v] if v == 0 else other + chi[lane, v] * chi[lane, v]
    norms = np.sqrt(own) * np.sqrt(other)
    return probability * (dot / norms if norms > 0.0 else 0.0)


@_inline
def _evaluate_one(code: int, g: int, lane: int, i: int, used: int, chi: Any, prefixes: Any, table: Any, readout: Any,
                  powers: Any, depth: int, variant: int, min_probability: float, q: Any, nxt: Any, out: Any,
                  fit: Any, prob: Any, pred: Any) -> None:
    """One history of :func:`_evaluate`: ``used`` positions advanced (pads are identities)."""
    R, L, K = prefixes.shape[1], powers.shape[0] - 1, powers[1]
    many = table.shape[0] > K
    n_v = chi.shape[1]
    row = code // powers[L - depth] + (g * powers[depth] if many else 0)
    for r in range(R):
        q[r] = prefixes[row, r]
    for t in range(depth, used):
        mat = (code // powers[L - 1 - t]) % K + (g * K if many else 0)
        for s in range(R):
            acc = q[0] * table[mat, 0, s]
            for r in range(1, R):
                acc = acc + q[r] * table[mat, r, s]
            nxt[s] = acc
        for r in range(R):
            q[r] = nxt[r]
    base = g * (n_v + 1)
    for c in range(n_v + 1):
        acc = q[0] * readout[0, base + c]
        for r in range(1, R):
            acc = acc + q[r] * readout[r, base + c]
        out[c] = acc
    probability = out[n_v]
    scale = 1.0 / (probability if probability > min_probability else 1.0)
    fit[lane, i] = _fitness(probability, out, scale, chi, lane, variant, min_probability)
    prob[lane, i] = probability
    for r in range(R):
        pred[lane, i, r] = q[r] * scale


@_njit
def _evaluate(codes: Any, lens: Any, src: Any, chi: Any, prefixes: Any, table: Any, readout: Any, powers: Any,
              depth: int, variant: int, min_probability: float, fit: Any, prob: Any, pred: Any) -> None:
    """:meth:`~psrverify.transfer.offsets.OffsetGroup.evaluate_codes` of codes ``[lanes, m]``
    (lane l is source ``src[l]`` against ``chi[l]``), into ``fit``, ``prob`` ``[lanes, m]`` and
    ``pred [lanes, m, R]``: the same products (up to the batch's longest history) in the same order.
    A history met again in its lane copies the first one's numbers (the same computation:
    the same bits); a hash table of codes per lane finds them."""
    lanes, m = codes.shape
    R = prefixes.shape[1]
    used = max(depth, lens.max())
    q, nxt, out = np.empty(R), np.empty(R), np.empty(chi.shape[1] + 1)
    size = 1
    while size < 2 * m:
        size *= 2
    slot_of = np.empty(size, dtype=np.int64)  # index in the lane of the code held, if stamped
    stamp = np.full(size, -1, dtype=np.int64)
    for lane in range(lanes):
        g = src[lane]
        for i in range(m):
            code = codes[lane, i]
            h = (code ^ (code >> 7) ^ (code >> 17)) & (size - 1)
            while stamp[h] == lane and codes[lane, slot_of[h]] != code:
                h = (h + 1) & (size - 1)
            if stamp[h] == lane:
                j = slot_of[h]
                fit[lane, i], prob[lane, i] = fit[lane, j], prob[lane, j]
                for r in range(R):
                    pred[lane, i, r] = pred[lane, j, r]
                continue
            stamp[h], slot_of[h] = lane, i
            _evaluate_one(code, g, lane, i, used, chi, prefixes, table, readout, powers, depth, variant,
                          min_probability, q, nxt, out, fit, prob, pred)


@_inline
def _stable_argsort(keys: Any, out: Any, work: Any) -> None:
    """``out[:] = np.argsort(keys, kind="stable")`` (no NaN among ``keys``): a bottom-up merge
    sort of the indices into the preallocated ``out`` and ``work`` (as long as ``keys``)."""
    n = keys.shape[0]
    for i in range(n):
        out[i] = i
    width, flipped = 1, False
    src, dst = out, work
    while width < n:
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j = lo, mid
            for t in range(lo, hi):
                if i < mid and (j >= hi or keys[src[j]] >= keys[src[i]]):
                    dst[t] = src[i]
                    i += 1
                else:
                    dst[t] = src[j]
                    j += 1
        src, dst = dst, src
        width *= 2
        flipped = not flipped
    if flipped:
        for i in range(n):
            out[i] = work[i]


@_inline
def _argsort_uniforms(u: Any, out: Any, count: Any, bucketed: Any) -> None:
    """``out[:] = np.argsort(u)`` for uniforms in [0, 1) (ties, of probability ~n^2 2^-53,
    aside): a counting sort into ``n`` buckets, then an insertion sort (~1 entry a bucket)."""
    n = u.shape[0]
    count[:] = 0
    for i in range(n):
        count[min(int(u[i] * n), n - 1) + 1] += 1
    for b in range(n):
        count[b + 1] += count[b]
    for i in range(n):
        b = min(int(u[i] * n), n - 1)
        bucketed[count[b]] = i
        count[b] += 1
    for i in range(n):
        j, v = i, bucketed[i]
        while j > 0 and u[out[j - 1]] > u[v]:
            out[j] = out[j - 1]
            j -= 1
        out[j] = v


@_inline
def _select(fit: Any, u: float, order: Any, m: int) -> int:
    """:func:`~psrverify.transfer.genetic._select_by_rank` of one uniform: an index of ``fit``."""
    P = fit.shape[0]
    mf = float(m)
    base = mf * (mf + 1.0)
    total = (P * (P + 1.0) - base) / 2.0
    v = u * total
    rank = np.floor((np.sqrt(1.0 + 4.0 * (2.0 * v + base)) - 1.0) / 2.0) + 1.0
    if (rank * (rank + 1.0) - base) / 2.0 <= v:
        rank = rank + 1.0
    if ((rank - 1.0) * rank - base) / 2.0 > v:
        rank = rank - 1.0
    if total > 0:
        rank = min(max(rank, mf + 1.0), float(P))
    else:
        rank = min(np.floor(u * P) + 1.0, float(P))
    return order[int(rank) - 1]


@_inline
def _splice(x: int, lx: int, y: int, ly: int, cut: int, powers: Any) -> tuple[int, int]:
    """:func:`~psrverify.transfer.codes._splice` of one pair: ``x[:c] + y[c:]``."""
    L = powers.shape[0] - 1
    head = min(cut, lx)
    gap = powers[cut - head]
    # (x // keep) * keep is x - x % keep (codes are non-negative): one division, not two.
    return x - x % powers[L - head] + (y % powers[L - cut]) * gap + gap - 1, head + max(ly - cut, 0)


@_inline
def _cross(x: int, lx: int, y: int, ly: int, u0: float, u1: float, pc: float, w: float,
           powers: Any) -> tuple[int, int, int, int]:
    """:func:`~psrverify.transfer.codes.crossover_codes` of one pair."""
    lo, hi = min(lx, ly), max(lx, ly)
    if not (u0 < pc and hi > 0):
        return x, lx, y, ly
    v = u1 * (w * lo + (hi - lo))
    cut = int(np.floor(v / w) + 1) if v < w * lo else int(lo + np.floor(v - w * lo) + 1)
    cut = min(max(cut, 1), max(hi, 1))
    c1, l1 = _splice(x, lx, y, ly, cut, powers)
    c2, l2 = _splice(y, ly, x, lx, cut, powers)
    return c1, l1, c2, l2


@_inline
def _mutate(code: int, length: int, limit: int, u: Any, i: int, n_a: int, n_o: int,
            pm: float, pindel: float, pappend: float, powers: Any) -> tuple[int, int]:
    """:func:`~psrverify.transfer.codes.mutate_codes` of one child, uniforms ``u[:, i]``."""
    L = powers.shape[0] - 1
    K = powers[1]
    n_pairs = n_a * n_o
    mutate = u[0, i] < pm
    if mutate and not (u[1, i] < pindel or length == 0):  # one step's action or observation
        place = powers[L - 1 - min(int(u[3, i] * length), length - 1)]
        pair = (code // place) % K
        a, o = pair // n_o, pair % n_o
        change_action = u[4, i] < 0.5 if n_a > 1 and n_o > 1 else n_a > 1
        new_a = (a + 1 + int(u[5, i] * max(n_a - 1, 1))) % n_a
        new_o = (o + 1 + int(u[5, i] * max(n_o - 1, 1))) % n_o
        code += ((new_a * n_o + o if change_action else a * n_o + new_o) - pair) * place
    elif mutate:  # insert or delete one step
        insert = (u[2, i] < 0.5 and length < limit) or length == 0
        grow = 1 if insert else 0
        at = min(int(u[3, i] * (length + grow)), max(length - 1 + grow, 0))
        low = code % powers[L - at]
        high = code - low  # (code // K^(L-at)) K^(L-at)
        if insert:
            code = high + int(u[6, i] * n_pairs) * powers[L - 1 - at] + low // K
            length += 1
        else:
            code = high + (code % powers[max(L - 1 - at, 0)]) * K + K - 1
            length -= 1
    if u[7, i] < pappend and length < limit:  # append a random step or a copy of the last
        last = (code // powers[L - max(length, 1)]) % K
        step = last if (u[8, i] < 0.5 and length > 0) else int(u[9, i] * n_pairs)
        code += (step - n_pairs) * powers[L - 1 - length]
        length += 1
    return code, length


@_njit
def _breed(pop: Any, lens: Any, fit: Any, limits: Any, u: Any, n: int, n_a: int, n_o: int, rates: Any,
           powers: Any, children: Any, child_len: Any) -> None:
    """Steps (a)-(d) of :func:`~psrverify.transfer.genetic._breed`: ``2P`` children per lane
    into ``children``, ``child_len`` ``[lanes, 2P + k]`` (their first ``2P`` columns).
    ``rates``: crossover, short-cut weight, mutation, indel, append."""
    lanes, P = lens.shape
    sel, cross = u[: 2 * n], u[2 * n : 4 * n]
    mut = u[4 * n : 24 * n].reshape(10, 2 * n)
    order, work = np.empty(P, dtype=np.int64), np.empty(P, dtype=np.int64)
    for lane in range(lanes):
        _stable_argsort(fit[lane], order, work)  # worst first; ties by position
        m = 0
        for j in range(P):
            if fit[lane, j] == -np.inf:
                m += 1
        for j in range(P):
            x = _select(fit[lane], sel[lane * 2 * P + 2 * j], order, m)
            y = _select(fit[lane], sel[lane * 2 * P + 2 * j + 1], order, m)
            i = lane * P + j
            c1, l1, c2, l2 = _cross(pop[lane, x], lens[lane, x], pop[lane, y], lens[lane, y],
                                    cross[i], cross[n + i], rates[0], rates[1], powers)
            children[lane, j], child_len[lane, j] = c1, l1
            children[lane, P + j], child_len[lane, P + j] = c2, l2
        for j in range(2 * P):
            f = lane * 2 * P + j
            if not (mut[0, f] < rates[2] or mut[7, f] < rates[4]):
                continue  # neither mutated nor appended to (what _mutate would return)
            children[lane, j], child_len[lane, j] = _mutate(children[lane, j], child_len[lane, j], limits[lane], mut, f,
                                                            n_a, n_o, rates[2], rates[3], rates[4], powers)


@_njit
def _survive(b_fit: Any, P: int, k: int, rejection: float, order_u: Any, keep_u: Any, slot_u: Any, keep: Any) -> None:
    """Steps (f)-(g) of :func:`~psrverify.transfer.genetic._survivors`: per lane, the ``P``
    batch indices of the next population, into ``keep [lanes, P]``."""
    lanes = b_fit.shape[0]
    order, slots = np.empty(2 * P, dtype=np.int64), np.empty(P, dtype=np.int64)
    count, work = np.empty(2 * P + 1, dtype=np.int64), np.empty(2 * P, dtype=np.int64)
    for lane in range(lanes):
        _argsort_uniforms(order_u[lane * 2 * P : (lane + 1) * 2 * P], order, count, work)
        for j in range(P):
            first, second = order[j], order[P + j]
            if b_fit[lane, first] >= b_fit[lane, second]:
                fitter, other = first, second
            else:
                fitter, other = second, first
            keep[lane, j] = fitter if keep_u[lane * P + j] < rejection else other
        if k:
            _argsort_uniforms(slot_u[lane * P : (lane + 1) * P], slots, count, work)
            for i in range(k):
                keep[lane, slots[i]] = 2 * P + i


@_njit
def _improve(b_fit: Any, batch: Any, b_len: Any, b_prob: Any, b_pred: Any,
             best_fit: Any, best_code: Any, best_len: Any, best_prob: Any, best_pred: Any) -> None:
    """:meth:`~psrverify.transfer.genetic._Best.improve`: each lane's first fittest, if fitter."""
    for lane in range(b_fit.shape[0]):
        i = np.argmax(b_fit[lane])
        if b_fit[lane, i] > best_fit[lane]:
            best_fit[lane], best_code[lane], best_len[lane] = b_fit[lane, i], batch[lane, i], b_len[lane, i]
            best_prob[lane] = b_prob[lane, i]
            best_pred[lane] = b_pred[lane, i]


@_njit
def start_search(pop: Any, lens: Any, src: Any, chi: Any, prefixes: Any, table: Any, readout: Any, powers: Any,
                 depth: int, variant: int, min_probability: float, fit: Any,
                 best_fit: Any, best_code: Any, best_len: Any, best_prob: Any, best_pred: Any) -> None:
    """Step (1) of :func:`~psrverify.transfer.genetic.search_offsets` on codes: the initial
    population ``pop``, ``lens`` ``[lanes, P]`` evaluated into ``fit``, and the best of each lane."""
    lanes, P = pop.shape
    prob, pred = np.empty((lanes, P)), np.empty((lanes, P, prefixes.shape[1]))
    _evaluate(pop, lens, src, chi, prefixes, table, readout, powers, depth, variant, min_probability, fit, prob, pred)
    for lane in range(lanes):
        i = np.argmax(fit[lane])
        best_fit[lane], best_code[lane], best_len[lane], best_prob[lane] = fit[lane, i], pop[lane, i], lens[lane, i], prob[lane, i]
        best_pred[lane] = pred[lane, i]


@_njit
def run_generations(g0: int, uniforms: Any, pool: Any, pool_len: Any, src: Any, chi: Any, limits: Any, prefixes: Any,
                    table: Any, readout: Any, powers: Any, depth: int, n_a: int, n_o: int, variant: int,
                    min_probability: float, k: int, rates: Any, rejection: float, pop: Any, lens: Any, fit: Any,
                    best_fit: Any, best_code: Any, best_len: Any, best_prob: Any, best_pred: Any,
                    traces: Any, fits: Any) -> None:
    """Generations ``g0, g0 + 1, ...`` (step 2 of :func:`~psrverify.transfer.genetic.search_offsets`
    on codes), one a row of ``uniforms [., 28 lanes P]`` (``_draw_uniforms``' layout), on the
    population ``pop``, ``lens``, ``fit`` ``[lanes, P]`` (updated in place).

    ``pool``, ``pool_len`` ``[lanes, P + G k]``: the random histories (the first P the initial
    population, then k fresh ones a generation); ``src``, ``chi``, ``limits``: each lane's
    source, target projection and longest history.  Keeps the best individual ever evaluated
    per lane in ``best_*``, and writes the best fitness after generation g into ``traces[g + 1]``
    and the population's fitness into ``fits[g + 1]``."""
    lanes, P = pop.shape
    R, n = prefixes.shape[1], lanes * P
    C = 2 * P + k
    batch, b_len = np.empty((lanes, C), dtype=np.int64), np.empty((lanes, C), dtype=np.int64)
    b_fit, b_prob, b_pred = np.empty((lanes, C)), np.empty((lanes, C)), np.empty((lanes, C, R))
    keep = np.empty((lanes, P), dtype=np.int64)
    for step in range(uniforms.shape[0]):
        g, u = g0 + step, uniforms[step]
        _breed(pop, lens, fit, limits, u, n, n_a, n_o, rates, powers, batch, b_len)
        start = P + g * k
        batch[:, 2 * P :], b_len[:, 2 * P :] = pool[:, start : start + k], pool_len[:, start : start + k]
        _evaluate(batch, b_len, src, chi, prefixes, table, readout, powers, depth, variant, min_probability,
                  b_fit, b_prob, b_pred)
        _improve(b_fit, batch, b_len, b_prob, b_pred, best_fit, best_code, best_len, best_prob, best_pred)
        traces[g + 1] = best_fit
        _survive(b_fit, P, k, rejection, u[24 * n : 26 * n], u[26 * n : 27 * n], u[27 * n : 28 * n], keep)
        for lane in range(lanes):
            for j in range(P):
                pop[lane, j], lens[lane, j], fit[lane, j] = batch[lane, keep[lane, j]], b_len[lane, keep[lane, j]], b_fit[lane, keep[lane, j]]
        fits[g + 1] = fit


@_njit
def sample_by_prefixes(groups: Any, lengths: Any, actions: Any, draws: Any, pairs: Any, n_o: int, depth: int,
                       K: int, steps: Any) -> None:
    """The loop of :func:`~psrverify.transfer.operators._sample_by_prefixes` on its pre-drawn
    ``actions``, ``draws`` ``[T, count]`` (``T`` the longest drawn length): each history's
    steps into ``steps [count, L]`` (filled with the pad) and its length into ``lengths``
    (shortened at a dead end), with the same cumulative sums and comparisons."""
    count, T = groups.shape[0], actions.shape[0]
    n_pairs = pairs.shape[1]
    pad = n_pairs
    cdf = np.empty(n_o)
    for i in range(count):
        row = groups[i] * K**depth + (K**depth - 1)  # the empty history: all pads
        for t in range(T):
            a = actions[t, i]
            for o in range(n_o):
                p = max(pairs[row, a * n_o + o], 0.0)
                cdf[o] = p if o == 0 else cdf[o - 1] + p
            draw = draws[t, i] * cdf[n_o - 1]
            obs = 0
            for o in range(n_o):
                if cdf[o] <= draw:
                    obs += 1
            obs = min(obs, n_o - 1)
            step_p = max(pairs[row, a * n_o + obs], 0.0)
            live = lengths[i] > t and step_p > 0
            if lengths[i] > t and not live:
                lengths[i] = t  # a dead end (float noise) stops there
            if live:
                pair = a * n_o + obs
                steps[i, t] = pair
                if t < depth:
                    row += (pair - pad) * K ** (depth - 1 - t)
