"""Exact coverage of the target's optimal actions by the sources' (a diagnostic of transfer,
never an input to it).

Algorithm 3 acts with a source's action, so a target state whose optimal actions no source
state ever takes optimally is one where transfer from these sources cannot be optimal
whatever the offsets.  Exactly, with the exact maze MDPs (:func:`psrverify.pocman.mdp.solve_mdp`,
every minimiser counted): a source *offers* the optimal actions of each of its states,
named in the target's letters (by name, or by the source's chosen mapping); a target state
is *uncovered* when none of its optimal actions is offered by any source.  The pellet cell
and cells that cannot reach it have no optimal action and are left out.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from psrverify.errors import InvalidArgument
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, cell_name
from psrverify.pocman.mdp import ExactMDP, solve_mdp

if TYPE_CHECKING:
    from psrverify.experiments.setup import TransferSetup

__all__ = ["UncoveredState", "Coverage", "offered_actions", "uncovered_states", "coverage"]


@dataclass(frozen=True)
class UncoveredState:
    """A target state (``r<row>c<column>``) with its optimal actions, none offered by a source."""

    state: str
    optimal: tuple[str, ...]


@dataclass(frozen=True)
class Coverage:
    """The target's uncovered states by name (``identity``) and under the sources' mappings
    (``mapped``: the chosen mapping where a source has one, else by name), each with the
    actions the sources offer (in the target's letters, N, E, S, W order)."""

    identity: tuple[UncoveredState, ...]
    mapped: tuple[UncoveredState, ...]
    offered_identity: tuple[str, ...]
    offered_mapped: tuple[str, ...]
    states: int

    @property
    def uncovered(self) -> int:
        """Uncovered target states under the mappings (what transfer runs with)."""
        return len(self.mapped)


def offered_actions(mdp: ExactMDP, names: Mapping[str, str] | None = None) -> frozenset[str]:
    """Every action optimal in some state of a maze, each named by ``names`` (default: itself)."""
    out: set[str] = set()
    for cell in mdp.q:
        out.update(a if names is None else names[a] for a in mdp.optimal(cell))
    return frozenset(out)


def uncovered_states(target: ExactMDP, offered: Iterable[str]) -> tuple[UncoveredState, ...]:
    """The target's states none of whose optimal actions is in ``offered``, in cell order."""
    given = set(offered)
    return tuple(
        UncoveredState(cell_name(c), target.optimal(c))
        for c in sorted(target.q)
        if not given.intersection(target.optimal(c))
    )


def _mdp(maze: Maze | None, params: PocmanParams | None, name: str) -> ExactMDP:
    if maze is None or params is None:
        raise InvalidArgument(f"coverage needs Pocman tasks (a maze): task {name!r} has none")
    return solve_mdp(maze, params)


def _ordered(actions: frozenset[str]) -> tuple[str, ...]:
    return tuple(a for a in DIRECTIONS if a in actions) + tuple(sorted(actions.difference(DIRECTIONS)))


def coverage(setup: TransferSetup) -> Coverage:
    """The exact coverage of ``setup``'s target by its sources (module docstring)."""
    target = _mdp(setup.target.maze, setup.target.pocman, setup.target.name)
    mappings = setup.mappings or (None,) * len(setup.sources)
    by_name: set[str] = set()
    mapped: set[str] = set()
    for source, choice in zip(setup.sources, mappings):
        mdp = _mdp(source.maze, source.pocman, source.name)
        by_name |= offered_actions(mdp)
        mapped |= offered_actions(mdp, None if choice is None else dict(choice.mapping.actions))
    return Coverage(
        identity=uncovered_states(target, by_name),
        mapped=uncovered_states(target, mapped),
        offered_identity=_ordered(frozenset(by_name)),
        offered_mapped=_ordered(frozenset(mapped)),
        states=len(target.q),
    )
