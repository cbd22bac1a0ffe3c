"""Steps 1-3 of the sweep over a spec: each task's space, its candidates, and which source
candidates go with which target candidates through the cross facts."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

from psrverify.errors import SpecError, did_you_mean
from psrverify.executor import Executor
from psrverify.experiments.designs.enumeration import Candidate, TaskSpace, screen_job
from psrverify.experiments.designs.jobs import Progress, map_jobs
from psrverify.facts import FactSpec, MazeFacts, check_fact, compile_fact, target_start_key
from psrverify.pocman import Maze, connected_shapes
from psrverify.spec import Spec

__all__ = ["spec_facts", "task_spaces", "Enumerated", "enumerate_spaces", "Combined", "combine", "count_designs"]


def spec_facts(spec: Spec, facts: Iterable[FactSpec] | None) -> list[FactSpec]:
    """``facts``, or else the spec's structured facts and those of its tasks."""
    if facts is not None:
        return list(facts)
    found = [f for f in getattr(spec, "facts", ()) if not isinstance(f, str) and hasattr(f, "kind")]
    for task in spec.tasks:
        found += [f for f in task.facts if not isinstance(f, str) and hasattr(f, "kind")]
    return [FactSpec(f.kind, f.args, f.where, f.task) for f in found]


def task_spaces(spec: Spec, facts: Sequence[FactSpec], box: tuple[int, int]) -> list[TaskSpace]:
    """What enumerating each maze task needs (the sources and the target, else every task)."""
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


@dataclass(frozen=True)
class Enumerated:
    """Every shape of the box screened for every space: per space, the placements enumerated,
    the eliminations per fact, and the candidates consistent with the space's own facts."""

    jobs: int  # (space, shape) jobs run
    enumerated: dict[str, int]
    eliminated: dict[str, Counter[str]]
    found: dict[str, list[Candidate]]


def enumerate_spaces(
    spaces: Sequence[TaskSpace], box: tuple[int, int], workers: int, executor: Executor | None, progress: Progress | None
) -> Enumerated:
    """Step 1-2: every shape of ``box`` screened for every space, on the executor."""
    shapes = connected_shapes(box)
    jobs = [(s, shape) for s in spaces for shape in shapes]
    outcomes = map_jobs(screen_job, jobs, workers=workers, executor=executor, progress=progress)
    enumerated: dict[str, int] = {}
    eliminated: dict[str, Counter[str]] = {}
    found: dict[str, list[Candidate]] = {}
    for (space, _), outcome in zip(jobs, outcomes):
        enumerated[space.name] = enumerated.get(space.name, 0) + outcome.enumerated
        eliminated.setdefault(space.name, Counter()).update(dict(outcome.eliminated))
        found.setdefault(space.name, []).extend(outcome.consistent)
    return Enumerated(len(jobs), enumerated, eliminated, found)


class Contexts:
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
class Combined:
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
    contexts: Contexts,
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


def combine(spaces: Sequence[TaskSpace], enum: Enumerated) -> Combined:
    """Which source candidates go with which target candidates, through the cross facts
    (updates ``enum.found`` and ``enum.eliminated`` for the sources that have them)."""
    found, contexts = enum.found, Contexts()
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
    return Combined(target_space, targets, sources, found, compatible)


def count_designs(combined: Combined) -> int:
    """Every design: per target candidate, its probes times the compatible sources."""
    total = 0
    if combined.target_space is not None and combined.sources:
        for ti, tc in enumerate(combined.targets):
            count = max(1, len(tc.probes))
            for s in combined.sources:
                count *= len(combined.compatible[s.name][ti])
            total += count
    return total
