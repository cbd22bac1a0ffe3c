"""Loading a spec: :func:`load_spec` reads a YAML spec (the format: :mod:`psrverify.spec`),
:func:`load_model` a YAML spec or a ``.POMDP`` file."""

from __future__ import annotations

import dataclasses
import os
import types
from collections.abc import Mapping
from pathlib import Path

from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from psrverify.data import resolve as resolve_shipped
from psrverify.errors import InvalidArgument, PsrVerifyError, SpecError, did_you_mean
from psrverify.notation import Steps, parse_sequence
from psrverify.params import ChoiceParams, ExperimentParams, GeneticParams, QLearningParams
from psrverify.spec.reader import SpecReader
from psrverify.spec.tasks import check_roles, read_task
from psrverify.spec.values import EMPTY, Spec, Task, check_spec_name, plain_stem
from psrverify.validation import check_bool
from psrverify.yamlnodes import compose, is_null, key_path, kind, read_text

__all__ = ["load_spec", "load_model"]

_TOP = (
    "name",
    "description",
    "facts",
    "paper",
    "pocman",
    "tasks",
    "validating_tests",
    "probe_state",
    "planning",
    "genetic",
    "experiment",
)


_VALIDATING = "a list of tests such as '(S2-1)^2(E1-1)', 'auto', or {auto: {max_length: 3, count: 4, criterion: separation}}"

_Tests = tuple[tuple[Steps, ...], tuple[str, ...]]


def _validating(reader: SpecReader, node: Node, target: Task | None) -> tuple[_Tests, ChoiceParams | None]:
    """``validating_tests:``: a list (the hand-coded tests), ``auto`` (chosen with the default
    :class:`ChoiceParams`) or ``{auto: {...}, tests: [...]}`` (chosen; ``tests`` optional, the
    hand-coded tests kept for comparison)."""
    key = "validating_tests"
    if isinstance(node, SequenceNode):
        return _validating_tests(reader, node, target, key), None
    if isinstance(node, ScalarNode) and not is_null(node):
        word = node.value.strip()
        if word != "auto":
            raise reader.fail(node, key, f"expected {_VALIDATING}, found {word!r}" + did_you_mean(word, ("auto",)))
        auto_node, tests_node = None, None
    elif isinstance(node, MappingNode):
        given = reader.mapping(node, key, ("auto", "tests"), ("auto",))
        auto_node, tests_node = given["auto"][1], given["tests"][1] if "tests" in given else None
    else:
        raise reader.fail(node, key, f"expected {_VALIDATING}, found {kind(node)}")
    if target is None:
        raise reader.fail(node, key, "validating tests need a target task (role: target)")
    if auto_node is None or is_null(auto_node):
        params = ChoiceParams()
    else:
        params = reader.params(auto_node, ChoiceParams, key_path(key, "auto"))
    tests = _validating_tests(reader, tests_node, target, key_path(key, "tests")) if tests_node is not None else ((), ())
    return tests, params


def _validating_tests(reader: SpecReader, node: Node, target: Task | None, key: str) -> _Tests:
    items = reader.sequence(node, key, "a list of tests such as '(S2-1)^2(E1-1)'")
    if not items:
        return (), ()
    if target is None:
        raise reader.fail(node, key, "validating tests need a target task (role: target)")
    model = target.pomdp
    tests: list[Steps] = []
    texts: list[str] = []
    for i, item in enumerate(items):
        path = key_path(key, i)
        text = reader.text(item, path, "a test such as '(S2-1)^2(E1-1)'")
        try:
            steps = parse_sequence(text, where=reader.where(item, path), what="validating test")
        except PsrVerifyError as err:
            raise reader.fail(item, path, err.what) from None
        if not steps:
            raise reader.fail(item, path, "a validating test must have at least one step")
        for action, obs in steps:
            for what, name, names in (("action", action, model.actions), ("observation", obs, model.observations)):
                if name not in names:
                    raise reader.fail(
                        item,
                        path,
                        f"unknown {what} {name!r} in {text!r}: the target {target.name!r} has "
                        f"{', '.join(names)}" + did_you_mean(name, names),
                    )
        if steps in tests:
            raise reader.fail(item, path, f"{text!r} repeats validating test {tests.index(steps)}")
        tests.append(steps)
        texts.append(text)
    return tuple(tests), tuple(texts)


def _probe_state(reader: SpecReader, node: Node, target: Task | None) -> str:
    name = reader.text(node, "probe_state", "a state (cell) name of the target, e.g. r3c1")
    if target is None:
        raise reader.fail(node, "probe_state", "probe_state needs a target task (role: target)")
    states = target.pomdp.states
    if name in states:
        return name
    labels = target.pomdp.state_labels
    if name in labels:
        return states[labels.index(name)]
    raise reader.fail(node, "probe_state", f"the target {target.name!r} has no state {name!r}" + did_you_mean(name, states))


def load_spec(path: str | os.PathLike[str], *, renormalise: bool = False) -> Spec:
    """Load and validate a YAML spec (module docstring: the format).

    ``renormalise`` is passed to :func:`psrverify.cassandra.load` for every
    ``pomdp_file`` task that does not say ``renormalise:`` itself.
    """
    check_bool("renormalise", renormalise)
    path = resolve_shipped(path)
    label = str(path)
    root = compose(label, read_text(path, label))
    if root is None:
        raise SpecError("the spec is empty: it needs at least 'tasks:'", where=label)
    reader = SpecReader(label, path.parent)
    if not isinstance(root, MappingNode):
        raise reader.fail(root, "", f"a spec must be a mapping with 'tasks:' and more, found {kind(root)}")
    top = reader.mapping(root, "", _TOP, ("tasks",))

    if "name" in top:
        name_node = top["name"][1]
        name = check_spec_name(reader.text(name_node, "name", "a spec name"), where=reader.where(name_node, "name"))
    else:
        name = plain_stem(path.stem)
    description = ""
    if "description" in top:
        description = reader.scalar(top["description"][1], "description", "a description").strip()
    facts = reader.facts(top["facts"][1], "facts", None) if "facts" in top else ()
    paper = _paper(reader, top["paper"][1]) if "paper" in top else EMPTY
    defaults = reader.pocman(top["pocman"][1], "pocman") if "pocman" in top else {}
    tasks = _read_tasks(reader, top["tasks"][1], defaults, renormalise)
    target = next((t for t in tasks if t.role == "target"), None)

    (tests, texts), auto = _validating(reader, top["validating_tests"][1], target) if "validating_tests" in top else (((), ()), None)
    probe = _probe_state(reader, top["probe_state"][1], target) if "probe_state" in top else None
    planning = reader.params(top["planning"][1], QLearningParams, "planning") if "planning" in top else QLearningParams()
    genetic = reader.params(top["genetic"][1], GeneticParams, "genetic") if "genetic" in top else GeneticParams()
    experiment = (
        reader.params(top["experiment"][1], ExperimentParams, "experiment") if "experiment" in top else ExperimentParams()
    )
    _check_sweeps(reader, top, genetic, experiment)
    return Spec(
        name=name,
        path=path,
        description=description,
        facts=facts,
        tasks=tuple(tasks),
        validating_tests=tests,
        validating_test_texts=texts,
        validating_auto=auto,
        probe_state=probe,
        planning=planning,
        genetic=genetic,
        experiment=experiment,
        paper=paper,
        lines=types.MappingProxyType(dict(reader.lines)),
    )


def _check_sweeps(
    reader: SpecReader, top: Mapping[str, tuple[Node, Node]], genetic: GeneticParams, experiment: ExperimentParams
) -> None:
    """Every point of Figs. 4-5's sweeps is an offset search ``genetic`` with one value
    replaced: refuse, at the sweep's entry, one that asks for too much (``GeneticParams``'s
    bounds), before any work."""
    for field, key in (("generations_sweep", "generations"), ("population_sweep", "population")):
        for i, value in enumerate(getattr(experiment, field)):
            try:
                dataclasses.replace(genetic, **{key: value})
            except InvalidArgument as err:
                path = key_path(key_path("experiment", field), i)
                node = _sweep_node(reader, top, field, i)
                raise reader.fail(node, path, f"the sweep's offset search with {key} {value}: {err.what.removeprefix('GeneticParams.')}") from None


def _sweep_node(reader: SpecReader, top: Mapping[str, tuple[Node, Node]], field: str, i: int) -> Node:
    """The YAML node of ``experiment.<field>[i]`` (the nearest that exists: the sweeps may be defaults)."""
    if "experiment" not in top:
        return top["genetic"][1] if "genetic" in top else top["tasks"][0]
    entries = reader.mapping(top["experiment"][1], "experiment", tuple(f.name for f in dataclasses.fields(ExperimentParams)))
    if field not in entries:
        return top["experiment"][0]
    node = entries[field][1]
    return node.value[i] if isinstance(node, SequenceNode) and i < len(node.value) else node


def _paper(reader: SpecReader, node: Node) -> Mapping[str, object]:
    """The ``paper:`` block as plain read-only values."""
    reader.mapping(node, "paper", ())  # a mapping, with plain keys
    plain = reader.plain(node, "paper")
    assert isinstance(plain, Mapping)  # reader.mapping accepted it
    return plain


def _read_tasks(
    reader: SpecReader, tasks_node: Node, defaults: dict[str, tuple[object, Node]], renormalise: bool
) -> list[Task]:
    """The ``tasks:`` list: at least one, names unique, roles consistent."""
    task_nodes = reader.sequence(tasks_node, "tasks", "a list of tasks")
    if not task_nodes:
        raise reader.fail(tasks_node, "tasks", "a spec needs at least one task")
    tasks: list[Task] = []
    for i, node in enumerate(task_nodes):
        task = read_task(reader, node, f"tasks[{i}]", defaults, renormalise)
        for other in tasks:
            if other.name == task.name:
                raise reader.fail(node, f"tasks[{i}].name", f"task name {task.name!r} is used twice (first on line {other.line})")
        tasks.append(task)
    check_roles(reader, tasks, task_nodes, tasks_node)
    return tasks


def load_model(path: str | os.PathLike[str], *, renormalise: bool = False) -> Spec:
    """A YAML spec (``.yaml``/``.yml``) or a Cassandra ``.POMDP`` file (any case) as a :class:`Spec`.

    A ``.POMDP`` file becomes one task named after the file (``tiger.aaai``
    for ``tiger.aaai.POMDP``), role ``None``, default parameters.
    ``renormalise`` is passed to :func:`psrverify.cassandra.load`, for a
    ``.POMDP`` file and for the ``pomdp_file`` tasks of a YAML spec.
    """
    path = resolve_shipped(path)
    label = str(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_spec(path, renormalise=renormalise)
    if suffix != ".pomdp":
        from psrverify.data import names

        shipped = did_you_mean(path.name, names()) if os.sep not in label and "/" not in label else ""
        raise SpecError(
            f"cannot tell what {path.name!r} is from its suffix: expected .yaml, .yml or .POMDP, or the name of a "
            f"shipped model{shipped or ' (psrverify.data.names())'}",
            where=label,
        )
    try:
        if not path.is_file():
            raise SpecError("file not found" if not path.exists() else "not a file", where=label)
    except (OSError, ValueError) as err:  # a name too long, a NUL character
        raise SpecError(f"cannot use the path: {err}", where=label) from None
    from psrverify import cassandra  # lazily, as in load_spec

    model = cassandra.load(path, renormalise=renormalise)
    name = plain_stem(path.name[: -len(path.suffix)])
    return Spec(
        name=name,
        path=path,
        description="",
        facts=(),
        tasks=(Task(name=name, role=None, pomdp=model),),
    )
