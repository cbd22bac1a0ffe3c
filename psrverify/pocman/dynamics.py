"""Pocman dynamics, written once: the sensor, slip and reward parameters, the slip model, the
pellet-reset walk and the exact POMDP of a maze (:mod:`psrverify.pocman` for the conventions)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TypeVar

from psrverify import limits
from psrverify.errors import SpecError, did_you_mean
from psrverify.notation import Steps, observation_label
from psrverify.numeric import to_float
from psrverify.pocman.maze import DIRECTIONS, Cell, Maze, towards
from psrverify.pomdp import POMDP, Pairs, SparseRows
from psrverify.validation import is_exact, is_integer

__all__ = [
    "PERPENDICULAR",
    "PocmanParams",
    "sensor_reading",
    "arrivals",
    "move_units",
    "occupiable",
    "noise_free_walks",
    "build_pomdp",
    "observation_rewards",
]

#: The directions a move slips to, for each intended direction.
PERPENDICULAR = {"N": ("E", "W"), "E": ("N", "S"), "S": ("E", "W"), "W": ("N", "S")}

#: A probability: exact, or as an integer count over a common denominator (:func:`move_units`).
P = TypeVar("P", int, Fraction)


def sensor_reading(sensors: Sequence[str], cell: Cell, is_free: Callable[[Cell], bool]) -> int:
    """The noise-free reading of ``cell``: bit i (from the top) is 1 when sensor i sees no wall."""
    reading = 0
    for direction in sensors:
        reading = (reading << 1) | int(is_free(towards(cell, direction)))
    return reading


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
            object.__setattr__(self, name, int(value))  # a numpy integer is kept as a plain int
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
        return sensor_reading(self.sensors, cell, maze.is_free)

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

def arrivals(maze: Maze, cell: Cell, action: str, success: P, slip: P) -> dict[Cell, P]:
    """The slip model: where ``action`` leads from ``cell``, next cell -> probability.  The move
    goes as intended with ``success`` and slips to each perpendicular direction with ``slip``;
    a move into a wall stays put."""
    out: dict[Cell, P] = {}
    for direction, p in ((action, success), (PERPENDICULAR[action][0], slip), (PERPENDICULAR[action][1], slip)):
        if p:
            nxt = maze.neighbour(cell, direction)
            out[nxt] = out[nxt] + p if nxt in out else p
    return out


def move_units(params: PocmanParams) -> tuple[int, int, int]:
    """``(success, slip, d)``: the move probabilities as integers over a common denominator d."""
    success = params.action_success
    slip = (1 - success) / 2
    d = math.lcm(success.denominator, slip.denominator)
    return int(success * d), int(slip * d), d


def occupiable(starts: Iterable[Cell], pellet: Cell, neighbour: Callable[[Cell, str], Cell]) -> set[Cell]:
    """The cells the agent can ever occupy: moves from a start, never on past the pellet
    (from the pellet every action resets to the start)."""
    seen = set(starts)
    todo = list(seen)
    while todo:
        cell = todo.pop()
        if cell == pellet:
            continue
        for d in DIRECTIONS:
            nxt = neighbour(cell, d)
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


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
    success, slip = params.action_success, (1 - params.action_success) / 2

    start_pairs = tuple((i, p) for i, p in enumerate(start) if p)
    transition = []
    for action in DIRECTIONS:
        matrix: list[Pairs] = []
        for s, cell in enumerate(cells):
            if s == pellet:
                matrix.append(start_pairs)
                continue
            row = {index[nxt]: p for nxt, p in arrivals(maze, cell, action, success, slip).items()}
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
