"""The spec reader: :class:`SpecReader` adds to the explicit-POMDP reader the Pocman
parameters, ``.POMDP`` files, ``facts:`` lists and mazes."""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from pathlib import Path

from yaml.nodes import MappingNode, Node, SequenceNode

from psrverify.errors import PsrVerifyError, did_you_mean
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams
from psrverify.pomdp import POMDP
from psrverify.spec.explicit import ModelReader
from psrverify.spec.values import EMPTY, FactSpec
from psrverify.yamlnodes import key_path

__all__ = ["SpecReader"]


class SpecReader(ModelReader):
    """The spec-specific parts: Pocman parameters, files, mazes, facts (explicit POMDPs:
    :class:`~psrverify.spec.explicit.ModelReader`)."""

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
                    args = EMPTY if args is None else types.MappingProxyType({"value": args})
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

