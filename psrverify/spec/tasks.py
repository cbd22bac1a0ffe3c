"""Reading the ``tasks:`` of a spec: each task's model (a maze, an explicit POMDP or a
``.POMDP`` file), its role and facts, and the rules between roles."""

from __future__ import annotations

from yaml.nodes import Node

from psrverify.errors import NumericalError, PsrVerifyError, SpecError, did_you_mean
from psrverify.pocman import Maze, PocmanParams, build_pomdp, observation_rewards
from psrverify.pomdp import POMDP
from psrverify.spec.reader import SpecReader
from psrverify.spec.values import ROLES, Task, check_plain_name
from psrverify.yamlnodes import is_null, key_path

__all__ = ["MAPPINGS", "read_task", "check_roles"]

_TASK = ("name", "role", "facts", "mapping", "pocman", "maze", "pomdp", "pomdp_file", "renormalise")
#: How a source's letters are matched with the target's (``mapping:``; the default first).
MAPPINGS = ("identity", "auto")
_SOURCES = ("maze", "pomdp", "pomdp_file")


def read_task(
    reader: SpecReader, node: Node, path: str, defaults: dict[str, tuple[object, Node]], renormalise: bool
) -> Task:
    m = reader.mapping(node, path, _TASK, ("name",))
    name = reader.text(m["name"][1], key_path(path, "name"), "a task name")
    try:  # a task's name becomes part of file names (check --psr-out FILE-<task>.json)
        check_plain_name(name, what="the task name", use="part of file names")
    except SpecError as err:
        raise reader.fail(m["name"][1], key_path(path, "name"), err.what) from None
    role = _read_role(reader, m["role"][1], key_path(path, "role")) if "role" in m else None
    facts = reader.facts(m["facts"][1], key_path(path, "facts"), name) if "facts" in m else ()
    mapping = _read_mapping(reader, m["mapping"][1], key_path(path, "mapping"), role) if "mapping" in m else "identity"
    given = [k for k in _SOURCES if k in m]
    if len(given) != 1:
        found = f"found {', '.join(given)}" if given else "found none"
        raise reader.fail(node, path, f"task {name!r} needs exactly one of maze, pomdp, pomdp_file ({found})")
    source = given[0]
    if "renormalise" in m and source != "pomdp_file":
        raise reader.fail(m["renormalise"][0], key_path(path, "renormalise"), "renormalise applies only to pomdp_file tasks")
    if "pocman" in m and source != "maze":
        raise reader.fail(m["pocman"][0], key_path(path, "pocman"), "pocman parameters apply only to maze tasks")
    value_node = m[source][1]
    value_path = key_path(path, source)
    line = node.start_mark.line + 1

    if source == "pomdp":
        return Task(name=name, role=role, pomdp=reader.explicit(value_node, value_path, name), facts=facts, line=line,
                    mapping=mapping)
    if source == "pomdp_file":
        if "renormalise" in m:  # the task's own choice wins over the caller's
            renormalise = reader.boolean(m["renormalise"][1], key_path(path, "renormalise"))
        model = reader.pomdp_file(value_node, value_path, renormalise)
        return Task(name=name, role=role, pomdp=model, facts=facts, line=line, mapping=mapping)
    model, maze, params, rewards, terminal = _maze_model(reader, node, path, m, defaults, name)
    return Task(
        name=name,
        role=role,
        pomdp=model,
        maze=maze,
        pocman=params,
        facts=facts,
        rewards=rewards,
        terminal=terminal,
        line=line,
        mapping=mapping,
    )


def _read_mapping(reader: SpecReader, node: Node, path: str, role: str | None) -> str:
    value = reader.text(node, path, "a mapping: identity or auto")
    if value not in MAPPINGS:
        raise reader.fail(node, path, f"unknown mapping {value!r} (use identity or auto)" + did_you_mean(value, MAPPINGS))
    if role != "source":
        raise reader.fail(node, path, f"mapping applies only to source tasks (this task's role is {role})")
    return value


def _read_role(reader: SpecReader, node: Node, path: str) -> str | None:
    if is_null(node):
        return None
    role = reader.text(node, path, "a role: source, target or null")
    if role not in ROLES:
        raise reader.fail(
            node, path, f"unknown role {role!r} (use source, target or null)" + did_you_mean(role, ("source", "target"))
        )
    return role


def _maze_model(
    reader: SpecReader,
    node: Node,
    path: str,
    m: dict[str, tuple[Node, Node]],
    defaults: dict[str, tuple[object, Node]],
    name: str,
) -> tuple[POMDP, Maze, PocmanParams, tuple[float, ...], tuple[bool, ...]]:
    """A maze task's model, maze, Pocman parameters (the spec's defaults merged with the
    task's own), observation rewards and terminal observations."""
    value_node, value_path = m["maze"][1], key_path(path, "maze")
    merged = {k: (v, n, key_path("pocman", k)) for k, (v, n) in defaults.items()}
    if "pocman" in m:
        own = reader.pocman(m["pocman"][1], key_path(path, "pocman"))
        merged.update({k: (v, n, key_path(path, f"pocman.{k}")) for k, (v, n) in own.items()})
    maze = reader.maze(value_node, value_path)
    if "sensors" not in merged:
        raise reader.fail(node, path, f"maze task {name!r} needs pocman.sensors (at the top level or in the task)")
    blame = m["pocman"][1] if "pocman" in m else merged["sensors"][1]
    try:
        params = PocmanParams(**{k: v for k, (v, _, _) in merged.items()})  # type: ignore[arg-type]
    except SpecError as err:
        raise reader.fail(blame, key_path(path, "pocman"), err.what) from None
    try:
        rewards, terminal = observation_rewards(params)
    except NumericalError as err:  # a reward too large for a float
        key = "step_reward" if "step_reward" in err.what else "pellet_reward"
        _, key_node, where = merged.get(key, (None, blame, key_path(path, "pocman")))
        raise reader.fail(key_node, where, err.what) from None
    try:
        model = build_pomdp(maze, params, name=name, origin=f"{reader.label}: {path}")
    except PsrVerifyError as err:  # a limit: the maze is too large
        raise reader.fail(value_node, value_path, err.what) from None
    return model, maze, params, rewards, terminal


def check_roles(reader: SpecReader, tasks: list[Task], nodes: list[Node], tasks_node: Node) -> None:
    targets = [(t, n) for t, n in zip(tasks, nodes) if t.role == "target"]
    if len(targets) > 1:
        names = ", ".join(t.name for t, _ in targets)
        raise reader.fail(targets[1][1], "tasks", f"at most one target task, found {len(targets)} ({names})")
    sources = [(i, t, n) for i, (t, n) in enumerate(zip(tasks, nodes)) if t.role == "source"]
    if sources and not targets:
        raise reader.fail(tasks_node, "tasks", "a spec with source tasks needs a target task (role: target)")
    if targets:
        target = targets[0][0]
        for i, task, node in sources:
            for what in ("actions", "observations"):
                mine, theirs = getattr(task.pomdp, what), getattr(target.pomdp, what)
                if mine != theirs:
                    raise reader.fail(
                        node,
                        f"tasks[{i}]",
                        f"source {task.name!r} has {what} ({', '.join(mine)}) but the target "
                        f"{target.name!r} has ({', '.join(theirs)}): transfer needs the same {what} in the same order",
                    )
