"""A fact as written and as compiled, the registry of fact kinds, and the argument readers."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import ClassVar, TypeVar

from psrverify.errors import NotationError, SpecError, did_you_mean
from psrverify.facts.context import MazeFacts
from psrverify.notation import Steps, parse_sequence
from psrverify.numeric import parse_exact
from psrverify.pocman import DIRECTIONS, is_cell_name
from psrverify.spec import FactSpec
from psrverify.validation import is_exact, is_integer, shown

__all__ = ["FactResult", "Fact", "FactKind", "REGISTRY", "register", "describe"]


@dataclass(frozen=True)
class FactResult:
    """Whether one fact holds, and the exact numbers behind the verdict."""

    fact: str
    holds: bool
    detail: str
    task: str | None = None


@dataclass(frozen=True)
class Fact:
    """A validated fact, ready to check (:func:`~psrverify.facts.compile_fact`).

    ``steps`` is the parsed test/history; ``cell`` a cell name, ``"start"``,
    ``"probe"`` or ``"some"``; ``number`` an exact number.
    """

    kind: str
    text: str
    where: str
    task: str | None
    integer: int = 0
    sensors: tuple[str, ...] = ()
    cell: str = ""
    action: str = ""
    unique: bool = False
    steps: Steps = ()
    state: str = ""
    resembles: bool = False
    op: str = ""
    number: Fraction = Fraction(0)

    @property
    def cost(self) -> int:
        """How expensive the fact is to check (cheap first: enumeration short-circuits in this order)."""
        return REGISTRY[self.kind].cost(self)

    @property
    def cross(self) -> bool:
        """Whether checking needs the target task too (``resembles: target_start``)."""
        return self.resembles

    @property
    def at_probe(self) -> bool:
        return self.kind == "optimal_action" and self.cell == "probe"


class FactKind(ABC):
    """One kind of fact: its arguments (:meth:`compile`) and its verdict (:meth:`check`)."""

    #: The key of the fact in a spec, and its arguments as documented.
    kind: ClassVar[str]
    args: ClassVar[str]
    #: How expensive checking it is (:attr:`Fact.cost`).
    rank: ClassVar[int] = 0

    def cost(self, fact: Fact) -> int:
        return self.rank

    @abstractmethod
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        """``base`` (kind, text, where, task) with the validated arguments of ``spec``."""

    @abstractmethod
    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        """Whether ``fact`` holds for the task of ``ctx`` and why (``target``: for cross facts)."""


#: Every kind of checkable fact, in the order the module docstring lists them.
REGISTRY: dict[str, FactKind] = {}

K = TypeVar("K", bound=type[FactKind])


def register(kind: str, args: str, *, rank: int = 0) -> Callable[[K], K]:
    """A class decorator: the class is fact kind ``kind`` with arguments ``args`` (as documented)
    and cost ``rank``, added to :data:`REGISTRY`."""

    def add(cls: K) -> K:
        cls.kind, cls.args, cls.rank = kind, args, rank
        REGISTRY[kind] = cls()
        return cls

    return add


def describe(spec: FactSpec) -> str:
    """The fact as written, in one line: ``optimal_action {at: start, action: S}``."""
    args = spec.args
    if set(args) == {"value"}:
        value = args["value"]
        text = "[" + ", ".join(map(str, value)) + "]" if isinstance(value, (list, tuple)) else str(value)
        return f"{spec.kind} {text}"
    return f"{spec.kind} {{" + ", ".join(f"{k}: {v}" for k, v in args.items()) + "}"


# ------------------------------------------------------------ argument readers
def keys(spec: FactSpec, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
    allowed = required + optional
    for key in spec.args:
        if key not in allowed:
            raise SpecError(
                f"{spec.kind}: unknown argument {key!r} (expected {', '.join(allowed)})" + did_you_mean(key, allowed),
                where=spec.where,
            )
    for key in required:
        if key not in spec.args:
            raise SpecError(
                f"{spec.kind}: missing argument {key!r} (expected {REGISTRY[spec.kind].args})", where=spec.where
            )


def integer(spec: FactSpec, value: object, low: int) -> int:
    if not is_integer(value) or value < low:
        raise SpecError(f"{spec.kind}: expected an integer >= {low}, got {shown(value)}", where=spec.where)
    return int(value)


def exact(spec: FactSpec, value: object) -> Fraction:
    if isinstance(value, bool):
        raise SpecError(f"{spec.kind}: expected an exact number, got {shown(value)}", where=spec.where)
    if is_exact(value):
        return Fraction(value)
    if isinstance(value, str):
        return parse_exact(value.strip(), where=spec.where, what=f"{spec.kind} value")
    raise SpecError(
        f"{spec.kind}: expected an exact number (an integer, 0.5 written as text, or 1/2), got {shown(value)}",
        where=spec.where,
    )


def action(spec: FactSpec, value: object, key: str) -> str:
    if value not in DIRECTIONS:
        raise SpecError(
            f"{spec.kind}: {key} must be one of {', '.join(DIRECTIONS)}, got {shown(value)}"
            + did_you_mean(str(value), DIRECTIONS),
            where=spec.where,
        )
    return str(value)


def steps(spec: FactSpec, value: object, key: str) -> Steps:
    if not isinstance(value, str):
        raise SpecError(f"{spec.kind}: {key} must be a test in the paper's notation such as '(N0-1)', got {shown(value)}", where=spec.where)
    try:
        parsed = parse_sequence(value)
    except NotationError as exc:
        raise SpecError(f"{spec.kind}: {key}: {exc.what}", where=spec.where) from None
    for a, _ in parsed:
        if a not in DIRECTIONS:
            raise SpecError(
                f"{spec.kind}: {key}: unknown action {a!r} (Pocman actions are {', '.join(DIRECTIONS)})"
                + did_you_mean(a, DIRECTIONS),
                where=spec.where,
            )
    return parsed


def boolean(spec: FactSpec, value: object, key: str) -> bool:
    if not isinstance(value, bool):
        raise SpecError(f"{spec.kind}: {key} must be true or false, got {shown(value)}", where=spec.where)
    return value


def place(spec: FactSpec, value: object, key: str, special: tuple[str, ...]) -> str:
    if not isinstance(value, str) or not (value in special or is_cell_name(value)):
        raise SpecError(
            f"{spec.kind}: {key} must be {' | '.join((*special, 'a cell name such as r3c1'))}, got {shown(value)}"
            + did_you_mean(str(value), special),
            where=spec.where,
        )
    return value
