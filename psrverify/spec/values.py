"""The spec's value types: :class:`Spec` (the loaded file), its :class:`Task` (an exact POMDP
and what planning needs to know about it) and :class:`FactSpec` (one entry of a ``facts:``
list); and the rule for spec names."""

from __future__ import annotations

import dataclasses
import re
import types
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from psrverify.errors import SpecError, did_you_mean
from psrverify.notation import Steps
from psrverify.params import ChoiceParams, ExperimentParams, GeneticParams, QLearningParams
from psrverify.pocman import Maze, PocmanParams
from psrverify.pomdp import POMDP
from psrverify.yamlnodes import nearest_line

__all__ = ["ROLES", "FactSpec", "Spec", "Task", "check_spec_name", "check_plain_name", "plain_stem", "EMPTY"]

#: The roles a task can have (``None``: neither, e.g. a lone model to check).
ROLES = ("source", "target", None)

_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}\Z")
#: The empty read-only mapping (``paper:`` and fact arguments when absent).
EMPTY: Mapping[str, object] = types.MappingProxyType({})


def check_spec_name(name: str, *, where: str | None = None) -> str:
    """``name`` if it is a plain name, safe as one folder name (``reproduce`` writes there).

    Letters, digits, ``-``, ``_`` and ``.``, at most 100 characters, not starting
    with ``.``: so never absolute, never ``..``, never a path with ``/``.
    """
    return check_plain_name(name, what="the spec name", use="a folder name", where=where)


def check_plain_name(name: str, *, what: str, use: str, where: str | None = None) -> str:
    """``name`` if it is a plain name (:func:`check_spec_name`'s rule), else a :class:`SpecError`
    saying ``what`` it is and ``use``, what it becomes (a folder name, part of a file name).

    >>> check_plain_name("../../escape", what="the task name", use="part of file names")
    Traceback (most recent call last):
    ...
    psrverify.errors.SpecError: the task name '../../escape' is not a plain name: use letters, digits, '-', '_' and '.' (at most 100, not starting with '.'; it becomes part of file names, so no '/' or '..')
    """
    if not _NAME.match(name):
        raise SpecError(
            f"{what} {name[:60]!r} is not a plain name: use letters, digits, '-', '_' and '.' "
            f"(at most 100, not starting with '.'; it becomes {use}, so no '/' or '..')",
            where=where,
        )
    return name


def plain_stem(stem: str) -> str:
    """A file stem made into a plain name (for specs without ``name:``)."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "_", stem).lstrip(".")[:100]
    return cleaned or "spec"


@dataclass(frozen=True)
class FactSpec:
    """One entry of a ``facts:`` list, as written; :mod:`psrverify.facts` checks the kinds.

    Attributes:
        kind: the key of a one-key mapping ``{kind: arguments}``, or ``"note"`` for prose.
        args: the arguments as plain values (:meth:`psrverify.yamlnodes.NodeReader.plain`):
            a mapping stays a mapping; a scalar or a list ``x`` becomes ``{"value": x}``;
            nothing becomes ``{}``; prose is ``{"text": ...}``.
        where: ``file:line: facts[i]`` (or ``tasks[j].facts[i]``), for error messages.
        task: the name of the task whose facts list holds it; ``None`` at spec level.
    """

    kind: str
    args: Mapping[str, object]
    where: str
    task: str | None = None

    @property
    def is_note(self) -> bool:
        return self.kind == "note"


def _notes(facts: tuple[FactSpec, ...]) -> tuple[str, ...]:
    return tuple(str(f.args["text"]) for f in facts if f.is_note and "text" in f.args)


@dataclass(frozen=True, eq=False)
class Task:
    """One task of a spec: its exact POMDP and what planning needs to know about it.

    Attributes:
        name: unique within the spec.
        role: ``"source"``, ``"target"`` or ``None``.
        pomdp: the exact model.
        maze: the Pocman maze it was built from, or ``None``.
        pocman: the maze's sensor/slip/reward parameters, or ``None``.
        facts: the facts listed in the task (prose notes and structured facts).
        rewards: for Pocman tasks, the reward folded into each observation (by index).
        terminal: for Pocman tasks, whether each observation carries the pellet reward.
        line: the spec line where the task starts (0 for a ``.POMDP`` file).
        mapping: for a source, how its letters are matched with the target's in transfer:
            ``"identity"`` (by name, the paper's) or ``"auto"`` (the exact choice of
            :func:`psrverify.transfer.mapping.choose_mapping`).
    """

    name: str
    role: str | None
    pomdp: POMDP
    maze: Maze | None = None
    pocman: PocmanParams | None = None
    facts: tuple[FactSpec, ...] = ()
    rewards: tuple[float, ...] | None = None
    terminal: tuple[bool, ...] | None = None
    line: int = 0
    mapping: str = "identity"

    @property
    def notes(self) -> tuple[str, ...]:
        """The prose facts of the task (what ``facts`` held before structured facts)."""
        return _notes(self.facts)


@dataclass(frozen=True, eq=False)
class Spec:
    """A loaded spec: tasks with exact POMDPs and every parameter of the experiments.

    ``validating_tests`` are the parsed tests (name pairs, for
    :meth:`~psrverify.pomdp.POMDP.encode`); ``validating_test_texts`` the same
    tests as written in the spec.  ``paper`` is the optional ``paper:`` block as
    plain read-only values; :meth:`where` locates any key path of the file.
    """

    name: str
    path: Path
    description: str
    facts: tuple[FactSpec, ...]
    tasks: tuple[Task, ...]
    validating_tests: tuple[Steps, ...] = ()
    validating_test_texts: tuple[str, ...] = ()
    #: ``validating_tests: auto`` (or ``{auto: {...}}``): how to choose them (None: the list is used).
    validating_auto: ChoiceParams | None = None
    probe_state: str | None = None
    planning: QLearningParams = dataclasses.field(default_factory=QLearningParams)
    genetic: GeneticParams = dataclasses.field(default_factory=GeneticParams)
    experiment: ExperimentParams = dataclasses.field(default_factory=ExperimentParams)
    paper: Mapping[str, object] = dataclasses.field(default_factory=lambda: EMPTY)
    #: The line of every key path read from the file (``"paper.fig4.mean"`` -> 12).
    lines: Mapping[str, int] = dataclasses.field(default_factory=lambda: types.MappingProxyType({}), repr=False)

    @property
    def target(self) -> Task | None:
        return next((t for t in self.tasks if t.role == "target"), None)

    @property
    def sources(self) -> tuple[Task, ...]:
        return tuple(t for t in self.tasks if t.role == "source")

    def task(self, name: str | None = None, *, option: str = "--task") -> Task:
        """The task called ``name``; without a name, the target, else the only task.

        Errors name ``option`` (the flag that chose the task) and offer a did-you-mean.
        """
        names = [t.name for t in self.tasks]
        if name is not None:
            for task in self.tasks:
                if task.name == name:
                    return task
            raise SpecError(f"no task {name!r} in {self.path} (tasks: {', '.join(names)})" + did_you_mean(name, names), where=option)
        if self.target is not None:
            return self.target
        if len(self.tasks) == 1:
            return self.tasks[0]
        raise SpecError(
            f"the spec has {len(self.tasks)} tasks and no target: choose one with {option} (tasks: {', '.join(names)})",
            where=str(self.path),
        )

    @property
    def notes(self) -> tuple[str, ...]:
        """The spec-level prose facts."""
        return _notes(self.facts)

    def where(self, key_path: str) -> str:
        """``"file:line: key.path"`` for a key path such as ``"paper.fig4.mean"`` or ``"tasks[1].maze"``.

        A path that was not in the file gets the line of its nearest part that was
        (``paper.fig4.missing`` -> the line of ``paper.fig4``), or no line at all.
        """
        line = nearest_line(self.lines, key_path)
        return f"{self.path}:{line}: {key_path}" if line is not None else f"{self.path}: {key_path}"


def pick_task(spec: Spec, name: str | None) -> Task:
    """The task named by ``--task``; without a name, the target, else the only task
    (the one rule of ``predict``, ``export`` and the gym environments)."""
    return spec.task(name, option="--task")
