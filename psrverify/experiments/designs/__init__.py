"""Every design the paper's stated facts allow, and each claim over them (DESIGN gap 5).

The paper's maze figures are lost, so one hand-made design per set is a
choice, not the paper.  :func:`enumerate_designs` takes a spec whose tasks
carry checkable facts (:mod:`psrverify.facts`) and

1. enumerates, for each maze task, every maze in a bounding box
   (:func:`psrverify.pocman.connected_shapes`): every
   connected set of free cells (4-neighbourhood), one start cell and one
   pellet cell on it, drawn in its own bounding box.  Translations inside the
   box are the same maze and are generated once (the shape touches the first
   row and the first column).  Mirrors and rotations are *not* identified:
   they exchange which action moves which way (and, for most sensor sets,
   which wall a sensor sees), so a mirrored maze is a different task for
   facts, tests and policies written with the action names N, E, S, W.  A maze with a
   free cell the agent never reaches (it lies beyond the pellet, which resets) nor senses
   (it is not next to the pellet) behaves exactly as the maze without it, so it is a
   duplicate and is counted under :data:`UNREACHED` -- for tasks whose facts neither
   count free cells nor name cells (those facts tell the two mazes apart);
2. keeps those that satisfy the task's facts exactly, checking the cheap
   facts first (free cells, sensors, noise-free walks, shortest paths, then
   the exact MDP, then exact PSR discovery last; everything one candidate's
   facts share is computed once, :class:`~psrverify.facts.MazeFacts`), and
   counts which fact eliminated each candidate (the first that fails, in that
   order);
3. combines one consistent maze per source and one per target (with every
   probe cell the target's ``at: probe`` facts allow) into designs, keeping
   the combinations that satisfy the cross-task facts (``resembles:
   target_start``);
4. screens the paper's claims on every design (:func:`claim_grid`):
   Algorithm 3's decision at the target's start and at the probe state with
   the *exhaustive* optimum offset up to ``experiment.exhaustive_length``
   steps (instead of the genetic search) and a *perfect* source policy (the
   exact MDP's Q-values weighted by the exact source belief after the offset,
   QMDP, instead of source Q-learning);
5. confirms a uniform sample of the designs (``confirm``) with the real pipeline at the
   spec's settings (:mod:`psrverify.experiments.confirm`: the genetic search, each
   source's Q-learning, the returns over the spec's trials), which also measures the
   return claims, which cannot be screened.

The per-shape work (:func:`screen_shape`) and the per-source screen
(:func:`screen_source`) are pure top-level functions of plain values, mapped
by :func:`map_jobs` over a local process pool (or any executor with ``map``);
the results do not depend on the number of workers (no randomness at all).

The package, along those steps: :mod:`~.enumeration` (1-2, one task's mazes),
:mod:`~.combine` (1-3 over a spec), :mod:`~.screening` (4, per candidate), :mod:`~.claims`
(4, over designs), :mod:`~.tally` (the counts), :mod:`~.records` (the result values and
their JSON), :mod:`~.sweep` (the order of it all), :mod:`~.jobs` (the executor mapping).
"""

from __future__ import annotations

from psrverify.experiments.designs.claims import (
    DesignClaim as DesignClaim,
    Decisions as Decisions,
    SET2_DECISIONS as SET2_DECISIONS,
    CLAIM_START as CLAIM_START,
    CLAIM_PROBE as CLAIM_PROBE,
    claim_grid as claim_grid,
    decisions_from_paper as decisions_from_paper,
)
from psrverify.experiments.designs.combine import (
    task_spaces as task_spaces,
)
from psrverify.experiments.designs.enumeration import (
    TaskSpace as TaskSpace,
    Candidate as Candidate,
    ShapeOutcome as ShapeOutcome,
    UNREACHED as UNREACHED,
    screen_shape as screen_shape,
)
from psrverify.experiments.designs.jobs import (
    Progress as Progress,
    map_jobs as map_jobs,
)
from psrverify.experiments.designs.records import (
    Design as Design,
    DesignSweep as DesignSweep,
)
from psrverify.experiments.designs.screening import (
    TargetView as TargetView,
    SourceScreen as SourceScreen,
    target_view as target_view,
    screen_source as screen_source,
)
from psrverify.experiments.designs.sweep import (
    MAX_BOX_CELLS as MAX_BOX_CELLS,
    DEFAULT_CONFIRM as DEFAULT_CONFIRM,
    enumerate_designs as enumerate_designs,
    screen_design as screen_design,
)

__all__ = [
    "TaskSpace",
    "Candidate",
    "ShapeOutcome",
    "TargetView",
    "SourceScreen",
    "DesignClaim",
    "Decisions",
    "Design",
    "DesignSweep",
    "SET2_DECISIONS",
    "decisions_from_paper",
    "CLAIM_START",
    "CLAIM_PROBE",
    "UNREACHED",
    "MAX_BOX_CELLS",
    "Progress",
    "screen_shape",
    "screen_source",
    "target_view",
    "claim_grid",
    "map_jobs",
    "task_spaces",
    "DEFAULT_CONFIRM",
    "enumerate_designs",
    "screen_design",
]
