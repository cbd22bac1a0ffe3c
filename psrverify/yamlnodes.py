"""Read YAML node by node, every value exact, every error at ``file:line: key.path``.

The YAML is read with PyYAML's node API (``yaml.compose``), never through
``yaml.safe_load``: every scalar is taken from its *text*, so ``0.95`` is
``Fraction("0.95")`` and ``19/20`` works too (through
:func:`psrverify.numeric.parse_exact`, which refuses numbers beyond the
limits of :mod:`psrverify.limits` before building them).  Every error names
the line of the offending node and its key path; unknown keys get a
"did you mean".  :class:`NodeReader` remembers the line of every key path it
reads, so a later check can still point at the file (:meth:`NodeReader.line_of`).

>>> reader = NodeReader("demo.yaml")
>>> root = compose("demo.yaml", "a:\\n  b: [0.95, 19/20, x]\\n")
>>> reader.plain(reader.mapping(root, "", ("a",))["a"][1], "a")
mappingproxy({'b': (Fraction(19, 20), Fraction(19, 20), 'x')})
>>> reader.where_of("a.b[2]")
'demo.yaml:2: a.b[2]'
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from psrverify import numeric
from psrverify.errors import InvalidArgument, LimitExceeded, NumericalError, PsrVerifyError, SpecError, did_you_mean
from psrverify.io import MAX_SPEC_BYTES, read_bounded

if typing.TYPE_CHECKING:  # pragma: no cover - typing only
    from _typeshed import DataclassInstance

__all__ = [
    "NodeReader",
    "compose",
    "read_text",
    "key_path",
    "kind",
    "is_null",
    "nearest_line",
    "check_expansion",
    "PlainValue",
    "MAX_SPEC_NODES",
    "MAX_SPEC_DEPTH",
]

#: What :meth:`NodeReader.plain` returns: str, int, Fraction, bool, None, tuples and read-only mappings.
PlainValue = object

_NULL_TAG = "tag:yaml.org,2002:null"
_BOOL_TAG = "tag:yaml.org,2002:bool"
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
_INTEGER = re.compile(r"[+-]?[0-9]+\Z")
_PLAIN_KEY = re.compile(r"[A-Za-z0-9_*+-]+\Z")
_TRUE = ("true", "yes", "on")
_FALSE = ("false", "no", "off")
_EXACT = "an exact number such as 0.95 or 19/20"

#: YAML nodes one file may expand to, every alias ``*a`` counted as a copy of its anchor's
#: value (the shipped specs and test specs need at most 255: NOTES-r3.md).  Checked on the
#: node graph before anything is built, so an alias bomb costs its text, not its expansion.
MAX_SPEC_NODES = 100_000
#: Nodes on the longest path from the top of a file to a leaf, through aliases (the shipped
#: specs need at most 8).
MAX_SPEC_DEPTH = 64


def is_null(node: Node) -> bool:
    """Whether ``node`` is YAML's null (``~``, ``null`` or nothing)."""
    return isinstance(node, ScalarNode) and node.tag == _NULL_TAG


def kind(node: Node) -> str:
    """What a node is, for "found ..." in messages."""
    if isinstance(node, MappingNode):
        return "a mapping"
    if isinstance(node, SequenceNode):
        return "a list"
    if is_null(node):
        return "nothing (null)"
    text = node.value
    return repr(text) if len(text) <= 40 else repr(text[:20] + "..." + text[-8:]) + f" ({len(text)} characters)"


def key_path(path: str, key: str | int) -> str:
    """``path`` extended by a key (``a.b``) or an index (``a[0]``); odd keys are quoted."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    part = key if _PLAIN_KEY.match(key) else repr(key)
    return f"{path}.{part}" if path else part


def nearest_line(lines: Mapping[str, int], path: str) -> int | None:
    """The line of ``path`` in ``lines``, or of its longest prefix there (``a.b[2]``, ``a.b``, ``a``)."""
    probe = path
    while probe:
        if probe in lines:
            return lines[probe]
        cut = max(probe.rfind("."), probe.rfind("["))
        probe = probe[:cut] if cut > 0 else ""
    return None


def compose(label: str, text: str) -> Node | None:
    """The YAML node tree of ``text``; syntax errors become :class:`SpecError` at ``label:line``."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"{label}:{mark.line + 1}" if mark is not None else label
        problem = err.problem or "malformed YAML"
        context = f" ({err.context})" if err.context else ""
        raise SpecError(f"YAML syntax error: {problem}{context}", where=where) from None
    except yaml.YAMLError as err:
        raise SpecError(f"YAML error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", where=label) from None
    except RecursionError:
        raise SpecError(f"YAML nested too deeply (more than MAX_SPEC_DEPTH = {MAX_SPEC_DEPTH} levels)", where=label) from None
    if root is not None:
        check_expansion(label, root)
    return root


def check_expansion(label: str, root: Node) -> None:
    """Refuse a node graph that expands past :data:`MAX_SPEC_NODES` or :data:`MAX_SPEC_DEPTH`.

    PyYAML composes an alias as the very node of its anchor, so the tree a reader walks is
    a graph whose expansion can be exponential in the text (nested aliases) or infinite (an
    anchor used inside its own value).  One walk of the graph, memoised per node, gives each
    node's expanded size (1 + its children's) and height without expanding anything; the
    first node past a limit is blamed at ``file:line: key.path``.

    >>> check_expansion("x.yaml", yaml.compose("a: &a [1, 2]\\nb: [*a, *a]\\n"))
    >>> check_expansion("x.yaml", yaml.compose("a: &a [1, *a]\\n"))
    Traceback (most recent call last):
    ...
    psrverify.errors.SpecError: x.yaml:1: a[1]: a recursive alias: an anchor's value uses its own alias ('&a [1, *a]')
    """
    _Expansion(label).visit(root, "", root.start_mark.line + 1, 1)


class _Expansion:
    """The memoised walk of :func:`check_expansion` (its recursion is bounded by the depth limit)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.sizes: dict[int, int] = {}
        self.heights: dict[int, int] = {}
        self.open: set[int] = set()

    def fail(self, path: str, line: int, what: str) -> SpecError:
        shown = path if len(path) <= 100 else f"{path[:60]}...{path[-30:]}"
        return SpecError(what, where=f"{self.label}:{line}: {shown}" if path else f"{self.label}:{line}")

    def visit(self, node: Node, path: str, line: int, depth: int) -> None:
        key = id(node)
        if key in self.open:
            raise self.fail(path, line, "a recursive alias: an anchor's value uses its own alias ('&a [1, *a]')")
        if key in self.heights:
            if depth + self.heights[key] - 1 > MAX_SPEC_DEPTH:
                raise self._too_deep(path, line)
            return
        if depth > MAX_SPEC_DEPTH:
            raise self._too_deep(path, line)
        self.open.add(key)
        size, height = 1, 0
        for child, child_path, child_line in _children(node, path, line):
            self.visit(child, child_path, child_line, depth + 1)
            size += self.sizes[id(child)]
            height = max(height, self.heights[id(child)])
        self.open.discard(key)
        if size > MAX_SPEC_NODES:
            raise self.fail(
                path,
                line,
                ("the file expands" if not path else "expands")
                + f" to more than MAX_SPEC_NODES = {MAX_SPEC_NODES:,} YAML nodes (every alias '*name' counted as "
                "a copy of its anchor's value): a spec that large needs fewer aliases or a pomdp_file",
            )
        self.sizes[key], self.heights[key] = size, height + 1

    def _too_deep(self, path: str, line: int) -> SpecError:
        return self.fail(path, line, f"nested more than MAX_SPEC_DEPTH = {MAX_SPEC_DEPTH} levels deep (counting through aliases)")


def _children(node: Node, path: str, line: int) -> list[tuple[Node, str, int]]:
    """A collection's child nodes with their key paths and lines (an alias: its parent's line)."""
    def line_in(child: Node) -> int:
        inside = node.start_mark.index <= child.start_mark.index <= node.end_mark.index
        return child.start_mark.line + 1 if inside else line

    if isinstance(node, SequenceNode):
        return [(item, key_path(path, i), line_in(item)) for i, item in enumerate(node.value)]
    if isinstance(node, MappingNode):
        out: list[tuple[Node, str, int]] = []
        for key_node, value_node in node.value:
            name = key_node.value if isinstance(key_node, ScalarNode) else "?"
            child_path, key_line = key_path(path, str(name)), line_in(key_node)
            out += [(key_node, child_path, key_line), (value_node, child_path, key_line)]
        return out
    return []


def read_text(path: Path, label: str) -> str:
    """The UTF-8 text of a regular file of at most :data:`~psrverify.io.MAX_SPEC_BYTES` bytes;
    every failure is a :class:`SpecError` naming ``label``."""
    try:
        if not path.exists():
            raise SpecError("file not found", where=label)
        if not path.is_file():
            raise SpecError("not a file", where=label)
        data = read_bounded(path, limit=MAX_SPEC_BYTES)  # bounded, and a FIFO swapped in cannot block
    except PsrVerifyError as err:
        raise SpecError(err.what, where=label) from None
    except (OSError, ValueError) as err:
        raise SpecError(f"cannot read the file: {err}", where=label) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError(f"not UTF-8 text ({err.reason} at byte {err.start})", where=label) from None


#: A params dataclass that :meth:`Reader.params` builds.
_P = typing.TypeVar("_P", bound="DataclassInstance")

class NodeReader:
    """Turns the nodes of one YAML file into values; every failure knows file, line and key path.

    (Longer than a screen: one short reader per kind of value, sharing the location logic.)
    """

    def __init__(self, label: str) -> None:
        self.label = label
        #: The line of every key path read so far (``"paper.fig4.mean"`` -> 12).
        self.lines: dict[str, int] = {}

    # -- places
    def where(self, node: Node, path: str, line: int | None = None) -> str:
        number = line if line is not None else node.start_mark.line + 1
        return f"{self.label}:{number}: {path}" if path else f"{self.label}:{number}"

    def fail(self, node: Node, path: str, what: str, *, line: int | None = None) -> SpecError:
        return SpecError(what, where=self.where(node, path, line))

    def remember(self, node: Node, path: str) -> None:
        self.lines.setdefault(path, node.start_mark.line + 1)

    def line_of(self, path: str) -> int | None:
        """The line of ``path``, or of its longest prefix that was read; ``None`` if none was."""
        return nearest_line(self.lines, path)

    def where_of(self, path: str) -> str:
        """``file:line: path`` for any key path (the line of its nearest part that was read)."""
        line = self.line_of(path)
        return f"{self.label}:{line}: {path}" if line is not None else f"{self.label}: {path}"

    # -- shapes
    def mapping(
        self, node: Node, path: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()
    ) -> dict[str, tuple[Node, Node]]:
        """The entries of a mapping node by key; ``allowed=()`` accepts any key."""
        if not isinstance(node, MappingNode):
            raise self.fail(node, path, f"expected a mapping (key: value), found {kind(node)}")
        out: dict[str, tuple[Node, Node]] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, ScalarNode) or is_null(key_node):
                raise self.fail(key_node, path, f"keys must be plain names, found {kind(key_node)}")
            key = key_node.value
            if key in out:
                first = out[key][0].start_mark.line + 1
                raise self.fail(key_node, key_path(path, key), f"duplicate key {key!r} (first given on line {first})")
            if allowed and key not in allowed:
                raise self.fail(
                    key_node,
                    key_path(path, key),
                    f"unknown key {key!r}" + did_you_mean(key, allowed) + f" (allowed here: {', '.join(allowed)})",
                )
            self.remember(key_node, key_path(path, key))
            out[key] = (key_node, value_node)
        for key in required:
            if key not in out:
                raise self.fail(node, path, f"missing key {key!r}")
        return out

    def free_mapping(self, node: Node, path: str) -> dict[str, tuple[Node, Node]]:
        return self.mapping(node, path, ())

    def sequence(self, node: Node, path: str, what: str = "a list") -> list[Node]:
        if not isinstance(node, SequenceNode):
            raise self.fail(node, path, f"expected {what}, found {kind(node)}")
        for i, item in enumerate(node.value):
            self.remember(item, key_path(path, i))
        return list(node.value)

    def scalar(self, node: Node, path: str, what: str) -> str:
        if not isinstance(node, ScalarNode) or is_null(node):
            raise self.fail(node, path, f"expected {what}, found {kind(node)}")
        return str(node.value)

    def text(self, node: Node, path: str, what: str = "a string") -> str:
        value = self.scalar(node, path, what).strip()
        if not value:
            raise self.fail(node, path, f"expected {what}, found an empty string")
        return value

    def texts(self, node: Node, path: str, what: str = "a string") -> tuple[str, ...]:
        return tuple(self.text(item, key_path(path, i), what) for i, item in enumerate(self.sequence(node, path)))

    def names(self, node: Node, path: str, what: str) -> tuple[str, ...]:
        items = self.sequence(node, path, f"a list of {what} names")
        if not items:
            raise self.fail(node, path, f"needs at least one {what[:-1] if what.endswith('s') else what}")
        out: list[str] = []
        for i, item in enumerate(items):
            name = self.text(item, key_path(path, i), "a name")
            if name in out:
                raise self.fail(item, key_path(path, i), f"{name!r} is listed twice")
            out.append(name)
        return tuple(out)

    # -- numbers
    def _exact(self, text: str, node: Node, path: str, what: str) -> Fraction:
        try:
            return numeric.parse_exact(text, where=self.where(node, path), what=what, error=SpecError)
        except LimitExceeded as err:
            if "max_digits" in err.what:
                problem = "too many digits"
            elif re.search(r"[eE]-", text) or text.lstrip("+-").startswith(("0.", ".")):
                problem = "too close to zero"
            else:
                problem = "too large"
            raise self.fail(node, path, f"number {problem} to handle exactly: {err.what}") from None

    def fraction(self, node: Node, path: str) -> Fraction:
        value = self.scalar(node, path, _EXACT).strip()
        if not numeric.is_number(value):
            raise self.fail(node, path, f"expected {_EXACT}, found {kind(node)}")
        return self._exact(value, node, path, "number")

    def integer(self, node: Node, path: str) -> int:
        value = self.scalar(node, path, "an integer").strip()
        if not _INTEGER.match(value):
            raise self.fail(node, path, f"expected an integer, found {kind(node)}")
        return int(self._exact(value, node, path, "integer"))

    def real(self, node: Node, path: str) -> float:
        """A float field: read exactly, then rounded once (too large for a float is an error)."""
        exact = self.fraction(node, path)
        try:
            return numeric.to_float(exact, what="number")
        except NumericalError as err:
            raise self.fail(node, path, err.what) from None

    def boolean(self, node: Node, path: str) -> bool:
        value = self.scalar(node, path, "true or false").strip().lower()
        if value in _TRUE:
            return True
        if value in _FALSE:
            return False
        raise self.fail(node, path, f"expected true or false, found {kind(node)}")

    def probability(self, node: Node, path: str) -> Fraction:
        value = self.fraction(node, path)
        if not 0 <= value <= 1:
            raise self.fail(node, path, f"must be a probability in [0, 1], got {numeric.short(value)}")
        return value

    # -- plain values (the paper block, fact arguments)
    def plain(self, node: Node, path: str) -> PlainValue:
        """Any value, read generically: mappings (read-only), lists (tuples) and scalars.

        An unquoted number is exact (``int`` or ``Fraction``); ``true``/``false``
        are bools, ``null`` is None, anything else (and anything quoted) a string.
        An unquoted scalar that YAML takes for a number but that is not an exact
        number (``.inf``, ``0x10``) is refused: quote it to keep it as text.
        """
        self.remember(node, path)
        if isinstance(node, MappingNode):
            return types.MappingProxyType(
                {key: self.plain(value, key_path(path, key)) for key, (_, value) in self.free_mapping(node, path).items()}
            )
        if isinstance(node, SequenceNode):
            return tuple(self.plain(item, key_path(path, i)) for i, item in enumerate(self.sequence(node, path)))
        if is_null(node):
            return None
        text = str(node.value)
        if getattr(node, "style", None) is not None:  # quoted or a block: always text
            return text
        if node.tag == _BOOL_TAG:
            return self.boolean(node, path)
        stripped = text.strip()
        if numeric.is_number(stripped):
            value = self._exact(stripped, node, path, "number")
            return int(value) if _INTEGER.match(stripped) else value
        if node.tag in _NUMBER_TAGS:
            raise self.fail(node, path, f"expected {_EXACT}, found {kind(node)} (quote it to keep it as text)")
        return text

    # -- typed dataclass fields
    def typed(self, node: Node, hint: object, path: str) -> object:
        origin = typing.get_origin(hint)
        if origin in (typing.Union, types.UnionType):
            options = [a for a in typing.get_args(hint) if a is not type(None)]
            if is_null(node) and len(options) < len(typing.get_args(hint)):
                return None
            if len(options) == 1:
                return self.typed(node, options[0], path)
        if origin is tuple:
            args = typing.get_args(hint)
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(
                    self.typed(item, args[0], key_path(path, i)) for i, item in enumerate(self.sequence(node, path))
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

    def params(self, node: Node, cls: type[_P], path: str) -> _P:
        """A frozen dataclass from a mapping of its fields; its own ``__post_init__`` validates.

        An :class:`InvalidArgument` naming ``Class.field`` is reported at that field's line.
        """
        hints = typing.get_type_hints(cls)
        fields = tuple(f.name for f in dataclasses.fields(cls))
        given = self.mapping(node, path, fields)
        kwargs = {key: self.typed(value, hints[key], key_path(path, key)) for key, (_, value) in given.items()}
        try:
            return cls(**kwargs)
        except InvalidArgument as err:
            field = _blamed_field(err.what, cls.__name__, fields)
            if field is not None and field in given:
                value_node, blamed = given[field][1], key_path(path, field)
                what = err.what.removeprefix(f"{cls.__name__}.")
                item = re.match(rf"{re.escape(field)}\[([0-9]+)\]", what)
                if item and isinstance(value_node, SequenceNode) and int(item.group(1)) < len(value_node.value):
                    value_node, blamed = value_node.value[int(item.group(1))], key_path(blamed, int(item.group(1)))
                raise self.fail(value_node, blamed, what) from None
            raise self.fail(node, path, err.what) from None
        except PsrVerifyError as err:
            raise self.fail(node, path, err.what) from None


def _blamed_field(message: str, cls: str, fields: tuple[str, ...]) -> str | None:
    match = re.match(rf"{re.escape(cls)}\.([A-Za-z_]+)", message)
    return match.group(1) if match and match.group(1) in fields else None
