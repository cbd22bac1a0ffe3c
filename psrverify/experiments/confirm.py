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

Several transfer methods (:mod:`psrverify.experiments.methods`; the paper's first) are
measured per design on the same training: each trial's Q-functions serve every method's
Algorithm 3 episodes; the claims are judged on the paper's method, and each method gets the
claims table's convergence verdict (:attr:`ConfirmedDesign.converged`).

A job is one design with all its trials (:func:`confirm_jobs`): the design's setup is built
once, every trial trained, then the reference episodes of all trials run in lockstep
(:meth:`~psrverify.experiments.setup.TransferSetup.run_batched`) and so do each method's
Algorithm 3 episodes of all trials (one genetic search per step serves every trial,
:meth:`~psrverify.experiments.setup.TransferSetup.run_validating_trials`).  Its seeds are
``SeedSequence`` children spawned in :func:`confirm_jobs`, and :func:`run_confirm_job` is a
pure function of (base, job), so the results are identical for any executor and worker count.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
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
    intervals_overlap,
    paper_claims,
)
from psrverify.experiments.mapping import map_sources
from psrverify.experiments.methods import PAPER, TransferMethod, method_setup
from psrverify.experiments.setup import PAPER_TRIALS, TaskModel, TransferSetup, train_all
from psrverify.experiments.similarity import StateSimilarity, corner, similarity_at
from psrverify.experiments.sweeps import TrialSummary
from psrverify.planning.evaluation import RandomController, Return
from psrverify.planning.qlearning import CMACQ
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
    "run_design_trials",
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
    transfer setup (its parameters, validating tests, ``paper:`` block), each task's maze
    parameters, from which a design's tasks are rebuilt, and the transfer ``methods`` measured
    (the paper's first: the claims are judged on it)."""

    setup: TransferSetup
    pocman: Mapping[str, PocmanParams]
    methods: tuple[TransferMethod, ...] = (PAPER,)
    #: How each design's sources are matched with its target before any method's own mapping
    #: (:func:`~psrverify.experiments.mapping.map_sources`'s mode; ``designs --mapping``).
    mapping: str = "spec"

    def __post_init__(self) -> None:
        methods = tuple(self.methods)
        if not methods or not all(isinstance(m, TransferMethod) for m in methods):
            raise InvalidArgument(f"methods must be a non-empty sequence of TransferMethod, got {self.methods!r}")
        if not methods[0].is_paper:
            raise InvalidArgument(f"the first method must be the paper's (the claims are judged on it), got {methods[0]!r}")
        names = [m.name for m in methods]
        if len(set(names)) != len(names):
            raise InvalidArgument(f"method names must be distinct, got {', '.join(names)}")
        object.__setattr__(self, "methods", methods)

    @classmethod
    def from_spec(
        cls, spec: Spec, setup: TransferSetup, methods: Sequence[TransferMethod] = (PAPER,), mapping: str = "spec"
    ) -> ConfirmBase:
        """From a loaded spec and its :func:`~psrverify.experiments.setup.prepare` setup."""
        return cls(setup, {t.name: t.pocman for t in spec.tasks if t.pocman is not None}, tuple(methods), mapping)


@dataclass(frozen=True)
class ConfirmJob:
    """One design with all its trials: its mazes, probe state, the target's optimal actions at
    the start (and the probe) and the screen's claim names (:func:`confirm_designs`), and its
    seeds: ``train`` one per trial; ``references`` (the reference episodes of every trial),
    ``decisions`` (Algorithm 3's decisions at the start and the probe with trial 0's
    Q-learning) and ``methods`` (one per method: its Algorithm 3 episodes of every trial)."""

    index: int
    design: int
    tasks: tuple[tuple[str, tuple[str, ...]], ...]
    probe_state: str | None
    optimal: tuple[tuple[str, ...], ...]
    screened: Mapping[str, str]
    train: tuple[np.random.SeedSequence, ...]
    references: np.random.SeedSequence
    decisions: np.random.SeedSequence
    methods: tuple[np.random.SeedSequence, ...]

    @property
    def trials(self) -> int:
        return len(self.train)

    def __repr__(self) -> str:
        return f"design {self.design} ({', '.join('/'.join(r) for _, r in self.tasks)}), {self.trials} trials"


@dataclass(frozen=True)
class TrialOutcome:
    """One trial's measurements: the returns in the target (``"validating"``: the first, the
    paper's, method; ``methods``: every method's Algorithm 3 return by name) and (trial 0) the
    decisions."""

    design: int
    trial: int
    returns: Mapping[str, Return]
    start: StateSimilarity | None = None
    probe: StateSimilarity | None = None
    methods: Mapping[str, Return] = field(default_factory=dict)


@dataclass(frozen=True)
class ConfirmedDesign:
    """A design's confirmed claims (``claim``, ``holds``, ``measured``), in the screen's names
    where the screen judges the same claim, and the returns summarised over trials
    (``returns``: the references and the paper's method as ``"validating"``; ``methods``: every
    method's Algorithm 3 return by name; ``converged``: per method, the claims table's verdict
    of "validating-test transfer converges to the Q-learning return" on that method's returns,
    by its criterion (the intervals overlap), judged whether or not the spec states the paper's
    figure).  ``trials``: the per-trial outcomes (not compared)."""

    claims: tuple[tuple[str, bool | None, str], ...]
    returns: Mapping[str, TrialSummary]
    methods: Mapping[str, TrialSummary] = field(default_factory=dict)
    converged: Mapping[str, bool | None] = field(default_factory=dict)
    trials: tuple[TrialOutcome, ...] = field(default=(), compare=False, repr=False)


def _model(base: ConfirmBase, old: TaskModel, rows: tuple[str, ...]) -> TaskModel:
    pomdp = build_pomdp(Maze(rows), base.pocman[old.name], name=old.name, origin="design")
    exact = build_psr(pomdp)
    return replace(old, pomdp=pomdp, exact_psr=exact, psr=exact.to_float(), maze=Maze(rows))


def design_setup(
    base: ConfirmBase, tasks: Sequence[tuple[str, Sequence[str]]], probe_state: str | None
) -> TransferSetup:
    """The spec's transfer setup with each named task's maze replaced by ``rows`` (rewards and
    parameters unchanged: a design only moves walls, start and pellet), each source then
    mapped as ``base.mapping`` says."""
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
    designed = replace(
        setup,
        target=target,
        sources=sources,
        target_validating=validating_matrix(target.pomdp, target.exact_psr, tests),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in sources),
        core_projections=tuple(
            core_test_projection_matrix(s.pomdp, s.exact_psr, target.pomdp, target.exact_psr) for s in sources
        ),
        probe_state=probe_state,
        mappings=(),  # the designed sources are new models: mapped afresh
    )
    return map_sources(designed, base.mapping)


def sample_indices(total: int, n: int, rng: np.random.Generator) -> tuple[int, ...]:
    """``min(n, total)`` distinct design numbers in ``range(total)``, uniformly, ascending."""
    if not is_integer(n) or n < 0:
        raise InvalidArgument(f"the number of designs to confirm must be an integer >= 0, got {n!r}")
    if n == 0 or total == 0:
        return ()
    return tuple(sorted(int(i) for i in rng.choice(total, size=min(n, total), replace=False)))


def confirm_jobs(
    designs: Sequence[tuple[tuple[tuple[str, tuple[str, ...]], ...], str | None]],
    trials: int,
    seed: np.random.SeedSequence,
    *,
    optimal: Sequence[Sequence[tuple[str, ...]]] | None = None,
    screened: Mapping[str, str] | None = None,
    methods: int = 1,
) -> list[ConfirmJob]:
    """One job per design: design ``d`` gets child ``d`` of ``seed``; its children ``0..trials-1``
    are the trials (each split in two: training, and an evaluation stream kept unused), then
    come the references', the decisions' and one per method."""
    if not is_integer(trials) or trials < 1:
        raise InvalidArgument(f"confirmation needs at least 1 trial, got {trials!r}")
    if not is_integer(methods) or methods < 1:
        raise InvalidArgument(f"confirmation needs at least 1 method, got {methods!r}")
    if optimal is not None and len(optimal) != len(designs):
        raise InvalidArgument(f"optimal needs one entry per design ({len(designs)}), got {len(optimal)}")
    jobs: list[ConfirmJob] = []
    for d, ((tasks, probe), design_seq) in enumerate(zip(designs, seed.spawn(len(designs)))):
        train = tuple(trial_seq.spawn(2)[0] for trial_seq in design_seq.spawn(trials))
        references, decisions, *per_method = design_seq.spawn(2 + methods)
        best = tuple(tuple(a) for a in optimal[d]) if optimal is not None else ()
        jobs.append(
            ConfirmJob(d, d, tasks, probe, best, dict(screened or {}), train, references, decisions, tuple(per_method))
        )
    return jobs


def run_design_trials(base: ConfirmBase, job: ConfirmJob, setup: TransferSetup | None = None) -> tuple[TrialOutcome, ...]:
    """Every trial of one design (a pure function of ``base`` and ``job``; ``setup``: the
    design's :func:`design_setup`, if already built)."""
    setup = setup if setup is not None else design_setup(base, job.tasks, job.probe_state)
    if len(job.methods) != len(base.methods):
        raise InvalidArgument(f"the job has seeds for {len(job.methods)} methods, the base measures {len(base.methods)}")
    qs = [train_all(setup, np.random.default_rng(seq)) for seq in job.train]
    n = setup.experiment.reference_episodes
    rng = np.random.default_rng(job.references)
    references = {
        "target_q_learning": setup.run_batched([setup.target_controller(q) for q in qs], n, rng),
        "core_test_projection": setup.run_batched([setup.core_controller(q) for q in qs], n, rng),
        "random": setup.run_batched([RandomController(setup.target.pomdp.n_actions) for _ in qs], n, rng),
    }
    methods: dict[str, tuple[Return, ...]] = {}
    for method, seq in zip(base.methods, job.methods):
        runs = method_setup(setup, method).run_validating_trials(
            qs, setup.experiment.episodes, np.random.default_rng(seq), offsets=method.offsets
        )
        methods[method.name] = tuple(r.result for r in runs)
    start, probe = _decisions(setup, qs[0], job, np.random.default_rng(job.decisions))
    paper = base.methods[0].name
    return tuple(
        TrialOutcome(
            job.design,
            t,
            {**{k: v[t] for k, v in references.items()}, "validating": methods[paper][t]},
            start if t == 0 else None,
            probe if t == 0 else None,
            {name: runs[t] for name, runs in methods.items()},
        )
        for t in range(len(qs))
    )


def _decisions(
    setup: TransferSetup, q: Mapping[str, CMACQ], job: ConfirmJob, rng: np.random.Generator
) -> tuple[StateSimilarity, StateSimilarity | None]:
    """Algorithm 3's decisions at the start and at the probe state (with trial 0's Q)."""
    target = setup.target.pomdp
    start = similarity_at(setup, q, target.start, rng, state="start", label="start")
    probe = None
    if job.probe_state is not None:
        cell = target.states.index(job.probe_state)
        probe = similarity_at(setup, q, corner(target, cell), rng, state=job.probe_state, label=job.probe_state)
    return start, probe


def run_confirm_job(base: ConfirmBase, job: ConfirmJob) -> ConfirmedDesign:
    """One design confirmed: its trials (:func:`run_design_trials`) judged (a pure function of
    ``base`` and ``job``)."""
    setup = design_setup(base, job.tasks, job.probe_state)
    outcomes = run_design_trials(base, job, setup)
    return _judge(setup, job.optimal, outcomes, job.screened, base.methods)


def _summary(runs: Sequence[Return], episodes: int) -> TrialSummary:
    return TrialSummary.from_trials([r.mean for r in runs], episodes, runs[0].returns if len(runs) == 1 else None)


def _summaries(outcomes: Sequence[TrialOutcome], setup: TransferSetup) -> dict[str, TrialSummary]:
    out = {}
    for key in (*_REFERENCES, "validating"):
        episodes = setup.experiment.episodes if key == "validating" else setup.experiment.reference_episodes
        out[key] = _summary([o.returns[key] for o in outcomes], episodes)
    return out


def _judge(
    setup: TransferSetup,
    optimal: Sequence[tuple[str, ...]],
    outcomes: Sequence[TrialOutcome],
    screened: Mapping[str, str],
    methods: Sequence[TransferMethod] = (PAPER,),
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
    per_method = {
        m.name: _summary([o.methods[m.name] for o in outcomes], setup.experiment.episodes) for m in methods
    }
    # the claims table's criterion (claim_validating_transfer), judged whether or not the spec states the figure
    converged = {name: intervals_overlap(s, summaries["target_q_learning"]) for name, s in per_method.items()}
    return ConfirmedDesign(tuple(claims), summaries, per_method, converged, tuple(outcomes))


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
    spec's trials, one job per design; ``optimal[d]``: design ``d``'s target optimal actions at
    the start (and the probe); ``screened``: the screen's generic claim names, start first.
    Same ``seed``, same result, whatever runs the jobs (``progress``: one step a design)."""
    if not designs:
        return ()
    jobs = confirm_jobs(
        designs, base.setup.experiment.trials, seed, optimal=optimal, screened=screened, methods=len(base.methods)
    )
    runner = executor if executor is not None else executor_for(workers)
    return tuple(run_jobs(run_confirm_job, base, jobs, executor=runner, progress=progress))
