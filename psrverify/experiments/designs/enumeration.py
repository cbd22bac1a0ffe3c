"""Step 1-2 of the sweep: every maze of a box for one task, checked against its facts.

Shapes come from :func:`psrverify.pocman.connected_shapes`; each (start, pellet) placement
on a shape is checked cheapest fact first, what the geometry decides before the exact MDP
and PSR discovery (:class:`~psrverify.facts.MazeFacts`, one per candidate).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from psrverify.facts import Fact, MazeFacts, check_fact
from psrverify.notation import observation_label
from psrverify.pocman import (
    DIRECTIONS,
    Cell,
    Maze,
    PocmanParams,
    maze_rows,
    noise_free_walks,
    occupiable,
    sensor_reading,
    shape_neighbour,
)
from psrverify.pocman.mdp import ExactMDP

__all__ = ["TaskSpace", "Candidate", "ShapeOutcome", "UNREACHED", "screen_shape", "screen_job"]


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


def _walk_fact(fact: Fact) -> bool:
    """A fact that needs a noise-free walk from the start (decided by it if :func:`_only_walk`)."""
    return (fact.kind == "noise_free_walk" and fact.cell == "start") or fact.kind == "offset_leads_to"


def _only_walk(fact: Fact) -> bool:
    return fact.kind == "noise_free_walk" or not (fact.action or fact.resembles or fact.state)


@dataclass(frozen=True)
class _Shape:
    """What every placement on one shape shares: the moves, the noise-free observation of
    each cell (as an ordinary cell and as the pellet), and each walk fact's noise-free walks
    from each start without a pellet, ``plain[(fact index, start)] = (walked, touched)``:
    valid for every pellet they do not touch."""

    cells: tuple[Cell, ...]
    neighbour: Callable[[Cell, str], Cell]
    step_labels: Mapping[Cell, str]
    pellet_labels: Mapping[Cell, str]
    plain: Mapping[tuple[int, Cell], tuple[bool, frozenset[Cell]]]


def _shape(space: TaskSpace, cells: tuple[Cell, ...]) -> _Shape:
    params = space.params
    free = set(cells)
    readings = {c: sensor_reading(params.sensors, c, free.__contains__) for c in cells}
    step_labels = {c: observation_label(readings[c], params.step_reward) for c in cells}
    pellet_labels = {c: observation_label(readings[c], params.pellet_reward) for c in cells}
    neighbour = shape_neighbour(free)
    plain: dict[tuple[int, Cell], tuple[bool, frozenset[Cell]]] = {}
    for i, fact in enumerate(space.facts):
        if _walk_fact(fact):
            for s in cells:
                walks, touched = noise_free_walks(
                    fact.steps, (s,), neighbour=neighbour, observation=step_labels.__getitem__, pellet=None, starts=(s,)
                )
                plain[(i, s)] = (bool(walks), touched)
    return _Shape(cells, neighbour, step_labels, pellet_labels, plain)


def screen_shape(space: TaskSpace, shape: tuple[Cell, ...]) -> ShapeOutcome:
    """Every (start, pellet) placement on ``shape`` checked against ``space.facts``, cheapest
    first, stopping at the first that fails (the per-candidate work of the enumeration)."""
    params = space.params
    n = len(shape)
    total = n * (n - 1)
    eliminated: Counter[str] = Counter()
    # Facts of the shape alone.
    for fact in space.facts:
        if fact.kind == "free_cells" and n != fact.integer:
            return ShapeOutcome(total, ((fact.text, total),), ())
        if fact.kind == "sensors" and params.sensors != fact.sensors:
            return ShapeOutcome(total, ((fact.text, total),), ())
    view = _shape(space, shape)
    consistent = []
    mdps: dict[Cell, ExactMDP] = {}  # the MDP does not depend on the start
    for start in shape:
        for pellet in shape:
            if pellet == start:
                continue
            failed = _check_placement(space, view, start, pellet, mdps)
            if isinstance(failed, str):
                eliminated[failed] += 1
            else:
                consistent.append(failed)
    return ShapeOutcome(total, tuple(sorted(eliminated.items())), tuple(consistent))


def _check_placement(space: TaskSpace, view: _Shape, start: Cell, pellet: Cell, mdps: dict[Cell, ExactMDP]) -> str | Candidate:
    """The text of the first failing fact (or of :data:`UNREACHED`), or the candidate.  Two passes in order of cost:
    first what the geometry decides (noise-free walks, the number of states bounding the
    PSR dimension), then the rest (the exact MDP, shared by every start for one pellet:
    ``mdps``; the PSR dimension)."""
    shape = view.cells
    if space.dedupe_unreached and _unreached(shape, start, pellet, view.neighbour):
        return UNREACHED
    failed = _geometry_fails(space, view, start, pellet)
    if failed is not None:
        return failed
    ctx: MazeFacts | None = None
    probes: tuple[str, ...] = ()
    probe_done = False
    for i, fact in enumerate(space.facts):
        if fact.kind in ("free_cells", "sensors") or ((i, start) in view.plain and _only_walk(fact)):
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


def _geometry_fails(space: TaskSpace, view: _Shape, start: Cell, pellet: Cell) -> str | None:
    """The text of the first fact the geometry decides against (noise-free walks, the number
    of states bounding the PSR dimension), or None."""
    for i, fact in enumerate(space.facts):
        if (i, start) in view.plain:
            ok, touched = view.plain[(i, start)]
            if pellet in touched:

                def observation(c: Cell) -> str:
                    return view.pellet_labels[c] if c == pellet else view.step_labels[c]

                ok = bool(
                    noise_free_walks(
                        fact.steps, (start,), neighbour=view.neighbour, observation=observation, pellet=pellet, starts=(start,)
                    )[0]
                )
            if not ok:
                return fact.text
        elif fact.kind == "psr_dimension" and len(view.cells) < fact.integer:
            return fact.text  # the dimension of a linear PSR is at most the number of states
    return None


#: Why a placement is a duplicate: a free cell the agent never reaches nor senses.
UNREACHED = "duplicate: a free cell the agent never reaches nor senses"


def _unreached(shape: Sequence[Cell], start: Cell, pellet: Cell, neighbour: Callable[[Cell, str], Cell]) -> bool:
    """Whether some free cell is neither reachable (from the start, never on past the pellet,
    which resets) nor next to the pellet (whose reading would see it): such a maze behaves
    exactly as the one without that cell, which the enumeration meets on its own."""
    seen = occupiable((start,), pellet, neighbour)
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


def screen_job(job: tuple[TaskSpace, tuple[Cell, ...]]) -> ShapeOutcome:
    """:func:`screen_shape` as one executor job."""
    return screen_shape(*job)
