"""Machine-checkable facts of a spec (paper sec. 5), each verified exactly.

A ``facts:`` entry of a spec (spec level: every task; task level: that task)
is either prose (a note, never checked) or a one-key mapping ``{kind: args}``:

``free_cells: 8``
    the maze has exactly 8 free cells.
``sensors: [N, W]``
    the task senses exactly these directions, in this bit order.
``psr_dimension: 8``
    the linear PSR dimension, exactly: settled by :func:`rank_bounds` when its bounds
    meet or exclude the value (a lower bound from closures modulo a prime, an upper bound
    from the cells the agent can reach), else by exact complete discovery
    (:func:`psrverify.psr.discovery.closure.discover`).
``optimal_action: {at: start | probe | r3c1, action: S, unique: false}``
    ``action`` is optimal at the start / at the spec's ``probe_state`` / at a
    named cell of the fully observable MDP (below); ``unique: true`` also
    demands that no other action ties.  Ties are stated in the detail.
``noise_free_walk: {test: "(S2-1)^2(E1-1)^2", from: start | some | r3c1}``
    the test is produced with every move going as intended and every sensor
    reading correctly, from a start cell / from some cell / from that cell.
``offset_leads_to: {history: "(N0-1)", state: r1c1, resembles: target_start, then_optimal: S}``
    the history offset, applied from the start (paper sec. 4.3.2), is a
    noise-free walk (the paper's offsets are highly probable histories), and
    the cell it leads to is ``state``; ``resembles: target_start``: that cell
    shows the same noise-free reading as the target's start cell, and every
    optimal action there is optimal at the target's start; ``then_optimal``:
    that action is optimal there (``unique`` as above).  Every key but
    ``history`` is optional.
``shortest_path: 5``
    fewest moves from a start cell to the pellet.
``best_return: 6``
    the best noise-free return of an episode, ``pellet_reward + (moves - 1) step_reward``.
``test_probability: {test: "(E1-1)^2", from: start | r3c1, op: ">", value: 0.5}``
    the test's exact probability from the start belief or from a cell
    (``op`` one of ``< <= = >= >``; ``value`` exact: ``0.5``, ``1/2``).

**The optimal action.**  With the cell visible, Pocman is a stochastic
shortest-path problem: every step costs 1 until the pellet is reached (the
episode's undiscounted return is ``pellet_reward + step_reward (T - 1)`` for
``T`` steps, so maximising the expected return is minimising ``E[T]``; the
reset after the pellet plays no part).  ``E[T]`` is solved exactly by policy
iteration: start from the noise-free shortest-path policy (proper when
``action_success > 0``), evaluate it with an exact rational solve
(:meth:`psrverify.linalg.ExactMatrix.solve`), improve greedily (keeping the current action
among ties), until stable.  ``Q(s, a) = 1 + Σ_{s'} P(s' | s, a) E[T | s']`` is
then exact, and the optimal actions of a cell are *all* minimisers.  At the
start with several start cells, the action minimises ``Σ_s b(s) Q(s, a)``.

:func:`check_facts` returns one :class:`FactResult` per checked fact; an
unknown kind or bad arguments raise :class:`~psrverify.errors.SpecError` at the
fact's ``where``, with a "did you mean".  Cell names refer to the maze as
written (``r<row>c<column>``, :mod:`psrverify.pocman`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from psrverify import linalg
from psrverify.spec import FactSpec  # re-exported: facts are parsed by the spec reader
from psrverify.errors import NotationError, SpecError, did_you_mean
from psrverify.validation import is_exact, is_integer
from psrverify.notation import Steps, format_paper, observation_label, parse_sequence
from psrverify.numeric import parse_exact, short
from psrverify.pocman import DIRECTIONS, Cell, Maze, PocmanParams, build_pomdp
from psrverify.pomdp import POMDP

__all__ = [
    "KINDS",
    "FactSpec",
    "FactResult",
    "Fact",
    "ExactMDP",
    "MazeFacts",
    "parse_fact",
    "compile_fact",
    "solve_mdp",
    "rank_bounds",
    "check_fact",
    "check_facts",
    "describe",
    "noise_free_walks",
    "target_start_key",
]

#: Every kind of checkable fact, with its arguments (module docstring: meaning).
KINDS: dict[str, str] = {
    "note": "prose, not checked: {text}",
    "free_cells": "an integer",
    "sensors": "a list of directions such as [N, W]",
    "psr_dimension": "an integer",
    "optimal_action": "{at: start | probe | <cell>, action: N|E|S|W, unique: false}",
    "noise_free_walk": "{test: <test>, from: start | some | <cell>}",
    "offset_leads_to": "{history: <history>, state: <cell>, resembles: target_start, then_optimal: <action>, unique: false}",
    "shortest_path": "an integer",
    "best_return": "an exact number",
    "test_probability": "{test: <test>, from: start | <cell>, op: < | <= | = | >= | >, value: <exact number>}",
}

_OPS = ("<", "<=", "=", ">=", ">")
#: How expensive each kind is to check (cheap first: enumeration short-circuits in this order).
_COST = {
    "free_cells": 0,
    "sensors": 0,
    "shortest_path": 1,
    "best_return": 1,
    "noise_free_walk": 1,
    "offset_leads_to": 2,
    "optimal_action": 3,
    "test_probability": 4,
    "psr_dimension": 5,
}


@dataclass(frozen=True)
class FactResult:
    """Whether one fact holds, and the exact numbers behind the verdict."""

    fact: str
    holds: bool
    detail: str
    task: str | None = None

    def to_dict(self) -> dict[str, object]:
        return {"fact": self.fact, "holds": self.holds, "detail": self.detail, "task": self.task}


def parse_fact(obj: object, where: str = "", task: str | None = None) -> FactSpec:
    """A :class:`FactSpec` from a plain YAML value: a string (a note) or ``{kind: args}``."""
    if isinstance(obj, str):
        return FactSpec("note", {"text": obj}, where, task)
    if not isinstance(obj, Mapping) or len(obj) != 1:
        raise SpecError(
            f"a fact is a string (a note) or a mapping with one key, the kind ({', '.join(KINDS)}), got {obj!r}",
            where=where,
        )
    ((kind, args),) = obj.items()
    kind = str(kind)
    if kind not in KINDS:
        raise SpecError(
            f"unknown fact kind {kind!r} (known: {', '.join(KINDS)})" + did_you_mean(kind, KINDS), where=where
        )
    if isinstance(args, Mapping):
        values = {str(k): v for k, v in args.items()}
    else:
        values = {"value": args}
    return FactSpec(kind, values, where, task)


# ------------------------------------------------------------ compiled facts
@dataclass(frozen=True)
class Fact:
    """A validated fact, ready to check (:func:`compile_fact`).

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
        if self.kind == "offset_leads_to" and not (self.resembles or self.action):
            return 1
        return _COST[self.kind]

    @property
    def cross(self) -> bool:
        """Whether checking needs the target task too (``resembles: target_start``)."""
        return self.resembles

    @property
    def at_probe(self) -> bool:
        return self.kind == "optimal_action" and self.cell == "probe"


def _keys(spec: FactSpec, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
    allowed = required + optional
    for key in spec.args:
        if key not in allowed:
            raise SpecError(
                f"{spec.kind}: unknown argument {key!r} (expected {', '.join(allowed)})" + did_you_mean(key, allowed),
                where=spec.where,
            )
    for key in required:
        if key not in spec.args:
            raise SpecError(f"{spec.kind}: missing argument {key!r} (expected {KINDS[spec.kind]})", where=spec.where)


def _integer(spec: FactSpec, value: object, low: int) -> int:
    if not is_integer(value) or value < low:
        raise SpecError(f"{spec.kind}: expected an integer >= {low}, got {value!r}", where=spec.where)
    return int(value)


def _exact(spec: FactSpec, value: object) -> Fraction:
    if isinstance(value, bool):
        raise SpecError(f"{spec.kind}: expected an exact number, got {value!r}", where=spec.where)
    if is_exact(value):
        return Fraction(value)
    if isinstance(value, str):
        return parse_exact(value.strip(), where=spec.where, what=f"{spec.kind} value")
    raise SpecError(
        f"{spec.kind}: expected an exact number (an integer, 0.5 written as text, or 1/2), got {value!r}",
        where=spec.where,
    )


def _action(spec: FactSpec, value: object, key: str) -> str:
    if value not in DIRECTIONS:
        raise SpecError(
            f"{spec.kind}: {key} must be one of {', '.join(DIRECTIONS)}, got {value!r}"
            + did_you_mean(str(value), DIRECTIONS),
            where=spec.where,
        )
    return str(value)


def _steps(spec: FactSpec, value: object, key: str) -> Steps:
    if not isinstance(value, str):
        raise SpecError(f"{spec.kind}: {key} must be a test in the paper's notation such as '(N0-1)', got {value!r}", where=spec.where)
    try:
        steps = parse_sequence(value)
    except NotationError as exc:
        raise SpecError(f"{spec.kind}: {key}: {exc.what}", where=spec.where) from None
    for a, _ in steps:
        if a not in DIRECTIONS:
            raise SpecError(
                f"{spec.kind}: {key}: unknown action {a!r} (Pocman actions are {', '.join(DIRECTIONS)})"
                + did_you_mean(a, DIRECTIONS),
                where=spec.where,
            )
    return steps


def _bool(spec: FactSpec, value: object, key: str) -> bool:
    if not isinstance(value, bool):
        raise SpecError(f"{spec.kind}: {key} must be true or false, got {value!r}", where=spec.where)
    return value


def _place(spec: FactSpec, value: object, key: str, special: tuple[str, ...]) -> str:
    if not isinstance(value, str) or not (value in special or _is_cell_name(value)):
        raise SpecError(
            f"{spec.kind}: {key} must be {' | '.join((*special, 'a cell name such as r3c1'))}, got {value!r}"
            + did_you_mean(str(value), special),
            where=spec.where,
        )
    return value


def _is_cell_name(text: str) -> bool:
    if not text.startswith("r") or "c" not in text:
        return False
    r, _, c = text[1:].partition("c")
    return r.isdigit() and c.isdigit()


def describe(spec: FactSpec) -> str:
    """The fact as written, in one line: ``optimal_action {at: start, action: S}``."""
    args = spec.args
    if set(args) == {"value"}:
        value = args["value"]
        text = "[" + ", ".join(map(str, value)) + "]" if isinstance(value, (list, tuple)) else str(value)
        return f"{spec.kind} {text}"
    return f"{spec.kind} {{" + ", ".join(f"{k}: {v}" for k, v in args.items()) + "}"


def compile_fact(spec: FactSpec) -> Fact:
    """Validate a fact's arguments (SpecError at ``spec.where``) into a :class:`Fact`."""
    kind = spec.kind
    if kind not in KINDS:
        raise SpecError(
            f"unknown fact kind {kind!r} (known: {', '.join(KINDS)})" + did_you_mean(kind, KINDS), where=spec.where
        )
    base = {"kind": kind, "text": describe(spec), "where": spec.where, "task": spec.task}
    a = spec.args
    if kind == "note":
        return Fact(**base)  # type: ignore[arg-type]
    if kind in ("free_cells", "psr_dimension", "shortest_path"):
        _keys(spec, ("value",))
        return Fact(**base, integer=_integer(spec, a["value"], 0 if kind == "shortest_path" else 1))  # type: ignore[arg-type]
    if kind == "best_return":
        _keys(spec, ("value",))
        return Fact(**base, number=_exact(spec, a["value"]))  # type: ignore[arg-type]
    if kind == "sensors":
        _keys(spec, ("value",))
        value = a["value"]
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
            raise SpecError(f"sensors: expected a list of directions such as [N, W], got {value!r}", where=spec.where)
        sensors = tuple(_action(spec, s, "each sensor") for s in value)
        if len(set(sensors)) != len(sensors):
            raise SpecError(f"sensors: {', '.join(sensors)} names a direction twice", where=spec.where)
        return Fact(**base, sensors=sensors)  # type: ignore[arg-type]
    if kind == "optimal_action":
        _keys(spec, ("at", "action"), ("unique",))
        return Fact(
            **base,  # type: ignore[arg-type]
            cell=_place(spec, a["at"], "at", ("start", "probe")),
            action=_action(spec, a["action"], "action"),
            unique=_bool(spec, a.get("unique", False), "unique"),
        )
    if kind == "noise_free_walk":
        _keys(spec, ("test",), ("from",))
        return Fact(
            **base,  # type: ignore[arg-type]
            steps=_steps(spec, a["test"], "test"),
            cell=_place(spec, a.get("from", "start"), "from", ("start", "some")),
        )
    if kind == "offset_leads_to":
        _keys(spec, ("history",), ("state", "resembles", "then_optimal", "unique"))
        resembles = a.get("resembles")
        if resembles is not None and resembles != "target_start":
            raise SpecError(
                f"offset_leads_to: resembles must be target_start, got {resembles!r}"
                + did_you_mean(str(resembles), ("target_start",)),
                where=spec.where,
            )
        state = a.get("state")
        return Fact(
            **base,  # type: ignore[arg-type]
            steps=_steps(spec, a["history"], "history"),
            state=_place(spec, state, "state", ()) if state is not None else "",
            resembles=resembles is not None,
            action=_action(spec, a["then_optimal"], "then_optimal") if "then_optimal" in a else "",
            unique=_bool(spec, a.get("unique", False), "unique"),
        )
    if kind == "test_probability":
        _keys(spec, ("test", "op", "value"), ("from",))
        op = a["op"]
        if op not in _OPS:
            raise SpecError(f"test_probability: op must be one of {' '.join(_OPS)}, got {op!r}", where=spec.where)
        return Fact(
            **base,  # type: ignore[arg-type]
            steps=_steps(spec, a["test"], "test"),
            cell=_place(spec, a.get("from", "start"), "from", ("start",)),
            op=str(op),
            number=_exact(spec, a["value"]),
        )
    raise AssertionError(kind)  # every kind of KINDS is handled above


# ----------------------------------------------------------------- the MDP
@dataclass(frozen=True)
class ExactMDP:
    """Expected steps to the pellet with the cell visible, exactly (module docstring).

    ``q[cell][a]`` is ``E[T | cell, action a first, optimal after]`` (actions in
    :data:`~psrverify.pocman.DIRECTIONS` order); cells that cannot reach the
    pellet and the pellet itself have no entry.  ``iterations``: policy
    evaluations made.
    """

    q: Mapping[Cell, tuple[Fraction, ...]]
    values: Mapping[Cell, Fraction]
    iterations: int

    def optimal(self, cell: Cell) -> tuple[str, ...]:
        """Every optimal action at ``cell`` (all minimisers of Q), in N, E, S, W order."""
        q = self.q[cell]
        best = min(q)
        return tuple(a for a, v in zip(DIRECTIONS, q) if v == best)

    def optimal_at(self, belief: Mapping[Cell, Fraction]) -> tuple[tuple[str, ...], tuple[Fraction, ...]]:
        """The minimisers of ``Σ_s b(s) Q(s, a)`` and those sums."""
        sums = tuple(sum((p * self.q[c][i] for c, p in belief.items()), Fraction(0)) for i in range(len(DIRECTIONS)))
        best = min(sums)
        return tuple(a for a, v in zip(DIRECTIONS, sums) if v == best), sums


def _move_units(params: PocmanParams) -> tuple[int, int, int]:
    """``(success, slip, d)``: the move probabilities as integers over a common denominator d."""
    success = params.action_success
    slip = (1 - success) / 2
    d = math.lcm(success.denominator, slip.denominator)
    return int(success * d), int(slip * d), d


_PERPENDICULAR = {"N": ("E", "W"), "E": ("N", "S"), "S": ("E", "W"), "W": ("N", "S")}


def _moves(maze: Maze, units: tuple[int, int, int], cell: Cell, action: str) -> dict[Cell, int]:
    """Where ``action`` leads from ``cell``: next cell -> probability times ``units[2]``."""
    success, slip, _ = units
    out: dict[Cell, int] = {}
    for direction, p in ((action, success), (_PERPENDICULAR[action][0], slip), (_PERPENDICULAR[action][1], slip)):
        if p:
            nxt = maze.neighbour(cell, direction)
            out[nxt] = out.get(nxt, 0) + p
    return out


def _distances(maze: Maze) -> dict[Cell, int]:
    """Noise-free moves from each cell to the pellet (cells that cannot reach it are absent)."""
    dist = {maze.pellet: 0}
    queue = deque([maze.pellet])
    while queue:
        cell = queue.popleft()
        for d in DIRECTIONS:
            nxt = maze.neighbour(cell, d)
            if nxt not in dist:
                dist[nxt] = dist[cell] + 1
                queue.append(nxt)
    return dist


def solve_mdp(maze: Maze, params: PocmanParams) -> ExactMDP:
    """Exact policy iteration for the expected steps to the pellet (module docstring)."""
    if params.action_success == 0:
        raise SpecError("optimal actions need action_success > 0 (every move slips otherwise)")
    dist = _distances(maze)
    cells = [c for c in maze.cells if c in dist and c != maze.pellet]
    index = {c: i for i, c in enumerate(cells)}
    n = len(cells)
    # P[a][i][j] * d: from cell i by action a to cell j (moves into the pellet end the episode).
    units = _move_units(params)
    d = units[2]
    P = []
    for a in DIRECTIONS:
        rows = []
        for c in cells:
            row = [0] * n
            for nxt, p in _moves(maze, units, c, a).items():
                if nxt != maze.pellet:
                    row[index[nxt]] += p
            rows.append(row)
        P.append(rows)
    scale = Fraction(1, d)
    matrices = [linalg.ExactMatrix.from_fractions(rows, n).rep * linalg.rational(scale) for rows in P]
    ones = linalg.ExactMatrix.from_fractions([[1]] * n, 1).rep
    policy = [next(k for k, a in enumerate(DIRECTIONS) if dist.get(maze.neighbour(c, a), -1) == dist[c] - 1) for c in cells]
    iterations = 0
    while True:
        iterations += 1
        # (d I - d P_pi) V = d 1: an integer system.
        system = [[d * int(i == j) - P[policy[i]][i][j] for j in range(n)] for i in range(n)]
        values = linalg.ExactMatrix.from_fractions(system, n).solve(linalg.ExactMatrix(ones * linalg.rational(Fraction(d)))).rep
        columns = [linalg.ExactMatrix(m * values + ones).to_fractions() for m in matrices]
        q = [tuple(columns[k][i][0] for k in range(len(DIRECTIONS))) for i in range(n)]
        changed = False
        for i in range(n):
            best = min(q[i])
            if q[i][policy[i]] != best:
                policy[i] = q[i].index(best)
                changed = True
        if not changed:
            v = linalg.ExactMatrix(values).to_fractions()
            return ExactMDP(
                q={c: q[i] for i, c in enumerate(cells)},
                values={c: v[i][0] for i, c in enumerate(cells)},
                iterations=iterations,
            )


def rank_bounds(maze: Maze, params: PocmanParams, *, above: int | None = None) -> tuple[int, int]:
    """Exact bounds ``(low, high)`` on the linear PSR dimension of a maze, cheaply.

    ``high`` is the number of cells the agent can ever occupy (beliefs live on them; a cell
    reachable only through the pellet is never reached, as the pellet resets).  ``low``
    comes from closures modulo a prime p:
    the span of every reachable belief ``b M_h`` and that of every test outcome
    vector ``M_t 1`` (breadth-first, :class:`~psrverify.linalg.EchelonMod`); vectors
    independent modulo p are independent over Q, so each dimension found is at
    most the true one, and ``low`` is the rank modulo p of ``P(h t)`` over the
    chosen histories and tests: a submatrix of the system-dynamics matrix.  When
    both closures reach ``high``, ``low == high`` and the dimension is certified.

    ``above``: stop as soon as ``low`` exceeds it (a quick "more than ``above``").
    """
    p = linalg.SMALL_PRIMES[0]
    cells = maze.cells
    n = len(cells)
    index = {c: i for i, c in enumerate(cells)}
    pellet = index[maze.pellet]
    residue: dict[Fraction, int] = {}

    def mod(x: Fraction) -> int:
        if x not in residue:
            residue[x] = linalg.mod_p_vector([x], p)[0]
        return residue[x]

    starts = maze.starts
    start = np.zeros(n, dtype=np.int64)
    for c in starts:
        start[index[c]] = mod(Fraction(1, len(starts)))
    # P(reading | cell) = right^(agreeing bits) wrong^(other bits), as residues.
    k = params.n_readings
    bits = len(params.sensors)
    right, wrong = mod(params.sensor_accuracy), mod(1 - params.sensor_accuracy)
    power = [pow(right, bits - d, p) * pow(wrong, d, p) % p for d in range(bits + 1)]
    observe = np.zeros((n, 2 * k), dtype=np.int64)
    for i, c in enumerate(cells):
        truth = params.true_reading(maze, c)
        offset = k if i == pellet else 0
        for reading in range(k):
            observe[i, offset + reading] = power[bin(reading ^ truth).count("1")]
    units = _move_units(params)
    unit = mod(Fraction(1, units[2]))
    steps = []
    for a in DIRECTIONS:
        move = np.zeros((n, n), dtype=np.int64)
        for i, c in enumerate(cells):
            if i == pellet:
                move[i] = start
                continue
            for nxt, prob in _moves(maze, units, c, a).items():
                move[i, index[nxt]] = (move[i, index[nxt]] + prob * unit) % p
        for o in range(2 * k):
            steps.append(move * observe[:, o][None, :] % p)
    forward = np.stack(steps)  # [pairs, n, n]: row vector b -> b M
    backward = np.ascontiguousarray(forward.transpose(0, 2, 1))  # u -> M u, as rows

    def closure(seed: np.ndarray, mats: np.ndarray, limit: int) -> np.ndarray:
        basis = linalg.EchelonMod(n, p)
        frontier = seed[None, :]
        chosen = [frontier[0]] if basis.absorb(frontier) else []
        while frontier.shape[0] and basis.size < limit:
            block = np.einsum("kr,prs->kps", frontier, mats).reshape(-1, n) % p
            picked = basis.absorb(block)
            frontier = block[picked]
            chosen.extend(frontier)
        return np.array(chosen, dtype=np.int64).reshape(-1, n)

    high = len(_reachable(maze))
    if above is not None and above < high:
        beliefs = closure(start, forward, above + 1)
        outcomes = closure(np.ones(n, dtype=np.int64), backward, above + 1)
        block = beliefs @ outcomes.T % p
        low = len(linalg.EchelonMod(block.shape[1], p).absorb(block))
        if low > above:
            return low, high
    beliefs = closure(start, forward, n)
    outcomes = closure(np.ones(n, dtype=np.int64), backward, n)
    if beliefs.shape[0] == n and outcomes.shape[0] == n:
        return n, n
    block = beliefs @ outcomes.T % p
    return len(linalg.EchelonMod(block.shape[1], p).absorb(block)), high


def _reachable(maze: Maze) -> set[Cell]:
    """The cells the agent can ever occupy: moves from a start, never on past the pellet
    (from the pellet every action resets to the start)."""
    seen = set(maze.starts)
    todo = list(seen)
    while todo:
        cell = todo.pop()
        if cell == maze.pellet:
            continue
        for d in DIRECTIONS:
            nxt = maze.neighbour(cell, d)
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


# --------------------------------------------------------- one maze's facts
def noise_free_walks(
    steps: Steps,
    origins: Iterable[Cell],
    *,
    neighbour: Callable[[Cell, str], Cell],
    observation: Callable[[Cell], str],
    pellet: Cell | None,
    starts: Sequence[Cell],
) -> tuple[tuple[tuple[Cell, ...], ...], frozenset[Cell]]:
    """Every walk of ``steps`` from ``origins`` with every move as intended and every reading
    correct (from the pellet every action resets to each start cell), and every cell the
    walks arrived at or were refused at (what the result depends on besides the geometry)."""
    paths: list[tuple[Cell, ...]] = [(c,) for c in origins]
    touched: set[Cell] = set()
    for action, obs in steps:
        nxt_paths = []
        for path in paths:
            here = path[-1]
            for nxt in (starts if here == pellet else (neighbour(here, action),)):
                touched.add(nxt)
                if observation(nxt) == obs:
                    nxt_paths.append(path + (nxt,))
        paths = nxt_paths
    return tuple(paths), frozenset(touched)


def _cell_name(cell: Cell) -> str:
    return f"r{cell[0]}c{cell[1]}"


def _num(x: Fraction) -> str:
    return short(x) if x.denominator == 1 else f"{short(x)} ({float(x):.4g})"


class MazeFacts:
    """Everything facts about one maze task share, each computed once when first needed:
    the noise-free observations, the exact MDP, the POMDP and its discovery.

    ``probe`` is the cell of the spec's ``probe_state`` (None: no probe);
    ``strict``: a cell name missing from the maze is an error (True, for a spec)
    or makes the fact fail (False, for enumerated candidates).
    """

    def __init__(
        self,
        maze: Maze,
        params: PocmanParams,
        *,
        name: str = "task",
        probe: Cell | None = None,
        pomdp: POMDP | None = None,
        strict: bool = True,
    ) -> None:
        self.maze = maze
        self.params = params
        self.name = name
        self.probe = probe
        self.strict = strict
        if pomdp is not None:
            self.__dict__["pomdp"] = pomdp

    @cached_property
    def observation(self) -> dict[Cell, str]:
        """The noise-free observation shown on arriving in each cell."""
        p = self.params
        return {
            c: observation_label(p.true_reading(self.maze, c), p.pellet_reward if c == self.maze.pellet else p.step_reward)
            for c in self.maze.cells
        }

    @cached_property
    def mdp(self) -> ExactMDP:
        return solve_mdp(self.maze, self.params)

    @cached_property
    def pomdp(self) -> POMDP:
        return build_pomdp(self.maze, self.params, name=self.name)

    @cached_property
    def rank(self) -> int:
        from psrverify.psr.discovery.closure import discover

        return discover(self.pomdp).rank

    def dimension_is(self, wanted: int) -> tuple[bool, str]:
        """Whether the PSR dimension is ``wanted``: decided by :func:`rank_bounds` when they
        settle it, else by exact complete discovery."""
        if "rank" not in self.__dict__:
            low, high = rank_bounds(self.maze, self.params, above=wanted)
            if low == high or not low <= wanted <= high:
                if low == high:
                    return low == wanted, f"PSR dimension {low} (certified: modulo a prime, beliefs and tests span all {high} reachable cells)"
                return False, f"PSR dimension in [{low}, {high}] (modular rank of P(h t), reachable cells), not {wanted}"
        return self.rank == wanted, f"PSR dimension {self.rank} (exact complete discovery)"

    @cached_property
    def distances(self) -> dict[Cell, int]:
        return _distances(self.maze)

    def shortest_path(self) -> int | None:
        found = [self.distances[s] for s in self.maze.starts if s in self.distances]
        return min(found) if found else None

    def walk(self, steps: Steps, cells: Iterable[Cell]) -> tuple[tuple[Cell, ...], ...]:
        """Every noise-free walk of ``steps`` from ``cells``: the visited cells, start included."""
        maze = self.maze
        return noise_free_walks(
            steps, cells, neighbour=maze.neighbour, observation=self.observation.__getitem__,
            pellet=maze.pellet, starts=maze.starts,
        )[0]

    def cell(self, name: str, fact: Fact) -> Cell | None:
        names = self.maze.state_names
        if name in names:
            return self.maze.cells[names.index(name)]
        if self.strict:
            raise SpecError(
                f"{fact.kind}: task {self.name!r} has no free cell {name!r}" + did_you_mean(name, names),
                where=fact.where,
            )
        return None

    def start_belief(self) -> dict[Cell, Fraction]:
        starts = self.maze.starts
        return {c: Fraction(1, len(starts)) for c in starts}

    def optimal_description(self, cell: Cell) -> str:
        q = self.mdp.q[cell]
        return ", ".join(f"{a} {_num(v)}" for a, v in zip(DIRECTIONS, q))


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
        return False, f"{_cell_name(cell)} is the pellet: every action resets"
    if cell not in ctx.mdp.q:
        return False, f"{_cell_name(cell)} cannot reach the pellet"
    best = ctx.mdp.optimal(cell)
    holds = action in best and (len(best) == 1 or not unique)
    ties = f" (tie: {', '.join(best)})" if len(best) > 1 else ""
    return holds, f"optimal at {_cell_name(cell)}: {'/'.join(best)}{ties}; expected steps {ctx.optimal_description(cell)}"


def check_fact(fact: Fact, ctx: MazeFacts, target: MazeFacts | None = None) -> tuple[bool, str]:
    """Whether ``fact`` holds for the task of ``ctx`` and why (``target``: for cross facts)."""
    maze, params, kind = ctx.maze, ctx.params, fact.kind
    if kind == "free_cells":
        n = len(maze.cells)
        return n == fact.integer, f"{n} free cells"
    if kind == "sensors":
        return params.sensors == fact.sensors, f"senses {', '.join(params.sensors)}"
    if kind == "psr_dimension":
        return ctx.dimension_is(fact.integer)
    if kind in ("shortest_path", "best_return"):
        moves = ctx.shortest_path()
        if moves is None:
            return False, "the pellet is unreachable"
        best = params.pellet_reward + (moves - 1) * params.step_reward
        text = f"shortest path {moves} moves, best noise-free return {best:+d}"
        return (moves == fact.integer) if kind == "shortest_path" else (best == fact.number), text
    if kind == "optimal_action":
        if fact.cell == "start":
            if len(maze.starts) == 1:
                return _optimal_verdict(ctx, maze.starts[0], fact.action, fact.unique)
            tied, sums = ctx.mdp.optimal_at(ctx.start_belief())
            holds = fact.action in tied and (len(tied) == 1 or not fact.unique)
            return holds, f"optimal at the start belief: {'/'.join(tied)}; expected steps " + ", ".join(
                f"{a} {_num(v)}" for a, v in zip(DIRECTIONS, sums)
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
        cell = ctx.cell(fact.cell, fact)
        if cell is None:
            return False, f"no free cell {fact.cell}"
        return _optimal_verdict(ctx, cell, fact.action, fact.unique)
    if kind == "noise_free_walk":
        _validate_steps(fact, ctx)
        if fact.cell == "start":
            origins: tuple[Cell, ...] = maze.starts
        elif fact.cell == "some":
            origins = maze.cells
        else:
            found = ctx.cell(fact.cell, fact)
            if found is None:
                return False, f"no free cell {fact.cell}"
            origins = (found,)
        walks = ctx.walk(fact.steps, origins)
        if not walks:
            where = {"start": "the start", "some": "any cell"}.get(fact.cell, fact.cell)
            return False, f"no noise-free walk from {where}"
        return True, "; ".join(" -> ".join(map(_cell_name, w)) for w in walks[:4]) + (" ..." if len(walks) > 4 else "")
    if kind == "offset_leads_to":
        _validate_steps(fact, ctx)
        walks = ctx.walk(fact.steps, maze.starts)
        if not walks:
            return False, f"{format_paper(fact.steps)} is no noise-free walk from the start"
        ends = tuple(sorted({w[-1] for w in walks}))
        parts = [f"leads to {', '.join(map(_cell_name, ends))}"]
        holds = True
        if fact.state:
            cell = ctx.cell(fact.state, fact)
            holds = holds and ends == (cell,)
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
    if kind == "test_probability":
        _validate_steps(fact, ctx)
        pomdp = ctx.pomdp
        test = pomdp.encode(fact.steps, where=fact.where)
        if fact.cell == "start":
            belief = pomdp.start
        else:
            cell = ctx.cell(fact.cell, fact)
            if cell is None:
                return False, f"no free cell {fact.cell}"
            belief = tuple(Fraction(int(c == cell)) for c in maze.cells)
        p = sum(pomdp.advance(belief, test), Fraction(0))
        v = fact.number
        holds = {"<": p < v, "<=": p <= v, "=": p == v, ">=": p >= v, ">": p > v}[fact.op]
        return holds, f"P = {_num(p)} from {fact.cell}"
    raise AssertionError(kind)


def target_start_key(target: MazeFacts) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """All ``resembles: target_start`` looks at in the target: the noise-free readings of its
    start cells and its optimal actions at the start."""
    tmaze = target.maze
    readings = tuple(sorted({target.params.true_reading(tmaze, s) for s in tmaze.starts}))
    if len(tmaze.starts) == 1:
        best = target.mdp.optimal(tmaze.starts[0])
    else:
        best = target.mdp.optimal_at(target.start_belief())[0]
    return readings, best


def _resembles(ctx: MazeFacts, ends: Sequence[Cell], target: MazeFacts) -> tuple[bool, str]:
    """Same noise-free reading as the target's start cell(s); every optimal action at the
    reached cell optimal at the target's start."""
    readings, t_best = target_start_key(target)
    t_readings = set(readings)
    holds = True
    for end in ends:
        if end == ctx.maze.pellet or end not in ctx.mdp.q:
            return False, f"{_cell_name(end)} has no optimal action"
        reading = ctx.params.true_reading(ctx.maze, end)
        best = ctx.mdp.optimal(end)
        holds = holds and t_readings == {reading} and set(best) <= set(t_best)
    shown = "/".join(str(r) for r in readings)
    return holds, f"target start: reading {shown}, optimal {'/'.join(t_best)}"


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
