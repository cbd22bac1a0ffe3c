"""The exact maze MDP: with the cell visible, Pocman is a stochastic shortest-path problem.

Every step costs 1 until the pellet is reached (the episode's undiscounted return is
``pellet_reward + step_reward (T - 1)`` for ``T`` steps, so maximising the expected return
is minimising ``E[T]``; the reset after the pellet plays no part).  ``E[T]`` is solved
exactly by policy iteration: start from the noise-free shortest-path policy (proper when
``action_success > 0``), evaluate it with an exact rational solve
(:meth:`psrverify.linalg.ExactMatrix.solve`), improve greedily (keeping the current action among ties),
until stable.  ``Q(s, a) = 1 + Σ_{s'} P(s' | s, a) E[T | s']`` is then exact, and the
optimal actions of a cell are *all* minimisers.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

from psrverify import linalg
from psrverify.errors import SpecError
from psrverify.pocman.dynamics import PocmanParams, arrivals, move_units
from psrverify.pocman.maze import DIRECTIONS, Cell, Maze

__all__ = ["ExactMDP", "solve_mdp", "pellet_distances"]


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


def pellet_distances(maze: Maze) -> dict[Cell, int]:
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
    dist = pellet_distances(maze)
    cells = [c for c in maze.cells if c in dist and c != maze.pellet]
    index = {c: i for i, c in enumerate(cells)}
    n = len(cells)
    # P[a][i][j] * d: from cell i by action a to cell j (moves into the pellet end the episode).
    success, slip, d = move_units(params)
    P = []
    for a in DIRECTIONS:
        rows = []
        for c in cells:
            row = [0] * n
            for nxt, p in arrivals(maze, c, a, success, slip).items():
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
