"""The return screen (psrverify.experiments.designs.returns): the cell MDP against the slip model
by hand, the verdict "optimal from the start" on hand-checked policies, and the expected return
against an exact recursion with Fractions written independently here."""

from fractions import Fraction
from functools import lru_cache

import numpy as np
import pytest

from psrverify.experiments.designs.returns import _policy_return, cell_mdp, optimal_return, return_grid
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams
from psrverify.pocman.mdp import solve_mdp

PARAMS = PocmanParams(sensors=("N", "W"))
E, W, N, S = (DIRECTIONS.index(d) for d in "EWNS")


def _mdp(rows, horizon=100):
    maze = Maze(rows)
    return maze, cell_mdp(maze, PARAMS, solve_mdp(maze, PARAMS), horizon)


def test_the_cell_mdp_of_a_corridor_by_hand():
    _, mdp = _mdp(("S.P",))
    assert mdp.cells == ("r1c1", "r1c2")
    # East from r1c2 enters the pellet with 0.9; the slips north/south hit walls and stay.
    assert mdp.pellet[E, 1] == pytest.approx(0.9) and mdp.moves[E, 1, 1] == pytest.approx(0.1)
    assert mdp.moves[E, 0, 1] == pytest.approx(0.9) and mdp.moves[W, 0, 0] == pytest.approx(1.0)
    assert mdp.start.tolist() == [1.0, 0.0]
    assert mdp.optimal[:, E].all() and not mdp.optimal[:, W].any()


def test_optimal_from_the_start_only_where_the_policy_goes():
    _, mdp = _mdp(("S.P", "##."))
    # r1c1 -> r1c2 -> pellet; r2c3 is below the pellet and reachable only by a slip from... nowhere
    # the policy goes (E in the corridor slips north/south into walls, never to r2c3).
    index = {c: i for i, c in enumerate(mdp.cells)}
    good = np.zeros(len(mdp.cells), dtype=np.int64)
    good[[index["r1c1"], index["r1c2"]]] = E
    good[index["r2c3"]] = S  # not optimal there (the pellet is north), but never reached
    bad_start = good.copy()
    bad_start[index["r1c1"]] = W
    bad_later = good.copy()
    bad_later[index["r1c2"]] = N
    holds, value = return_grid(mdp, [np.array([good[i], bad_start[i], bad_later[i]]) for i in range(len(mdp.cells))])
    assert holds.tolist() == [True, False, False]
    assert value[0] == pytest.approx(optimal_return(mdp)) and value[1] < value[0] and value[2] < value[0]


def _exact_return(maze: Maze, policy: dict, horizon: int) -> Fraction:
    """Expected return from the start by the recursion over the slip model, in Fractions."""
    success, slip = PARAMS.action_success, (1 - PARAMS.action_success) / 2
    perpendicular = {"N": "EW", "S": "EW", "E": "NS", "W": "NS"}

    @lru_cache(maxsize=None)
    def value(cell, steps):
        if steps == 0:
            return Fraction(0)
        action = policy[cell]
        total = Fraction(0)
        for direction, p in ((action, success), (perpendicular[action][0], slip), (perpendicular[action][1], slip)):
            nxt = maze.neighbour(cell, direction)
            if nxt == maze.pellet:
                total += p * PARAMS.pellet_reward
            else:
                total += p * (PARAMS.step_reward + value(nxt, steps - 1))
        return total

    return sum((value(c, horizon) for c in maze.starts), Fraction(0)) / len(maze.starts)


@pytest.mark.parametrize("seed", range(4))
def test_the_expected_return_is_the_exact_recursion(seed):
    maze, mdp = _mdp(("S..", ".#.", "..P"), horizon=12)
    rng = np.random.default_rng(seed)
    policy = rng.integers(0, 4, size=len(mdp.cells))
    free = [c for c in maze.cells if c != maze.pellet]
    exact = _exact_return(maze, {c: DIRECTIONS[int(a)] for c, a in zip(free, policy)}, 12)
    assert _policy_return(mdp, policy[None, :])[0] == pytest.approx(float(exact), abs=1e-9)
