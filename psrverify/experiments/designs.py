"""Every design the paper's stated facts allow, and each claim over them (DESIGN gap 5).

The paper's maze figures are lost, so one hand-made design per set is a
choice, not the paper.  :func:`enumerate_designs` takes a spec whose tasks
carry checkable facts (:mod:`psrverify.facts`) and

1. enumerates, for each maze task, every maze in a bounding box: every
   connected set of free cells (4-neighbourhood), one start cell and one
   pellet cell on it, drawn in its own bounding box.  Translations inside the
   box are the same maze and are generated once (the shape touches the first
   row and the first column).  Mirrors and rotations are *not* identified:
   they exchange which action moves which way (and, for most sensor sets,
   which wall a sensor sees), so a mirrored maze is a different task for
   facts, tests and policies written with the action names N, E, S, W.  A maze with a
   free cell the agent never reaches (it lies beyond the pellet, which resets) nor senses
   (it is not next to the pellet) behaves exactly as the maze without it, so it is a
   duplicate and is counted under :data:`UNREACHED` -- for tasks whose facts neither
   count free cells nor name cells (those facts tell the two mazes apart);
2. keeps those that satisfy the task's facts exactly, checking the cheap
   facts first (free cells, sensors, noise-free walks, shortest paths, then
   the exact MDP, then exact PSR discovery last; everything one candidate's
   facts share is computed once, :class:`~psrverify.facts.MazeFacts`), and
   counts which fact eliminated each candidate (the first that fails, in that
   order);
3. combines one consistent maze per source and one per target (with every
   probe cell the target's ``at: probe`` facts allow) into designs, keeping
   the combinations that satisfy the cross-task facts (``resembles:
   target_start``);
4. screens the paper's claims on every design (:func:`claim_grid`):
   Algorithm 3's decision at the target's start and at the probe state with
   the *exhaustive* optimum offset up to ``experiment.exhaustive_length``
   steps (instead of the genetic search) and a *perfect* source policy (the
   exact MDP's Q-values weighted by the exact source belief after the offset,
   QMDP, instead of source Q-learning);
5. confirms a uniform sample of the designs (``confirm``) with the real pipeline at the
   spec's settings (:mod:`psrverify.experiments.confirm`: the genetic search, each
   source's Q-learning, the returns over the spec's trials), which also measures the
   return claims, which cannot be screened.

The per-shape work (:func:`screen_shape`) and the per-source screen
(:func:`screen_source`) are pure top-level functions of plain values, mapped
by :func:`map_jobs` over a local process pool (or any executor with ``map``);
the results do not depend on the number of workers (no randomness at all).
"""

from __future__ import annotations

import itertools
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any, TypeVar

import numpy as np

from psrverify.executor import Executor, executor_for, run_jobs
from psrverify.errors import InvalidArgument, SpecError, did_you_mean
from psrverify.validation import check_int, check_seed, is_integer
from psrverify.experiments.confirm import ConfirmBase, confirm_designs, sample_indices
from psrverify.experiments.setup import PAPER_TRIALS, prepare
from psrverify.facts import (
    ExactMDP,
    Fact,
    FactSpec,
    MazeFacts,
    check_fact,
    compile_fact,
    noise_free_walks,
    target_start_key,
)
from psrverify.notation import Steps, format_paper, observation_label
from psrverify.pocman import DIRECTIONS, FREE, PELLET, START, WALL, Cell, Maze, PocmanParams
from psrverify.psr.build import build_psr
from psrverify.transfer.fitness import fitness_from_projections
from psrverify.transfer.genetic import GeneticParams
from psrverify.transfer.projection import encode_tests, validating_matrix

__all__ = [
    "TaskSpace",
    "Candidate",
    "ShapeOutcome",
    "TargetView",
    "SourceScreen",
    "DesignClaim",
    "Decisions",
    "Design",
    "DesignSweep",
    "SET2_DECISIONS",
    "decisions_from_paper",
    "CLAIM_START",
    "CLAIM_PROBE",
    "UNREACHED",
    "connected_shapes",
    "maze_rows",
    "screen_shape",
    "screen_source",
    "target_view",
    "claim_grid",
    "map_jobs",
    "DEFAULT_CONFIRM",
    "enumerate_designs",
    "screen_design",
]

Progress = Callable[[int, int], None]
T = TypeVar("T")
R = TypeVar("R")

#: Largest bounding box (cells) enumerated.
MAX_BOX_CELLS = 25


# ============================================================ the candidates
@dataclass(frozen=True)
class TaskSpace:
    """What enumerating one task needs: its sensor/slip/reward parameters and facts.

    ``facts`` are the task's own and the spec-level facts that need no other
    task, cheapest first; ``cross`` those that need the target
    (``resembles: target_start``), checked when designs are combined.
    """

    name: str
    role: str | None
    params: PocmanParams
    facts: tuple[Fact, ...]
    cross: tuple[Fact, ...]
    box: tuple[int, int]
    dedupe_unreached: bool = True


@dataclass(frozen=True)
class Candidate:
    """A maze that satisfies its task's facts: its rows (pocman syntax) and, for a target
    with ``at: probe`` facts, every cell where they hold (otherwise empty)."""

    rows: tuple[str, ...]
    probes: tuple[str, ...] = ()


@dataclass(frozen=True)
class ShapeOutcome:
    """One shape's placements: how many, which fact eliminated how many, which remain."""

    enumerated: int
    eliminated: tuple[tuple[str, int], ...]
    consistent: tuple[Candidate, ...]


def connected_shapes(box: tuple[int, int]) -> tuple[tuple[Cell, ...], ...]:
    """Every connected set of cells of a ``rows x cols`` box, up to translation (the set touches
    row 1 and column 1), cells counted from 1, each set sorted, the sets in a fixed order."""
    rows, cols = box
    cells = [(r, c) for r in range(1, rows + 1) for c in range(1, cols + 1)]
    order = {cell: i for i, cell in enumerate(cells)}

    def neighbours(cell: Cell) -> list[Cell]:
        r, c = cell
        return [n for n in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)) if n in order]

    found: list[tuple[Cell, ...]] = []
    # Connected sets whose first cell in reading order is ``root``, each grown once
    # (Redelmeier: extend by an untried neighbour, never revisit excluded ones).
    for root in cells:
        if root[0] != 1:
            break

        def grow(current: list[Cell], untried: list[Cell], excluded: set[Cell]) -> None:
            while untried:
                cell = untried.pop()
                new = [
                    n
                    for n in neighbours(cell)
                    if order[n] > order[root] and n not in excluded and n not in current and n not in untried
                ]
                excluded_here = excluded | set(new)
                current.append(cell)
                found.append(tuple(sorted(current)))
                grow(current, untried + new, excluded_here)
                current.pop()
                excluded = excluded | {cell}

        grow([], [root], {root})
    return tuple(s for s in found if min(c for _, c in s) == 1)


def maze_rows(shape: Sequence[Cell], start: Cell, pellet: Cell) -> tuple[str, ...]:
    """The rows of a maze in its bounding box (pocman syntax)."""
    height = max(r for r, _ in shape)
    width = max(c for _, c in shape)
    free = set(shape)
    out = []
    for r in range(1, height + 1):
        line = []
        for c in range(1, width + 1):
            cell = (r, c)
            line.append(START if cell == start else PELLET if cell == pellet else FREE if cell in free else WALL)
        out.append("".join(line))
    return tuple(out)


_DELTA = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}


def _reading(free: set[Cell], cell: Cell, sensors: Sequence[str]) -> int:
    reading = 0
    for d in sensors:
        dr, dc = _DELTA[d]
        reading = (reading << 1) | int((cell[0] + dr, cell[1] + dc) in free)
    return reading


def _walk_fact(fact: Fact) -> bool:
    """A fact that needs a noise-free walk from the start (decided by it if :func:`_only_walk`)."""
    return (fact.kind == "noise_free_walk" and fact.cell == "start") or fact.kind == "offset_leads_to"


def _only_walk(fact: Fact) -> bool:
    return fact.kind == "noise_free_walk" or not (fact.action or fact.resembles or fact.state)


def screen_shape(space: TaskSpace, shape: tuple[Cell, ...]) -> ShapeOutcome:
    """Every (start, pellet) placement on ``shape`` checked against ``space.facts``, cheapest
    first, stopping at the first that fails (the per-candidate work of the enumeration)."""
    params = space.params
    n = len(shape)
    total = n * (n - 1)
    eliminated: Counter[str] = Counter()
    facts = space.facts
    # Facts of the shape alone.
    for fact in facts:
        if fact.kind == "free_cells" and n != fact.integer:
            return ShapeOutcome(total, ((fact.text, total),), ())
        if fact.kind == "sensors" and params.sensors != fact.sensors:
            return ShapeOutcome(total, ((fact.text, total),), ())
    free = set(shape)
    step_labels = {c: observation_label(_reading(free, c, params.sensors), params.step_reward) for c in shape}
    pellet_labels = {c: observation_label(_reading(free, c, params.sensors), params.pellet_reward) for c in shape}

    def neighbour(cell: Cell, action: str) -> Cell:
        dr, dc = _DELTA[action]
        nxt = (cell[0] + dr, cell[1] + dc)
        return nxt if nxt in free else cell

    # Noise-free walks from each start without a pellet: valid for every pellet they do not touch.
    plain: dict[tuple[int, Cell], tuple[bool, frozenset[Cell]]] = {}
    for i, fact in enumerate(facts):
        if _walk_fact(fact):
            for s in shape:
                walks, touched = noise_free_walks(
                    fact.steps, (s,), neighbour=neighbour, observation=step_labels.__getitem__, pellet=None, starts=(s,)
                )
                plain[(i, s)] = (bool(walks), touched)
    consistent = []
    mdps: dict[Cell, ExactMDP] = {}  # the MDP does not depend on the start
    for start in shape:
        for pellet in shape:
            if pellet == start:
                continue
            failed = _check_placement(space, shape, start, pellet, plain, neighbour, step_labels, pellet_labels, mdps)
            if isinstance(failed, str):
                eliminated[failed] += 1
            else:
                consistent.append(failed)
    return ShapeOutcome(total, tuple(sorted(eliminated.items())), tuple(consistent))


def _check_placement(
    space: TaskSpace,
    shape: tuple[Cell, ...],
    start: Cell,
    pellet: Cell,
    plain: Mapping[tuple[int, Cell], tuple[bool, frozenset[Cell]]],
    neighbour: Callable[[Cell, str], Cell],
    step_labels: Mapping[Cell, str],
    pellet_labels: Mapping[Cell, str],
    mdps: dict[Cell, ExactMDP],
) -> str | Candidate:
    """The text of the first failing fact (or of :data:`UNREACHED`), or the candidate.  Two passes in order of cost:
    first what the geometry decides (noise-free walks, the number of states bounding the
    PSR dimension), then the rest (the exact MDP, shared by every start for one pellet:
    ``mdps``; the PSR dimension)."""
    if space.dedupe_unreached and _unreached(shape, start, pellet, neighbour):
        return UNREACHED
    for i, fact in enumerate(space.facts):
        if (i, start) in plain:
            ok, touched = plain[(i, start)]
            if pellet in touched:

                def observation(c: Cell) -> str:
                    return pellet_labels[c] if c == pellet else step_labels[c]

                ok = bool(
                    noise_free_walks(
                        fact.steps, (start,), neighbour=neighbour, observation=observation, pellet=pellet, starts=(start,)
                    )[0]
                )
            if not ok:
                return fact.text
        elif fact.kind == "psr_dimension" and len(shape) < fact.integer:
            return fact.text  # the dimension of a linear PSR is at most the number of states
    ctx: MazeFacts | None = None
    probes: tuple[str, ...] = ()
    probe_done = False
    for i, fact in enumerate(space.facts):
        if fact.kind in ("free_cells", "sensors") or ((i, start) in plain and _only_walk(fact)):
            continue  # decided above
        if ctx is None:
            ctx = MazeFacts(Maze(maze_rows(shape, start, pellet)), space.params, name=space.name, strict=False)
        if pellet in mdps and "mdp" not in ctx.__dict__:
            ctx.__dict__["mdp"] = mdps[pellet]
        if fact.at_probe:
            if not probe_done:
                probe_done = True
                probes = _probe_cells(space, ctx)
            if not probes:
                return fact.text
            continue
        holds = check_fact(fact, ctx)[0]
        if "mdp" in ctx.__dict__:
            mdps[pellet] = ctx.mdp
        if not holds:
            return fact.text
    return Candidate(ctx.maze.rows if ctx else maze_rows(shape, start, pellet), probes)


#: Why a placement is a duplicate: a free cell the agent never reaches nor senses.
UNREACHED = "duplicate: a free cell the agent never reaches nor senses"


def _unreached(shape: Sequence[Cell], start: Cell, pellet: Cell, neighbour: Callable[[Cell, str], Cell]) -> bool:
    """Whether some free cell is neither reachable (from the start, never on past the pellet,
    which resets) nor next to the pellet (whose reading would see it): such a maze behaves
    exactly as the one without that cell, which the enumeration meets on its own."""
    seen = {start}
    todo = [start]
    while todo:
        cell = todo.pop()
        if cell == pellet:
            continue
        for d in DIRECTIONS:
            nxt = neighbour(cell, d)
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    if len(seen) == len(shape):
        return False
    near = {neighbour(pellet, d) for d in DIRECTIONS}
    return any(c not in seen and c not in near for c in shape)


def _probe_cells(space: TaskSpace, ctx: MazeFacts) -> tuple[str, ...]:
    """Every cell where all of the task's ``at: probe`` facts hold."""
    probe_facts = [f for f in space.facts if f.at_probe]
    out = []
    for cell, name in zip(ctx.maze.cells, ctx.maze.state_names):
        if cell == ctx.maze.pellet:
            continue
        ctx.probe = cell
        if all(check_fact(f, ctx)[0] for f in probe_facts):
            out.append(name)
    ctx.probe = None
    return tuple(out)


# ================================================================= mapping
def _apply(fn: Callable[[T], R], chunk: Sequence[T]) -> list[R]:
    """One executor job: ``fn`` over a chunk of items (jobs are chunks, not items: the
    4x4 box has 883,008 placements per task)."""
    return [fn(x) for x in chunk]


def map_jobs(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    executor: Executor | None = None,
    progress: Progress | None = None,
    done: int = 0,
    total: int | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, in order, through :func:`psrverify.executor.run_jobs`
    (``executor``: local processes or a Dask cluster; default ``workers`` local
    processes); ``progress(done, total)`` in items as chunks finish."""
    items = list(items)
    total = len(items) + done if total is None else total
    if not items:
        return []
    runner = executor if executor is not None else executor_for(workers)
    size = max(1, len(items) // (16 * max(1, runner.workers)))
    chunks = [items[i : i + size] for i in range(0, len(items), size)]
    report = None if progress is None else (lambda d, t: progress(done + min(d * size, len(items)), total))
    results = run_jobs(_apply, fn, chunks, executor=runner, progress=report)
    return [r for chunk in results for r in chunk]


# ================================================================== claims
@dataclass(frozen=True)
class TargetView:
    """A target candidate as the screen sees it: chi^T(V | b) at the start and at each probe
    cell (exact, then rounded) and the target's optimal actions there (exact MDP)."""

    rows: tuple[str, ...]
    configs: tuple[str, ...]
    chi: tuple[tuple[float, ...], ...]
    optimal: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class SourceScreen:
    """One source candidate's exhaustive optimum offset against each of K target configurations
    (one entry per configuration): the offset, its similarity (the fitness), P(H_o), the
    correlation of the projections, and the perfect source policy's action at b^S(H_o)
    (ties: the first in N, E, S, W)."""

    rows: tuple[str, ...]
    length: int
    offsets: tuple[str, ...]
    similarity: np.ndarray
    probability: np.ndarray
    correlation: np.ndarray
    actions: tuple[str, ...]


def target_view(
    rows: tuple[str, ...], probes: tuple[str, ...], params: PocmanParams, tests: tuple[Steps, ...]
) -> TargetView:
    """The target's projections and optimal actions at the start and at every probe cell."""
    ctx = MazeFacts(Maze(rows), params, name="target", strict=False)
    pomdp = ctx.pomdp
    encoded = encode_tests(pomdp, tests, what="validating test")
    outcomes = [pomdp.outcome_vector(t) for t in encoded]
    configs = ("start", *probes)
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
            best = ctx.mdp.optimal(cell)
        chis.append(tuple(float(sum((b * u for b, u in zip(belief, out) if b), Fraction(0))) for out in outcomes))
        optimal.append(best)
    return TargetView(rows, configs, tuple(chis), tuple(optimal))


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
    return SourceScreen(rows, length, tuple(offsets), similarity, prob, corr, tuple(actions))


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


@dataclass(frozen=True)
class DesignClaim:
    """One claim on one design: ``holds`` (None: not meaningful here) and what was measured."""

    claim: str
    holds: bool | None
    measured: str


@dataclass(frozen=True)
class Decisions:
    """The paper's numbers for Algorithm 3's decisions (SET-2, sec. 5), for :func:`claim_grid`."""

    start_offsets: tuple[str, ...]
    probe_offsets: tuple[str, ...]
    start_action: str
    start_source: int
    probe_action: str
    correlation_first: float
    correlation_others: float
    probe_similarities: tuple[float, ...]
    similarity_tolerance: float


#: SET-2's reported decisions (sec. 5); the thresholds are those of ``paper_claims``.
SET2_DECISIONS = Decisions(
    start_offsets=("(N0-1)", "(E2-1)"),
    probe_offsets=("(S2-1)^2", "(N2-1)(W2-1)(N0-1)"),
    start_action="S",
    start_source=0,
    probe_action="E",
    correlation_first=0.8,
    correlation_others=0.1,
    probe_similarities=(0.73, 0.42),
    similarity_tolerance=0.05,
)

CLAIM_START = "screen: transferred action at the start is optimal in the target"
CLAIM_PROBE = "screen: transferred action at the probe state is optimal in the target"


@dataclass(frozen=True)
class _Side:
    """One source's screen entries at one configuration, over its candidates (arrays [C]);
    actions as indices into :data:`~psrverify.pocman.DIRECTIONS`."""

    similarity: np.ndarray
    correlation: np.ndarray
    offsets: np.ndarray  # str objects
    actions: np.ndarray  # int8


def _side(screens: Sequence[SourceScreen], index: int) -> _Side:
    return _Side(
        similarity=np.array([s.similarity[index] for s in screens]),
        correlation=np.array([s.correlation[index] for s in screens]),
        offsets=np.array([s.offsets[index] for s in screens], dtype=object),
        actions=np.array([DIRECTIONS.index(s.actions[index]) for s in screens], dtype=np.int8),
    )


def _grid(sides: Sequence[_Side], name: str) -> list[np.ndarray]:
    """Each source's array of attribute ``name``, shaped to broadcast over the design grid."""
    n = len(sides)
    out = []
    for i, side in enumerate(sides):
        shape = [1] * n
        shape[i] = -1
        out.append(getattr(side, name).reshape(shape))
    return out


def _decision(sides: Sequence[_Side]) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 3's choice over the grid (the most similar source, the first among equals)
    and the chosen source's action (an index into DIRECTIONS)."""
    sims = _grid(sides, "similarity")
    actions = _grid(sides, "actions")
    if len(sides) == 2:
        chosen = (sims[1] > sims[0]).astype(np.int64)
        return chosen, np.where(chosen == 1, actions[1], actions[0])
    chosen = np.argmax(np.stack(np.broadcast_arrays(*sims)), axis=0)
    return chosen, np.choose(chosen, np.broadcast_arrays(*actions))


def _optimal_mask(actions: tuple[str, ...]) -> np.ndarray:
    return np.array([d in actions for d in DIRECTIONS])


def claim_grid(
    view: TargetView,
    start: Sequence[_Side],
    probe: Sequence[_Side] | None,
    k: int | None,
    decisions: Decisions | None,
) -> dict[str, np.ndarray]:
    """Every screened claim over the grid of source combinations (one axis per source):
    whether Algorithm 3's transferred action is optimal in the target at the start and at
    the probe, and, with ``decisions``, the paper's offsets, correlations, actions and
    similarities, judged as ``paper_claims`` judges them."""
    out: dict[str, np.ndarray] = {}
    chosen, action = _decision(start)
    out[CLAIM_START] = _optimal_mask(view.optimal[0])[action]
    if probe is not None and k is not None:
        pchosen, paction = _decision(probe)
        out[CLAIM_PROBE] = _optimal_mask(view.optimal[k])[paction]
    if decisions is None or len(start) != len(decisions.start_offsets):
        return out
    d = decisions

    def all_of(arrays: Iterable[np.ndarray]) -> np.ndarray:
        result = np.ones(chosen.shape, dtype=bool)
        for a in arrays:
            result = result & a
        return result

    out["history offsets at the start (source-1 / source-2)"] = all_of(
        o == e for o, e in zip(_grid(start, "offsets"), d.start_offsets)
    )
    corr = _grid(start, "correlation")
    out["projection correlation at the start (source-1 / source-2)"] = all_of(
        [corr[0] >= d.correlation_first, *(np.abs(c) <= d.correlation_others for c in corr[1:])]
    )
    out["action at the start"] = (action == DIRECTIONS.index(d.start_action)) & (chosen == d.start_source)
    if probe is not None:
        out["history offsets at the red dot (source-1 / source-2)"] = all_of(
            o == e for o, e in zip(_grid(probe, "offsets"), d.probe_offsets)
        )
        east = DIRECTIONS.index(d.probe_action)
        out["action at the red dot (both sources after their offsets)"] = all_of(
            [paction == east, *(a == east for a in _grid(probe, "actions"))]
        )
        out["similarities at the red dot (source-1 / source-2)"] = all_of(
            np.abs(s - e) <= d.similarity_tolerance for s, e in zip(_grid(probe, "similarity"), d.probe_similarities)
        )
    return {name: np.broadcast_to(v, chosen.shape) for name, v in out.items()}


def _measured(
    names: Sequence[str], view: TargetView, start: Sequence[_Side], probe: Sequence[_Side] | None, k: int | None
) -> dict[str, str]:
    """What was measured, for one design (every side has one candidate)."""
    c, a = _decision(start)
    chosen, action = int(c.item()), DIRECTIONS[int(a.item())]
    out = {
        CLAIM_START: f"{action} from {names[chosen]}; target optimal {'/'.join(view.optimal[0])}",
        "history offsets at the start (source-1 / source-2)": " / ".join(str(s.offsets[0]) for s in start),
        "projection correlation at the start (source-1 / source-2)": " / ".join(f"{s.correlation[0]:.3f}" for s in start),
        "action at the start": f"{action} (from {names[chosen]})",
    }
    if probe is not None and k is not None:
        pc, pa = _decision(probe)
        pchosen, paction = int(pc.item()), DIRECTIONS[int(pa.item())]
        out[CLAIM_PROBE] = f"{paction} from {names[pchosen]}; target optimal {'/'.join(view.optimal[k])}"
        out["history offsets at the red dot (source-1 / source-2)"] = " / ".join(str(s.offsets[0]) for s in probe)
        out["action at the red dot (both sources after their offsets)"] = (
            f"{paction} (from {names[pchosen]}; {' / '.join(DIRECTIONS[int(s.actions[0])] for s in probe)})"
        )
        out["similarities at the red dot (source-1 / source-2)"] = " / ".join(f"{s.similarity[0]:.3g}" for s in probe)
    return out


# ================================================================== results
@dataclass(frozen=True)
class Design:
    """One combination of consistent mazes, its probe state and its screened claims."""

    tasks: tuple[tuple[str, tuple[str, ...]], ...]
    probe_state: str | None
    claims: tuple[DesignClaim, ...] = ()
    #: Its number among all designs (the order of :attr:`DesignSweep.designs`), -1 if unknown.
    index: int = -1
    #: The confirmed claims (:mod:`psrverify.experiments.confirm`), None if not confirmed.
    confirmed: tuple[DesignClaim, ...] | None = None


@dataclass(frozen=True)
class DesignSweep:
    """What :func:`enumerate_designs` found (``to_json`` gives the documented JSON).

    Attributes:
        enumerated, consistent: per task, mazes placed in the box / satisfying its facts.
        eliminated_by: per task, fact text -> candidates it eliminated (the first failing).
        total: how many designs there are; designs: the first ``max_listed`` of them, in
            order (targets, then sources' candidates, then probe cells), with their claims.
        summary: per claim, in how many of all ``total`` designs it holds.
        candidates: each task's consistent mazes.
        screened: whether claims were screened; not_done: what the sweep did not do.
        seconds: wall time per phase.
    """

    spec: str
    box: tuple[int, int]
    enumerated: Mapping[str, int]
    consistent: Mapping[str, int]
    eliminated_by: Mapping[str, Mapping[str, int]]
    total: int
    designs: tuple[Design, ...]
    summary: tuple[tuple[str, int, int], ...] = ()
    candidates: Mapping[str, tuple[Candidate, ...]] = field(default_factory=dict)
    screened: bool = False
    exhaustive_length: int = 0
    fitness: str = ""
    not_done: tuple[str, ...] = ()
    seconds: Mapping[str, float] = field(default_factory=dict)
    #: How the sample was confirmed (empty: not confirmed); see :mod:`psrverify.experiments.confirm`.
    confirmation: Mapping[str, object] = field(default_factory=dict)
    #: The spec's own design, screened (None: not screened or not a maze spec).
    spec_design: Design | None = None

    def summary_rows(self) -> list[dict[str, object]]:
        """Per claim: the screen over every design (``holds_in`` / ``of``, also as
        ``screened_holds_in`` / ``screened_of``), the confirmation over the sample
        (``confirmed_holds_in`` / ``confirmed_of``: designs where it was judged), in how many
        confirmed designs the screen agreed (``agree`` of ``compared``), and the screen's verdict
        on the spec's own design (``spec_design``).  Claims that cannot be screened (the return
        claims) have ``screened: false`` and null screen counts."""
        order = [name for name, _, _ in self.summary]
        screen = {name: (k, n) for name, k, n in self.summary}
        sample = [d for d in self.designs if d.confirmed is not None]
        held: Counter[str] = Counter()
        judged: Counter[str] = Counter()
        agree: Counter[str] = Counter()
        compared: Counter[str] = Counter()
        for d in sample:
            screened = {c.claim: c.holds for c in d.claims}
            for c in d.confirmed or ():
                if c.claim not in order:
                    order.append(c.claim)
                if c.holds is None:
                    continue
                judged[c.claim] += 1
                held[c.claim] += int(c.holds)
                if screened.get(c.claim) is not None:
                    compared[c.claim] += 1
                    agree[c.claim] += int(screened[c.claim] == c.holds)
        own = {c.claim: c.holds for c in self.spec_design.claims} if self.spec_design else {}
        rows: list[dict[str, object]] = []
        for name in order:
            k, n = screen.get(name, (None, None))
            rows.append(
                {
                    "claim": name,
                    "screened": name in screen,
                    "holds_in": k,
                    "of": n,
                    "screened_holds_in": k,
                    "screened_of": n,
                    "confirmed_holds_in": held[name] if sample else None,
                    "confirmed_of": judged[name] if sample else None,
                    "agree": agree[name] if sample else None,
                    "compared": compared[name] if sample else None,
                    "spec_design": own.get(name),
                }
            )
        return rows

    def to_json(self) -> dict[str, object]:
        """The JSON contract of ``python -m psrverify designs``."""

        def claims(items: Iterable[DesignClaim]) -> list[dict[str, object]]:
            return [{"claim": c.claim, "holds": c.holds, "measured": c.measured} for c in items]

        return {
            "spec": self.spec,
            "box": f"{self.box[0]}x{self.box[1]}",
            "enumerated": dict(self.enumerated),
            "consistent": dict(self.consistent),
            "eliminated_by": {t: dict(v) for t, v in self.eliminated_by.items()},
            "total_designs": self.total,
            "listed_designs": len(self.designs),
            "designs": [
                {
                    "index": d.index,
                    "tasks": {name: list(rows) for name, rows in d.tasks},
                    "probe_state": d.probe_state,
                    "claims": claims(d.claims),
                    "confirmed": None if d.confirmed is None else claims(d.confirmed),
                }
                for d in self.designs
            ],
            "summary": self.summary_rows(),
            "confirmation": dict(self.confirmation) or None,
            "spec_design": None
            if self.spec_design is None
            else {
                "tasks": {name: list(rows) for name, rows in self.spec_design.tasks},
                "probe_state": self.spec_design.probe_state,
                "claims": claims(self.spec_design.claims),
            },
            "screen": {
                "screened": self.screened,
                "offsets": f"exhaustive optimum up to {self.exhaustive_length} steps" if self.screened else None,
                "source_policy": "exact MDP Q-values weighted by the exact belief after the offset (QMDP)"
                if self.screened
                else None,
                "fitness": self.fitness or None,
            },
            "not_done": list(self.not_done),
            "seconds": dict(self.seconds),
        }


# ============================================================== the sweep
def _spec_facts(spec: Any, facts: Iterable[FactSpec] | None) -> list[FactSpec]:
    if facts is not None:
        return list(facts)
    found = [f for f in getattr(spec, "facts", ()) if not isinstance(f, str) and hasattr(f, "kind")]
    for task in spec.tasks:
        found += [f for f in task.facts if not isinstance(f, str) and hasattr(f, "kind")]
    return [FactSpec(f.kind, f.args, f.where, f.task) for f in found]


def _spaces(spec: Any, facts: Sequence[FactSpec], box: tuple[int, int]) -> list[TaskSpace]:
    tasks = [t for t in spec.tasks if t.role in ("source", "target")] or list(spec.tasks)
    names = [t.name for t in spec.tasks]
    compiled = [compile_fact(f) for f in facts]
    for f in compiled:
        if f.task is not None and f.task not in names:
            raise SpecError(f"fact for unknown task {f.task!r}" + did_you_mean(f.task, names), where=f.where)
    out = []
    for task in tasks:
        if task.pocman is None:
            raise SpecError(f"designs: task {task.name!r} is not a maze task (maze:), so it cannot be enumerated")
        mine = [f for f in compiled if f.kind != "note" and f.task in (None, task.name)]
        for f in mine:
            if f.at_probe and task.role != "target":
                raise SpecError(f"optimal_action at probe: only the target has a probe state, not {task.name!r}", where=f.where)
        # A cross fact's own part (the walk, the cell, the action there) prunes early too.
        local = tuple(
            sorted((f if not f.cross else replace(f, resembles=False) for f in mine), key=lambda f: f.cost)
        )
        cross = tuple(f for f in mine if f.cross)
        # Dropping a cell the agent never reaches nor senses changes nothing the task's facts
        # see unless they count cells or name them (names follow the maze's layout).
        dedupe = not any(
            f.kind == "free_cells" or _is_named(f.cell) or _is_named(f.state) for f in mine
        )
        out.append(TaskSpace(task.name, task.role, task.pocman, local, cross, box, dedupe))
    return out


def _is_named(place: str) -> bool:
    return bool(place) and place not in ("start", "probe", "some")


def decisions_from_paper(spec: Any) -> Decisions | None:
    """The paper's decisions stated in the spec's ``paper:`` block (``offsets``, ``actions``,
    ``correlations``, ``similarities``; see :mod:`psrverify.experiments.claims`), or None
    when the block does not state them all.  Correlations: the first source's at least its
    stated value minus the tolerance, the others' at most theirs plus it."""
    paper = getattr(spec, "paper", None) or {}
    try:
        offsets, actions = paper["offsets"], paper["actions"]
        correlations, similarities = paper["correlations"], paper["similarities"]
        sources = [t.name for t in spec.sources]
        corr = [float(x) for x in correlations["start"]]
        corr_tol = float(correlations.get("tolerance", Fraction(1, 10)))
        return Decisions(
            start_offsets=tuple(str(x) for x in offsets["start"]),
            probe_offsets=tuple(str(x) for x in offsets["probe"]),
            start_action=str(actions["start"]["action"]),
            start_source=sources.index(str(actions["start"]["source"])),
            probe_action=str(actions["probe"]["action"]),
            correlation_first=corr[0] - corr_tol,
            correlation_others=max(abs(c) for c in corr[1:]) + corr_tol,
            probe_similarities=tuple(float(x) for x in similarities["probe"]),
            similarity_tolerance=float(similarities.get("tolerance", Fraction(1, 20))),
        )
    except (KeyError, TypeError, ValueError, IndexError, AttributeError):
        return None


def _decisions_for(spec: Any, n_sources: int, decisions: Decisions | None) -> Decisions | None:
    if decisions is not None:
        return decisions
    found = decisions_from_paper(spec)
    return found if found is not None and len(found.probe_similarities) == n_sources else None


def _check_sweep_args(box: Any, workers: Any) -> None:
    """The arguments of :func:`enumerate_designs` that it checks itself."""
    if (
        not isinstance(box, tuple)
        or len(box) != 2
        or not all(is_integer(x) and x >= 1 for x in box)
    ):
        raise InvalidArgument(f"box must be (rows, cols) of positive integers, got {box!r}")
    if box[0] * box[1] > MAX_BOX_CELLS:
        raise InvalidArgument(f"box {box[0]}x{box[1]} has more than {MAX_BOX_CELLS} cells")
    check_int("workers", workers, min_value=1)


@dataclass(frozen=True)
class _Enumerated:
    """Every shape of the box screened for every space: per space, the placements enumerated,
    the eliminations per fact, and the candidates consistent with the space's own facts."""

    jobs: int  # (space, shape) jobs run
    enumerated: dict[str, int]
    eliminated: dict[str, Counter[str]]
    found: dict[str, list[Candidate]]


def _enumerate_spaces(
    spaces: Sequence[TaskSpace], box: tuple[int, int], workers: int, executor: Any, progress: Progress | None
) -> _Enumerated:
    shapes = connected_shapes(box)
    jobs = [(s, shape) for s in spaces for shape in shapes]
    outcomes = map_jobs(_screen_job, jobs, workers=workers, executor=executor, progress=progress)
    enumerated: dict[str, int] = {}
    eliminated: dict[str, Counter[str]] = {}
    found: dict[str, list[Candidate]] = {}
    for (space, _), outcome in zip(jobs, outcomes):
        enumerated[space.name] = enumerated.get(space.name, 0) + outcome.enumerated
        eliminated.setdefault(space.name, Counter()).update(dict(outcome.eliminated))
        found.setdefault(space.name, []).extend(outcome.consistent)
    return _Enumerated(len(jobs), enumerated, eliminated, found)


class _Contexts:
    """The :class:`MazeFacts` of a (space, rows), built once and kept until dropped."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, tuple[str, ...]], MazeFacts] = {}

    def get(self, space: TaskSpace, rows: tuple[str, ...]) -> MazeFacts:
        key = (space.name, rows)
        if key not in self._cache:
            self._cache[key] = MazeFacts(Maze(rows), space.params, name=space.name, strict=False)
        return self._cache[key]

    def drop(self, space: TaskSpace, rows: tuple[str, ...]) -> None:
        self._cache.pop((space.name, rows), None)


_Key = tuple[tuple[int, ...], tuple[str, ...]]  # what cross facts see of a target (target_start_key)


@dataclass(frozen=True)
class _Combined:
    """Sources and targets after the cross facts: ``compatible[source][ti]`` lists the indices
    (into ``found[source]``) of the source candidates that go with target candidate ``ti``."""

    target_space: TaskSpace | None
    targets: list[Candidate]
    sources: list[TaskSpace]
    found: dict[str, list[Candidate]]
    compatible: dict[str, list[list[int]]]


def _cross_screen(
    space: TaskSpace,
    representative: dict[_Key, MazeFacts],
    found: dict[str, list[Candidate]],
    eliminated: dict[str, Counter[str]],
    has_targets: bool,
    contexts: _Contexts,
) -> tuple[list[Candidate], dict[_Key, list[int]]]:
    """The candidates of source ``space`` that some target goes with (all of them without
    targets), and per target key the indices of those it goes with; counts the others."""
    keep: list[Candidate] = []
    by_key: dict[_Key, list[int]] = {key: [] for key in representative}
    for cand in found[space.name]:
        ok = []
        first_failure = None
        for key, tctx in representative.items():
            failed = next((f for f in space.cross if not check_fact(f, contexts.get(space, cand.rows), tctx)[0]), None)
            if failed is None:
                ok.append(key)
            elif first_failure is None:
                first_failure = failed
        if ok or not has_targets:
            for key in ok:
                by_key[key].append(len(keep))
            keep.append(cand)
        else:
            eliminated[space.name][(first_failure or space.cross[0]).text] += 1
        contexts.drop(space, cand.rows)
    return keep, by_key


def _combine(spaces: Sequence[TaskSpace], enum: _Enumerated) -> _Combined:
    """Which source candidates go with which target candidates, through the cross facts
    (updates ``enum.found`` and ``enum.eliminated`` for the sources that have them)."""
    found, contexts = enum.found, _Contexts()
    target_space = next((s for s in spaces if s.role == "target"), None)
    sources = [s for s in spaces if s.role == "source"]
    targets = found.get(target_space.name, []) if target_space else []
    # Cross facts see only the target's start (target_start_key): one check per distinct key.
    keys: list[_Key] = []
    representative: dict[_Key, MazeFacts] = {}
    if any(s.cross for s in sources):
        for tc in targets:
            tctx = contexts.get(target_space, tc.rows)  # type: ignore[arg-type]
            key = target_start_key(tctx)
            keys.append(key)
            representative.setdefault(key, tctx)
    compatible: dict[str, list[list[int]]] = {}  # source -> per target: its candidate indices
    for space in sources:
        if not space.cross:
            everything = list(range(len(found[space.name])))
            compatible[space.name] = [everything for _ in targets]
            continue
        keep, by_key = _cross_screen(
            space, representative, found, enum.eliminated, bool(targets), contexts
        )
        found[space.name] = keep
        compatible[space.name] = [by_key[key] for key in keys]
    return _Combined(target_space, targets, sources, found, compatible)


def _count_designs(combined: _Combined) -> int:
    """Every design: per target candidate, its probes times the compatible sources."""
    total = 0
    if combined.target_space is not None and combined.sources:
        for ti, tc in enumerate(combined.targets):
            count = max(1, len(tc.probes))
            for s in combined.sources:
                count *= len(combined.compatible[s.name][ti])
            total += count
    return total


def _screen_candidates(
    spec: Any, combined: _Combined, workers: int, executor: Any, progress: Progress | None, done: int
) -> tuple[list[TargetView], dict[str, list[SourceScreen]]]:
    """Every target candidate's view and every source candidate's screen against all of them."""
    tests = tuple(spec.validating_tests)
    views = map_jobs(
        _view_job, [(tc.rows, tc.probes, combined.target_space.params, tests) for tc in combined.targets],  # type: ignore[union-attr]
        workers=workers, executor=executor,
    )
    chis = np.array([chi for v in views for chi in v.chi], dtype=np.float64)
    source_jobs = [
        (cand.rows, chis, s.params, tests, spec.genetic, spec.experiment.exhaustive_length)
        for s in combined.sources
        for cand in combined.found[s.name]
    ]
    results = map_jobs(
        _source_job, source_jobs, workers=workers, executor=executor, progress=progress,
        done=done, total=done + len(source_jobs),
    )
    screens: dict[str, list[SourceScreen]] = {}
    i = 0
    for s in combined.sources:
        screens[s.name] = results[i : i + len(combined.found[s.name])]
        i += len(combined.found[s.name])
    return views, screens


@dataclass(frozen=True)
class _Tally:
    """Every claim over every design (in first-seen order) and the designs listed one by one."""

    holds: Counter[str] = field(default_factory=Counter)
    judged: Counter[str] = field(default_factory=Counter)
    order: list[str] = field(default_factory=list)
    listed: list[Design] = field(default_factory=list)
    #: Design numbers to keep besides the listed ones (the confirmation sample), and those kept
    #: with the target's optimal actions at the start (and the probe).
    wanted: frozenset[int] = frozenset()
    sampled: dict[int, tuple[Design, tuple[tuple[str, ...], ...]]] = field(default_factory=dict)


def _tally_probe(
    tally: _Tally,
    combined: _Combined,
    tc: Candidate,
    lists: list[list[int]],
    view: TargetView,
    screens: dict[str, list[SourceScreen]],
    probe: str | None,
    offset: int,
    decisions: Decisions | None,
    max_listed: int,
    base: int = 0,
) -> None:
    """The claims of target candidate ``tc`` at ``probe`` with every compatible source pick;
    ``offset`` is the index of the target's first configuration in the screens, ``base`` the
    number of the first of these designs (they are numbered in ``itertools.product`` order)."""
    sources = combined.sources
    names = [s.name for s in sources]
    k = view.configs.index(probe) if probe is not None else None
    start_sides = [_side([screens[s.name][j] for j in c], offset) for s, c in zip(sources, lists)]
    probe_sides = (
        [_side([screens[s.name][j] for j in c], offset + k) for s, c in zip(sources, lists)]
        if k is not None
        else None
    )
    grid = claim_grid(view, start_sides, probe_sides, k, decisions)
    for name, values in grid.items():
        if name not in tally.order:
            tally.order.append(name)
        tally.holds[name] += int(values.sum())
        tally.judged[name] += values.size
    shape = tuple(len(c) for c in lists)
    size = int(np.prod(shape))

    def one(picks: tuple[int, ...], number: int) -> Design:
        one_start = [_pick(side, p) for side, p in zip(start_sides, picks)]
        one_probe = [_pick(side, p) for side, p in zip(probe_sides, picks)] if probe_sides else None
        text = _measured(names, view, one_start, one_probe, k)
        claims = tuple(DesignClaim(name, bool(values[picks]), text[name]) for name, values in grid.items())
        rows = [combined.found[s.name][c[p]].rows for s, c, p in zip(sources, lists, picks)]
        return replace(_design(sources, rows, combined.target_space, tc, probe, claims), index=number)  # type: ignore[arg-type]

    for i, picks in enumerate(itertools.product(*(range(n) for n in shape))):
        if len(tally.listed) >= max_listed:
            break
        tally.listed.append(one(picks, base + i))
    optimal = (view.optimal[0],) + ((view.optimal[k],) if k is not None else ())
    for number in sorted(n for n in tally.wanted if base <= n < base + size):
        picks = tuple(int(x) for x in np.unravel_index(number - base, shape))
        tally.sampled[number] = (one(picks, number), optimal)


def _tally_claims(
    combined: _Combined,
    views: list[TargetView],
    screens: dict[str, list[SourceScreen]],
    decisions: Decisions | None,
    max_listed: int,
    wanted: Iterable[int] = (),
) -> _Tally:
    """Every claim over every design, the first ``max_listed`` designs one by one, and (screened
    designs only) those numbered in ``wanted``."""
    tally = _Tally(wanted=frozenset(wanted))
    sources = combined.sources
    offset = 0  # index of a target's first configuration in the screens' ``chis``
    number = 0  # of the next design
    for ti, tc in enumerate(combined.targets if sources else []):
        lists = [combined.compatible[s.name][ti] for s in sources]
        count = int(np.prod([len(c) for c in lists]))
        probes: tuple[str | None, ...] = tc.probes or (None,)
        if count and screens:
            for probe in probes:
                _tally_probe(tally, combined, tc, lists, views[ti], screens, probe, offset, decisions, max_listed, number)
                number += count
        elif count:
            for picks in itertools.product(*lists):
                for probe in probes:
                    if len(tally.listed) < max_listed:
                        rows = [combined.found[s.name][p].rows for s, p in zip(sources, picks)]
                        design = _design(sources, rows, combined.target_space, tc, probe, ())  # type: ignore[arg-type]
                        tally.listed.append(replace(design, index=number))
                    number += 1
        if views:
            offset += len(views[ti].configs)
    return tally


_NOT_CONFIRMED = (
    "claims are screened with exhaustive offsets and a perfect (QMDP) source policy on every design; "
    "confirmation with the genetic search and source Q-learning at the paper's settings was not run (--confirm 0)"
)
_RETURNS_NOT_SCREENED = (
    "the return claims (transfer converges to the Q-learning return; core-test projection does not work well) "
    "need episodes: they are not screened, only measured on the confirmed sample"
)
_ONE_START = "one start cell per maze (the maze syntax allows several)"

#: Designs confirmed by default (``designs --confirm``): about 75 CPU seconds each for SET-2 at the
#: paper's settings (10 trials) on one core.
DEFAULT_CONFIRM = 10


def enumerate_designs(
    spec: Any,
    *,
    box: tuple[int, int] = (4, 4),
    facts: Iterable[FactSpec] | None = None,
    workers: int = 1,
    executor: Any = None,
    progress: Progress | None = None,
    screen: bool = True,
    decisions: Decisions | None = None,
    max_listed: int = 100,
    confirm: int = 0,
    seed: int | None = None,
    confirm_progress: Progress | None = None,
) -> DesignSweep:
    """Every design of ``spec`` in a ``box`` that satisfies its facts, with screened claims
    (module docstring).  ``facts``: the facts to use (default: the spec's structured ones);
    ``decisions``: the paper's numbers to judge (default: those the spec's ``paper:`` block
    states, :func:`decisions_from_paper`; without them only the generic screens); ``max_listed``: designs
    listed one by one (the summary counts all).  ``confirm``: designs drawn uniformly (from
    ``seed``, default ``experiment.seed``) and confirmed with the real pipeline
    (:mod:`psrverify.experiments.confirm`), as jobs on the same executor."""
    _check_sweep_args(box, workers)
    if not is_integer(confirm) or confirm < 0:
        raise InvalidArgument(f"confirm must be an integer >= 0 (designs to confirm), got {confirm!r}")
    if seed is None:
        seed = getattr(getattr(spec, "experiment", None), "seed", 0)
    seed = check_seed("seed", seed)
    t0 = time.perf_counter()
    spaces = _spaces(spec, _spec_facts(spec, facts), box)
    enum = _enumerate_spaces(spaces, box, workers, executor, progress)
    t1 = time.perf_counter()
    combined = _combine(spaces, enum)
    consistent = {s.name: len(combined.found.get(s.name, [])) for s in spaces}
    total = _count_designs(combined)
    t2 = time.perf_counter()
    sources = combined.sources
    do_screen = bool(screen and combined.target_space is not None and sources and spec.validating_tests)
    decisions = _decisions_for(spec, len(sources), decisions)
    views: list[TargetView] = []
    screens: dict[str, list[SourceScreen]] = {}
    if do_screen and total:
        views, screens = _screen_candidates(spec, combined, workers, executor, progress, enum.jobs)
    t3 = time.perf_counter()
    sample_seq, jobs_seq = np.random.SeedSequence(seed).spawn(2)
    wanted = sample_indices(total, confirm, np.random.default_rng(sample_seq)) if screens else ()
    tally = _tally_claims(combined, views, screens, decisions, max_listed, wanted)
    t4 = time.perf_counter()
    confirmed: dict[int, tuple[DesignClaim, ...]] = {}
    if wanted:
        sampled = [tally.sampled[n] for n in wanted]
        base = ConfirmBase.from_spec(spec, prepare(spec))
        results = confirm_designs(
            base,
            [(d.tasks, d.probe_state) for d, _ in sampled],
            [optimal for _, optimal in sampled],
            seed=jobs_seq,
            screened={"start": CLAIM_START, "probe": CLAIM_PROBE},
            workers=workers,
            executor=executor,
            progress=confirm_progress,
        )
        confirmed = {n: tuple(DesignClaim(*c) for c in r.claims) for n, r in zip(wanted, results)}
    t5 = time.perf_counter()
    designs = {d.index: d for d in tally.listed}
    for n in wanted:
        designs.setdefault(n, tally.sampled[n][0])
    listed = tuple(replace(designs[n], confirmed=confirmed.get(n)) for n in sorted(designs))
    confirmation: dict[str, object] = {}
    if wanted:
        exp, gen = spec.experiment, spec.genetic
        confirmation = {
            "sample": len(wanted),
            "requested": confirm,
            "seed": seed,
            "sampling": "uniform over all designs, without replacement",
            "trials": exp.trials,
            "episodes": exp.episodes,
            "reference_episodes": exp.reference_episodes,
            "population": gen.population,
            "generations": gen.generations,
            "fitness": gen.fitness,
            "source_policy": "each source's CMAC Q-learning",
            "offsets": "the genetic search",
            "indicative": exp.trials < PAPER_TRIALS,
        }
    not_done = [_RETURNS_NOT_SCREENED, _ONE_START]
    if not wanted:
        not_done.insert(0, _NOT_CONFIRMED if screens else "no claims screened, none confirmed")
    return DesignSweep(
        spec=str(spec.name),
        box=box,
        enumerated=enum.enumerated,
        consistent=consistent,
        eliminated_by={k: dict(sorted(v.items())) for k, v in enum.eliminated.items()},
        total=total,
        designs=listed,
        summary=tuple((name, tally.holds[name], tally.judged[name]) for name in tally.order),
        candidates={k: tuple(v) for k, v in combined.found.items()},
        screened=bool(screens),
        exhaustive_length=spec.experiment.exhaustive_length if screens else 0,
        fitness=spec.genetic.fitness if screens else "",
        not_done=tuple(not_done),
        seconds={"enumerate": t1 - t0, "combine": t2 - t1, "screen": t3 - t2, "claims": t4 - t3, "confirm": t5 - t4},
        confirmation=confirmation,
        spec_design=_spec_design(spec, decisions) if screens else None,
    )


def _spec_design(spec: Any, decisions: Decisions | None) -> Design | None:
    """The spec's own design, screened, when every task is a maze (the claims table's reference)."""
    try:
        return screen_design(spec, decisions=decisions)
    except SpecError:
        return None


def _pick(side: _Side, i: int) -> _Side:
    return _Side(side.similarity[i : i + 1], side.correlation[i : i + 1], side.offsets[i : i + 1], side.actions[i : i + 1])


def _design(
    sources: Sequence[TaskSpace],
    rows: Sequence[tuple[str, ...]],
    target: TaskSpace,
    tc: Candidate,
    probe: str | None,
    claims: tuple[DesignClaim, ...],
) -> Design:
    tasks = tuple((s.name, r) for s, r in zip(sources, rows)) + ((target.name, tc.rows),)
    return Design(tasks=tasks, probe_state=probe, claims=claims)


def _screen_job(job: tuple[TaskSpace, tuple[Cell, ...]]) -> ShapeOutcome:
    return screen_shape(*job)


def _view_job(job: tuple[Any, ...]) -> TargetView:
    return target_view(*job)


def _source_job(job: tuple[Any, ...]) -> SourceScreen:
    return screen_source(*job)


def screen_design(
    spec: Any,
    mazes: Mapping[str, Sequence[str]] | None = None,
    *,
    probe_state: str | None = None,
    decisions: Decisions | None = None,
) -> Design:
    """The screened claims of one design: the spec's own mazes, or ``mazes`` (task name -> rows)
    in their place; ``probe_state`` default: the spec's (what the claims table needs to say
    how representative the spec's design is)."""
    sources = [t for t in spec.tasks if t.role == "source"]
    target = spec.target
    if target is None or not sources:
        raise SpecError(f"spec {spec.name!r} needs a target and at least one source to screen a design")
    for t in (*sources, target):
        if t.pocman is None:
            raise SpecError(f"designs: task {t.name!r} is not a maze task (maze:)")
    chosen = {t.name: tuple(t.maze.rows) for t in (*sources, target)}
    for name, rows in (mazes or {}).items():
        if name not in chosen:
            raise InvalidArgument(f"no task {name!r} to replace" + did_you_mean(name, chosen))
        chosen[name] = tuple(rows)
    probe = probe_state if probe_state is not None else spec.probe_state
    tests = tuple(spec.validating_tests)
    view = target_view(chosen[target.name], (probe,) if probe else (), target.pocman, tests)
    chis = np.array(view.chi, dtype=np.float64)
    length = spec.experiment.exhaustive_length
    screens = [screen_source(chosen[s.name], chis, s.pocman, tests, spec.genetic, length) for s in sources]
    decisions = _decisions_for(spec, len(sources), decisions)
    k = 1 if probe else None
    start = [_side([sc], 0) for sc in screens]
    at_probe = [_side([sc], 1) for sc in screens] if k else None
    grid = claim_grid(view, start, at_probe, k, decisions)
    text = _measured([s.name for s in sources], view, start, at_probe, k)
    index = (0,) * len(sources)
    claims = tuple(DesignClaim(name, bool(values[index]), text[name]) for name, values in grid.items())
    return Design(tasks=tuple((name, rows) for name, rows in chosen.items()), probe_state=probe, claims=claims)
