"""Every maze shape of a bounding box: connected sets of free cells, drawn as maze rows."""

from __future__ import annotations

from collections.abc import Callable, Sequence, Set

from psrverify.pocman.maze import FREE, PELLET, START, WALL, Cell, towards

__all__ = ["connected_shapes", "maze_rows", "shape_neighbour"]


def connected_shapes(box: tuple[int, int]) -> tuple[tuple[Cell, ...], ...]:
    """Every connected set of cells of a ``rows x cols`` box, up to translation (the set touches
    row 1 and column 1), cells counted from 1, each set sorted, the sets in a fixed order."""
    rows, cols = box
    cells = [(r, c) for r in range(1, rows + 1) for c in range(1, cols + 1)]
    order = {cell: i for i, cell in enumerate(cells)}

    def neighbours(cell: Cell) -> list[Cell]:
        r, c = cell
        return [n for n in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)) if n in order]

    found: list[tuple[Cell, ...]] = []
    # Connected sets whose first cell in reading order is ``root``, each grown once
    # (Redelmeier: extend by an untried neighbour, never revisit excluded ones).
    for root in cells:
        if root[0] != 1:
            break

        def grow(current: list[Cell], untried: list[Cell], excluded: set[Cell]) -> None:
            while untried:
                cell = untried.pop()
                new = [
                    n
                    for n in neighbours(cell)
                    if order[n] > order[root] and n not in excluded and n not in current and n not in untried
                ]
                excluded_here = excluded | set(new)
                current.append(cell)
                found.append(tuple(sorted(current)))
                grow(current, untried + new, excluded_here)
                current.pop()
                excluded = excluded | {cell}

        grow([], [root], {root})
    return tuple(s for s in found if min(c for _, c in s) == 1)


def maze_rows(shape: Sequence[Cell], start: Cell, pellet: Cell) -> tuple[str, ...]:
    """The rows of a maze in its bounding box (pocman syntax)."""
    height = max(r for r, _ in shape)
    width = max(c for _, c in shape)
    free = set(shape)
    out = []
    for r in range(1, height + 1):
        line = []
        for c in range(1, width + 1):
            cell = (r, c)
            line.append(START if cell == start else PELLET if cell == pellet else FREE if cell in free else WALL)
        out.append("".join(line))
    return tuple(out)


def shape_neighbour(free: Set[Cell]) -> Callable[[Cell, str], Cell]:
    """:meth:`~psrverify.pocman.Maze.neighbour` of the maze whose free cells are ``free``."""

    def neighbour(cell: Cell, action: str) -> Cell:
        nxt = towards(cell, action)
        return nxt if nxt in free else cell

    return neighbour
