"""YAML specs -> frozen dataclasses, every number exact, every error at ``file:line: key.path``.

The node-by-node reading (exact numbers from their text, ``file:line: key.path``
errors, "did you mean" on unknown keys) is :mod:`psrverify.yamlnodes`; this
module knows what a spec contains.

Format::

    name: set2                    # optional, default: the file name without suffix; a plain
                                  # name (letters, digits, - _ .; not starting with '.')
    description: free text        # optional
    facts:                        # optional; each entry a string (a prose note) or a
      - "a note in prose"         # one-key mapping {kind: arguments}, checked by
      - {free_cells: 8}           # psrverify.facts (see FactSpec)
    paper:                        # optional: the paper's figures, read as plain values
      fig4: {mean: 5.2, trials: 10}   # (numbers exact); claims read them, see Spec.where
    pocman:                       # defaults for every maze task, each overridable per task
      sensors: [N, W]             #   directions sensed; first = most significant bit
      sensor_accuracy: 0.95       #   exact numbers: 0.95 or 19/20
      action_success: 0.9         #   slips to each perpendicular direction: (1 - 0.9) / 2
      step_reward: -1             #   integers: they become part of observation names
      pellet_reward: 10
    tasks:                        # at least one
      - name: target              # unique
        role: target              # source | target | null (default); at most one target,
                                  # and sources need a target with the same actions and observations
        facts: [...]              # as at the top level
        pocman: {sensors: [N, W]} # key-by-key override (maze tasks only)
        maze: |                   # exactly one of maze / pomdp / pomdp_file
          S..#                    #   a literal block (or a list of row strings):
          .###                    #   '#' wall, '.' free, 'S' start, 'P' pellet;
          ...P                    #   see psrverify.pocman
      - name: tiger
        pomdp:                    # an explicit POMDP, every number exact
          states: [left, right]
          actions: [listen, open-left, open-right]
          observations: [hear-left, hear-right]
          start: uniform          # or a list [1/2, 1/2] or a mapping {left: 1/2, right: 1/2}
          T:                      # per action name ("*" = every action not listed):
            listen: identity      #   identity | uniform | a list of rows | {state: row}
            "*": uniform          #   a row: a list, a mapping {state: p} (missing = 0), or uniform
          O:                      # O rows are indexed by the *next* state
            listen: [[0.85, 0.15], [0.15, 0.85]]
            "*": uniform
          discount: 0.95          # optional, exact, 0 < discount <= 1
          R:                      # optional reward rules R(action, state, next_state, observation):
            - {action: listen, value: -1}             # an omitted key (or "*") matches every name;
            - {action: open-left, state: left, value: -100}   # a later rule overrides an earlier
      - name: tiger-file                              # one where both match; unmatched = 0
        pomdp_file: ../data/pomdp-files/tiger.aaai.POMDP   # relative to this spec file
        renormalise: false        # passed to psrverify.cassandra.load (default: load_spec's)
    validating_tests:             # in the paper's notation (or a:o pairs), target's names only
      - (S2-1)^2(E1-1)^2
    probe_state: r3c1             # the paper's "red dot": a state of the target
    planning:   {tilings: 8, ...}       # fields of psrverify.params.QLearningParams
    genetic:    {population: 50, ...}   # fields of psrverify.params.GeneticParams
    experiment: {trials: 10, ...}       # fields of psrverify.params.ExperimentParams

Every row of an explicit POMDP must sum to exactly 1.  A ``.POMDP`` file can
stand in for a whole spec: :func:`load_model` chooses by suffix.
"""

from __future__ import annotations

import dataclasses
import os
import re
import types
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from psrverify import limits, numeric
from psrverify.errors import NumericalError, PsrVerifyError, SpecError, did_you_mean
from psrverify.notation import Steps, parse_sequence
from psrverify.params import ExperimentParams, GeneticParams, QLearningParams
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, build_pomdp, observation_rewards
from psrverify.pomdp import POMDP, SparseRows
from psrverify.rewards import Rewards, Rule
from psrverify.validation import check_bool
from psrverify.yamlnodes import NodeReader, compose, is_null, key_path, kind, nearest_line, read_text

__all__ = ["ROLES", "FactSpec", "Spec", "Task", "load_spec", "load_model", "check_spec_name"]

#: The roles a task can have (``None``: neither, e.g. a lone model to check).
ROLES = ("source", "target", None)

_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}\Z")
_REWARD_KEYS = ("action", "state", "next_state", "observation", "value")
_EMPTY: Mapping[str, object] = types.MappingProxyType({})


def check_spec_name(name: str, *, where: str | None = None) -> str:
    """``name`` if it is a plain name, safe as one folder name (``reproduce`` writes there).

    Letters, digits, ``-``, ``_`` and ``.``, at most 100 characters, not starting
    with ``.``: so never absolute, never ``..``, never a path with ``/``.
    """
    if not _NAME.match(name):
        raise SpecError(
            f"the spec name {name[:60]!r} is not a plain name: use letters, digits, '-', '_' and '.' "
            "(at most 100, not starting with '.'; it becomes a folder name, so no '/' or '..')",
            where=where,
        )
    return name


def _plain_stem(stem: str) -> str:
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
    probe_state: str | None = None
    planning: QLearningParams = dataclasses.field(default_factory=QLearningParams)
    genetic: GeneticParams = dataclasses.field(default_factory=GeneticParams)
    experiment: ExperimentParams = dataclasses.field(default_factory=ExperimentParams)
    paper: Mapping[str, object] = dataclasses.field(default_factory=lambda: _EMPTY)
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


# --------------------------------------------------------------------- reader
class _SpecReader(NodeReader):
    """The spec-specific parts: Pocman parameters, explicit POMDPs, files, mazes, facts.

    (Longer than a screen: one short method per section of the spec format.)
    """

    def __init__(self, label: str, directory: Path) -> None:
        super().__init__(label)
        self.directory = directory

    # -- Pocman parameters
    def pocman(self, node: Node, path: str) -> dict[str, tuple[object, Node]]:
        allowed = tuple(f.name for f in dataclasses.fields(PocmanParams))
        out: dict[str, tuple[object, Node]] = {}
        for key, (_, value_node) in self.mapping(node, path, allowed).items():
            field_path = key_path(path, key)
            value: object
            if key == "sensors":
                items = self.sequence(value_node, field_path, "a list of directions such as [N, W]")
                sensors = []
                for i, item in enumerate(items):
                    direction = self.text(item, key_path(field_path, i), "a direction N, E, S or W")
                    if direction not in DIRECTIONS:
                        raise self.fail(
                            item,
                            key_path(field_path, i),
                            f"unknown sensor direction {direction!r} (use N, E, S or W)"
                            + did_you_mean(direction, DIRECTIONS),
                        )
                    if direction in sensors:
                        raise self.fail(item, key_path(field_path, i), f"sensor {direction} is listed twice")
                    sensors.append(direction)
                if not sensors:
                    raise self.fail(value_node, field_path, "needs at least one sensor direction")
                value = tuple(sensors)
            elif key in ("sensor_accuracy", "action_success"):
                value = self.probability(value_node, field_path)
            else:
                value = self.integer(value_node, field_path)
            out[key] = (value, value_node)
        return out

    # -- explicit POMDPs
    def row(self, node: Node, columns: tuple[str, ...], path: str) -> tuple[Fraction, ...]:
        n = len(columns)
        if isinstance(node, ScalarNode) and not is_null(node) and node.value.strip() == "uniform":
            return tuple(Fraction(1, n) for _ in columns)
        if isinstance(node, SequenceNode):
            items = node.value
            if len(items) != n:
                shown = ", ".join(columns[:8]) + (", ..." if n > 8 else "")
                raise self.fail(node, path, f"row has {len(items)} entries, expected {n} ({shown})")
            values = [self.fraction(item, key_path(path, j)) for j, item in enumerate(items)]
        elif isinstance(node, MappingNode):
            values = [Fraction(0)] * n
            for key, (key_node, value_node) in self.free_mapping(node, path).items():
                if key not in columns:
                    raise self.fail(key_node, key_path(path, key), f"unknown name {key!r}" + did_you_mean(key, columns))
                values[columns.index(key)] = self.fraction(value_node, key_path(path, key))
        else:
            raise self.fail(node, path, f"expected a row (a list, a mapping name: p, or uniform), found {kind(node)}")
        for value in values:
            if value < 0:
                raise self.fail(node, path, f"row has a negative probability {numeric.short(value)}")
        total = sum(values, Fraction(0))
        if total != 1:
            raise self.fail(node, path, f"row sums to {numeric.short(total)}, not exactly 1")
        return tuple(values)

    def matrix(
        self, node: Node, rows: tuple[str, ...], columns: tuple[str, ...], path: str, *, square: bool
    ) -> tuple[tuple[Fraction, ...], ...]:
        if isinstance(node, ScalarNode) and not is_null(node):
            word = node.value.strip()
            if word == "uniform":
                return tuple(tuple(Fraction(1, len(columns)) for _ in columns) for _ in rows)
            if word == "identity" and square:
                return tuple(tuple(Fraction(int(i == j)) for j in range(len(columns))) for i in range(len(rows)))
            allowed = "identity, uniform" if square else "uniform"
            raise self.fail(
                node, path, f"expected a matrix (a list of rows, a mapping state: row, or {allowed}), found {word!r}"
            )
        if isinstance(node, SequenceNode):
            items = node.value
            if len(items) != len(rows):
                raise self.fail(node, path, f"matrix has {len(items)} rows, expected {len(rows)} (one per state)")
            return tuple(self.row(item, columns, key_path(path, i)) for i, item in enumerate(items))
        if isinstance(node, MappingNode):
            given = self.free_mapping(node, path)
            for key, (key_node, _) in given.items():
                if key not in rows:
                    raise self.fail(key_node, key_path(path, key), f"unknown state {key!r}" + did_you_mean(key, rows))
            missing = [r for r in rows if r not in given]
            if missing:
                raise self.fail(node, path, f"no row for state(s) {', '.join(missing)}")
            return tuple(self.row(given[r][1], columns, key_path(path, r)) for r in rows)
        raise self.fail(node, path, f"expected a matrix, found {kind(node)}")

    def per_action(
        self,
        node: Node,
        actions: tuple[str, ...],
        rows: tuple[str, ...],
        columns: tuple[str, ...],
        path: str,
        *,
        square: bool,
    ) -> tuple[tuple[tuple[Fraction, ...], ...], ...]:
        given = self.free_mapping(node, path)
        for key, (key_node, _) in given.items():
            if key != "*" and key not in actions:
                raise self.fail(
                    key_node,
                    key_path(path, key),
                    f"unknown action {key!r}" + did_you_mean(key, actions) + " ('*' means every other action)",
                )
        out = []
        for action in actions:
            if action in given:
                out.append(self.matrix(given[action][1], rows, columns, key_path(path, action), square=square))
            elif "*" in given:
                out.append(self.matrix(given["*"][1], rows, columns, key_path(path, "*"), square=square))
            else:
                raise self.fail(
                    node, path, f"no matrix for action {action!r} (give it, or '*' for every action not listed)"
                )
        return tuple(out)

    def explicit(self, node: Node, path: str, name: str) -> POMDP:
        required = ("states", "actions", "observations", "start", "T", "O")
        m = self.mapping(node, path, required + ("discount", "R"), required)
        states = self.names(m["states"][1], key_path(path, "states"), "states")
        actions = self.names(m["actions"][1], key_path(path, "actions"), "actions")
        observations = self.names(m["observations"][1], key_path(path, "observations"), "observations")
        n_s, n_a, n_o = len(states), len(actions), len(observations)
        entries = n_a * n_s * n_s + n_a * n_s * n_o
        try:
            limits.require("max_entries", entries, f"the model {name!r} ({entries} exact entries in T and O)")
        except PsrVerifyError as err:
            raise self.fail(node, path, err.what) from None
        transition = self.per_action(m["T"][1], actions, states, states, key_path(path, "T"), square=True)
        observation = self.per_action(m["O"][1], actions, states, observations, key_path(path, "O"), square=False)
        start = self.row(m["start"][1], states, key_path(path, "start"))
        discount = self.discount(m["discount"][1], key_path(path, "discount")) if "discount" in m else None
        rewards = self.rewards(m["R"][1], key_path(path, "R"), (actions, states, states, observations)) if "R" in m else Rewards()
        return POMDP(
            name=name,
            states=states,
            actions=actions,
            observations=observations,
            transition=tuple(SparseRows.from_dense(m, n_s) for m in transition),
            observation=tuple(SparseRows.from_dense(m, n_o) for m in observation),
            start=start,
            rewards=rewards,
            discount=discount,
            origin=f"{self.label}: {path}",
        )

    def discount(self, node: Node, path: str) -> Fraction:
        value = self.fraction(node, path)
        if not 0 < value <= 1:
            raise self.fail(node, path, f"the discount must lie in (0, 1], got {numeric.short(value)}")
        return value

    def rewards(self, node: Node, path: str, names: tuple[tuple[str, ...], ...]) -> Rewards:
        """Reward rules -> :class:`psrverify.rewards.Rewards` (ordered rules, nothing expanded).

        Each rule names an action, state, next state and observation (omitted or
        ``"*"``: every one) and a ``value``; later rules override earlier ones where
        both match, as ``R:`` lines do in a ``.POMDP`` file.
        """
        rules: list[Rule] = []
        for i, item in enumerate(self.sequence(node, path, "a list of reward rules such as {action: listen, value: -1}")):
            rule_path = key_path(path, i)
            m = self.mapping(item, rule_path, _REWARD_KEYS, ("value",))
            value = self.fraction(m["value"][1], key_path(rule_path, "value"))
            pattern: list[int | None] = []
            for key, choices in zip(_REWARD_KEYS[:4], names):
                given = "*" if key not in m else self.text(m[key][1], key_path(rule_path, key), f"a name or '*' for {key}")
                if given == "*":
                    pattern.append(None)
                elif given in choices:
                    pattern.append(choices.index(given))
                else:
                    raise self.fail(
                        m[key][1],
                        key_path(rule_path, key),
                        f"unknown {key.replace('_', ' ')} {given!r}" + did_you_mean(given, choices)
                        + f" (the model has {', '.join(choices[:8])}{', ...' if len(choices) > 8 else ''}; '*' means every one)",
                    )
            rules.append((pattern[0], pattern[1], pattern[2], pattern[3], value))
        return Rewards(tuple(rules))

    def pomdp_file(self, node: Node, path: str, renormalise: bool) -> POMDP:
        relative = self.text(node, path, "a path to a .POMDP file")
        target = self.directory / relative
        try:
            exists = target.is_file()
        except (OSError, ValueError) as err:  # a name too long, a NUL character
            raise self.fail(node, path, f"cannot use the path {relative!r}: {err}") from None
        if not exists:
            raise self.fail(node, path, f"file not found: {relative!r} (looked for {target})")
        from psrverify import cassandra  # lazily: only specs that name a file need the reader

        try:
            return cassandra.load(target, renormalise=renormalise)
        except PsrVerifyError as err:
            raise self.fail(node, path, f"in {relative!r}: {err}") from None

    def facts(self, node: Node, path: str, task: str | None) -> tuple[FactSpec, ...]:
        """A ``facts:`` list: prose strings and one-key mappings ``{kind: arguments}``."""
        out = []
        for i, item in enumerate(self.sequence(node, path, "a list of facts")):
            item_path = key_path(path, i)
            where = self.where(item, item_path)
            if isinstance(item, MappingNode):
                entries = self.free_mapping(item, item_path)
                if len(entries) != 1:
                    found = ", ".join(entries) or "none"
                    raise self.fail(
                        item, item_path, f"a fact is a string or a mapping with one key {{kind: arguments}}, found keys {found}"
                    )
                (fact_kind, (_, value)), = entries.items()
                args = self.plain(value, key_path(item_path, fact_kind))
                if not isinstance(args, Mapping):
                    args = _EMPTY if args is None else types.MappingProxyType({"value": args})
                out.append(FactSpec(fact_kind, args, where, task))
            else:
                text = self.text(item, item_path, "a fact: a string or a mapping {kind: arguments}")
                out.append(FactSpec("note", types.MappingProxyType({"text": text}), where, task))
        return tuple(out)

    # -- mazes
    def maze(self, node: Node, path: str) -> Maze:
        if isinstance(node, SequenceNode):
            items = node.value
            rows = [self.scalar(item, key_path(path, i), "a row of the maze") for i, item in enumerate(items)]

            def locate(row: int) -> str:
                item = items[row - 1] if 1 <= row <= len(items) else node
                return self.where(item, path)

            return Maze.parse("\n".join(rows), locate=locate)
        text = self.scalar(node, path, "a maze: a literal block 'maze: |' or a list of rows")
        style = getattr(node, "style", None)  # a ScalarNode's: scalar() refused anything else
        if style == ">":
            raise self.fail(node, path, "a folded block '>' joins the rows; write the maze as a literal block 'maze: |'")
        first = node.start_mark.line + (2 if style == "|" else 1)

        def locate_block(row: int) -> str:
            line = first + row - 1 if row and style == "|" else node.start_mark.line + 1
            return self.where(node, path, line)

        return Maze.parse(text, locate=locate_block)




# ----------------------------------------------------------------------- spec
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
_TASK = ("name", "role", "facts", "pocman", "maze", "pomdp", "pomdp_file", "renormalise")
_SOURCES = ("maze", "pomdp", "pomdp_file")


def _read_task(
    reader: _SpecReader, node: Node, path: str, defaults: dict[str, tuple[object, Node]], renormalise: bool
) -> Task:
    m = reader.mapping(node, path, _TASK, ("name",))
    name = reader.text(m["name"][1], key_path(path, "name"), "a task name")
    role: str | None = None
    if "role" in m and not is_null(m["role"][1]):
        role_node = m["role"][1]
        role = reader.text(role_node, key_path(path, "role"), "a role: source, target or null")
        if role not in ROLES:
            raise reader.fail(
                role_node,
                key_path(path, "role"),
                f"unknown role {role!r} (use source, target or null)" + did_you_mean(role, ("source", "target")),
            )
    facts = reader.facts(m["facts"][1], key_path(path, "facts"), name) if "facts" in m else ()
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
        return Task(name=name, role=role, pomdp=reader.explicit(value_node, value_path, name), facts=facts, line=line)
    if source == "pomdp_file":
        if "renormalise" in m:  # the task's own choice wins over the caller's
            renormalise = reader.boolean(m["renormalise"][1], key_path(path, "renormalise"))
        model = reader.pomdp_file(value_node, value_path, renormalise)
        return Task(name=name, role=role, pomdp=model, facts=facts, line=line)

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
    )


def _check_roles(reader: _SpecReader, tasks: list[Task], nodes: list[Node], tasks_node: Node) -> None:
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


def _validating_tests(reader: _SpecReader, node: Node, target: Task | None) -> tuple[tuple[Steps, ...], tuple[str, ...]]:
    items = reader.sequence(node, "validating_tests", "a list of tests such as '(S2-1)^2(E1-1)'")
    if not items:
        return (), ()
    if target is None:
        raise reader.fail(node, "validating_tests", "validating tests need a target task (role: target)")
    model = target.pomdp
    tests: list[Steps] = []
    texts: list[str] = []
    for i, item in enumerate(items):
        path = key_path("validating_tests", i)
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


def _probe_state(reader: _SpecReader, node: Node, target: Task | None) -> str:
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
    path = Path(path)
    label = str(path)
    root = compose(label, read_text(path, label))
    if root is None:
        raise SpecError("the spec is empty: it needs at least 'tasks:'", where=label)
    reader = _SpecReader(label, path.parent)
    if not isinstance(root, MappingNode):
        raise reader.fail(root, "", f"a spec must be a mapping with 'tasks:' and more, found {kind(root)}")
    top = reader.mapping(root, "", _TOP, ("tasks",))

    if "name" in top:
        name_node = top["name"][1]
        name = check_spec_name(reader.text(name_node, "name", "a spec name"), where=reader.where(name_node, "name"))
    else:
        name = _plain_stem(path.stem)
    description = ""
    if "description" in top:
        description = reader.scalar(top["description"][1], "description", "a description").strip()
    facts = reader.facts(top["facts"][1], "facts", None) if "facts" in top else ()
    paper: Mapping[str, object] = _EMPTY
    if "paper" in top:
        reader.mapping(top["paper"][1], "paper", ())  # a mapping, with plain keys
        plain = reader.plain(top["paper"][1], "paper")
        assert isinstance(plain, Mapping)  # reader.mapping accepted it
        paper = plain
    defaults = reader.pocman(top["pocman"][1], "pocman") if "pocman" in top else {}

    tasks_node = top["tasks"][1]
    task_nodes = reader.sequence(tasks_node, "tasks", "a list of tasks")
    if not task_nodes:
        raise reader.fail(tasks_node, "tasks", "a spec needs at least one task")
    tasks: list[Task] = []
    for i, node in enumerate(task_nodes):
        task = _read_task(reader, node, f"tasks[{i}]", defaults, renormalise)
        for other in tasks:
            if other.name == task.name:
                raise reader.fail(node, f"tasks[{i}].name", f"task name {task.name!r} is used twice (first on line {other.line})")
        tasks.append(task)
    _check_roles(reader, tasks, task_nodes, tasks_node)
    target = next((t for t in tasks if t.role == "target"), None)

    tests, texts = _validating_tests(reader, top["validating_tests"][1], target) if "validating_tests" in top else ((), ())
    probe = _probe_state(reader, top["probe_state"][1], target) if "probe_state" in top else None
    planning = reader.params(top["planning"][1], QLearningParams, "planning") if "planning" in top else QLearningParams()
    genetic = reader.params(top["genetic"][1], GeneticParams, "genetic") if "genetic" in top else GeneticParams()
    experiment = (
        reader.params(top["experiment"][1], ExperimentParams, "experiment") if "experiment" in top else ExperimentParams()
    )
    return Spec(
        name=name,
        path=path,
        description=description,
        facts=facts,
        tasks=tuple(tasks),
        validating_tests=tests,
        validating_test_texts=texts,
        probe_state=probe,
        planning=planning,
        genetic=genetic,
        experiment=experiment,
        paper=paper,
        lines=types.MappingProxyType(dict(reader.lines)),
    )


def load_model(path: str | os.PathLike[str], *, renormalise: bool = False) -> Spec:
    """A YAML spec (``.yaml``/``.yml``) or a Cassandra ``.POMDP`` file (any case) as a :class:`Spec`.

    A ``.POMDP`` file becomes one task named after the file (``tiger.aaai``
    for ``tiger.aaai.POMDP``), role ``None``, default parameters.
    ``renormalise`` is passed to :func:`psrverify.cassandra.load`, for a
    ``.POMDP`` file and for the ``pomdp_file`` tasks of a YAML spec.
    """
    path = Path(path)
    label = str(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_spec(path, renormalise=renormalise)
    if suffix != ".pomdp":
        raise SpecError(
            f"cannot tell what {path.name!r} is from its suffix: expected .yaml, .yml or .POMDP",
            where=label,
        )
    try:
        if not path.is_file():
            raise SpecError("file not found" if not path.exists() else "not a file", where=label)
    except (OSError, ValueError) as err:  # a name too long, a NUL character
        raise SpecError(f"cannot use the path: {err}", where=label) from None
    from psrverify import cassandra  # lazily, as in load_spec

    model = cassandra.load(path, renormalise=renormalise)
    name = _plain_stem(path.name[: -len(path.suffix)])
    return Spec(
        name=name,
        path=path,
        description="",
        facts=(),
        tasks=(Task(name=name, role=None, pomdp=model),),
    )


def pick_task(spec: Spec, name: str | None) -> Task:
    """The task named by ``--task``; without a name, the target, else the only task
    (the one rule of ``predict``, ``export`` and the gym environments)."""
    return spec.task(name, option="--task")
