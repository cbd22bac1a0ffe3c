"""What the facts about one maze task share, each computed once (:class:`MazeFacts`)."""

from __future__ import annotations

from collections.abc import Iterable
from fractions import Fraction
from functools import cached_property

from psrverify.errors import SpecError, did_you_mean
from psrverify.facts.dimension import rank_bounds
from psrverify.notation import Steps, observation_label
from psrverify.numeric import short
from psrverify.pocman import DIRECTIONS, Cell, Maze, PocmanParams, build_pomdp, noise_free_walks
from psrverify.pocman.mdp import ExactMDP, pellet_distances, solve_mdp
from psrverify.pomdp import POMDP

__all__ = ["MazeFacts", "exact_text", "target_start_key"]


def exact_text(x: Fraction) -> str:
    """An exact number as text, with its float value when it is no integer."""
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
        return pellet_distances(self.maze)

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

    def cell(self, name: str, kind: str, where: str) -> Cell | None:
        """The cell named ``name``; a missing one is an error of the fact ``kind`` at ``where``
        (``strict``) or None."""
        names = self.maze.state_names
        if name in names:
            return self.maze.cells[names.index(name)]
        if self.strict:
            raise SpecError(
                f"{kind}: task {self.name!r} has no free cell {name!r}" + did_you_mean(name, names),
                where=where,
            )
        return None

    def start_belief(self) -> dict[Cell, Fraction]:
        starts = self.maze.starts
        return {c: Fraction(1, len(starts)) for c in starts}

    def optimal_description(self, cell: Cell) -> str:
        q = self.mdp.q[cell]
        return ", ".join(f"{a} {exact_text(v)}" for a, v in zip(DIRECTIONS, q))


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
