"""Cheap exact bounds on the linear PSR dimension of a maze (the ``psr_dimension`` fact)."""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

import numpy as np

from psrverify import linalg
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, arrivals, move_units, occupiable

__all__ = ["rank_bounds"]


def _residue(p: int) -> Callable[[Fraction], int]:
    """``x -> x mod p``, each value reduced once."""
    residue: dict[Fraction, int] = {}

    def mod(x: Fraction) -> int:
        if x not in residue:
            residue[x] = linalg.mod_p_vector([x], p)[0]
        return residue[x]

    return mod


def _observe_mod(maze: Maze, params: PocmanParams, mod: Callable[[Fraction], int], p: int) -> np.ndarray:
    """P(o | cell) modulo p, ``[n, |O|]``: right^(agreeing bits) wrong^(other bits)."""
    cells = maze.cells
    k = params.n_readings
    bits = len(params.sensors)
    right, wrong = mod(params.sensor_accuracy), mod(1 - params.sensor_accuracy)
    power = [pow(right, bits - d, p) * pow(wrong, d, p) % p for d in range(bits + 1)]
    observe = np.zeros((len(cells), 2 * k), dtype=np.int64)
    for i, c in enumerate(cells):
        truth = params.true_reading(maze, c)
        offset = k if c == maze.pellet else 0
        for reading in range(k):
            observe[i, offset + reading] = power[bin(reading ^ truth).count("1")]
    return observe


def _steps_mod(maze: Maze, params: PocmanParams, p: int) -> tuple[np.ndarray, np.ndarray]:
    """The start belief and every step matrix ``T_ao`` modulo p (``[pairs, n, n]``)."""
    mod = _residue(p)
    cells = maze.cells
    n = len(cells)
    index = {c: i for i, c in enumerate(cells)}
    start = np.zeros(n, dtype=np.int64)
    for c in maze.starts:
        start[index[c]] = mod(Fraction(1, len(maze.starts)))
    observe = _observe_mod(maze, params, mod, p)
    success, slip, d = move_units(params)
    unit = mod(Fraction(1, d))
    steps = []
    for a in DIRECTIONS:
        move = np.zeros((n, n), dtype=np.int64)
        for i, c in enumerate(cells):
            if c == maze.pellet:
                move[i] = start
                continue
            for nxt, prob in arrivals(maze, c, a, success, slip).items():
                move[i, index[nxt]] = (move[i, index[nxt]] + prob * unit) % p
        for o in range(observe.shape[1]):
            steps.append(move * observe[:, o][None, :] % p)
    return start, np.stack(steps)


def _closure(seed: np.ndarray, mats: np.ndarray, limit: int, p: int) -> np.ndarray:
    """Breadth-first: the vectors ``seed M ...`` that extend the span modulo p, up to ``limit``."""
    n = seed.shape[0]
    basis = linalg.EchelonMod(n, p)
    frontier = seed[None, :]
    chosen = [frontier[0]] if basis.absorb(frontier) else []
    while frontier.shape[0] and basis.size < limit:
        block = np.einsum("kr,prs->kps", frontier, mats).reshape(-1, n) % p
        picked = basis.absorb(block)
        frontier = block[picked]
        chosen.extend(frontier)
    return np.array(chosen, dtype=np.int64).reshape(-1, n)


def _rank_mod(beliefs: np.ndarray, outcomes: np.ndarray, p: int) -> int:
    """The rank modulo p of ``P(h t)`` over the chosen histories and tests."""
    block = beliefs @ outcomes.T % p
    return len(linalg.EchelonMod(block.shape[1], p).absorb(block))


def rank_bounds(maze: Maze, params: PocmanParams, *, above: int | None = None) -> tuple[int, int]:
    """Exact bounds ``(low, high)`` on the linear PSR dimension of a maze, cheaply.

    ``high`` is the number of cells the agent can ever occupy (beliefs live on them; a cell
    reachable only through the pellet is never reached, as the pellet resets).  ``low``
    comes from closures modulo a prime p:
    the span of every reachable belief ``b T_h`` and that of every test outcome
    vector ``T_t 1`` (breadth-first, :class:`~psrverify.linalg.EchelonMod`); vectors
    independent modulo p are independent over Q, so each dimension found is at
    most the true one, and ``low`` is the rank modulo p of ``P(h t)`` over the
    chosen histories and tests: a submatrix of the system-dynamics matrix.  When
    both closures reach ``high``, ``low == high`` and the dimension is certified.

    ``above``: stop as soon as ``low`` exceeds it (a quick "more than ``above``").
    """
    p = linalg.SMALL_PRIMES[0]
    n = len(maze.cells)
    start, forward = _steps_mod(maze, params, p)  # forward: row vector b -> b M
    backward = np.ascontiguousarray(forward.transpose(0, 2, 1))  # u -> M u, as rows
    ones = np.ones(n, dtype=np.int64)
    high = len(occupiable(maze.starts, maze.pellet, maze.neighbour))
    if above is not None and above < high:
        low = _rank_mod(_closure(start, forward, above + 1, p), _closure(ones, backward, above + 1, p), p)
        if low > above:
            return low, high
    beliefs = _closure(start, forward, n, p)
    outcomes = _closure(ones, backward, n, p)
    if beliefs.shape[0] == n and outcomes.shape[0] == n:
        return n, n
    return _rank_mod(beliefs, outcomes, p), high
