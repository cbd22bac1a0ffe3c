"""The facts' front: read a fact, compile it and check it through the registry of kinds."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from psrverify.errors import SpecError, did_you_mean
from psrverify.facts import kinds as _kinds  # noqa: F401 - registers every kind
from psrverify.facts.context import MazeFacts
from psrverify.facts.fact import REGISTRY, Fact, FactResult, describe
from psrverify.spec import FactSpec
from psrverify.validation import shown

__all__ = ["KINDS", "parse_fact", "compile_fact", "check_fact", "check_facts"]

#: Every kind of checkable fact, with its arguments (package docstring: meaning).
KINDS: dict[str, str] = {name: kind.args for name, kind in REGISTRY.items()}


def _unknown(kind: str, where: str) -> SpecError:
    return SpecError(f"unknown fact kind {kind!r} (known: {', '.join(KINDS)})" + did_you_mean(kind, KINDS), where=where)


def parse_fact(obj: object, where: str = "", task: str | None = None) -> FactSpec:
    """A :class:`FactSpec` from a plain YAML value: a string (a note) or ``{kind: args}``."""
    if isinstance(obj, str):
        return FactSpec("note", {"text": obj}, where, task)
    if not isinstance(obj, Mapping) or len(obj) != 1:
        raise SpecError(
            f"a fact is a string (a note) or a mapping with one key, the kind ({', '.join(KINDS)}), got {shown(obj)}",
            where=where,
        )
    ((kind, args),) = obj.items()
    kind = str(kind)
    if kind not in KINDS:
        raise _unknown(kind, where)
    if isinstance(args, Mapping):
        values = {str(k): v for k, v in args.items()}
    else:
        values = {"value": args}
    return FactSpec(kind, values, where, task)


def compile_fact(spec: FactSpec) -> Fact:
    """Validate a fact's arguments (SpecError at ``spec.where``) into a :class:`Fact`."""
    if spec.kind not in REGISTRY:
        raise _unknown(spec.kind, spec.where)
    base = Fact(kind=spec.kind, text=describe(spec), where=spec.where, task=spec.task)
    return REGISTRY[spec.kind].compile(spec, base)


def check_fact(fact: Fact, ctx: MazeFacts, target: MazeFacts | None = None) -> tuple[bool, str]:
    """Whether ``fact`` holds for the task of ``ctx`` and why (``target``: for cross facts)."""
    return REGISTRY[fact.kind].check(fact, ctx, target)


# ------------------------------------------------------------------ a spec
def _task_context(task: object, probe_state: str | None) -> MazeFacts:
    maze = getattr(task, "maze", None)
    params = getattr(task, "pocman", None)
    name = getattr(task, "name", "task")
    if maze is None or params is None:
        raise SpecError(f"facts can only be checked on maze tasks; task {name!r} has no maze")
    probe = None
    if probe_state is not None and getattr(task, "role", None) == "target" and probe_state in maze.state_names:
        probe = maze.cell_of(probe_state)
    return MazeFacts(maze, params, name=name, probe=probe, pomdp=getattr(task, "pomdp", None))


def check_facts(spec_or_task: Any, facts: Iterable[FactSpec] | None = None) -> tuple[FactResult, ...]:
    """Check facts exactly: on a spec (every task; spec-level facts, ``task=None``, on every
    task; the task's ``probe_state`` for ``at: probe``) or on one task.  ``facts``: the facts
    to check (default: the spec's / task's own, where they are :class:`FactSpec` values).
    Notes are skipped.  Results in order of the facts, spec-level ones once per task."""
    tasks: Sequence[Any] | None = getattr(spec_or_task, "tasks", None)
    if tasks is None:
        tasks = (spec_or_task,)
        probe_state = None
        target_task = None
        if facts is None:
            facts = [f for f in getattr(spec_or_task, "facts", ()) if isinstance(f, FactSpec)]
    else:
        probe_state = getattr(spec_or_task, "probe_state", None)
        target_task = getattr(spec_or_task, "target", None)
        if facts is None:
            found = [f for f in getattr(spec_or_task, "facts", ()) if isinstance(f, FactSpec)]
            for t in tasks:
                found += [f for f in t.facts if isinstance(f, FactSpec)]
            facts = found
    compiled = [compile_fact(f) for f in facts]
    names = [t.name for t in tasks]
    for f in compiled:
        if f.task is not None and f.task not in names:
            raise SpecError(f"fact for unknown task {f.task!r}" + did_you_mean(f.task, names), where=f.where)
    contexts: dict[str, MazeFacts] = {}

    def context(task: object) -> MazeFacts:
        name = task.name  # type: ignore[attr-defined]
        if name not in contexts:
            contexts[name] = _task_context(task, probe_state)
        return contexts[name]

    out = []
    for task in tasks:
        for fact in compiled:
            if fact.kind == "note" or (fact.task is not None and fact.task != task.name):
                continue
            target = context(target_task) if (fact.cross and target_task is not None) else None
            holds, detail = check_fact(fact, context(task), target)
            out.append(FactResult(fact.text, holds, detail, task.name))
    return tuple(out)
