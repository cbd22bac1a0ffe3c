"""The Pocman grid: an ASCII maze, its free cells and their names (:mod:`psrverify.pocman`)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

from psrverify.errors import SpecError, did_you_mean

__all__ = [
    "DIRECTIONS",
    "WALL",
    "FREE",
    "START",
    "PELLET",
    "Cell",
    "Maze",
    "cell_name",
    "is_cell_name",
    "towards",
    "render",
]

#: The actions, in the order every Pocman POMDP lists them.
DIRECTIONS = ("N", "E", "S", "W")
WALL, FREE, START, PELLET = "#", ".", "S", "P"
_CHARACTERS = (WALL, FREE, START, PELLET)
_DELTA = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}

#: A cell as (row, column), both counted from 1.
Cell = tuple[int, int]


def cell_name(cell: Cell) -> str:
    """The state name of a cell: ``r<row>c<column>``."""
    return f"r{cell[0]}c{cell[1]}"


def is_cell_name(text: str) -> bool:
    """Whether ``text`` has the form of a cell name (``r3c1``), whatever the maze."""
    if not text.startswith("r") or "c" not in text:
        return False
    r, _, c = text[1:].partition("c")
    return r.isdigit() and c.isdigit()


def towards(cell: Cell, direction: str) -> Cell:
    """The cell next to ``cell`` in ``direction`` (wall or not)."""
    dr, dc = _DELTA[direction]
    return (cell[0] + dr, cell[1] + dc)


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
                f"{cell_name(start)} (row {start[0]}, column {start[1]}) to the pellet "
                f"{cell_name(pellets[0])}"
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
            here = queue.popleft()
            for direction in DIRECTIONS:
                nxt = towards(here, direction)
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
        return tuple(cell_name(cell) for cell in self.cells)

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
        nxt = towards(cell, direction)
        return nxt if self.is_free(nxt) else cell

    def open_towards(self, cell: Cell, direction: str) -> bool:
        """Whether there is no wall next to ``cell`` in ``direction``."""
        return self.is_free(towards(cell, direction))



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

