"""One class per kind of fact, each with its ``compile`` (arguments) and ``check`` (verdict),
registered in :data:`~psrverify.facts.fact.REGISTRY` in the order the package docstring lists them."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import replace
from fractions import Fraction
from typing import ClassVar

from psrverify.errors import SpecError, did_you_mean
from psrverify.facts import fact as read
from psrverify.facts.context import MazeFacts, exact_text, target_start_key
from psrverify.facts.fact import Fact, FactKind, register
from psrverify.notation import format_paper
from psrverify.pocman import DIRECTIONS, Cell, cell_name
from psrverify.spec import FactSpec
from psrverify.validation import shown

__all__ = [
    "Note",
    "FreeCells",
    "Sensors",
    "PsrDimension",
    "OptimalAction",
    "NoiseFreeWalk",
    "OffsetLeadsTo",
    "ShortestPath",
    "BestReturn",
    "TestProbability",
]

_OPS = ("<", "<=", "=", ">=", ">")


def _validate_steps(fact: Fact, ctx: MazeFacts) -> None:
    observations = ctx.params.observations
    for _, o in fact.steps:
        if o not in observations:
            raise SpecError(
                f"{fact.kind}: unknown observation {o!r} for task {ctx.name!r} (with sensors "
                f"{', '.join(ctx.params.sensors)} the observations are {' '.join(observations)})"
                + did_you_mean(o, observations),
                where=fact.where,
            )


def _optimal_verdict(ctx: MazeFacts, cell: Cell, action: str, unique: bool) -> tuple[bool, str]:
    if cell == ctx.maze.pellet:
        return False, f"{cell_name(cell)} is the pellet: every action resets"
    if cell not in ctx.mdp.q:
        return False, f"{cell_name(cell)} cannot reach the pellet"
    best = ctx.mdp.optimal(cell)
    holds = action in best and (len(best) == 1 or not unique)
    ties = f" (tie: {', '.join(best)})" if len(best) > 1 else ""
    return holds, f"optimal at {cell_name(cell)}: {'/'.join(best)}{ties}; expected steps {ctx.optimal_description(cell)}"


def _resembles(ctx: MazeFacts, ends: Sequence[Cell], target: MazeFacts) -> tuple[bool, str]:
    """Same noise-free reading as the target's start cell(s); every optimal action at the
    reached cell optimal at the target's start."""
    readings, t_best = target_start_key(target)
    t_readings = set(readings)
    holds = True
    for end in ends:
        if end == ctx.maze.pellet or end not in ctx.mdp.q:
            return False, f"{cell_name(end)} has no optimal action"
        reading = ctx.params.true_reading(ctx.maze, end)
        best = ctx.mdp.optimal(end)
        holds = holds and t_readings == {reading} and set(best) <= set(t_best)
    shown = "/".join(str(r) for r in readings)
    return holds, f"target start: reading {shown}, optimal {'/'.join(t_best)}"


class _Integer(FactKind):
    """A kind written ``kind: n``, an integer at least ``low``."""

    low: ClassVar[int] = 1

    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("value",))
        return replace(base, integer=read.integer(spec, spec.args["value"], self.low))


class _Shortest(FactKind):
    """A kind about the shortest noise-free path to the pellet: fewest moves, best return."""

    @abstractmethod
    def holds(self, fact: Fact, moves: int, best: int) -> bool:
        """Whether the fact holds with ``moves`` fewest moves and ``best`` best return."""

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        moves = ctx.shortest_path()
        if moves is None:
            return False, "the pellet is unreachable"
        best = ctx.params.pellet_reward + (moves - 1) * ctx.params.step_reward
        return self.holds(fact, moves, best), f"shortest path {moves} moves, best noise-free return {best:+d}"


@register("note", "prose, not checked: {text}")
class Note(FactKind):
    """Prose: never checked (:func:`~psrverify.facts.check_facts` skips notes)."""

    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        return base

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        return True, "a note, not checked"


@register("free_cells", "an integer")
class FreeCells(_Integer):
    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        n = len(ctx.maze.cells)
        return n == fact.integer, f"{n} free cells"


@register("sensors", "a list of directions such as [N, W]")
class Sensors(FactKind):
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("value",))
        value = spec.args["value"]
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
            raise SpecError(f"sensors: expected a list of directions such as [N, W], got {shown(value)}", where=spec.where)
        sensors = tuple(read.action(spec, s, "each sensor") for s in value)
        if len(set(sensors)) != len(sensors):
            raise SpecError(f"sensors: {', '.join(sensors)} names a direction twice", where=spec.where)
        return replace(base, sensors=sensors)

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        return ctx.params.sensors == fact.sensors, f"senses {', '.join(ctx.params.sensors)}"


@register("psr_dimension", "an integer", rank=5)
class PsrDimension(_Integer):
    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        return ctx.dimension_is(fact.integer)


@register("optimal_action", "{at: start | probe | <cell>, action: N|E|S|W, unique: false}", rank=3)
class OptimalAction(FactKind):
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("at", "action"), ("unique",))
        a = spec.args
        return replace(
            base,
            cell=read.place(spec, a["at"], "at", ("start", "probe")),
            action=read.action(spec, a["action"], "action"),
            unique=read.boolean(spec, a.get("unique", False), "unique"),
        )

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        maze = ctx.maze
        if fact.cell == "start":
            if len(maze.starts) == 1:
                return _optimal_verdict(ctx, maze.starts[0], fact.action, fact.unique)
            tied, sums = ctx.mdp.optimal_at(ctx.start_belief())
            holds = fact.action in tied and (len(tied) == 1 or not fact.unique)
            return holds, f"optimal at the start belief: {'/'.join(tied)}; expected steps " + ", ".join(
                f"{a} {exact_text(v)}" for a, v in zip(DIRECTIONS, sums)
            )
        if fact.cell == "probe":
            if ctx.probe is None:
                if ctx.strict:
                    raise SpecError(
                        f"optimal_action at probe: task {ctx.name!r} has no probe_state (only the target has one)",
                        where=fact.where,
                    )
                return False, "no probe state"
            return _optimal_verdict(ctx, ctx.probe, fact.action, fact.unique)
        cell = ctx.cell(fact.cell, fact.kind, fact.where)
        if cell is None:
            return False, f"no free cell {fact.cell}"
        return _optimal_verdict(ctx, cell, fact.action, fact.unique)


@register("noise_free_walk", "{test: <test>, from: start | some | <cell>}", rank=1)
class NoiseFreeWalk(FactKind):
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("test",), ("from",))
        a = spec.args
        return replace(
            base,
            steps=read.steps(spec, a["test"], "test"),
            cell=read.place(spec, a.get("from", "start"), "from", ("start", "some")),
        )

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        _validate_steps(fact, ctx)
        if fact.cell == "start":
            origins: tuple[Cell, ...] = ctx.maze.starts
        elif fact.cell == "some":
            origins = ctx.maze.cells
        else:
            found = ctx.cell(fact.cell, fact.kind, fact.where)
            if found is None:
                return False, f"no free cell {fact.cell}"
            origins = (found,)
        walks = ctx.walk(fact.steps, origins)
        if not walks:
            where = {"start": "the start", "some": "any cell"}.get(fact.cell, fact.cell)
            return False, f"no noise-free walk from {where}"
        return True, "; ".join(" -> ".join(map(cell_name, w)) for w in walks[:4]) + (" ..." if len(walks) > 4 else "")


@register(
    "offset_leads_to",
    "{history: <history>, state: <cell>, resembles: target_start, then_optimal: <action>, unique: false}",
    rank=2,
)
class OffsetLeadsTo(FactKind):
    def cost(self, fact: Fact) -> int:
        return self.rank if (fact.resembles or fact.action) else 1

    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("history",), ("state", "resembles", "then_optimal", "unique"))
        a = spec.args
        resembles = a.get("resembles")
        if resembles is not None and resembles != "target_start":
            raise SpecError(
                f"offset_leads_to: resembles must be target_start, got {shown(resembles)}"
                + did_you_mean(str(resembles), ("target_start",)),
                where=spec.where,
            )
        state = a.get("state")
        return replace(
            base,
            steps=read.steps(spec, a["history"], "history"),
            state=read.place(spec, state, "state", ()) if state is not None else "",
            resembles=resembles is not None,
            action=read.action(spec, a["then_optimal"], "then_optimal") if "then_optimal" in a else "",
            unique=read.boolean(spec, a.get("unique", False), "unique"),
        )

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        _validate_steps(fact, ctx)
        walks = ctx.walk(fact.steps, ctx.maze.starts)
        if not walks:
            return False, f"{format_paper(fact.steps)} is no noise-free walk from the start"
        ends = tuple(sorted({w[-1] for w in walks}))
        parts = [f"leads to {', '.join(map(cell_name, ends))}"]
        holds = True
        if fact.state:
            holds = ends == (ctx.cell(fact.state, fact.kind, fact.where),)
        if fact.action or fact.resembles:
            for end in ends:
                ok, text = _optimal_verdict(ctx, end, fact.action or "N", fact.unique)
                if fact.action:
                    holds = holds and ok
                parts.append(text)
        if fact.resembles:
            if target is None:
                raise SpecError(
                    f"offset_leads_to: resembles target_start needs the spec's target (task {ctx.name!r})",
                    where=fact.where,
                )
            same, text = _resembles(ctx, ends, target)
            holds = holds and same
            parts.append(text)
        return holds, "; ".join(parts)


@register("shortest_path", "an integer", rank=1)
class ShortestPath(_Integer, _Shortest):
    low = 0

    def holds(self, fact: Fact, moves: int, best: int) -> bool:
        return moves == fact.integer


@register("best_return", "an exact number", rank=1)
class BestReturn(_Shortest):
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("value",))
        return replace(base, number=read.exact(spec, spec.args["value"]))

    def holds(self, fact: Fact, moves: int, best: int) -> bool:
        return best == fact.number


@register(
    "test_probability",
    "{test: <test>, from: start | <cell>, op: < | <= | = | >= | >, value: <exact number>}",
    rank=4,
)
class TestProbability(FactKind):
    def compile(self, spec: FactSpec, base: Fact) -> Fact:
        read.keys(spec, ("test", "op", "value"), ("from",))
        a = spec.args
        op = a["op"]
        if op not in _OPS:
            raise SpecError(f"test_probability: op must be one of {' '.join(_OPS)}, got {shown(op)}", where=spec.where)
        return replace(
            base,
            steps=read.steps(spec, a["test"], "test"),
            cell=read.place(spec, a.get("from", "start"), "from", ("start",)),
            op=str(op),
            number=read.exact(spec, a["value"]),
        )

    def check(self, fact: Fact, ctx: MazeFacts, target: MazeFacts | None) -> tuple[bool, str]:
        _validate_steps(fact, ctx)
        pomdp = ctx.pomdp
        test = pomdp.encode(fact.steps, where=fact.where)
        if fact.cell == "start":
            belief = pomdp.start
        else:
            cell = ctx.cell(fact.cell, fact.kind, fact.where)
            if cell is None:
                return False, f"no free cell {fact.cell}"
            belief = tuple(Fraction(int(c == cell)) for c in ctx.maze.cells)
        p = sum(pomdp.advance(belief, test), Fraction(0))
        v = fact.number
        holds = {"<": p < v, "<=": p <= v, "=": p == v, ">=": p >= v, ">": p > v}[fact.op]
        return holds, f"P = {exact_text(p)} from {fact.cell}"
