"""Confirmation of screened design claims with the real pipeline (issue 10, Deliver 3).

The screen of :mod:`psrverify.experiments.designs` judges Algorithm 3's decisions with the
*exhaustive* optimum offsets and a *perfect* (QMDP) source policy, on every design.
Confirmation runs, on a sample of designs, what ``reproduce`` runs on the spec's own:
every task's CMAC Q-learning, Algorithm 3 with the genetic search at the spec's
settings (``genetic.population`` / ``generations``: the paper's 50 / 30), the returns
in the target over ``experiment.trials`` trials (``experiment.episodes`` Algorithm 3
episodes and ``reference_episodes`` for target Q-learning, core-test projection and
random per trial), and the decisions at the start and at the probe state (trial 0's
Q-learning).  It judges them with the claims table's own functions
(:func:`~psrverify.experiments.claims.paper_claims`), so a confirmed verdict is what the
claims table would say of that design.  The return claims (Algorithm 3 converges to the
Q-learning return; core-test projection does not work well) cannot be screened: they
need episodes, and are measured here only.

Jobs are one (design, trial) each, with their own ``SeedSequence`` children
(:func:`confirm_jobs`), and :func:`run_confirm_job` is a pure function of (base, job), so
the results are identical for any executor and worker count.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.executor import Executor, executor_for, run_jobs
from psrverify.experiments.claims import (
    claim_action_at_probe,
    claim_action_at_start,
    claim_core_test_projection,
    claim_correlations,
    claim_offsets_at_probe,
    claim_offsets_at_start,
    claim_similarities_at_probe,
    claim_validating_transfer,
    paper_claims,
)
from psrverify.experiments.setup import PAPER_TRIALS, TaskModel, TransferSetup, train_all
from psrverify.experiments.similarity import StateSimilarity, corner, similarity_at
from psrverify.experiments.sweeps import TrialSummary
from psrverify.planning.evaluation import RandomController, Return
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.results import Claim
from psrverify.transfer.projection import core_test_projection_matrix, validating_matrix
from psrverify.validation import is_integer

if TYPE_CHECKING:
    from psrverify.spec import Spec

__all__ = [
    "RETURN_CLAIMS",
    "SCREEN_NAMES",
    "ConfirmBase",
    "ConfirmJob",
    "TrialOutcome",
    "ConfirmedDesign",
    "design_setup",
    "confirm_jobs",
    "run_confirm_job",
    "confirm_designs",
    "sample_indices",
]

Progress = Callable[[int, int], None]

#: The screen's name of each claim the claims table judges from a decision (by its ``paper:`` key).
SCREEN_NAMES: Mapping[str, str] = {
    "paper.offsets.start": "history offsets at the start (source-1 / source-2)",
    "paper.correlations": "projection correlation at the start (source-1 / source-2)",
    "paper.actions.start": "action at the start",
    "paper.offsets.probe": "history offsets at the red dot (source-1 / source-2)",
    "paper.actions.probe": "action at the red dot (both sources after their offsets)",
    "paper.similarities": "similarities at the red dot (source-1 / source-2)",
}

#: The claims that need episodes: measured in confirmation only, never screened.
RETURN_CLAIMS = ("paper.validating_test_projection", "paper.core_test_projection")

_CLAIMS = (
    claim_core_test_projection,
    claim_validating_transfer,
    claim_correlations,
    claim_offsets_at_start,
    claim_action_at_start,
    claim_offsets_at_probe,
    claim_action_at_probe,
    claim_similarities_at_probe,
)

#: The references run per trial besides Algorithm 3 (their keys in :attr:`TrialOutcome.returns`).
_REFERENCES = ("target_q_learning", "core_test_projection", "random")


@dataclass(frozen=True, eq=False)
class ConfirmBase:
    """What every confirmation job shares (picklable, sent to each worker once): the spec's
    transfer setup (its parameters, validating tests, ``paper:`` block) and each task's maze
    parameters, from which a design's tasks are rebuilt."""

    setup: TransferSetup
    pocman: Mapping[str, PocmanParams]

    @classmethod
    def from_spec(cls, spec: Spec, setup: TransferSetup) -> ConfirmBase:
        """From a loaded spec and its :func:`~psrverify.experiments.setup.prepare` setup."""
        return cls(setup, {t.name: t.pocman for t in spec.tasks if t.pocman is not None})


@dataclass(frozen=True)
class ConfirmJob:
    """One trial of one design: its mazes, probe state and seeds (``decisions``: also take
    Algorithm 3's decisions at the start and the probe state, in trial 0)."""

    index: int
    design: int
    trial: int
    tasks: tuple[tuple[str, tuple[str, ...]], ...]
    probe_state: str | None
    train: np.random.SeedSequence
    evaluate: np.random.SeedSequence
    decisions: bool

    def __repr__(self) -> str:
        return f"design {self.design} ({', '.join('/'.join(r) for _, r in self.tasks)}), trial {self.trial}"


@dataclass(frozen=True)
class TrialOutcome:
    """One job's measurements: the returns in the target and (trial 0) the decisions."""

    design: int
    trial: int
    returns: Mapping[str, Return]
    start: StateSimilarity | None = None
    probe: StateSimilarity | None = None


@dataclass(frozen=True)
class ConfirmedDesign:
    """A design's confirmed claims (``claim``, ``holds``, ``measured``), in the screen's names
    where the screen judges the same claim, and the returns summarised over trials."""

    claims: tuple[tuple[str, bool | None, str], ...]
    returns: Mapping[str, TrialSummary]


def _model(base: ConfirmBase, old: TaskModel, rows: tuple[str, ...]) -> TaskModel:
    pomdp = build_pomdp(Maze(rows), base.pocman[old.name], name=old.name, origin="design")
    exact = build_psr(pomdp)
    return replace(old, pomdp=pomdp, exact_psr=exact, psr=exact.to_float(), maze=Maze(rows))


def design_setup(
    base: ConfirmBase, tasks: Sequence[tuple[str, Sequence[str]]], probe_state: str | None
) -> TransferSetup:
    """The spec's transfer setup with each named task's maze replaced by ``rows`` (rewards and
    parameters unchanged: a design only moves walls, start and pellet)."""
    mazes = {name: tuple(rows) for name, rows in tasks}
    setup = base.setup
    unknown = set(mazes) - {t.name for t in setup.tasks}
    if unknown:
        raise InvalidArgument(f"design names tasks the spec does not have: {', '.join(sorted(unknown))}")
    target = _model(base, setup.target, mazes[setup.target.name]) if setup.target.name in mazes else setup.target
    sources = tuple(_model(base, s, mazes[s.name]) if s.name in mazes else s for s in setup.sources)
    tests = setup.validating_tests
    if probe_state is not None and probe_state not in target.pomdp.states:
        raise InvalidArgument(f"probe state {probe_state!r} is not a cell of the design's target")
    return replace(
        setup,
        target=target,
        sources=sources,
        target_validating=validating_matrix(target.pomdp, target.exact_psr, tests),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in sources),
        core_projections=tuple(
            core_test_projection_matrix(s.pomdp, s.exact_psr, target.pomdp, target.exact_psr) for s in sources
        ),
        probe_state=probe_state,
    )


def sample_indices(total: int, n: int, rng: np.random.Generator) -> tuple[int, ...]:
    """``min(n, total)`` distinct design numbers in ``range(total)``, uniformly, ascending."""
    if not is_integer(n) or n < 0:
        raise InvalidArgument(f"the number of designs to confirm must be an integer >= 0, got {n!r}")
    if n == 0 or total == 0:
        return ()
    return tuple(sorted(int(i) for i in rng.choice(total, size=min(n, total), replace=False)))


def confirm_jobs(
    designs: Sequence[tuple[tuple[tuple[str, tuple[str, ...]], ...], str | None]], trials: int, seed: np.random.SeedSequence
) -> list[ConfirmJob]:
    """One job per (design, trial): design ``d`` gets child ``d`` of ``seed``, trial ``t`` its
    child ``t`` (split into training and evaluation)."""
    if not is_integer(trials) or trials < 1:
        raise InvalidArgument(f"confirmation needs at least 1 trial, got {trials!r}")
    jobs: list[ConfirmJob] = []
    for d, ((tasks, probe), design_seq) in enumerate(zip(designs, seed.spawn(len(designs)))):
        for t, trial_seq in enumerate(design_seq.spawn(trials)):
            train, evaluate = trial_seq.spawn(2)
            jobs.append(ConfirmJob(len(jobs), d, t, tasks, probe, train, evaluate, t == 0))
    return jobs


def run_confirm_job(base: ConfirmBase, job: ConfirmJob) -> TrialOutcome:
    """One trial of one design (a pure function of ``base`` and ``job``)."""
    setup = design_setup(base, job.tasks, job.probe_state)
    q = train_all(setup, np.random.default_rng(job.train))
    rng = np.random.default_rng(job.evaluate)
    n = setup.experiment.reference_episodes
    target = setup.target
    returns = {
        "target_q_learning": setup.run(setup.target_controller(q), n, rng),
        "core_test_projection": setup.run(setup.core_controller(q), n, rng),
        "random": setup.run(RandomController(target.pomdp.n_actions), n, rng),
        "validating": setup.run_validating(q, setup.experiment.episodes, rng).result,
    }
    start = probe = None
    if job.decisions:
        start = similarity_at(setup, q, target.pomdp.start, rng, state="start", label="start")
        if job.probe_state is not None:
            cell = target.pomdp.states.index(job.probe_state)
            probe = similarity_at(setup, q, corner(target.pomdp, cell), rng, state=job.probe_state, label=job.probe_state)
    return TrialOutcome(job.design, job.trial, returns, start, probe)


def _summaries(outcomes: Sequence[TrialOutcome], setup: TransferSetup) -> dict[str, TrialSummary]:
    out = {}
    for key in (*_REFERENCES, "validating"):
        runs = [o.returns[key] for o in outcomes]
        episodes = setup.experiment.episodes if key == "validating" else setup.experiment.reference_episodes
        out[key] = TrialSummary.from_trials([r.mean for r in runs], episodes, runs[0].returns if len(runs) == 1 else None)
    return out


def _judge(
    setup: TransferSetup,
    optimal: Sequence[tuple[str, ...]],
    outcomes: Sequence[TrialOutcome],
    screened: Mapping[str, str],
) -> ConfirmedDesign:
    """The claims of one design from its trials; ``optimal``: the target's optimal actions at the
    start and at the probe state; ``screened``: the screen's claim names (generic first)."""
    first = next(o for o in outcomes if o.trial == 0)
    summaries = _summaries(outcomes, setup)
    claims: list[tuple[str, bool | None, str]] = []
    generic = list(screened.values())
    for at, best, name in zip((first.start, first.probe), optimal, generic):
        if at is not None:
            claims.append((name, at.action in best, f"{at.action} from {at.chosen}; target optimal {'/'.join(best)}"))
    judged: tuple[Claim, ...] = paper_claims(
        setup,
        start=first.start,
        probe=first.probe,
        summaries={
            "q_learning": summaries["target_q_learning"],
            "core_test": summaries["core_test_projection"],
            "random": summaries["random"],
            "transfer": summaries["validating"],
        },
        reduced=setup.experiment.trials < PAPER_TRIALS,
        claims=_CLAIMS,
    )
    for c in judged:
        claims.append((SCREEN_NAMES.get(c.key, c.name), c.holds, c.measured))
    return ConfirmedDesign(tuple(claims), summaries)


def confirm_designs(
    base: ConfirmBase,
    designs: Sequence[tuple[tuple[tuple[str, tuple[str, ...]], ...], str | None]],
    optimal: Sequence[Sequence[tuple[str, ...]]],
    *,
    seed: np.random.SeedSequence,
    screened: Mapping[str, str],
    workers: int = 1,
    executor: Executor | None = None,
    progress: Progress | None = None,
) -> tuple[ConfirmedDesign, ...]:
    """Every design of ``designs`` (its (task, rows) pairs and probe state) confirmed over the
    spec's trials; ``optimal[d]``: design ``d``'s target optimal actions at the start (and the
    probe); ``screened``: the screen's generic claim names, start first.  Same ``seed``, same
    result, whatever runs the jobs."""
    if not designs:
        return ()
    jobs = confirm_jobs(designs, base.setup.experiment.trials, seed)
    runner = executor if executor is not None else executor_for(workers)
    outcomes = run_jobs(run_confirm_job, base, jobs, executor=runner, progress=progress)
    out = []
    for d, (tasks, probe) in enumerate(designs):
        mine = [o for o in outcomes if o.design == d]
        setup = design_setup(base, tasks, probe)
        out.append(_judge(setup, optimal[d], mine, screened))
    return tuple(out)
