"""Step 4 of the sweep, per candidate: the target's projections and optimal actions, and each
source's exhaustive optimum offset with a perfect (QMDP) source policy after it."""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from psrverify.experiments.coverage import offered_actions
from psrverify.experiments.designs.returns import CellMDP, cell_mdp
from psrverify.facts import MazeFacts
from psrverify.notation import Steps, format_paper
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams
from psrverify.psr.build import build_psr
from psrverify.transfer.fitness import fitness_from_projections
from psrverify.transfer.genetic import GeneticParams
from psrverify.transfer.projection import encode_tests, validating_matrix

__all__ = ["TargetView", "SourceScreen", "target_view", "screen_source", "view_job", "source_job"]


@dataclass(frozen=True)
class TargetView:
    """A target candidate as the screen sees it: chi^T(V | b) at the start and at each probe
    cell (exact, then rounded) and the target's optimal actions there (exact MDP); with
    ``cells`` (the return screen, :mod:`~psrverify.experiments.designs.returns`), also at the
    point belief on every free cell but the pellet: those configurations follow the start and
    the probes, in ``cells.cells`` order, from index :attr:`cell_offset`.  ``states``: the
    optimal actions of every cell that has one (for the exact coverage)."""

    rows: tuple[str, ...]
    configs: tuple[str, ...]
    chi: tuple[tuple[float, ...], ...]
    optimal: tuple[tuple[str, ...], ...]
    cells: CellMDP | None = None
    states: tuple[tuple[str, ...], ...] = ()

    @property
    def cell_offset(self) -> int:
        """The index of the first cell configuration (after the start and the probes)."""
        return len(self.configs) - (len(self.cells.cells) if self.cells is not None else 0)


@dataclass(frozen=True)
class SourceScreen:
    """One source candidate's exhaustive optimum offset against each of K target configurations
    (one entry per configuration): the offset, its similarity (the fitness), P(H_o), the
    correlation of the projections, and the perfect source policy's action at b^S(H_o)
    (ties: the first in N, E, S, W); ``offered``: every action optimal in one of its states
    (exact MDP, by name: the exact coverage)."""

    rows: tuple[str, ...]
    length: int
    offsets: tuple[str, ...]
    similarity: np.ndarray
    probability: np.ndarray
    correlation: np.ndarray
    actions: tuple[str, ...]
    offered: tuple[str, ...] = ()


def target_view(
    rows: tuple[str, ...],
    probes: tuple[str, ...],
    params: PocmanParams,
    tests: tuple[Steps, ...],
    horizon: int | None = None,
) -> TargetView:
    """The target's projections and optimal actions at the start and at every probe cell; with
    ``horizon`` (episode steps), also at every free cell for the return screen."""
    ctx = MazeFacts(Maze(rows), params, name="target", strict=False)
    pomdp = ctx.pomdp
    encoded = encode_tests(pomdp, tests, what="validating test")
    outcomes = [pomdp.outcome_vector(t) for t in encoded]
    cells = cell_mdp(ctx.maze, params, ctx.mdp, horizon) if horizon is not None else None
    configs = ("start", *probes, *(cells.cells if cells is not None else ()))
    chis = []
    optimal = []
    for config in configs:
        if config == "start":
            belief = pomdp.start
            start = ctx.maze.starts
            best = ctx.mdp.optimal(start[0]) if len(start) == 1 else ctx.mdp.optimal_at(ctx.start_belief())[0]
        else:
            cell = ctx.maze.cell_of(config)
            belief = tuple(Fraction(int(c == cell)) for c in ctx.maze.cells)
            best = ctx.mdp.optimal(cell) if cell in ctx.mdp.q else ()
        chis.append(tuple(float(sum((b * u for b, u in zip(belief, out) if b), Fraction(0))) for out in outcomes))
        optimal.append(best)
    states = tuple(ctx.mdp.optimal(c) for c in sorted(ctx.mdp.q))
    return TargetView(rows, configs, tuple(chis), tuple(optimal), cells, states)


def _histories(psr: Any, length: int, min_probability: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every possible history up to ``length`` (empty first, then by length, indices ascending:
    the order of :func:`~psrverify.transfer.genetic.exhaustive_offset`): step codes ``[H, length]``
    (-1 pads), lengths ``[H]``, unnormalised prediction vectors ``[H, r]``."""
    r = psr.rank
    flat = psr.M.reshape(-1, r, r)
    n_pairs = flat.shape[0]
    m_empty = psr.m_test(())
    q = np.asarray(psr.initial, dtype=np.float64)[None, :]
    hist = np.full((1, length), -1, dtype=np.int64)
    all_q, all_h, all_len = [q], [hist], [np.zeros(1, dtype=np.int64)]
    for k in range(length):
        q = np.einsum("kr,prs->kps", q, flat).reshape(-1, r)
        hist = np.repeat(hist, n_pairs, axis=0)
        hist[:, k] = np.tile(np.arange(n_pairs), hist.shape[0] // n_pairs)
        alive = q @ m_empty > min_probability
        q, hist = q[alive], hist[alive]
        all_q.append(q)
        all_h.append(hist)
        all_len.append(np.full(q.shape[0], k + 1, dtype=np.int64))
        if not q.shape[0]:
            break
    return np.concatenate(all_h), np.concatenate(all_len), np.concatenate(all_q)


def _undominated(points: np.ndarray, block: int = 512) -> np.ndarray:
    """Indices (ascending) of the rows no other row can beat for any strictly positive weight:
    drop exact duplicates but the first, and every row some other row is >= in every
    coordinate (and different from)."""
    _, first = np.unique(points, axis=0, return_index=True)
    rows = np.sort(first)
    order = rows[np.argsort(-points[rows].sum(axis=1), kind="stable")]
    kept = np.zeros((0, points.shape[1]))
    kept_index: list[np.ndarray] = []
    for start in range(0, order.shape[0], block):
        idx = order[start : start + block]
        cand = points[idx]
        alive = np.ones(len(idx), dtype=bool)
        if kept.shape[0]:
            alive &= ~np.any(np.all(kept[None, :, :] >= cand[:, None, :], axis=2), axis=1)
        inner = np.asarray(np.all(cand[None, :, :] >= cand[:, None, :], axis=2))  # inner[i, j]: j >= i everywhere
        np.fill_diagonal(inner, False)
        alive &= ~np.any(inner, axis=1)
        kept = np.vstack([kept, cand[alive]])
        kept_index.append(idx[alive])
    return np.sort(np.concatenate(kept_index)) if kept_index else np.zeros(0, dtype=np.int64)


def screen_source(
    rows: tuple[str, ...],
    chis: np.ndarray,
    params: PocmanParams,
    tests: tuple[Steps, ...],
    genetic: GeneticParams,
    length: int,
) -> SourceScreen:
    """The exhaustive optimum offset of one source (every possible history up to
    ``min(length, rank, max_length)`` steps, the fitness variant of ``genetic``; the first
    among equals, as :func:`~psrverify.transfer.genetic.exhaustive_offset`) against each row
    of ``chis`` ``[K, |V|]``, and the perfect source policy's action after it.

    For the ``product`` fitness only histories whose unnormalised projection ``P(h) chi^S(h)``
    no other one dominates can be optimal, so the rest are not scored (:func:`_best_histories`)."""
    ctx = MazeFacts(Maze(rows), params, name="source", strict=False)
    pomdp = ctx.pomdp
    exact = build_psr(pomdp)
    psr = exact.to_float()
    m_v = np.asarray(validating_matrix(pomdp, exact, tests), dtype=np.float64)
    length = min(length, psr.rank, genetic.max_length)
    hist, lengths, q = _histories(psr, length, genetic.min_probability)
    chis = np.asarray(chis, dtype=np.float64).reshape(-1, m_v.shape[1])
    probability = q @ psr.m_test(())
    chi_s = (q / probability[:, None]) @ m_v
    n_o = psr.n_observations
    cells = ctx.maze.cells
    pellet = ctx.maze.pellet
    policies: dict[int, tuple[str, str]] = {}

    def chosen(h: int) -> tuple[str, str]:
        if h not in policies:
            encoded = tuple((int(x) // n_o, int(x) % n_o) for x in hist[h, : lengths[h]])
            belief = pomdp.belief_after(encoded)
            # Mass on the pellet cell costs the same for every action (it resets): left out.
            weights = {c: b for c, b in zip(cells, belief) if b and c != pellet}
            best = ctx.mdp.optimal_at(weights)[0] if weights else DIRECTIONS
            policies[h] = (format_paper(pomdp.names(encoded)) if encoded else "ε", best[0])
        return policies[h]

    best, similarity = _best_histories(probability, chi_s, q @ m_v, chis, genetic)
    prob = probability[best]
    corr = _row_correlation(chi_s[best], chis)
    offsets, actions = [], []
    for h in best:
        offset, action = chosen(int(h))
        offsets.append(offset)
        actions.append(action)
    offered = offered_actions(ctx.mdp)
    return SourceScreen(
        rows, length, tuple(offsets), similarity, prob, corr, tuple(actions), tuple(a for a in DIRECTIONS if a in offered)
    )


def _scores(probability: np.ndarray, chi_s: np.ndarray, chis: np.ndarray, genetic: GeneticParams) -> np.ndarray:
    """Fitness ``[K, H]`` of every history against every target configuration."""
    K, H = chis.shape[0], probability.shape[0]
    fit = np.empty((K, H))
    if H <= K:  # one column per history, every configuration at once
        for h in range(H):
            fit[:, h] = fitness_from_projections(
                np.full(K, probability[h]), np.broadcast_to(chi_s[h], chis.shape), chis, genetic.fitness,
                genetic.min_probability,
            )
    else:
        for k in range(K):
            fit[k] = fitness_from_projections(probability, chi_s, chis[k], genetic.fitness, genetic.min_probability)
    return fit


def _best_histories(
    probability: np.ndarray, chi_s: np.ndarray, weights: np.ndarray, chis: np.ndarray, genetic: GeneticParams
) -> tuple[np.ndarray, np.ndarray]:
    """For each target configuration, the index of the best history (the first among equals)
    and its fitness.  For the ``product`` fitness ``P(h) chi^S(h) . chi^T = w_h . chi^T`` with
    ``chi^T >= 0``: configurations are grouped by which tests they give positive probability,
    and in each group only histories whose ``w`` no other one dominates on those tests are
    scored (:func:`_undominated`); the others can never be the first best."""
    K = chis.shape[0]
    best = np.zeros(K, dtype=np.int64)
    similarity = np.zeros(K)
    if genetic.fitness == "product" and (chis >= 0).all():
        support = chis > 0
        patterns, group = np.unique(support, axis=0, return_inverse=True)
        for g, pattern in enumerate(patterns):
            rows = np.flatnonzero(group.reshape(-1) == g)
            candidates = _undominated(weights[:, pattern]) if pattern.any() else np.zeros(1, dtype=np.int64)
            fit = _scores(probability[candidates], chi_s[candidates], chis[rows], genetic)
            pick = np.argmax(fit, axis=1)
            best[rows] = candidates[pick]
            similarity[rows] = fit[np.arange(rows.shape[0]), pick]
        return best, similarity
    fit = _scores(probability, chi_s, chis, genetic)
    best = np.argmax(fit, axis=1)  # histories are in enumeration order
    return best, fit[np.arange(K), best]


def _row_correlation(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`~psrverify.transfer.projection.correlation` of each row pair (nan if one is constant)."""
    dx = x - x.mean(axis=1, keepdims=True)
    dy = y - y.mean(axis=1, keepdims=True)
    denominator = np.sqrt(np.einsum("kv,kv->k", dx, dx) * np.einsum("kv,kv->k", dy, dy))
    numerator = np.einsum("kv,kv->k", dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denominator == 0.0, np.nan, numerator / np.where(denominator == 0.0, 1.0, denominator))


def view_job(job: tuple[Any, ...]) -> TargetView:
    """:func:`target_view` as one executor job."""
    return target_view(*job)


def source_job(job: tuple[Any, ...]) -> SourceScreen:
    """:func:`screen_source` as one executor job."""
    return screen_source(*job)
