"""The results of the commands, as typed values: what ``check``, ``predict``, ``equivalent``
and ``reproduce`` established, before :mod:`psrverify.report` turns it into output.

The check run (tasks, planning, the transfer run and its controls), a prediction, an
equivalence proof, and a reproduction with its claims.  The values they are made of are
defined beside the code that computes them: :class:`~psrverify.checks.CheckResult`,
:class:`~psrverify.facts.FactResult`, :class:`~psrverify.planning.evaluation.Return`, the
sweeps (:class:`~psrverify.experiments.sweeps.Sweeps`,
:class:`~psrverify.experiments.sweeps.TrialSummary`), the similarities and bounds of
:mod:`~psrverify.experiments.similarity`, and the design sweep of ``designs``
(:class:`~psrverify.experiments.designs.DesignSweep`).  The values here name only their
types, so that reading a result does not load the code that computes one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TYPE_CHECKING

from psrverify.checks import CheckResult
from psrverify.facts import FactResult
from psrverify.params import FITNESS_VARIANTS
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.discovery.closure import Discovery
from psrverify.psr.equivalence import Equivalence, describe_steps
from psrverify.psr.automaton import LinearAutomaton
from psrverify.psr.l2distance import L2Distance
from psrverify.psr.learning import Learned
from psrverify.psr.learning_checks import LearnedCheck
from psrverify.psr.mapping import MappingSearch
from psrverify.psr.model import LinearPSR
from psrverify.spec import Spec

if TYPE_CHECKING:  # types only: computing them loads scipy and the experiments
    from psrverify.experiments.coverage import Coverage
    from psrverify.experiments.similarity import (
        SimilarityByState,
        StateSimilarity,
        TaskDiscriminability,
        ValidatingProbability,
    )
    from psrverify.experiments.chosen_tests import ChoiceComparison
    from psrverify.experiments.future_work import FutureWork
    from psrverify.experiments.stopping import Stopped
    from psrverify.experiments.sweeps import Sweeps
    from psrverify.planning.evaluation import Return
    from psrverify.planning.qlearning import CMACQ
    from psrverify.transfer.mapping import MappingChoice

__all__ = [
    "TaskVerification",
    "PlanningResult",
    "CheckRun",
    "CheckTransfer",
    "Prediction",
    "EquivalenceSide",
    "EquivalenceRun",
    "Claim",
    "Reproduction",
]


# --------------------------------------------------------------------- check
@dataclass(frozen=True, eq=False)
class TaskVerification:
    """Everything ``check`` established about one task's PSR."""

    name: str
    role: str | None
    pomdp: POMDP
    discovery: Discovery
    adl_rank: int
    adl_rounds: int
    float_rank: int
    psr: LinearPSR
    checks: tuple[CheckResult, ...]
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def core_tests(self) -> tuple[str, ...]:
        return tuple(self.pomdp.describe(t) for t in self.psr.core_tests)


@dataclass(frozen=True, eq=False)
class PlanningResult:
    """Returns of CMAC Q-learning beside its floor and ceiling, for one task.

    ``returns`` maps policy name (random, cmac_q, qmdp, pbvi, mdp) to a
    :class:`~psrverify.planning.evaluation.Return`; ``mdp_expected`` is the MDP
    bound's exact expected return and ``pbvi_bound`` PBVI's value at the start.
    Every value is over ``max_steps`` steps (the horizon); ``discount`` is the model's
    (``None``: undiscounted, Pocman) and ``tail_bound`` = ``discount^H · max|R| / (1 - discount)``,
    how far a discounted H-step value can be from the infinite-horizon one.  ``qmdp_bound``
    is ``max_a b0 · Q_MDP,H(·, a)``, an upper bound on the optimal H-step value at the start
    (``pbvi_bound`` a lower one).
    """

    returns: dict[str, Return]
    mdp_expected: float
    pbvi_bound: float
    training_seconds: float
    updates: int
    episodes: int
    max_steps: int
    discount: float | None = None
    tail_bound: float | None = None
    qmdp_bound: float | None = None


@dataclass(frozen=True, eq=False)
class CheckRun:
    """The whole ``check`` of a spec: every task verified, planned and the transfer compared."""

    source: str
    spec: Spec
    seed: int
    tasks: tuple[TaskVerification, ...]
    planning: dict[str, PlanningResult]
    transfer: CheckTransfer | None
    #: The trained CMAC Q-functions by task name (transfer reuses the sources').
    q_functions: Mapping[str, CMACQ] = field(default_factory=dict)
    #: The spec's machine-checked facts (:func:`psrverify.facts.check_facts`), each verified exactly.
    facts: tuple[FactResult, ...] = ()
    #: Tasks with rewards whose planning stopped (a file's float PSR whose Eq. (1) drifts), by name: why.
    planning_skipped: Mapping[str, str] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(t.passed for t in self.tasks) and all(f.holds for f in self.facts)


# ------------------------------------------------------------------- predict
@dataclass(frozen=True)
class Prediction:
    """The answer of ``predict``: P(test | history) from the POMDP and from its PSR, exactly."""

    model: str
    task: str
    history: str
    test: str
    pomdp: Fraction
    psr: Fraction
    rank: int

    @property
    def equal(self) -> bool:
        return self.pomdp == self.psr


# ---------------------------------------------------------------- equivalent
@dataclass(frozen=True, eq=False)
class EquivalenceSide:
    """One model of ``equivalent``: what the user named, and the model read from it."""

    argument: str
    task: str
    #: A POMDP, an exact PSR, or a float PSR (a learned one) as its automaton.
    model: POMDP | LinearPSR | LinearAutomaton
    #: A Pocman task's sensor directions (reading-bit order), for ``--map auto``; else None.
    sensors: tuple[str, ...] | None = None

    @property
    def kind(self) -> str:
        if isinstance(self.model, LinearAutomaton):
            return self.model.kind
        return "POMDP" if isinstance(self.model, POMDP) else "PSR"

    @property
    def size(self) -> int:
        """States of a POMDP, core tests of a PSR (the rank of a float PSR)."""
        if isinstance(self.model, LinearAutomaton):
            return self.model.dimension - 1
        return self.model.n_states if isinstance(self.model, POMDP) else self.model.rank


@dataclass(frozen=True, eq=False)
class EquivalenceRun:
    """``psrverify equivalent A B``: both models, the verdict, and where the time went.

    With ``--map auto``, ``mapping`` is the search (:func:`psrverify.psr.mapping.find_mapping`)
    and ``result`` its ``verdict``: the proof under the mapping found, the counterexample of
    the first candidate decided, or None when every bijection broke an exact invariant.
    """

    a: EquivalenceSide
    b: EquivalenceSide
    result: Equivalence | None
    seconds: Mapping[str, float]
    mapping: MappingSearch | None = None

    @property
    def passed(self) -> bool:
        if self.mapping is not None:
            return self.mapping.found
        return self.result is not None and self.result.equivalent

    def describe(self, steps: Encoded) -> str:
        """A history or test of the counterexample (indices of model A) in A's names."""
        return describe_steps(steps, self.a.model.actions, self.a.model.observations)


@dataclass(frozen=True, eq=False)
class DistanceRun:
    """``psrverify distance A B``: both models and their discounted L2 distance
    (:mod:`psrverify.psr.l2distance`), with where the time went."""

    a: EquivalenceSide
    b: EquivalenceSide
    result: L2Distance
    seconds: Mapping[str, float]


@dataclass(frozen=True, eq=False)
class LearnRun:
    """``psrverify learn MODEL``: the model, the PSR learned from its samples, and its
    verification against the model (:mod:`psrverify.psr.learning_checks`)."""

    side: EquivalenceSide
    learned: Learned
    check: LearnedCheck
    seed: int
    seconds: Mapping[str, float]


# ------------------------------------------------------------ check transfer
@dataclass(frozen=True)
class CheckTransfer:
    """The quick transfer run of ``check`` (all returns in the target).

    Attributes:
        target_q_learning: greedy on the target's own CMAC Q.
        core_test_projection: Algorithm 2.
        validating_test_projection: Algorithm 3 at the spec's genetic settings.
        random: uniformly random actions (the floor).
        decision_ms: milliseconds per Algorithm 3 decision (amortised over the episodes run
            in lockstep; one decision alone takes about 10 ms on SET-2, see the benchmark).
        fitness: the fitness variant used.
        sources_chosen: how many decisions each source won.
        controls: Algorithm 3 with one part replaced: ``qmdp_source`` (QMDP on the source
            instead of its Q-learning) and ``exhaustive_offsets`` (the exhaustive optimum up to
            ``exhaustive_length`` instead of the genetic search).
        discriminability: max_s P(v | s) per task and validating test, with warnings.
        indicative: the run was reduced (``--quick``): its comparisons are indicative only.
        mappings: per source (name, its chosen mapping into the target's letters, or None when
            matched by name), :func:`psrverify.experiments.mapping.map_sources`.
        coverage: the target's states whose optimal actions no source offers, by name and
            under the mappings (:mod:`psrverify.experiments.coverage`), or None (not mazes).
        validating_choice: the validating tests chosen automatically beside the hand-coded ones
            (None: a task has no maze, so no exactly solved policy).
        source_distances: each source's exact L2 distance to the target; the control
            ``closest_source`` runs Algorithm 3 with the closest one only.
    """

    target_q_learning: Return
    core_test_projection: Return
    validating_test_projection: Return
    random: Return
    decision_ms: float
    fitness: str
    sources_chosen: dict[str, int] = field(default_factory=dict)
    controls: dict[str, Return] = field(default_factory=dict)
    discriminability: tuple[TaskDiscriminability, ...] = ()
    indicative: bool = False
    mappings: tuple[tuple[str, MappingChoice | None], ...] = ()
    coverage: Coverage | None = None
    validating_choice: ChoiceComparison | None = None
    #: Per source (name, D: its exact discounted L2 distance to the target, as transfer sees it:
    #: after its mapping), :func:`psrverify.experiments.check_run.source_distances`.
    source_distances: tuple[tuple[str, float], ...] = ()

    @property
    def warnings(self) -> tuple[str, ...]:
        from psrverify.experiments.similarity import discriminability_warnings

        return discriminability_warnings(self.discriminability)


# ----------------------------------------------------------------- reproduce
@dataclass(frozen=True)
class Claim:
    """One statement of the paper next to what was measured.

    ``holds`` is True/False where the comparison is meaningful, None where it is
    informational (the paper gives no number, or the measurement is missing).
    ``key`` is the ``paper:`` entry the figure came from; ``indicative`` marks a
    verdict from a reduced run (``--quick``, fewer trials than the paper's).
    """

    name: str
    paper_value: str
    measured: str
    holds: bool | None
    note: str = ""
    key: str = ""
    indicative: bool = False


@dataclass(frozen=True)
class Reproduction:
    """Everything ``reproduce`` measures for one spec.

    Attributes:
        similarity: Fig. 3 in each fitness variant (the spec's variant first).
        start, probe: the decisions at the start belief and at the probe state
            (the paper's red dot), in the spec's variant.
        by_variant: the same two decisions in every variant.
        probabilities: the validating tests' exact probabilities from each task's start.
        discriminability: max_s P(v | s) per task and validating test, with warnings.
        sweeps: Figs. 4 and 5 with references and controls.
        claims: the claims table.
        indicative: a reduced run (``--quick`` or fewer trials than the paper's): the
            claims' verdicts are indicative only.
        stopped: why the run ended early (None: it ran to the end); then ``start`` is None
            if no fitness variant's analyses finished, and ``similarity``, ``by_variant``,
            ``probabilities``, ``discriminability`` and the sweeps hold what finished.
        designs: the design-sensitivity section (each claim over the designs the paper's
            text allows), or None when ``reproduce`` was given neither ``--designs`` nor
            ``--design-box``.
    """

    spec_name: str
    seed: int
    similarity: tuple[SimilarityByState, ...]
    start: StateSimilarity | None
    probe: StateSimilarity | None
    by_variant: tuple[tuple[str, StateSimilarity, StateSimilarity | None], ...]
    probabilities: tuple[ValidatingProbability, ...]
    sweeps: Sweeps
    claims: tuple[Claim, ...]
    seconds: float = field(default=0.0)
    discriminability: tuple[TaskDiscriminability, ...] = ()
    indicative: bool = False
    stopped: Stopped | None = None
    #: The design-sensitivity section (:func:`psrverify.experiments.design_section.design_section`), or None.
    designs: Mapping[str, object] | None = None
    #: The section "The paper's future work" (:mod:`psrverify.experiments.future_work`), or None
    #: when it was not run (stopped before it).
    future_work: FutureWork | None = None
    #: Per source (name, the mapping it was relabelled by, or None: by name), as in :class:`CheckTransfer`.
    mappings: tuple[tuple[str, MappingChoice | None], ...] = ()

    @property
    def warnings(self) -> tuple[str, ...]:
        from psrverify.experiments.similarity import discriminability_warnings

        return discriminability_warnings(self.discriminability)

    @property
    def partial(self) -> bool:
        """The run stopped before its end (:attr:`stopped`)."""
        return self.stopped is not None

    @property
    def finished(self) -> tuple[str, ...]:
        """The parts of the run that finished, by name (the sweeps' settings with all their trials)."""
        out = []
        if self.probabilities:
            out.append("validating tests' exact probabilities")
        if self.discriminability:
            out.append("discriminability bounds")
        out += [f"Fig. 3 and the decisions, {variant} fitness" for variant, _, _ in self.by_variant]
        return (*out, *self.sweeps.finished)

    @property
    def missing(self) -> tuple[str, ...]:
        """The parts that did not finish (empty for a complete run)."""
        if self.stopped is None:
            return ()
        out = []
        if not self.probabilities:
            out.append("validating tests' exact probabilities")
        if not self.discriminability:
            out.append("discriminability bounds")
        done = {variant for variant, _, _ in self.by_variant}
        out += [f"Fig. 3 and the decisions, {v} fitness" for v in FITNESS_VARIANTS if v not in done]
        return (*out, *self.sweeps.missing)
