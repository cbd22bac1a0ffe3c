"""Machine-checkable facts of a spec (paper sec. 5), each verified exactly.

A ``facts:`` entry of a spec (spec level: every task; task level: that task)
is either prose (a note, never checked) or a one-key mapping ``{kind: args}``:

``free_cells: 8``
    the maze has exactly 8 free cells.
``sensors: [N, W]``
    the task senses exactly these directions, in this bit order.
``psr_dimension: 8``
    the linear PSR dimension, exactly: settled by :func:`rank_bounds` when its bounds
    meet or exclude the value (a lower bound from closures modulo a prime, an upper bound
    from the cells the agent can reach), else by exact complete discovery
    (:func:`psrverify.psr.discovery.closure.discover`).
``optimal_action: {at: start | probe | r3c1, action: S, unique: false}``
    ``action`` is optimal at the start / at the spec's ``probe_state`` / at a
    named cell of the fully observable MDP (below); ``unique: true`` also
    demands that no other action ties.  Ties are stated in the detail.
``noise_free_walk: {test: "(S2-1)^2(E1-1)^2", from: start | some | r3c1}``
    the test is produced with every move going as intended and every sensor
    reading correctly, from a start cell / from some cell / from that cell.
``offset_leads_to: {history: "(N0-1)", state: r1c1, resembles: target_start, then_optimal: S}``
    the history offset, applied from the start (paper sec. 4.3.2), is a
    noise-free walk (the paper's offsets are highly probable histories), and
    the cell it leads to is ``state``; ``resembles: target_start``: that cell
    shows the same noise-free reading as the target's start cell, and every
    optimal action there is optimal at the target's start; ``then_optimal``:
    that action is optimal there (``unique`` as above).  Every key but
    ``history`` is optional.
``shortest_path: 5``
    fewest moves from a start cell to the pellet.
``best_return: 6``
    the best noise-free return of an episode, ``pellet_reward + (moves - 1) step_reward``.
``test_probability: {test: "(E1-1)^2", from: start | r3c1, op: ">", value: 0.5}``
    the test's exact probability from the start belief or from a cell
    (``op`` one of ``< <= = >= >``; ``value`` exact: ``0.5``, ``1/2``).

**The optimal action.**  With the cell visible, Pocman is a stochastic
shortest-path problem, solved exactly by policy iteration (:mod:`psrverify.pocman.mdp`);
the optimal actions of a cell are *all* minimisers of its exact ``Q(s, a)``.  At the
start with several start cells, the action minimises ``Σ_s b(s) Q(s, a)``.

The package: :mod:`~psrverify.facts.fact` (the values and the registry of kinds),
:mod:`~psrverify.facts.kinds` (one class per kind: ``compile`` and ``check``),
:mod:`~psrverify.facts.context` (what one maze's facts share), :mod:`~psrverify.facts.dimension`
(bounds on the PSR dimension), :mod:`~psrverify.facts.check` (the front).

:func:`check_facts` returns one :class:`FactResult` per checked fact; an
unknown kind or bad arguments raise :class:`~psrverify.errors.SpecError` at the
fact's ``where``, with a "did you mean".  Cell names refer to the maze as
written (``r<row>c<column>``, :mod:`psrverify.pocman`).
"""

from __future__ import annotations

from psrverify.facts.check import (
    KINDS as KINDS,
    check_fact as check_fact,
    check_facts as check_facts,
    compile_fact as compile_fact,
    parse_fact as parse_fact,
)
from psrverify.facts.context import MazeFacts as MazeFacts, target_start_key as target_start_key
from psrverify.facts.dimension import rank_bounds as rank_bounds
from psrverify.facts.fact import Fact as Fact, FactResult as FactResult, describe as describe
from psrverify.pocman import noise_free_walks as noise_free_walks
from psrverify.pocman.mdp import ExactMDP as ExactMDP, solve_mdp as solve_mdp
from psrverify.spec import FactSpec as FactSpec  # facts are parsed by the spec reader

__all__ = [
    "KINDS",
    "FactSpec",
    "FactResult",
    "Fact",
    "ExactMDP",
    "MazeFacts",
    "parse_fact",
    "compile_fact",
    "solve_mdp",
    "rank_bounds",
    "check_fact",
    "check_facts",
    "describe",
    "noise_free_walks",
    "target_start_key",
]
