"""Pocman mazes (paper sec. 5): an ASCII maze and sensor/slip/reward parameters -> exact POMDP.

A maze is written in ASCII, one line per row::

    S..#
    .##.
    ...P

``#`` is a wall, ``.`` a free cell, ``S`` a start cell (the start belief is
uniform over the ``S`` cells), ``P`` the one pellet cell.  Rows must all be
equally long (trailing spaces are ignored).  The border is *implied*:
everything outside the rectangle is a wall, so a ``#`` frame may be written
but is never needed.  Rows and columns are counted from 1, as an editor
does, and a cell's state is named ``r<row>c<column>`` after its place in
the text as written.

Dynamics (DESIGN.md "Model conventions"):

* actions ``N, E, S, W`` in that order; an action moves as intended with
  probability ``action_success`` (9/10) and slips to each perpendicular
  direction with probability ``(1 - action_success) / 2`` (1/20 each); a move
  into a wall (also a slipped one) leaves the agent in place;
* the agent cannot see its cell; each listed sensor reports wall/no-wall in
  its direction, correct with probability ``sensor_accuracy`` (19/20),
  independently.  The *reading* is the integer whose binary digits are the
  sensors in the order listed, first sensor = most significant bit, bit 1 =
  no wall: with sensors ``N, W``, ``2`` (binary 10) means no wall to the
  north and a wall to the west;
* rewards are folded into observations (paper sec. 3.1): the observation
  after a step is ``observation_label(reading, reward)``, e.g. ``"2-1"``; the
  reading is a noisy reading of the *next* cell and the reward is
  ``pellet_reward`` (+10) when the next cell is the pellet, else
  ``step_reward`` (-1);
* a PSR needs a process that goes on, so from the pellet cell every action
  resets the agent to the start belief, with the ordinary observation of the
  new cell and ``step_reward``.

Observations are every reading with the step reward, then every reading
with the pellet reward, readings ascending: for two sensors
``0-1 1-1 2-1 3-1 0+10 1+10 2+10 3+10``.

>>> picture = Maze.parse("S..#\\n.##.\\n...P")     # the maze above: 9 free cells
>>> picture.height, picture.width, len(picture.cells), picture.starts, picture.pellet
(3, 4, 9, ((1, 1),), (3, 4))
>>> maze = Maze.parse("S.P")
>>> model = build_pomdp(maze, PocmanParams(sensors=("W", "E")), name="corridor")
>>> model.states, model.observations[:4]
(('r1c1', 'r1c2', 'r1c3'), ('0-1', '1-1', '2-1', '3-1'))
>>> model.transition[1][0]   # East from r1c1: 9/10 east, slips N and S bump
(Fraction(1, 10), Fraction(9, 10), Fraction(0, 1))
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

from psrverify import limits
from psrverify.errors import SpecError, did_you_mean
from psrverify.validation import is_exact, is_integer
from psrverify.notation import observation_label
from psrverify.numeric import to_float
from psrverify.pomdp import POMDP, Pairs, SparseRows

__all__ = [
    "DIRECTIONS",
    "WALL",
    "FREE",
    "START",
    "PELLET",
    "Cell",
    "Maze",
    "PocmanParams",
    "build_pomdp",
    "render",
    "observation_rewards",
]

#: The actions, in the order every Pocman POMDP lists them.
DIRECTIONS = ("N", "E", "S", "W")
WALL, FREE, START, PELLET = "#", ".", "S", "P"
_CHARACTERS = (WALL, FREE, START, PELLET)
_DELTA = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}
_PERPENDICULAR = {"N": ("E", "W"), "E": ("N", "S"), "S": ("E", "W"), "W": ("N", "S")}

#: A cell as (row, column), both counted from 1.
Cell = tuple[int, int]


def _cell_name(cell: Cell) -> str:
    return f"r{cell[0]}c{cell[1]}"


def _problem(rows: tuple[str, ...]) -> tuple[int, str] | None:
    """The first thing wrong with a maze, as (row counted from 1, or 0 for the whole maze, message)."""
    if not rows:
        return 0, "the maze is empty: write one line per row with '#', '.', 'S' and 'P'"
    for r, row in enumerate(rows, 1):
        for c, char in enumerate(row, 1):
            if char not in _CHARACTERS:
                return r, (
                    f"row {r}, column {c}: unknown character {char!r} in the maze "
                    "(use '#' wall, '.' free, 'S' start, 'P' pellet)"
                )
    width = len(rows[0])
    for r, row in enumerate(rows, 1):
        if len(row) != width:
            return r, (
                f"row {r} has {len(row)} columns but row 1 has {width}: the maze must be "
                "rectangular (pad with '#')"
            )
    pellets = [(r, c) for r, row in enumerate(rows, 1) for c, ch in enumerate(row, 1) if ch == PELLET]
    if not pellets:
        return 0, "the maze has no pellet cell 'P' (it needs exactly one)"
    if len(pellets) > 1:
        where = ", ".join(f"row {r} column {c}" for r, c in pellets)
        return pellets[1][0], f"the maze has {len(pellets)} pellet cells 'P' ({where}); it needs exactly one"
    starts = [(r, c) for r, row in enumerate(rows, 1) for c, ch in enumerate(row, 1) if ch == START]
    if not starts:
        return 0, "the maze has no start cell 'S' (it needs at least one)"
    reachable = _reachable(rows, starts)
    for start in starts:
        if pellets[0] not in reachable[start]:
            return start[0], (
                f"pellet unreachable: no path of free cells leads from the start cell "
                f"{_cell_name(start)} (row {start[0]}, column {start[1]}) to the pellet "
                f"{_cell_name(pellets[0])}"
            )
    return None


def _free(rows: tuple[str, ...], cell: Cell) -> bool:
    r, c = cell
    return 1 <= r <= len(rows) and 1 <= c <= len(rows[r - 1]) and rows[r - 1][c - 1] != WALL


def _reachable(rows: tuple[str, ...], starts: list[Cell]) -> dict[Cell, set[Cell]]:
    out: dict[Cell, set[Cell]] = {}
    for start in starts:
        seen = {start}
        queue = deque([start])
        while queue:
            r, c = queue.popleft()
            for dr, dc in _DELTA.values():
                nxt = (r + dr, c + dc)
                if nxt not in seen and _free(rows, nxt):
                    seen.add(nxt)
                    queue.append(nxt)
        out[start] = seen
    return out


@dataclass(frozen=True)
class Maze:
    """A Pocman maze, valid once built: rectangular, one pellet, at least one start,
    the pellet reachable from every start.

    ``rows`` are the lines of the ASCII picture; use :meth:`parse` for text.
    """

    rows: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(self.rows))
        problem = _problem(self.rows)
        if problem is not None:
            raise SpecError(problem[1])

    @classmethod
    def parse(cls, text: str, *, locate: Callable[[int], str] | None = None) -> Maze:
        """A maze from its ASCII picture; leading/trailing blank lines and trailing spaces are dropped.

        ``locate(row)`` names the place of a problem for the error's ``where``
        (``row`` counted from 1 in ``text``; 0 means the maze as a whole), so a
        spec can point at the file line of the offending row.
        """
        lines = text.split("\n")
        first = 0
        while first < len(lines) and not lines[first].strip():
            first += 1
        last = len(lines)
        while last > first and not lines[last - 1].strip():
            last -= 1
        rows = tuple(line.rstrip() for line in lines[first:last])
        problem = _problem(rows)
        if problem is not None:
            row, what = problem
            where = locate(row + first if row else 0) if locate else None
            raise SpecError(what, where=where)
        return cls(rows)

    # ------------------------------------------------------------ geometry
    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    def is_free(self, cell: Cell) -> bool:
        """Whether ``cell`` is inside the maze and not a wall (outside is wall)."""
        return _free(self.rows, cell)

    @cached_property
    def cells(self) -> tuple[Cell, ...]:
        """The free cells in reading order (row-major): these are the POMDP's states."""
        return tuple(
            (r, c)
            for r, row in enumerate(self.rows, 1)
            for c, ch in enumerate(row, 1)
            if ch != WALL
        )

    @cached_property
    def starts(self) -> tuple[Cell, ...]:
        return tuple(cell for cell in self.cells if self.rows[cell[0] - 1][cell[1] - 1] == START)

    @cached_property
    def pellet(self) -> Cell:
        return next(cell for cell in self.cells if self.rows[cell[0] - 1][cell[1] - 1] == PELLET)

    @cached_property
    def state_names(self) -> tuple[str, ...]:
        """``r<row>c<column>`` for each free cell, in :attr:`cells` order."""
        return tuple(_cell_name(cell) for cell in self.cells)

    @cached_property
    def state_labels(self) -> tuple[str, ...]:
        """The numbers 1..n of the free cells in reading order, for figures."""
        return tuple(str(i) for i in range(1, len(self.cells) + 1))

    def cell_of(self, state: str) -> Cell:
        """The cell of a state name such as ``'r2c3'``."""
        names = self.state_names
        if state not in names:
            raise SpecError(f"no free cell {state!r} in the maze" + did_you_mean(state, names))
        return self.cells[names.index(state)]

    def neighbour(self, cell: Cell, direction: str) -> Cell:
        """Where a move from ``cell`` towards ``direction`` ends: the next cell, or ``cell`` at a wall."""
        dr, dc = _DELTA[direction]
        nxt = (cell[0] + dr, cell[1] + dc)
        return nxt if self.is_free(nxt) else cell

    def open_towards(self, cell: Cell, direction: str) -> bool:
        """Whether there is no wall next to ``cell`` in ``direction``."""
        dr, dc = _DELTA[direction]
        return self.is_free((cell[0] + dr, cell[1] + dc))


def _exact(value: object, name: str) -> Fraction:
    if not is_exact(value):
        raise SpecError(
            f"{name} must be an exact number (int or Fraction, e.g. Fraction('0.95')), "
            f"got {value!r} of type {type(value).__name__}"
        )
    value = Fraction(value)
    if not 0 <= value <= 1:
        raise SpecError(f"{name} must be a probability in [0, 1], got {value}")
    return value


@dataclass(frozen=True)
class PocmanParams:
    """Sensor, slip and reward parameters of a Pocman maze (paper sec. 5).

    Attributes:
        sensors: the directions sensed, from ``N, E, S, W``, in reading-bit order
            (first = most significant bit).
        sensor_accuracy: probability that one sensor reads correctly (paper: 0.95).
        action_success: probability that a move goes as intended (paper: 0.9); it
            slips to each perpendicular direction with half the rest.
        step_reward: reward of every ordinary step (paper: -1).
        pellet_reward: reward of the step that reaches the pellet (paper: +10).
    """

    sensors: tuple[str, ...]
    sensor_accuracy: Fraction = Fraction(19, 20)
    action_success: Fraction = Fraction(9, 10)
    step_reward: int = -1
    pellet_reward: int = 10

    def __post_init__(self) -> None:
        if isinstance(self.sensors, str) or not isinstance(self.sensors, (tuple, list)):
            raise SpecError(f"sensors must be a sequence of directions such as ('N', 'W'), got {self.sensors!r}")
        sensors = tuple(self.sensors)
        if not 1 <= len(sensors) <= 4:
            raise SpecError(f"sensors must list 1 to 4 of N, E, S, W, got {len(sensors)}")
        for s in sensors:
            if s not in DIRECTIONS:
                raise SpecError(
                    f"unknown sensor direction {s!r} (use N, E, S or W)" + did_you_mean(str(s), DIRECTIONS)
                )
        if len(set(sensors)) != len(sensors):
            raise SpecError(f"sensors {', '.join(sensors)} name a direction twice")
        object.__setattr__(self, "sensors", sensors)
        object.__setattr__(self, "sensor_accuracy", _exact(self.sensor_accuracy, "sensor_accuracy"))
        object.__setattr__(self, "action_success", _exact(self.action_success, "action_success"))
        for name in ("step_reward", "pellet_reward"):
            value = getattr(self, name)
            if not is_integer(value):
                raise SpecError(f"{name} must be an integer (it becomes part of observation names), got {value!r}")
        if self.step_reward == self.pellet_reward:
            raise SpecError(
                f"step_reward and pellet_reward are both {self.step_reward}: the observations "
                "could not tell the pellet apart"
            )

    @property
    def n_readings(self) -> int:
        return 1 << len(self.sensors)

    @property
    def observations(self) -> tuple[str, ...]:
        """Every reading with the step reward, then every reading with the pellet reward."""
        return tuple(
            observation_label(reading, reward)
            for reward in (self.step_reward, self.pellet_reward)
            for reading in range(self.n_readings)
        )

    def true_reading(self, maze: Maze, cell: Cell) -> int:
        """The noise-free reading of ``cell``: bit i (from the top) is 1 when sensor i sees no wall."""
        reading = 0
        for direction in self.sensors:
            reading = (reading << 1) | int(maze.open_towards(cell, direction))
        return reading

    def reading_distribution(self, maze: Maze, cell: Cell) -> tuple[Fraction, ...]:
        """P(reading | cell) for every reading, each sensor independently right w.p. accuracy."""
        k = len(self.sensors)
        truth = self.true_reading(maze, cell)
        right, wrong = self.sensor_accuracy, 1 - self.sensor_accuracy
        out = []
        for reading in range(self.n_readings):
            p = Fraction(1)
            for bit in range(k):
                p *= right if (reading >> bit) & 1 == (truth >> bit) & 1 else wrong
            out.append(p)
        return tuple(out)


def build_pomdp(maze: Maze, params: PocmanParams, *, name: str, origin: str = "") -> POMDP:
    """The exact POMDP of a Pocman maze (module docstring: dynamics and observation order)."""
    cells = maze.cells
    n = len(cells)
    n_a, n_o = len(DIRECTIONS), len(params.observations)
    limits.require(
        "max_entries",
        n_a * n * n + n_a * n * n_o,
        f"the POMDP of the maze {name!r} ({n} free cells: {n_a * n * n + n_a * n * n_o} exact entries)",
    )
    index = {cell: i for i, cell in enumerate(cells)}
    pellet = index[maze.pellet]
    start = [Fraction(0)] * n
    for cell in maze.starts:
        start[index[cell]] = Fraction(1, len(maze.starts))
    slip = (1 - params.action_success) / 2

    start_pairs = tuple((i, p) for i, p in enumerate(start) if p)
    transition = []
    for action in DIRECTIONS:
        matrix: list[Pairs] = []
        for s, cell in enumerate(cells):
            if s == pellet:
                matrix.append(start_pairs)
                continue
            row: dict[int, Fraction] = {}
            moves = ((action, params.action_success),) + tuple((d, slip) for d in _PERPENDICULAR[action])
            for direction, p in moves:
                if p:
                    j = index[maze.neighbour(cell, direction)]
                    row[j] = row.get(j, Fraction(0)) + p
            matrix.append(tuple(sorted(row.items())))
        transition.append(SparseRows(matrix, n))

    k = params.n_readings
    rows: list[Pairs] = []
    for s, cell in enumerate(cells):
        offset = k if s == pellet else 0
        rows.append(tuple((offset + r, p) for r, p in enumerate(params.reading_distribution(maze, cell)) if p))
    observation = SparseRows(rows, 2 * k)

    return POMDP(
        name=name,
        states=maze.state_names,
        actions=DIRECTIONS,
        observations=params.observations,
        transition=tuple(transition),
        observation=tuple(observation for _ in DIRECTIONS),
        start=tuple(start),
        origin=origin or "pocman maze",
        state_labels=maze.state_labels,
    )


def render(maze: Maze, labels: Mapping[str, str] | None = None) -> str:
    """An ASCII picture of the maze with the implied border drawn.

    Each free cell shows its label (by default its number 1..n from
    :attr:`Maze.state_labels`) followed by ``S`` for a start or ``P`` for the
    pellet; ``labels`` maps state names to other texts (an action, a value).
    """
    names = maze.state_names
    if labels is None:
        labels = dict(zip(names, maze.state_labels))
    else:
        for key in labels:
            if key not in names:
                raise SpecError(f"render: no free cell {key!r} in the maze" + did_you_mean(key, names))
    texts = {}
    for cell, state in zip(maze.cells, names):
        mark = maze.rows[cell[0] - 1][cell[1] - 1]
        texts[cell] = labels.get(state, "") + (mark if mark in (START, PELLET) else "")
    width = max(2, max(len(t) for t in texts.values()))
    lines = []
    for r in range(0, maze.height + 2):
        parts = []
        for c in range(0, maze.width + 2):
            parts.append(texts[(r, c)].rjust(width) if (r, c) in texts else WALL * width)
        lines.append(" ".join(parts))
    return "\n".join(lines) + "\n"



def observation_rewards(params: PocmanParams) -> tuple[tuple[float, ...], tuple[bool, ...]]:
    """The reward folded into each observation of a Pocman POMDP, and whether it ends an episode.

    In :attr:`PocmanParams.observations` order: every reading with ``step_reward``
    (not terminal), then every reading with ``pellet_reward`` (terminal: the pellet).
    Rewards too large for a float raise :class:`~psrverify.errors.NumericalError`.

    >>> observation_rewards(PocmanParams(sensors=("N",)))
    ((-1.0, -1.0, 10.0, 10.0), (False, False, True, True))
    """
    k = params.n_readings
    step = to_float(params.step_reward, what="step_reward")
    pellet = to_float(params.pellet_reward, what="pellet_reward")
    return (step,) * k + (pellet,) * k, (False,) * k + (True,) * k
