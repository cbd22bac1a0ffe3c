"""The return screen: a cheap, stated proxy for "Algorithm 3 converges to the Q-learning return",
judged on *every* design (issue 18, Deliver 4).

The proxy is the screen's transfer (the exhaustive optimum offsets and the perfect QMDP
source policy, :mod:`~psrverify.experiments.designs.screening`) run on the target's cells
instead of its beliefs: at each free cell ``c`` of the target, with the point belief on ``c``,
Algorithm 3 picks the most similar source and that source's action, which makes a
memoryless policy ``π(c)`` of the target's cell MDP (the maze with the cell visible: the
slip model, an episode ends on entering the pellet).  Two numbers per design:

* **holds** (exact, combinatorial): ``π`` is an optimal policy of the cell MDP from the
  start, i.e. at every cell ``π`` can reach from the start before the pellet, ``π(c)`` is
  one of the cell's exact optimal actions (:func:`~psrverify.pocman.mdp.solve_mdp`).  With
  every action's cost positive this is exactly "``π``'s expected return from the start equals
  the optimum": a suboptimal action at a reachable cell costs expected steps.
* **return**: ``π``'s expected return from the start over the episode horizon (float
  dynamic programming), next to the optimal policy's.

The proxy sees the cell, which the real transfer does not: it is an optimistic screen of the
decisions, and its agreement with the confirmed return claim is measured on the confirmed
sample (:meth:`~psrverify.experiments.designs.DesignSweep.summary_rows`, ``agree`` of
``compared``), never assumed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from psrverify.pocman import DIRECTIONS, Maze, PocmanParams
from psrverify.pocman.dynamics import arrivals
from psrverify.pocman.maze import cell_name
from psrverify.pocman.mdp import ExactMDP

__all__ = ["CLAIM_RETURN", "CellMDP", "cell_mdp", "return_grid", "optimal_return", "return_text"]

#: The return claim's name in the claims table (and so in confirmation): the screen judges the
#: same claim by the proxy.
CLAIM_RETURN = "validating-test transfer converges to the Q-learning return"


@dataclass(frozen=True, eq=False)
class CellMDP:
    """A target maze with the cell visible, as the return screen needs it.

    ``cells``: the free cells that are not the pellet (names), in the maze's order;
    ``moves[a, c, c']``: P(c' | c, a) over those cells (the pellet's share is
    ``pellet[a, c]``); ``start``: the start distribution; ``optimal[c]``: mask of the exact
    optimal actions (all False where the pellet is unreachable); ``step``/``reward``: the step
    and pellet rewards; ``horizon``: the episode's steps."""

    cells: tuple[str, ...]
    moves: np.ndarray
    pellet: np.ndarray
    start: np.ndarray
    optimal: np.ndarray
    step: float
    reward: float
    horizon: int

    @cached_property
    def optimum(self) -> float:
        """The expected return from the start of the first exact optimal action at every cell
        (computed once: every listed design of a target quotes it)."""
        best = np.argmax(self.optimal, axis=1)[None, :]
        return float(_policy_return(self, best)[0])


def cell_mdp(maze: Maze, params: PocmanParams, mdp: ExactMDP, horizon: int) -> CellMDP:
    """The :class:`CellMDP` of ``maze`` (exact MDP ``mdp``), episodes of ``horizon`` steps."""
    free = [c for c in maze.cells if c != maze.pellet]
    index = {c: i for i, c in enumerate(free)}
    n, a = len(free), len(DIRECTIONS)
    success, slip = params.action_success, (1 - params.action_success) / 2
    moves = np.zeros((a, n, n))
    pellet = np.zeros((a, n))
    for i, cell in enumerate(free):
        for k, action in enumerate(DIRECTIONS):
            for nxt, p in arrivals(maze, cell, action, success, slip).items():
                if nxt == maze.pellet:
                    pellet[k, i] += float(p)
                else:
                    moves[k, i, index[nxt]] += float(p)
    start = np.zeros(n)
    for c in maze.starts:
        start[index[c]] += 1.0 / len(maze.starts)
    optimal = np.zeros((n, a), dtype=bool)
    for i, cell in enumerate(free):
        if cell in mdp.q:
            optimal[i] = [d in mdp.optimal(cell) for d in DIRECTIONS]
    return CellMDP(
        cells=tuple(cell_name(c) for c in free),
        moves=moves,
        pellet=pellet,
        start=start,
        optimal=optimal,
        step=float(params.step_reward),
        reward=float(params.pellet_reward),
        horizon=horizon,
    )


def _policy_return(mdp: CellMDP, policy: np.ndarray) -> np.ndarray:
    """Expected return from the start of each memoryless policy (rows of ``policy`` [D, C],
    action indices) over the horizon: ``V_t(c) = Σ_c' P(c'|c,π(c)) (step + V_{t-1}(c'))
    + P(pellet|c,π(c)) reward``."""
    d, n = policy.shape
    rows = np.arange(n)
    moves = mdp.moves[policy, rows[None, :], :]  # [D, C, C]
    to_pellet = mdp.pellet[policy, rows[None, :]]  # [D, C]
    value = np.zeros((d, n))
    stay = moves.sum(axis=2)
    for _ in range(mdp.horizon):
        value = np.einsum("dij,dj->di", moves, value) + stay * mdp.step + to_pellet * mdp.reward
    return value @ mdp.start


def _optimal_from_start(mdp: CellMDP, policy: np.ndarray) -> np.ndarray:
    """Whether each policy picks an exact optimal action at every cell it reaches from the start."""
    d, n = policy.shape
    rows = np.arange(n)
    step = mdp.moves[policy, rows[None, :], :] > 0  # [D, C, C]
    reach = np.broadcast_to(mdp.start > 0, (d, n)).copy()
    for _ in range(n):
        more = reach | np.einsum("di,dij->dj", reach.astype(np.int64), step.astype(np.int64)).astype(bool)
        if (more == reach).all():
            break
        reach = more
    good = mdp.optimal[rows[None, :], policy]  # [D, C]
    return ~np.any(reach & ~good, axis=1)


def return_grid(mdp: CellMDP, actions: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The proxy over the grid of source picks: ``actions[c]`` is Algorithm 3's action (index
    into :data:`~psrverify.pocman.DIRECTIONS`) at the point belief on cell ``c`` of
    :attr:`CellMDP.cells`, over the grid.  Returns (holds, expected return), shaped as the grid."""
    actions = [np.asarray(a) for a in actions]
    shape = np.broadcast_shapes(*(a.shape for a in actions))
    policy = np.stack([np.broadcast_to(a, shape).reshape(-1) for a in actions], axis=1).astype(np.int64)
    holds = _optimal_from_start(mdp, policy).reshape(shape)
    value = _policy_return(mdp, policy).reshape(shape)
    return holds, value


def optimal_return(mdp: CellMDP) -> float:
    """:attr:`CellMDP.optimum`."""
    return mdp.optimum


def return_text(mdp: CellMDP, holds: bool, value: float, policy_cells: int) -> str:
    """What the proxy measured on one design."""
    verdict = "optimal" if holds else "not optimal"
    return (
        f"proxy (cells visible, exhaustive offsets, QMDP sources): policy {verdict} from the start; "
        f"expected return {value:+.2f}, optimal {mdp.optimum:+.2f} over {mdp.horizon} steps "
        f"({policy_cells} cells)"
    )
