"""YAML specs -> frozen dataclasses, every number exact, every error at ``file:line: key.path``.

The YAML is read with PyYAML's node API (``yaml.compose``), never through
``yaml.safe_load``: every scalar is taken from its *text*, so ``0.95`` is
``Fraction("0.95")`` and ``19/20`` works too, and every error names the
line of the offending node and its key path, e.g.
``specs/bad.yaml:14: tasks[1].maze: row 2, column 4: unknown character 'x'``.
Unknown keys are rejected with a "did you mean".

Format::

    name: set2                    # optional, default: the file name without suffix
    description: free text        # optional
    facts: [...]                  # paper facts this spec reproduces (strings)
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
        facts: [...]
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
      - name: tiger-file
        pomdp_file: ../data/pomdp-files/tiger.aaai.POMDP   # relative to this spec file
        renormalise: false        # passed to psrverify.cassandra.load
    validating_tests:             # in the paper's notation (or a:o pairs), target's names only
      - (S2-1)^2(E1-1)^2
    probe_state: r3c1             # the paper's "red dot": a state of the target
    planning:   {tilings: 8, ...}       # fields of psrverify.planning.qlearning.QLearningParams
    genetic:    {population: 50, ...}   # fields of psrverify.transfer.genetic.GeneticParams
    experiment: {trials: 10, ...}       # fields of psrverify.experiments.ExperimentParams

Every row of an explicit POMDP must sum to exactly 1.  A ``.POMDP`` file can
stand in for a whole spec: :func:`load_model` chooses by suffix.
"""

from __future__ import annotations

import dataclasses
import os
import re
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from psrverify.errors import PsrVerifyError, SpecError, did_you_mean
from psrverify.experiments import ExperimentParams
from psrverify.notation import Steps, parse_sequence
from psrverify.planning.qlearning import QLearningParams
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, build_pomdp
from psrverify.pomdp import POMDP
from psrverify.transfer.genetic import FITNESS_VARIANTS, GeneticParams

__all__ = ["ROLES", "Spec", "Task", "load_spec", "load_model"]

#: The roles a task can have (``None``: neither, e.g. a lone model to check).
ROLES = ("source", "target", None)

_NULL_TAG = "tag:yaml.org,2002:null"
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?\Z")
_RATIO = re.compile(r"[+-]?[0-9]+/[0-9]+\Z")
_INTEGER = re.compile(r"[+-]?[0-9]+\Z")
_PLAIN_KEY = re.compile(r"[A-Za-z0-9_*+-]+\Z")
_TRUE = ("true", "yes", "on")
_FALSE = ("false", "no", "off")


@dataclass(frozen=True, eq=False)
class Task:
    """One task of a spec: its exact POMDP and what planning needs to know about it.

    Attributes:
        name: unique within the spec.
        role: ``"source"``, ``"target"`` or ``None``.
        pomdp: the exact model.
        maze: the Pocman maze it was built from, or ``None``.
        pocman: the maze's sensor/slip/reward parameters, or ``None``.
        facts: the paper facts this task reproduces.
        rewards: for Pocman tasks, the reward folded into each observation (by index).
        terminal: for Pocman tasks, whether each observation carries the pellet reward.
        line: the spec line where the task starts (0 for a ``.POMDP`` file).
    """

    name: str
    role: str | None
    pomdp: POMDP
    maze: Maze | None = None
    pocman: PocmanParams | None = None
    facts: tuple[str, ...] = ()
    rewards: tuple[float, ...] | None = None
    terminal: tuple[bool, ...] | None = None
    line: int = 0


@dataclass(frozen=True, eq=False)
class Spec:
    """A loaded spec: tasks with exact POMDPs and every parameter of the experiments.

    ``validating_tests`` are the parsed tests (name pairs, for
    :meth:`~psrverify.pomdp.POMDP.encode`); ``validating_test_texts`` the same
    tests as written in the spec.
    """

    name: str
    path: Path
    description: str
    facts: tuple[str, ...]
    tasks: tuple[Task, ...]
    validating_tests: tuple[Steps, ...] = ()
    validating_test_texts: tuple[str, ...] = ()
    probe_state: str | None = None
    planning: QLearningParams = dataclasses.field(default_factory=QLearningParams)
    genetic: GeneticParams = dataclasses.field(default_factory=GeneticParams)
    experiment: ExperimentParams = dataclasses.field(default_factory=ExperimentParams)
    #: The spec's optional ``paper:`` block (the paper's figures the claims compare with).
    paper: Mapping[str, object] = dataclasses.field(default_factory=dict)

    @property
    def target(self) -> Task | None:
        return next((t for t in self.tasks if t.role == "target"), None)

    @property
    def sources(self) -> tuple[Task, ...]:
        return tuple(t for t in self.tasks if t.role == "source")

    def task(self, name: str) -> Task:
        for t in self.tasks:
            if t.name == name:
                return t
        names = [t.name for t in self.tasks]
        raise SpecError(f"spec {self.name!r} has no task {name!r}" + did_you_mean(name, names))


# --------------------------------------------------------------------- checks
def _at_least(low: int) -> Callable[[object], str | None]:
    def check(value: object) -> str | None:
        return None if value >= low else f"must be at least {low}, got {value}"  # type: ignore[operator]

    return check


def _probability(value: object) -> str | None:
    return None if 0 <= value <= 1 else f"must be a probability in [0, 1], got {value}"  # type: ignore[operator]


def _positive_probability(value: object) -> str | None:
    return None if 0 < value <= 1 else f"must be in (0, 1], got {value}"  # type: ignore[operator]


def _positive(value: object) -> str | None:
    return None if value > 0 else f"must be positive, got {value}"  # type: ignore[operator]


def _below_one(value: object) -> str | None:
    return None if 0 <= value < 1 else f"must lie in [0, 1), got {value}"  # type: ignore[operator]


def _one_of(choices: tuple[str, ...]) -> Callable[[object], str | None]:
    def check(value: object) -> str | None:
        if value in choices:
            return None
        return f"must be one of {', '.join(choices)}, got {value!r}" + did_you_mean(str(value), choices)

    return check


def _each(check: Callable[[object], str | None]) -> Callable[[object], str | None]:
    def each(values: object) -> str | None:
        if not values:
            return "must list at least one value"
        for v in values:  # type: ignore[attr-defined]
            problem = check(v)
            if problem:
                return f"every entry {problem}"
        return None

    return each


_CHECKS: dict[type, dict[str, Callable[[object], str | None]]] = {
    QLearningParams: {
        "tilings": _at_least(1),
        "levels": _at_least(1),
        "offset": _at_least(0),
        "alpha": _positive_probability,
        "gamma": _probability,
        "init_scale": _at_least(0),
        "trajectories": _at_least(1),
        "trajectory_length": _at_least(1),
        "epochs": _at_least(1),
        "memory": _at_least(1),
        "episodes": _at_least(2),  # a confidence interval needs two episodes
        "episode_steps": _at_least(1),
    },
    GeneticParams: {
        "population": _at_least(2),
        "generations": _at_least(0),
        "max_length": _at_least(0),
        "crossover": _probability,
        "mutation": _probability,
        "indel": _probability,
        "append": _probability,
        "rejection": _probability,
        "reinit": _probability,
        "fitness": _one_of(FITNESS_VARIANTS),
        "short_cut_weight": _positive,
        "min_probability": _below_one,
    },
    ExperimentParams: {
        "trials": _at_least(1),
        "episodes": _at_least(2),
        "check_episodes": _at_least(2),
        "reference_episodes": _at_least(2),
        "pbvi_points": _at_least(1),
        "batch": _at_least(1),
        "generations_sweep": _each(_at_least(1)),
        "population_sweep": _each(_at_least(2)),
        "exhaustive_length": _at_least(0),
        "check_length": _at_least(1),
        "seed": _at_least(0),
    },
}


def _kind(node: Node) -> str:
    if isinstance(node, MappingNode):
        return "a mapping"
    if isinstance(node, SequenceNode):
        return "a list"
    if node.tag == _NULL_TAG:
        return "nothing (null)"
    return f"{node.value!r}"


def _key_path(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    part = key if _PLAIN_KEY.match(key) else repr(key)
    return f"{path}.{part}" if path else part


# --------------------------------------------------------------------- reader
class _Reader:
    """Turns nodes of one YAML file into values; every failure knows file, line and key path."""

    def __init__(self, label: str, directory: Path) -> None:
        self.label = label
        self.directory = directory

    def where(self, node: Node, path: str, line: int | None = None) -> str:
        number = line if line is not None else node.start_mark.line + 1
        return f"{self.label}:{number}: {path}" if path else f"{self.label}:{number}"

    def fail(self, node: Node, path: str, what: str, *, line: int | None = None) -> SpecError:
        return SpecError(what, where=self.where(node, path, line))

    # -- shapes
    def mapping(
        self, node: Node, path: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()
    ) -> dict[str, tuple[Node, Node]]:
        """The entries of a mapping node by key; ``allowed=()`` accepts any key."""
        if not isinstance(node, MappingNode):
            raise self.fail(node, path, f"expected a mapping (key: value), found {_kind(node)}")
        out: dict[str, tuple[Node, Node]] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, ScalarNode) or key_node.tag == _NULL_TAG:
                raise self.fail(key_node, path, f"keys must be plain names, found {_kind(key_node)}")
            key = key_node.value
            if key in out:
                first = out[key][0].start_mark.line + 1
                raise self.fail(key_node, _key_path(path, key), f"duplicate key {key!r} (first given on line {first})")
            if allowed and key not in allowed:
                raise self.fail(
                    key_node,
                    _key_path(path, key),
                    f"unknown key {key!r}" + did_you_mean(key, allowed) + f" (allowed here: {', '.join(allowed)})",
                )
            out[key] = (key_node, value_node)
        for key in required:
            if key not in out:
                raise self.fail(node, path, f"missing key {key!r}")
        return out

    def free_mapping(self, node: Node, path: str) -> dict[str, tuple[Node, Node]]:
        return self.mapping(node, path, ())

    def sequence(self, node: Node, path: str, what: str = "a list") -> list[Node]:
        if not isinstance(node, SequenceNode):
            raise self.fail(node, path, f"expected {what}, found {_kind(node)}")
        return list(node.value)

    def scalar(self, node: Node, path: str, what: str) -> str:
        if not isinstance(node, ScalarNode) or node.tag == _NULL_TAG:
            raise self.fail(node, path, f"expected {what}, found {_kind(node)}")
        return node.value

    def text(self, node: Node, path: str, what: str = "a string") -> str:
        value = self.scalar(node, path, what).strip()
        if not value:
            raise self.fail(node, path, f"expected {what}, found an empty string")
        return value

    def texts(self, node: Node, path: str, what: str = "a string") -> tuple[str, ...]:
        return tuple(self.text(item, _key_path(path, i), what) for i, item in enumerate(self.sequence(node, path)))

    def names(self, node: Node, path: str, what: str) -> tuple[str, ...]:
        items = self.sequence(node, path, f"a list of {what} names")
        if not items:
            raise self.fail(node, path, f"needs at least one {what[:-1] if what.endswith('s') else what}")
        out: list[str] = []
        for i, item in enumerate(items):
            name = self.text(item, _key_path(path, i), "a name")
            if name in out:
                raise self.fail(item, _key_path(path, i), f"{name!r} is listed twice")
            out.append(name)
        return tuple(out)

    # -- numbers
    def fraction(self, node: Node, path: str) -> Fraction:
        value = self.scalar(node, path, "an exact number such as 0.95 or 19/20").strip()
        if not (_NUMBER.match(value) or _RATIO.match(value)):
            raise self.fail(node, path, f"expected an exact number such as 0.95 or 19/20, found {value!r}")
        try:
            return Fraction(value)
        except (ValueError, ZeroDivisionError) as err:
            raise self.fail(node, path, f"{value!r} is not a usable number ({err})") from None

    def integer(self, node: Node, path: str) -> int:
        value = self.scalar(node, path, "an integer").strip()
        if not _INTEGER.match(value):
            raise self.fail(node, path, f"expected an integer, found {value!r}")
        try:
            return int(value)
        except ValueError as err:
            raise self.fail(node, path, f"{value[:20]!r}... is not a usable integer ({err})") from None

    def real(self, node: Node, path: str) -> float:
        exact = self.fraction(node, path)
        try:
            return float(exact)
        except OverflowError:
            raise self.fail(node, path, f"{node.value!r} is too large for a float") from None

    def boolean(self, node: Node, path: str) -> bool:
        value = self.scalar(node, path, "true or false").strip().lower()
        if value in _TRUE:
            return True
        if value in _FALSE:
            return False
        raise self.fail(node, path, f"expected true or false, found {node.value!r}")

    def probability(self, node: Node, path: str) -> Fraction:
        value = self.fraction(node, path)
        if not 0 <= value <= 1:
            raise self.fail(node, path, f"must be a probability in [0, 1], got {value}")
        return value

    # -- typed dataclass fields
    def typed(self, node: Node, hint: object, path: str) -> object:
        origin = typing.get_origin(hint)
        if origin in (typing.Union, types.UnionType):
            options = [a for a in typing.get_args(hint) if a is not type(None)]
            if isinstance(node, ScalarNode) and node.tag == _NULL_TAG and len(options) < len(typing.get_args(hint)):
                return None
            if len(options) == 1:
                return self.typed(node, options[0], path)
        if origin is tuple:
            args = typing.get_args(hint)
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(
                    self.typed(item, args[0], _key_path(path, i)) for i, item in enumerate(self.sequence(node, path))
                )
        if hint is bool:
            return self.boolean(node, path)
        if hint is int:
            return self.integer(node, path)
        if hint is float:
            return self.real(node, path)
        if hint is Fraction:
            return self.fraction(node, path)
        if hint is str:
            return self.text(node, path)
        raise self.fail(node, path, f"this field has type {hint}, which a spec cannot give")

    def params(self, node: Node, cls: type, path: str) -> object:
        hints = typing.get_type_hints(cls)
        fields = tuple(f.name for f in dataclasses.fields(cls))
        checks = _CHECKS.get(cls, {})
        kwargs: dict[str, object] = {}
        for key, (_, value_node) in self.mapping(node, path, fields).items():
            field_path = _key_path(path, key)
            value = self.typed(value_node, hints[key], field_path)
            check = checks.get(key)
            problem = check(value) if check is not None and value is not None else None
            if problem:
                raise self.fail(value_node, field_path, problem)
            kwargs[key] = value
        try:
            return cls(**kwargs)
        except (PsrVerifyError, TypeError, ValueError) as err:
            raise self.fail(node, path, str(err)) from None

    # -- Pocman parameters
    def pocman(self, node: Node, path: str) -> dict[str, tuple[object, Node]]:
        allowed = tuple(f.name for f in dataclasses.fields(PocmanParams))
        out: dict[str, tuple[object, Node]] = {}
        for key, (_, value_node) in self.mapping(node, path, allowed).items():
            field_path = _key_path(path, key)
            value: object
            if key == "sensors":
                items = self.sequence(value_node, field_path, "a list of directions such as [N, W]")
                sensors = []
                for i, item in enumerate(items):
                    direction = self.text(item, _key_path(field_path, i), "a direction N, E, S or W")
                    if direction not in DIRECTIONS:
                        raise self.fail(
                            item,
                            _key_path(field_path, i),
                            f"unknown sensor direction {direction!r} (use N, E, S or W)"
                            + did_you_mean(direction, DIRECTIONS),
                        )
                    if direction in sensors:
                        raise self.fail(item, _key_path(field_path, i), f"sensor {direction} is listed twice")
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
        if isinstance(node, ScalarNode) and node.tag != _NULL_TAG and node.value.strip() == "uniform":
            return tuple(Fraction(1, n) for _ in columns)
        if isinstance(node, SequenceNode):
            items = node.value
            if len(items) != n:
                shown = ", ".join(columns[:8]) + (", ..." if n > 8 else "")
                raise self.fail(node, path, f"row has {len(items)} entries, expected {n} ({shown})")
            values = [self.fraction(item, _key_path(path, j)) for j, item in enumerate(items)]
        elif isinstance(node, MappingNode):
            values = [Fraction(0)] * n
            for key, (key_node, value_node) in self.free_mapping(node, path).items():
                if key not in columns:
                    raise self.fail(key_node, _key_path(path, key), f"unknown name {key!r}" + did_you_mean(key, columns))
                values[columns.index(key)] = self.fraction(value_node, _key_path(path, key))
        else:
            raise self.fail(node, path, f"expected a row (a list, a mapping name: p, or uniform), found {_kind(node)}")
        for value in values:
            if value < 0:
                raise self.fail(node, path, f"row has a negative probability {value}")
        total = sum(values, Fraction(0))
        if total != 1:
            raise self.fail(node, path, f"row sums to {total} ({float(total):.9g}), not exactly 1")
        return tuple(values)

    def matrix(
        self, node: Node, rows: tuple[str, ...], columns: tuple[str, ...], path: str, *, square: bool
    ) -> tuple[tuple[Fraction, ...], ...]:
        if isinstance(node, ScalarNode) and node.tag != _NULL_TAG:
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
            return tuple(self.row(item, columns, _key_path(path, i)) for i, item in enumerate(items))
        if isinstance(node, MappingNode):
            given = self.free_mapping(node, path)
            for key, (key_node, _) in given.items():
                if key not in rows:
                    raise self.fail(key_node, _key_path(path, key), f"unknown state {key!r}" + did_you_mean(key, rows))
            missing = [r for r in rows if r not in given]
            if missing:
                raise self.fail(node, path, f"no row for state(s) {', '.join(missing)}")
            return tuple(self.row(given[r][1], columns, _key_path(path, r)) for r in rows)
        raise self.fail(node, path, f"expected a matrix, found {_kind(node)}")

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
                    _key_path(path, key),
                    f"unknown action {key!r}" + did_you_mean(key, actions) + " ('*' means every other action)",
                )
        out = []
        for action in actions:
            if action in given:
                out.append(self.matrix(given[action][1], rows, columns, _key_path(path, action), square=square))
            elif "*" in given:
                out.append(self.matrix(given["*"][1], rows, columns, _key_path(path, "*"), square=square))
            else:
                raise self.fail(
                    node, path, f"no matrix for action {action!r} (give it, or '*' for every action not listed)"
                )
        return tuple(out)

    def explicit(self, node: Node, path: str, name: str) -> POMDP:
        keys = ("states", "actions", "observations", "start", "T", "O")
        m = self.mapping(node, path, keys, keys)
        states = self.names(m["states"][1], _key_path(path, "states"), "states")
        actions = self.names(m["actions"][1], _key_path(path, "actions"), "actions")
        observations = self.names(m["observations"][1], _key_path(path, "observations"), "observations")
        transition = self.per_action(m["T"][1], actions, states, states, _key_path(path, "T"), square=True)
        observation = self.per_action(m["O"][1], actions, states, observations, _key_path(path, "O"), square=False)
        start = self.row(m["start"][1], states, _key_path(path, "start"))
        try:
            return POMDP(
                name=name,
                states=states,
                actions=actions,
                observations=observations,
                transition=transition,
                observation=observation,
                start=start,
                origin=f"{self.label}: {path}",
            )
        except PsrVerifyError as err:
            raise self.fail(node, path, err.what) from None

    def pomdp_file(self, node: Node, path: str, renormalise: bool) -> POMDP:
        relative = self.text(node, path, "a path to a .POMDP file")
        target = self.directory / relative
        try:
            exists = target.is_file()
        except (OSError, ValueError) as err:
            raise self.fail(node, path, f"cannot use the path {relative!r}: {err}") from None
        if not exists:
            raise self.fail(node, path, f"file not found: {relative!r} (looked for {target})")
        from psrverify import cassandra  # lazily: only specs that name a file need the reader

        try:
            return cassandra.load(target, renormalise=renormalise)
        except PsrVerifyError as err:
            raise self.fail(node, path, f"in {relative!r}: {err}") from None
        except (OSError, UnicodeDecodeError) as err:
            raise self.fail(node, path, f"cannot read {relative!r}: {err}") from None

    # -- mazes
    def maze(self, node: Node, path: str) -> Maze:
        if isinstance(node, SequenceNode):
            items = node.value
            rows = [self.scalar(item, _key_path(path, i), "a row of the maze") for i, item in enumerate(items)]

            def locate(row: int) -> str:
                item = items[row - 1] if 1 <= row <= len(items) else node
                return self.where(item, path)

            return Maze.parse("\n".join(rows), locate=locate)
        text = self.scalar(node, path, "a maze: a literal block 'maze: |' or a list of rows")
        if node.style == ">":
            raise self.fail(node, path, "a folded block '>' joins the rows; write the maze as a literal block 'maze: |'")
        first = node.start_mark.line + (2 if node.style == "|" else 1)

        def locate_block(row: int) -> str:
            line = first + row - 1 if row and node.style == "|" else node.start_mark.line + 1
            return self.where(node, path, line)

        return Maze.parse(text, locate=locate_block)


# ----------------------------------------------------------------------- spec
_TOP = (
    "name",
    "description",
    "facts",
    "pocman",
    "tasks",
    "validating_tests",
    "probe_state",
    "planning",
    "genetic",
    "experiment",
    "paper",
)
_TASK = ("name", "role", "facts", "pocman", "maze", "pomdp", "pomdp_file", "renormalise")
_SOURCES = ("maze", "pomdp", "pomdp_file")


def _read_task(reader: _Reader, node: Node, path: str, defaults: dict[str, tuple[object, Node]]) -> Task:
    m = reader.mapping(node, path, _TASK, ("name",))
    name = reader.text(m["name"][1], _key_path(path, "name"), "a task name")
    role: str | None = None
    if "role" in m:
        role_node = m["role"][1]
        if not (isinstance(role_node, ScalarNode) and role_node.tag == _NULL_TAG):
            role = reader.text(role_node, _key_path(path, "role"), "a role: source, target or null")
            if role not in ROLES:
                raise reader.fail(
                    role_node,
                    _key_path(path, "role"),
                    f"unknown role {role!r} (use source, target or null)" + did_you_mean(role, ("source", "target")),
                )
    facts = reader.texts(m["facts"][1], _key_path(path, "facts"), "a fact") if "facts" in m else ()
    given = [k for k in _SOURCES if k in m]
    if len(given) != 1:
        found = f"found {', '.join(given)}" if given else "found none"
        raise reader.fail(node, path, f"task {name!r} needs exactly one of maze, pomdp, pomdp_file ({found})")
    kind = given[0]
    if "renormalise" in m and kind != "pomdp_file":
        raise reader.fail(m["renormalise"][0], _key_path(path, "renormalise"), "renormalise applies only to pomdp_file tasks")
    if "pocman" in m and kind != "maze":
        raise reader.fail(m["pocman"][0], _key_path(path, "pocman"), "pocman parameters apply only to maze tasks")
    value_node = m[kind][1]
    value_path = _key_path(path, kind)
    line = node.start_mark.line + 1

    if kind == "pomdp":
        return Task(name=name, role=role, pomdp=reader.explicit(value_node, value_path, name), facts=facts, line=line)
    if kind == "pomdp_file":
        renormalise = reader.boolean(m["renormalise"][1], _key_path(path, "renormalise")) if "renormalise" in m else False
        model = reader.pomdp_file(value_node, value_path, renormalise)
        return Task(name=name, role=role, pomdp=model, facts=facts, line=line)

    merged = dict(defaults)
    if "pocman" in m:
        merged.update(reader.pocman(m["pocman"][1], _key_path(path, "pocman")))
    maze = reader.maze(value_node, value_path)
    if "sensors" not in merged:
        raise reader.fail(node, path, f"maze task {name!r} needs pocman.sensors (at the top level or in the task)")
    try:
        params = PocmanParams(**{k: v for k, (v, _) in merged.items()})
    except PsrVerifyError as err:
        blame = m["pocman"][1] if "pocman" in m else merged["sensors"][1]
        raise reader.fail(blame, _key_path(path, "pocman"), err.what) from None
    model = build_pomdp(maze, params, name=name, origin=f"{reader.label}: {path}")
    rewards = tuple(float(model.observation_reward(o)) for o in range(model.n_observations))  # type: ignore[arg-type]
    terminal = tuple(model.observation_reward(o) == params.pellet_reward for o in range(model.n_observations))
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


def _check_roles(reader: _Reader, tasks: list[Task], nodes: list[Node], tasks_node: Node) -> None:
    targets = [(t, n) for t, n in zip(tasks, nodes) if t.role == "target"]
    if len(targets) > 1:
        names = ", ".join(t.name for t, _ in targets)
        raise reader.fail(targets[1][1], "tasks", f"at most one target task, found {len(targets)} ({names})")
    sources = [(t, n) for t, n in zip(tasks, nodes) if t.role == "source"]
    if sources and not targets:
        raise reader.fail(tasks_node, "tasks", "a spec with source tasks needs a target task (role: target)")
    if targets:
        target = targets[0][0]
        for (task, node), i in ((sn, tasks.index(sn[0])) for sn in sources):
            for what in ("actions", "observations"):
                mine, theirs = getattr(task.pomdp, what), getattr(target.pomdp, what)
                if mine != theirs:
                    raise reader.fail(
                        node,
                        f"tasks[{i}]",
                        f"source {task.name!r} has {what} ({', '.join(mine)}) but the target "
                        f"{target.name!r} has ({', '.join(theirs)}): transfer needs the same {what} in the same order",
                    )


def _validating_tests(reader: _Reader, node: Node, target: Task | None) -> tuple[tuple[Steps, ...], tuple[str, ...]]:
    items = reader.sequence(node, "validating_tests", "a list of tests such as '(S2-1)^2(E1-1)'")
    if not items:
        return (), ()
    if target is None:
        raise reader.fail(node, "validating_tests", "validating tests need a target task (role: target)")
    model = target.pomdp
    tests: list[Steps] = []
    texts: list[str] = []
    for i, item in enumerate(items):
        path = _key_path("validating_tests", i)
        text = reader.text(item, path, "a test such as '(S2-1)^2(E1-1)'")
        try:
            steps = parse_sequence(text)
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


def _probe_state(reader: _Reader, node: Node, target: Task | None) -> str:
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


def _compose(label: str, text: str) -> Node | None:
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"{label}:{mark.line + 1}" if mark is not None else label
        problem = err.problem or "malformed YAML"
        context = f" ({err.context})" if err.context else ""
        raise SpecError(f"YAML syntax error: {problem}{context}", where=where) from None
    except yaml.YAMLError as err:
        raise SpecError(f"YAML error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", where=label) from None
    except RecursionError:
        raise SpecError("YAML nested too deeply", where=label) from None


def _read_text(path: Path, label: str) -> str:
    try:
        if not path.exists():
            raise SpecError("file not found", where=label)
        if not path.is_file():
            raise SpecError("not a file", where=label)
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise SpecError(f"not UTF-8 text ({err.reason} at byte {err.start})", where=label) from None
    except (OSError, ValueError) as err:
        raise SpecError(f"cannot read the file: {err}", where=label) from None


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Load and validate a YAML spec (module docstring: the format)."""
    path = Path(path)
    label = str(path)
    root = _compose(label, _read_text(path, label))
    if root is None:
        raise SpecError("the spec is empty: it needs at least 'tasks:'", where=label)
    reader = _Reader(label, path.parent)
    if not isinstance(root, MappingNode):
        raise reader.fail(root, "", f"a spec must be a mapping with 'tasks:' and more, found {_kind(root)}")
    top = reader.mapping(root, "", _TOP, ("tasks",))

    name = reader.text(top["name"][1], "name", "a spec name") if "name" in top else path.stem
    description = ""
    if "description" in top:
        description = reader.scalar(top["description"][1], "description", "a description").strip()
    facts = reader.texts(top["facts"][1], "facts", "a fact") if "facts" in top else ()
    defaults = reader.pocman(top["pocman"][1], "pocman") if "pocman" in top else {}

    tasks_node = top["tasks"][1]
    task_nodes = reader.sequence(tasks_node, "tasks", "a list of tasks")
    if not task_nodes:
        raise reader.fail(tasks_node, "tasks", "a spec needs at least one task")
    tasks: list[Task] = []
    for i, node in enumerate(task_nodes):
        task = _read_task(reader, node, f"tasks[{i}]", defaults)
        for other in tasks:
            if other.name == task.name:
                raise reader.fail(node, f"tasks[{i}].name", f"task name {task.name!r} is used twice (first on line {other.line})")
        tasks.append(task)
    _check_roles(reader, tasks, task_nodes, tasks_node)
    target = next((t for t in tasks if t.role == "target"), None)

    tests, texts = _validating_tests(reader, top["validating_tests"][1], target) if "validating_tests" in top else ((), ())
    probe = _probe_state(reader, top["probe_state"][1], target) if "probe_state" in top else None
    params = {
        key: reader.params(top[key][1], cls, key) if key in top else cls()
        for key, cls in (("planning", QLearningParams), ("genetic", GeneticParams), ("experiment", ExperimentParams))
    }
    return Spec(
        name=name,
        path=path,
        description=description,
        facts=facts,
        tasks=tuple(tasks),
        validating_tests=tests,
        validating_test_texts=texts,
        probe_state=probe,
        planning=params["planning"],  # type: ignore[arg-type]
        genetic=params["genetic"],  # type: ignore[arg-type]
        experiment=params["experiment"],  # type: ignore[arg-type]
        paper=_paper_block(reader, top["paper"][1], "paper") if "paper" in top else {},
    )


def load_model(path: str | os.PathLike[str], *, renormalise: bool = False) -> Spec:
    """A YAML spec (``.yaml``/``.yml``) or a Cassandra ``.POMDP`` file (any case) as a :class:`Spec`.

    A ``.POMDP`` file becomes one task named after the file (``tiger.aaai``
    for ``tiger.aaai.POMDP``), role ``None``, default parameters;
    ``renormalise`` is passed to :func:`psrverify.cassandra.load`.
    """
    path = Path(path)
    label = str(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_spec(path)
    if suffix != ".pomdp":
        raise SpecError(
            f"cannot tell what {path.name!r} is from its suffix: expected .yaml, .yml or .POMDP",
            where=label,
        )
    try:
        if not path.is_file():
            raise SpecError("file not found" if not path.exists() else "not a file", where=label)
    except (OSError, ValueError) as err:
        raise SpecError(f"cannot use the path: {err}", where=label) from None
    from psrverify import cassandra  # lazily, as in load_spec

    try:
        model = cassandra.load(path, renormalise=renormalise)
    except (OSError, UnicodeDecodeError) as err:
        raise SpecError(f"cannot read the file: {err}", where=label) from None
    name = path.name[: -len(path.suffix)]
    return Spec(
        name=name,
        path=path,
        description="",
        facts=(),
        tasks=(Task(name=name, role=None, pomdp=model),),
    )


def _paper_block(reader: _Reader, node: Node, path: str) -> Mapping[str, object]:
    """The ``paper:`` block as plain values: mappings, tuples, int, exact Fraction, bool, None, str."""
    value = _paper_value(reader, node, path)
    if not isinstance(value, dict):
        raise reader.fail(node, path, f"'paper' must be a mapping of the paper's figures, found {_kind(node)}")
    return value


def _paper_value(reader: _Reader, node: Node, path: str) -> object:
    if isinstance(node, MappingNode):
        out: dict[str, object] = {}
        for key_node, value_node in node.value:
            key = reader.text(key_node, path, "a key")
            out[key] = _paper_value(reader, value_node, _key_path(path, key))
        return out
    if isinstance(node, SequenceNode):
        return tuple(_paper_value(reader, item, f"{path}[{i}]") for i, item in enumerate(node.value))
    text = str(node.value)
    if node.tag == _NULL_TAG:
        return None
    if node.style is None and text.lower() in _TRUE + _FALSE:
        return text.lower() in _TRUE
    if node.style is None and _INTEGER.match(text):
        return int(text)
    if node.style is None and (_NUMBER.match(text) or _RATIO.match(text)):
        return Fraction(text)
    return text
