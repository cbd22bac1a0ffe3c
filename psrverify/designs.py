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
   facts, tests and policies written with the action names N, E, S, W;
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
4. screens the paper's claims on every design (:func:`screen_claims`):
   Algorithm 3's decision at the target's start and at the probe state with
   the *exhaustive* optimum offset up to ``experiment.exhaustive_length``
   steps (instead of the genetic search) and a *perfect* source policy (the
   exact MDP's Q-values weighted by the exact source belief after the offset,
   QMDP, instead of source Q-learning).  Confirmation with the genetic search
   and Q-learning at the paper's settings is not done here.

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
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any, TypeVar

import numpy as np

from psrverify.errors import InvalidArgument, SpecError
from psrverify.facts import (
    ExactMDP,
    Fact,
    FactSpec,
    MazeFacts,
    check_fact,
    compile_fact,
    noise_free_walks,
)
from psrverify.notation import Steps, format_paper, observation_label
from psrverify.pocman import DIRECTIONS, FREE, PELLET, START, WALL, Cell, Maze, PocmanParams
from psrverify.psr.model import build_psr
from psrverify.transfer.genetic import GeneticParams, fitness_from_projections
from psrverify.transfer.projection import correlation, encode_tests, validating_matrix

__all__ = [
    "TaskSpace",
    "Candidate",
    "ShapeOutcome",
    "TargetView",
    "Match",
    "SourceScreen",
    "DesignClaim",
    "Design",
    "DesignSweep",
    "SET2_DECISIONS",
    "connected_shapes",
    "maze_rows",
    "screen_shape",
    "screen_source",
    "target_view",
    "screen_claims",
    "map_jobs",
    "enumerate_designs",
    "screen_design",
    "Decisions",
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
    """The text of the first failing fact, or the candidate.  Two passes in order of cost:
    first what the geometry decides (noise-free walks, the number of states bounding the
    PSR dimension), then the rest (the exact MDP, shared by every start for one pellet:
    ``mdps``; the PSR dimension)."""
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
def map_jobs(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    executor: Any = None,
    progress: Progress | None = None,
    done: int = 0,
    total: int | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, in order, on ``executor`` (anything with ``map``), on a
    local pool of ``workers`` processes, or here; ``progress(done, total)`` after each."""
    total = len(items) + done if total is None else total
    if executor is not None:
        results: Iterable[R] = executor.map(fn, items)
    elif workers > 1 and len(items) > 1:
        pool = ProcessPoolExecutor(workers)
        chunk = max(1, len(items) // (8 * workers))
        results = pool.map(fn, items, chunksize=chunk)
    else:
        pool = None
        results = map(fn, items)
    out = []
    try:
        for i, r in enumerate(results):
            out.append(r)
            if progress is not None:
                progress(done + i + 1, total)
    finally:
        if executor is None and workers > 1 and len(items) > 1:
            pool.shutdown(cancel_futures=True)  # type: ignore[union-attr]
    return out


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
class Match:
    """One source's exhaustive optimum offset against one target configuration.

    ``action`` is the perfect source policy's at b^S(H_o) (ties: the first in N, E, S, W),
    ``ties`` every action as good."""

    offset: str
    similarity: float
    probability: float
    dot: float
    correlation: float
    action: str
    ties: tuple[str, ...]


@dataclass(frozen=True)
class SourceScreen:
    """One source candidate against every target view: ``matches[t][k]`` for view t, config k."""

    rows: tuple[str, ...]
    length: int
    matches: tuple[tuple[Match, ...], ...]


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


def screen_source(
    rows: tuple[str, ...],
    views: tuple[TargetView, ...],
    params: PocmanParams,
    tests: tuple[Steps, ...],
    genetic: GeneticParams,
    length: int,
) -> SourceScreen:
    """The exhaustive optimum offset (histories up to ``length``, the fitness variant of
    ``genetic``) of one source against every target view, with the perfect source policy's
    action after it."""
    ctx = MazeFacts(Maze(rows), params, name="source", strict=False)
    pomdp = ctx.pomdp
    exact = build_psr(pomdp)
    psr = exact.to_float
    m_v = np.asarray(validating_matrix(pomdp, exact, tests), dtype=np.float64)
    # The offset length of the experiments' exhaustive search: min(length, rank, max_length).
    hist, lengths, q = _histories(psr, min(length, psr.rank, genetic.max_length), genetic.min_probability)
    probability = q @ psr.m_test(())
    chi_s = (q / probability[:, None]) @ m_v
    n_o = psr.n_observations
    cells = ctx.maze.cells
    pellet = ctx.maze.pellet
    action_cache: dict[int, tuple[str, ...]] = {}

    def policy(h: int) -> tuple[str, ...]:
        if h not in action_cache:
            encoded = tuple((int(x) // n_o, int(x) % n_o) for x in hist[h, : lengths[h]])
            belief = pomdp.belief_after(encoded)
            # Mass on the pellet cell costs the same for every action (it resets): left out.
            weights = {c: b for c, b in zip(cells, belief) if b and c != pellet}
            action_cache[h] = ctx.mdp.optimal_at(weights)[0] if weights else DIRECTIONS
        return action_cache[h]

    out = []
    for view in views:
        row = []
        for chi in view.chi:
            target = np.asarray(chi, dtype=np.float64)
            fit = fitness_from_projections(probability, chi_s, target, genetic.fitness, genetic.min_probability)
            h = int(np.argmax(fit))
            encoded = tuple((int(x) // n_o, int(x) % n_o) for x in hist[h, : lengths[h]])
            ties = policy(h)
            row.append(
                Match(
                    offset=format_paper(pomdp.names(encoded)) if encoded else "ε",
                    similarity=float(fit[h]),
                    probability=float(probability[h]),
                    dot=float(chi_s[h] @ target),
                    correlation=correlation(chi_s[h], target),
                    action=ties[0],
                    ties=ties,
                )
            )
        out.append(tuple(row))
    return SourceScreen(rows, length, tuple(out))


@dataclass(frozen=True)
class DesignClaim:
    """One claim on one design: ``holds`` (None: not meaningful here) and what was measured."""

    claim: str
    holds: bool | None
    measured: str


@dataclass(frozen=True)
class Decisions:
    """The paper's numbers for Algorithm 3's decisions (SET-2, sec. 5), for :func:`screen_claims`."""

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


def _decide(matches: Sequence[Match]) -> int:
    best = max(m.similarity for m in matches)
    return next(i for i, m in enumerate(matches) if m.similarity == best)


def screen_claims(
    sources: Sequence[str],
    view: TargetView,
    config: int | None,
    matches_start: Sequence[Match],
    matches_probe: Sequence[Match] | None,
    decisions: Decisions | None,
) -> tuple[DesignClaim, ...]:
    """The screened claims of one design: the transferred action is optimal in the target
    (at the start, at the probe), and, with ``decisions``, the paper's offsets, correlations,
    actions and similarities (as ``paper_claims`` judges them)."""
    out = []
    i = _decide(matches_start)
    action = matches_start[i].action
    out.append(
        DesignClaim(
            "screen: transferred action at the start is optimal in the target",
            action in view.optimal[0],
            f"{action} from {sources[i]}; target optimal {'/'.join(view.optimal[0])}",
        )
    )
    if matches_probe is not None and config is not None:
        j = _decide(matches_probe)
        paction = matches_probe[j].action
        out.append(
            DesignClaim(
                "screen: transferred action at the probe state is optimal in the target",
                paction in view.optimal[config],
                f"{paction} from {sources[j]}; target optimal {'/'.join(view.optimal[config])}",
            )
        )
    if decisions is None or len(matches_start) != len(decisions.start_offsets):
        return tuple(out)
    d = decisions
    offsets = tuple(m.offset for m in matches_start)
    out.append(
        DesignClaim(
            "history offsets at the start (source-1 / source-2)",
            offsets == d.start_offsets,
            " / ".join(offsets),
        )
    )
    corr = [m.correlation for m in matches_start]
    out.append(
        DesignClaim(
            "projection correlation at the start (source-1 / source-2)",
            bool(corr[0] >= d.correlation_first and all(abs(c) <= d.correlation_others for c in corr[1:])),
            " / ".join(f"{c:.3f}" for c in corr),
        )
    )
    out.append(
        DesignClaim(
            "action at the start",
            action == d.start_action and i == d.start_source,
            f"{action} (from {sources[i]})",
        )
    )
    if matches_probe is not None:
        poffsets = tuple(m.offset for m in matches_probe)
        out.append(
            DesignClaim(
                "history offsets at the red dot (source-1 / source-2)",
                poffsets == d.probe_offsets,
                " / ".join(poffsets),
            )
        )
        j = _decide(matches_probe)
        actions = [m.action for m in matches_probe]
        out.append(
            DesignClaim(
                "action at the red dot (both sources after their offsets)",
                matches_probe[j].action == d.probe_action and all(a == d.probe_action for a in actions),
                f"{matches_probe[j].action} (from {sources[j]}; {' / '.join(actions)})",
            )
        )
        sims = [m.similarity for m in matches_probe]
        out.append(
            DesignClaim(
                "similarities at the red dot (source-1 / source-2)",
                all(abs(s - e) <= d.similarity_tolerance for s, e in zip(sims, d.probe_similarities)),
                " / ".join(f"{s:.3g}" for s in sims),
            )
        )
    return tuple(out)


# ================================================================== results
@dataclass(frozen=True)
class Design:
    """One combination of consistent mazes, its probe state and its screened claims."""

    tasks: tuple[tuple[str, tuple[str, ...]], ...]
    probe_state: str | None
    claims: tuple[DesignClaim, ...] = ()


@dataclass(frozen=True)
class DesignSweep:
    """What :func:`enumerate_designs` found (``to_json`` gives the documented JSON).

    Attributes:
        enumerated, consistent: per task, mazes placed in the box / satisfying its facts.
        eliminated_by: per task, fact text -> candidates it eliminated (the first failing).
        designs: every design with its claims.
        screened: whether claims were screened; not_done: what the sweep did not do.
        seconds: wall time per phase.
    """

    spec: str
    box: tuple[int, int]
    enumerated: Mapping[str, int]
    consistent: Mapping[str, int]
    eliminated_by: Mapping[str, Mapping[str, int]]
    designs: tuple[Design, ...]
    candidates: Mapping[str, tuple[Candidate, ...]] = field(default_factory=dict)
    screened: bool = False
    exhaustive_length: int = 0
    fitness: str = ""
    not_done: tuple[str, ...] = ()
    seconds: Mapping[str, float] = field(default_factory=dict)

    def summary(self) -> list[dict[str, object]]:
        """Per claim: in how many designs it holds, of how many where it was judged."""
        order: list[str] = []
        holds: Counter[str] = Counter()
        judged: Counter[str] = Counter()
        for d in self.designs:
            for c in d.claims:
                if c.claim not in judged and c.claim not in order:
                    order.append(c.claim)
                if c.holds is not None:
                    judged[c.claim] += 1
                    holds[c.claim] += bool(c.holds)
        return [{"claim": c, "holds_in": holds[c], "of": judged[c]} for c in order]

    def to_json(self) -> dict[str, object]:
        """The JSON contract of ``python -m psrverify designs``."""
        return {
            "spec": self.spec,
            "box": f"{self.box[0]}x{self.box[1]}",
            "enumerated": dict(self.enumerated),
            "consistent": dict(self.consistent),
            "eliminated_by": {t: dict(v) for t, v in self.eliminated_by.items()},
            "designs": [
                {
                    "tasks": {name: list(rows) for name, rows in d.tasks},
                    "probe_state": d.probe_state,
                    "claims": [{"claim": c.claim, "holds": c.holds, "measured": c.measured} for c in d.claims],
                }
                for d in self.designs
            ],
            "summary": self.summary(),
            "screen": {
                "screened": self.screened,
                "offsets": f"exhaustive optimum up to {self.exhaustive_length} steps",
                "source_policy": "exact MDP Q-values weighted by the exact belief after the offset (QMDP)",
                "fitness": self.fitness,
            },
            "not_done": list(self.not_done),
            "seconds": dict(self.seconds),
        }


# ============================================================== the sweep
def _spec_facts(spec: Any, facts: Iterable[FactSpec] | None) -> list[FactSpec]:
    if facts is not None:
        return list(facts)
    found = [f for f in getattr(spec, "facts", ()) if isinstance(f, FactSpec) or hasattr(f, "kind")]
    for task in spec.tasks:
        found += [f for f in task.facts if isinstance(f, FactSpec) or hasattr(f, "kind")]
    return found


def _spaces(spec: Any, facts: Sequence[FactSpec], box: tuple[int, int]) -> list[TaskSpace]:
    tasks = [t for t in spec.tasks if t.role in ("source", "target")] or list(spec.tasks)
    names = [t.name for t in spec.tasks]
    compiled = [compile_fact(f) for f in facts]
    for f in compiled:
        if f.task is not None and f.task not in names:
            from psrverify.errors import did_you_mean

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
        out.append(TaskSpace(task.name, task.role, task.pocman, local, cross, box))
    return out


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
    max_designs: int = 200_000,
) -> DesignSweep:
    """Every design of ``spec`` in a ``box`` that satisfies its facts, with screened claims
    (module docstring).  ``facts``: the facts to use (default: the spec's structured ones);
    ``decisions``: the paper's numbers to judge (default :data:`SET2_DECISIONS` for a spec
    named set2 with two sources, else only the generic screens)."""
    if (
        not isinstance(box, tuple)
        or len(box) != 2
        or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 1 for x in box)
    ):
        raise InvalidArgument(f"box must be (rows, cols) of positive integers, got {box!r}")
    if box[0] * box[1] > MAX_BOX_CELLS:
        raise InvalidArgument(f"box {box[0]}x{box[1]} has more than {MAX_BOX_CELLS} cells")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidArgument(f"workers must be a positive integer, got {workers!r}")
    t0 = time.perf_counter()
    spaces = _spaces(spec, _spec_facts(spec, facts), box)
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
    t1 = time.perf_counter()

    # Cross facts, then the combinations.
    target_space = next((s for s in spaces if s.role == "target"), None)
    sources = [s for s in spaces if s.role == "source"]
    contexts: dict[tuple[str, tuple[str, ...]], MazeFacts] = {}

    def ctx(space: TaskSpace, rows: tuple[str, ...]) -> MazeFacts:
        key = (space.name, rows)
        if key not in contexts:
            contexts[key] = MazeFacts(Maze(rows), space.params, name=space.name, strict=False)
        return contexts[key]

    targets = found.get(target_space.name, []) if target_space else []
    compatible: dict[str, dict[int, set[int]]] = {}
    for space in sources:
        keep = []
        pairs: dict[int, set[int]] = {}
        for cand in found[space.name]:
            ok_targets = set()
            first_failure = None
            for ti, tc in enumerate(targets):
                failed = next(
                    (f for f in space.cross if not check_fact(f, ctx(space, cand.rows), ctx(target_space, tc.rows))[0]),  # type: ignore[arg-type]
                    None,
                )
                if failed is None:
                    ok_targets.add(ti)
                elif first_failure is None:
                    first_failure = failed
            if not space.cross:
                ok_targets = set(range(len(targets)))
            if ok_targets or not targets:
                pairs[len(keep)] = ok_targets
                keep.append(cand)
            else:
                eliminated[space.name][(first_failure or space.cross[0]).text] += 1
        found[space.name] = keep
        compatible[space.name] = pairs
    consistent = {s.name: len(found.get(s.name, [])) for s in spaces}

    combos: list[tuple[tuple[int, ...], int, str | None]] = []
    if target_space is not None and sources:
        for ti, tc in enumerate(targets):
            choices = [[i for i, ok in compatible[s.name].items() if ti in ok] for s in sources]
            count = 1
            for c in choices:
                count *= len(c)
            if len(combos) + count * max(1, len(tc.probes)) > max_designs:
                raise InvalidArgument(
                    f"more than {max_designs} designs: add facts, use a smaller box or raise max_designs"
                )
            for picks in itertools.product(*choices):
                for probe in tc.probes or (None,):
                    combos.append((picks, ti, probe))
    t2 = time.perf_counter()

    designs: list[Design] = []
    screened = False
    if screen and target_space is not None and combos and spec.validating_tests:
        screened = True
        tests = tuple(spec.validating_tests)
        length = spec.experiment.exhaustive_length
        views = tuple(target_view(tc.rows, tc.probes, target_space.params, tests) for tc in targets)
        source_jobs = [
            (s.name, cand.rows, views, s.params, tests, spec.genetic, length) for s in sources for cand in found[s.name]
        ]
        base = len(jobs)
        screens = map_jobs(
            _source_job, source_jobs, workers=workers, executor=executor, progress=progress, done=base,
            total=base + len(source_jobs),
        )
        by_source: dict[tuple[str, tuple[str, ...]], SourceScreen] = {
            (job[0], job[1]): sc for job, sc in zip(source_jobs, screens)
        }
        if decisions is None and str(spec.name).lower().replace("-", "") == "set2" and len(sources) == 2:
            decisions = SET2_DECISIONS
        names = [s.name for s in sources]
        for picks, ti, probe in combos:
            view = views[ti]
            k = view.configs.index(probe) if probe is not None else None
            rows = [found[s.name][p].rows for s, p in zip(sources, picks)]
            ms = [by_source[(s.name, r)].matches[ti] for s, r in zip(sources, rows)]
            claims = screen_claims(
                names, view, k, [m[0] for m in ms], [m[k] for m in ms] if k is not None else None, decisions
            )
            designs.append(_design(sources, rows, target_space, targets[ti], probe, claims))
    else:
        for picks, ti, probe in combos:
            rows = [found[s.name][p].rows for s, p in zip(sources, picks)]
            designs.append(_design(sources, rows, target_space, targets[ti], probe, ()))  # type: ignore[arg-type]
    t3 = time.perf_counter()
    not_done = [
        "claims are screened with exhaustive offsets and a perfect (QMDP) source policy; "
        "confirmation with the genetic search and source Q-learning at the paper's settings is not run",
        "the return claim (transfer converges to the Q-learning return) needs episodes and is not screened",
        "one start cell per maze (the maze syntax allows several)",
    ]
    return DesignSweep(
        spec=str(spec.name),
        box=box,
        enumerated=enumerated,
        consistent=consistent,
        eliminated_by={k: dict(sorted(v.items())) for k, v in eliminated.items()},
        designs=tuple(designs),
        candidates={k: tuple(v) for k, v in found.items()},
        screened=screened,
        exhaustive_length=spec.experiment.exhaustive_length if screened else 0,
        fitness=spec.genetic.fitness if screened else "",
        not_done=tuple(not_done),
        seconds={"enumerate": t1 - t0, "combine": t2 - t1, "screen": t3 - t2},
    )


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


def _source_job(job: tuple[Any, ...]) -> SourceScreen:
    _, rows, views, params, tests, genetic, length = job
    return screen_source(rows, views, params, tests, genetic, length)



def screen_design(
    spec: Any,
    mazes: Mapping[str, Sequence[str]] | None = None,
    *,
    probe_state: str | None = None,
    decisions: Decisions | None = None,
) -> Design:
    """The screened claims of one design: the spec's own mazes, or ``mazes`` (task name -> rows)
    in their place; ``probe_state`` default: the spec's."""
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
            from psrverify.errors import did_you_mean

            raise InvalidArgument(f"no task {name!r} to replace" + did_you_mean(name, chosen))
        chosen[name] = tuple(rows)
    probe = probe_state if probe_state is not None else spec.probe_state
    tests = tuple(spec.validating_tests)
    view = target_view(chosen[target.name], (probe,) if probe else (), target.pocman, tests)
    length = spec.experiment.exhaustive_length
    screens = [screen_source(chosen[s.name], (view,), s.pocman, tests, spec.genetic, length) for s in sources]
    if decisions is None and str(spec.name).lower().replace("-", "") == "set2" and len(sources) == 2:
        decisions = SET2_DECISIONS
    k = 1 if probe else None
    claims = screen_claims(
        [s.name for s in sources],
        view,
        k,
        [sc.matches[0][0] for sc in screens],
        [sc.matches[0][1] for sc in screens] if k else None,
        decisions,
    )
    return Design(tasks=tuple((name, rows) for name, rows in chosen.items()), probe_state=probe, claims=claims)
