"""The genetic search for history offsets (paper sec. 4.3.2, Alg. 3's offset search).

A *history offset* ``H_o`` of a source is a history that, applied to the
source's initial prediction vector, puts the source in a configuration like
the target's now.  It maximises a fitness built from

* ``P(h)``, the probability of the history from the source's start (the
  numerator ``m_h · b^s(ε)`` of Eq. (s1)), and
* the similarity ``chi^S(V, h) · chi^T(V, h^T)`` of the two tasks'
  projections onto the validating tests V.

The fitness (:attr:`GeneticParams.fitness`, four variants) is in
:mod:`psrverify.transfer.fitness`; the batched evaluation of a population in
:mod:`psrverify.transfer.offsets`; sampling, crossover and mutation in
:mod:`psrverify.transfer.operators`; the exhaustive optimum in
:mod:`psrverify.transfer.exhaustive`.

The search (sec. 4.3.2 and 5) reads top to bottom in :func:`search_offsets`:

1. ``population`` random histories of random length ``0..L`` with
   ``L = min(rank of the source, max_length)``; "random" means sampled from the
   source itself under uniformly random actions, so every one is possible.
2. Each of ``generations`` generations:

   a. rank-based selection: the individuals are ranked by fitness (worst = 1)
      and ``population`` pairs are drawn with probability proportional to rank
      (impossible individuals get weight 0);
   b. each pair is crossed over with probability ``crossover`` at a cut point
      ``c`` in ``1..max(len)``; cut points up to ``min(len)`` weigh
      ``short_cut_weight`` times more (shorter children); children are
      ``x[:c] + y[c:]`` and ``y[:c] + x[c:]``; an uncrossed pair is copied;
   c. each child is mutated with probability ``mutation``: with probability
      ``indel`` one step is inserted or deleted (even odds, as length allows),
      else one step's action or observation is changed to another uniformly;
   d. with probability ``append`` a step is appended (as length allows): a
      uniformly random one or a copy of the last (even odds);
   e. the ``2 * population`` children are evaluated in one batch, together with
      the generation's ``round(reinit * population)`` fresh random histories;
   f. rejection: the children are paired at random and the fitter of each pair
      survives with probability ``rejection``, the other otherwise;
   g. ``round(reinit * population)`` survivors chosen at random are replaced
      by the fresh random histories.

3. The best individual *ever evaluated* is returned (elitism outside the
   population: the population itself is not elitist, as in the paper).

Several sources, and several target configurations (episodes run in lockstep), are
searched at once as independent *lanes* of one vectorised computation
(:func:`search_offsets`).  On integer codes, steps (1)-(3) run compiled with numba
(:mod:`psrverify.transfer.kernels`) on the same uniforms, with the same numbers, unless numba
is missing or ``PSRVERIFY_NO_NUMBA=1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.params import FITNESS_VARIANTS, GeneticParams  # re-exported: they live in psrverify.params
from psrverify.transfer import kernels
from psrverify.transfer.codes import codes_fit, crossover_codes, decode_rows, encode_rows, mutate_codes, powers
from psrverify.transfer.fitness import history_fitness
from psrverify.transfer.offsets import Offset, OffsetGroup, OffsetProblem, offset_of
from psrverify.transfer.operators import crossover, mutate, sample_histories

__all__ = ["GeneticParams", "FITNESS_VARIANTS", "search_offset", "search_offsets"]


def _finite_mean(fitness: np.ndarray) -> np.ndarray:
    """Mean of each row's finite entries (nan for a row with none), over the last axis."""
    finite = np.isfinite(fitness)
    count = finite.sum(axis=-1)
    total = np.where(finite, fitness, 0.0).sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _select_by_rank(fit: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Per row of ``fit [S, P]``, one individual per uniform of ``u [S, n]``, drawn with
    probability proportional to its rank (worst = 1; impossible individuals weigh 0, uniform
    if all are impossible): the inverse CDF over the individuals in rank order, where the CDF
    of rank ``r`` is ``(r (r + 1) - m (m + 1)) / 2`` with ``m`` impossible ones, solved in
    closed form (then corrected by one where rounding put it off by one)."""
    P = fit.shape[1]
    order = np.argsort(fit, axis=1, kind="stable")  # worst first; ties by position
    m = np.count_nonzero(fit == -np.inf, axis=1)[:, None].astype(np.float64)
    base = m * (m + 1.0)
    total = (P * (P + 1.0) - base) / 2.0
    v = u * total
    rank = np.floor((np.sqrt(1.0 + 4.0 * (2.0 * v + base)) - 1.0) / 2.0) + 1.0
    rank = np.where((rank * (rank + 1.0) - base) / 2.0 <= v, rank + 1.0, rank)
    rank = np.where(((rank - 1.0) * rank - base) / 2.0 > v, rank - 1.0, rank)
    rank = np.where(total > 0, np.clip(rank, m + 1.0, P), np.minimum(np.floor(u * P) + 1.0, P))
    return np.take_along_axis(order, rank.astype(np.int64) - 1, axis=1)


@dataclass(frozen=True)
class _Lanes:
    """The independent searches of one call: lane ``b * S + s`` is source s against target
    configuration b."""

    batched: bool  # chi_target was [B, |V|]
    B: int
    S: int
    source: np.ndarray  # [lanes]: each lane's source
    chi: np.ndarray  # [lanes, |V|]: each lane's target projection

    @property
    def count(self) -> int:
        return self.B * self.S


def _lanes(group: OffsetGroup, chi_target: np.ndarray) -> _Lanes:
    """Check ``chi_target`` ([|V|] or [B, |V|]) and lay out the lanes."""
    chi = np.asarray(chi_target, dtype=np.float64)
    n_v = group.validating.shape[2]
    if chi.shape[-1:] != (n_v,) or chi.ndim not in (1, 2):
        raise InvalidArgument(
            f"chi_target must have one entry per validating test ({n_v}), got shape {chi.shape}"
        )
    batched = chi.ndim == 2
    chis = chi if batched else chi[None, :]
    B, S = chis.shape[0], group.size
    return _Lanes(batched, B, S, np.tile(np.arange(S), B), np.repeat(chis, S, axis=0))


class _Uniforms(NamedTuple):
    """One generation's uniforms, drawn in one batch and cut in this order."""

    sel: np.ndarray
    cross: np.ndarray
    mut: np.ndarray
    order: np.ndarray
    keep: np.ndarray
    slots: np.ndarray


def _draw_uniforms(rng: np.random.Generator, n: int) -> _Uniforms:
    """The uniforms of one generation for ``n`` = lanes * P individuals."""
    cuts = np.cumsum([0, 2 * n, 2 * n, 20 * n, 2 * n, n, n])
    u = rng.random(int(cuts[-1]))
    return _Uniforms(*(u[cuts[j] : cuts[j + 1]] for j in range(6)))


def _evaluate_lanes(
    group: OffsetGroup, lanes: _Lanes, batch: np.ndarray, lens: np.ndarray, params: GeneticParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fitness, probability and prediction of ``batch`` (``[lanes, m, L]`` rows or ``[lanes, m]``
    codes) of lengths ``lens [lanes, m]``, one batched evaluation."""
    n_lanes, m = lens.shape
    chi = lanes.chi[0] if lanes.B == 1 else np.repeat(lanes.chi, m, axis=0)
    owners = np.repeat(lanes.source, m)
    if batch.ndim == 2:
        fit, prob, pred = group.evaluate_codes(
            owners, batch.reshape(n_lanes * m), lens.reshape(n_lanes * m), chi, params.fitness, params.min_probability
        )
    else:
        fit, prob, pred = group.evaluate(
            owners, batch.reshape(n_lanes * m, -1), chi, params.fitness, params.min_probability
        )
    return fit.reshape(n_lanes, m), prob.reshape(n_lanes, m), pred.reshape(n_lanes, m, -1)


@dataclass(frozen=True)
class _Best:
    """The best individual so far, per lane (arrays updated in place)."""

    fit: np.ndarray
    row: np.ndarray
    length: np.ndarray
    prob: np.ndarray
    pred: np.ndarray

    @staticmethod
    def of(fit: np.ndarray, pop: np.ndarray, lens: np.ndarray, prob: np.ndarray, pred: np.ndarray) -> _Best:
        sel = np.arange(fit.shape[0])
        i = np.argmax(fit, axis=1)
        return _Best(fit[sel, i].copy(), pop[sel, i].copy(), lens[sel, i].copy(), prob[sel, i].copy(), pred[sel, i].copy())

    def improve(self, fit: np.ndarray, batch: np.ndarray, lens: np.ndarray, prob: np.ndarray, pred: np.ndarray) -> None:
        sel = np.arange(fit.shape[0])
        i = np.argmax(fit, axis=1)
        better = fit[sel, i] > self.fit
        if better.any():
            w, j = sel[better], i[better]
            self.fit[w], self.row[w], self.length[w] = fit[w, j], batch[w, j], lens[w, j]
            self.prob[w], self.pred[w] = prob[w, j], pred[w, j]


def _breed(
    group: OffsetGroup,
    params: GeneticParams,
    pop: np.ndarray,
    lens: np.ndarray,
    fit: np.ndarray,
    limits: np.ndarray,
    u: _Uniforms,
) -> tuple[np.ndarray, np.ndarray]:
    """Steps (a)-(d): 2P children per lane (``[lanes, 2P, L]`` rows, or ``[lanes, 2P]`` codes)
    and their lengths."""
    lanes, P = lens.shape
    shape = pop.shape[2:]
    n = lanes * P
    # (a) rank-based selection of P pairs per lane.
    parents = _select_by_rank(fit, u.sel.reshape(lanes, 2 * P)) + (np.arange(lanes) * P)[:, None]
    x, y = parents[:, 0::2].reshape(n), parents[:, 1::2].reshape(n)
    flat_pop, flat_len = pop.reshape(n, *shape), lens.reshape(n)
    codes = not shape
    # (b) crossover.
    cross = crossover_codes if codes else crossover
    c1, l1, c2, l2 = cross(group, flat_pop[x], flat_len[x], flat_pop[y], flat_len[y], params, u.cross.reshape(2, n))
    children = np.concatenate([c1.reshape(lanes, P, *shape), c2.reshape(lanes, P, *shape)], axis=1).reshape(2 * n, *shape)
    child_len = np.concatenate([l1.reshape(lanes, P), l2.reshape(lanes, P)], axis=1).reshape(2 * n)
    # (c, d) mutation and appending.
    (mutate_codes if codes else mutate)(group, children, child_len, limits, params, u.mut.reshape(10, 2 * n))
    return children.reshape(lanes, 2 * P, *shape), child_len.reshape(lanes, 2 * P)


def _survivors(b_fit: np.ndarray, P: int, k: int, rejection: float, u: _Uniforms) -> np.ndarray:
    """Steps (f)-(g): per lane, the P batch indices that make the next population."""
    lanes = b_fit.shape[0]
    rows = np.arange(lanes)[:, None]
    # (f) rejection: random pairs of children, the fitter survives w.p. `rejection`.
    order = np.argsort(u.order.reshape(lanes, 2 * P), axis=1)
    first, second = order[:, :P], order[:, P:]
    first_wins = b_fit[rows, first] >= b_fit[rows, second]
    fitter = np.where(first_wins, first, second)
    other = np.where(first_wins, second, first)
    keep = np.where(u.keep.reshape(lanes, P) < rejection, fitter, other)
    # (g) re-initialisation: k random survivors give way to the fresh histories.
    if k:
        slots = np.argsort(u.slots.reshape(lanes, P), axis=1)[:, :k]
        keep[rows, slots] = 2 * P + np.arange(k)
    return keep


def _lane_offsets(
    group: OffsetGroup,
    lanes: _Lanes,
    best: _Best,
    traces: list[np.ndarray],
    means: list[np.ndarray],
    evaluations: int,
    params: GeneticParams,
) -> tuple[Offset, ...] | list[tuple[Offset, ...]]:
    """One :class:`Offset` per lane, grouped per target configuration."""
    trace = np.array(traces).T.tolist()  # [lanes][G + 1]: one conversion for every lane
    mean_trace = np.array(means).T.tolist()
    out = []
    for lane in range(lanes.count):
        problem = group.problems[lane % lanes.S]
        target = lanes.chi[lane]
        fitness, row, length = best.fit[lane], best.row[lane], int(best.length[lane])
        probability, prediction = best.prob[lane], best.pred[lane]
        if row.ndim == 0:
            row = decode_rows(group, row[None])[0]
        if not np.isfinite(fitness):
            # Only if every individual fell below min_probability; the empty history is the fallback.
            fitness, probability, prediction = history_fitness(
                problem.psr, problem.validating, target, (), params.fitness, params.min_probability
            )
            length = 0
        out.append(
            offset_of(
                problem,
                target,
                problem.decode(row, length),
                fitness,
                probability,
                prediction,
                evaluations,
                tuple(trace[lane]),
                tuple(mean_trace[lane]),
            )
        )
    S = lanes.S
    per_target = [tuple(out[b * S : (b + 1) * S]) for b in range(lanes.B)]
    return per_target if lanes.batched else per_target[0]


def _search_compiled(
    group: OffsetGroup,
    lanes: _Lanes,
    pool: np.ndarray,
    pool_len: np.ndarray,
    params: GeneticParams,
    rng: np.random.Generator,
    k: int,
) -> tuple[_Best, list[np.ndarray], list[np.ndarray]]:
    """Steps (1)-(2g) and elitism on codes, compiled (:mod:`psrverify.transfer.kernels`): the
    uniforms drawn a few generations at a time into one reused buffer (the same stream as
    ``_draw_uniforms`` a generation), the same numbers as the numpy loop of :func:`search_offsets`."""
    P, G = params.population, params.generations
    n, count, R = lanes.count * P, lanes.count, group.initial.shape[1]
    best = _Best(np.empty(count), np.empty(count, dtype=np.int64), np.empty(count, dtype=np.int64), np.empty(count), np.empty((count, R)))
    traces, fits = np.empty((G + 1, count)), np.empty((G + 1, count, P))
    pool, pool_len, chi = np.ascontiguousarray(pool), np.ascontiguousarray(pool_len), np.ascontiguousarray(lanes.chi)
    pop, lens = pool[:, :P].copy(), pool_len[:, :P].copy()
    model = (group.prefixes, group.table, group.readout, powers(group), group.prefix_depth)
    variant, floor = kernels.VARIANT_CODES[params.fitness], float(params.min_probability)
    kernels.start_search(pop, lens, lanes.source, chi, *model, variant, floor, fits[0], best.fit, best.row, best.length, best.prob, best.pred)
    traces[0], fit = best.fit, fits[0].copy()
    rates = np.array([params.crossover, params.short_cut_weight, params.mutation, params.indel, params.append])
    chunk = max(1, min(G, kernels.UNIFORMS_CHUNK // (28 * n)))
    buffer = np.empty((chunk, 28 * n))
    for g0 in range(0, G, chunk):
        u = buffer[: min(chunk, G - g0)]
        rng.random(out=u)
        kernels.run_generations(
            g0, u, pool, pool_len, lanes.source, chi, group.max_lengths[lanes.source], *model[:4], group.prefix_depth,
            group.n_actions, group.n_observations, variant, floor, k, rates, float(params.rejection),
            pop, lens, fit, best.fit, best.row, best.length, best.prob, best.pred, traces, fits,
        )
    return best, list(traces), list(_finite_mean(fits))


def search_offsets(
    group: OffsetGroup,
    chi_target: np.ndarray,
    params: GeneticParams,
    rng: np.random.Generator,
    *,
    codes: bool | None = None,
) -> tuple[Offset, ...] | list[tuple[Offset, ...]]:
    """The genetic search (module docstring) for every source of ``group``.

    ``chi_target`` is chi^T(V, h) ``[|V|]``: the result is one :class:`Offset` per
    source.  Or it is ``[B, |V|]``, B target configurations at once (B episodes
    run in lockstep): the result is a list of B such tuples.  Every (target,
    source) *lane* is an independent search; all lanes run as one vectorised
    computation.  Histories are held as integer codes (:mod:`psrverify.transfer.codes`) when
    they fit (``codes=None``), else as padded rows; both give the same result.
    """
    lanes = _lanes(group, chi_target)
    codes = codes_fit(group) if codes is None else codes and codes_fit(group)
    P, G = params.population, params.generations
    k = min(int(round(params.reinit * P)), P)
    C = 2 * P + k  # evaluated per lane and generation: the children, then the fresh histories
    # Every random history the search will need, sampled in one batch: [lanes, P + G k].
    per = P + G * k
    pool, pool_len = sample_histories(group, np.repeat(lanes.source, per), rng)
    L = pool.shape[1]
    pool = encode_rows(group, pool).reshape(lanes.count, per) if codes else pool.reshape(lanes.count, per, L)
    pool_len = pool_len.reshape(lanes.count, per)
    if codes and kernels.compiled():
        best, traces, means = _search_compiled(group, lanes, pool, pool_len, params, rng, k)
        return _lane_offsets(group, lanes, best, traces, means, P + G * C, params)
    pop, lens = pool[:, :P].copy(), pool_len[:, :P].copy()
    fit, prob, pred = _evaluate_lanes(group, lanes, pop, lens, params)
    best = _Best.of(fit, pop, lens, prob, pred)
    traces = [best.fit.copy()]
    means = [_finite_mean(fit)]
    limits = np.repeat(group.max_lengths[lanes.source], 2 * P)
    rows = np.arange(lanes.count)[:, None]
    for g in range(G):
        u = _draw_uniforms(rng, lanes.count * P)
        children, child_len = _breed(group, params, pop, lens, fit, limits, u)
        # (e) one batched evaluation: the children and this generation's fresh histories.
        start = P + g * k
        batch = np.concatenate([children, pool[:, start : start + k]], axis=1)
        batch_len = np.concatenate([child_len, pool_len[:, start : start + k]], axis=1)
        b_fit, b_prob, b_pred = _evaluate_lanes(group, lanes, batch, batch_len, params)
        best.improve(b_fit, batch, batch_len, b_prob, b_pred)
        traces.append(best.fit.copy())
        keep = _survivors(b_fit, P, k, params.rejection, u)
        pop, lens, fit = batch[rows, keep], batch_len[rows, keep], b_fit[rows, keep]
        means.append(_finite_mean(fit))
    return _lane_offsets(group, lanes, best, traces, means, P + G * C, params)


def search_offset(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    params: GeneticParams,
    rng: np.random.Generator,
) -> Offset:
    """The genetic search for the history offset H_o of one source (module docstring);
    ``chi_target`` is chi^T(V, h), the target's projection onto the validating tests now."""
    chi_target = np.asarray(chi_target, dtype=np.float64)
    if chi_target.ndim != 1:
        raise InvalidArgument(f"chi_target must be one projection [|V|], got shape {chi_target.shape}")
    return cast(tuple[Offset, ...], search_offsets(problem.group, chi_target, params, rng))[0]
