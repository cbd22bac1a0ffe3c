"""The paper's experiments and sweeps (sec. 5, Figs. 3-5), as functions returning values.

* :func:`prepare` turns a spec into a :class:`TransferSetup`: every task's exact
  and float PSR, the validating-test matrices M^K_V and the core-test
  projection matrices M^T_{Q^S}.
* :func:`run_check_transfer` is the quick run of ``check``: target CMAC
  Q-learning, core-test projection (Algorithm 2) and validating-test projection
  (Algorithm 3) returns in the target.
* :func:`similarity_by_state` is Fig. 3: for each target cell, the target belief
  concentrated on it, each source's best offset and similarity, the choice.
* :func:`run_sweeps` is Figs. 4 and 5: return against generations (population
  fixed) and against population (generations fixed), averaged over trials,
  next to target Q-learning, core-test projection, random and PBVI.
* :func:`paper_claims` puts the paper's numbers next to what was measured.
* :func:`run_reproduce` runs all of it.

Randomness: every function takes a seed or a ``numpy.random.Generator``.  The
sweeps split their work into jobs (one per trial and setting) whose seeds come
from ``numpy.random.SeedSequence(seed).spawn``, so results do not depend on how
many worker processes run them.  A trial trains every task's CMAC Q-function
from its own seed; each job of the trial retrains it from that seed (0.1 s a
task) rather than shipping it.

Episode counts (measured on SET-2, 2 cores, ``OPENBLAS_NUM_THREADS=1``): one
Algorithm 3 decision alone at the paper's settings (2 sources, population 50,
30 generations) takes about 10 ms; with 50 episodes in lockstep
(:func:`~psrverify.transfer.validating.run_validating_episodes`) about 3 ms
each.  On SET-2 transfer fails, so every episode runs its 100 steps: one
decision at each of the sweeps' 13 settings costs about 28 ms together, i.e.
about 2.8 s per episode of every setting.  Hence the defaults:
``ExperimentParams.episodes`` = 20 validating-test episodes per trial and
setting (10 trials: 200 episodes per point; the whole SET-2 ``run_reproduce``
took 266 s on 2 workers), ``reference_episodes`` = 100 for the cheap
references, and ``check_episodes`` = 50 in ``check`` (``run_check_transfer``
on SET-2: 12 s).  Set ``OPENBLAS_NUM_THREADS=1`` before numpy loads: worker
processes inherit the parent's BLAS threads.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from fractions import Fraction

import numpy as np
from scipy import stats

from psrverify.errors import SpecError
from psrverify.notation import Steps, format_paper
from psrverify.planning.bounds import PBVIController, mdp_bound, pbvi
from psrverify.planning.evaluation import (
    Controller,
    PSRGreedyController,
    RandomController,
    Return,
    run_episodes,
)
from psrverify.planning.qlearning import CMACQ, QLearningParams, train_q
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.model import FloatPSR, LinearPSR, build_psr
from psrverify.transfer.core_tests import CoreTestProjectionController, ProjectedSource
from psrverify.transfer.genetic import (
    FITNESS_VARIANTS,
    GeneticParams,
    OffsetProblem,
    exhaustive_offset,
)
from psrverify.transfer.projection import (
    action_map,
    core_test_projection_matrix,
    correlation,
    encode_tests,
    validating_matrix,
)
from psrverify.transfer.validating import (
    BatchedRun,
    ValidatingSource,
    ValidatingTestProjectionController,
    run_validating_episodes,
)

__all__ = [
    "ExperimentParams",
    "TaskModel",
    "TransferSetup",
    "prepare",
    "train_all",
    "CheckTransfer",
    "run_check_transfer",
    "SourceMatch",
    "StateSimilarity",
    "SimilarityByState",
    "similarity_at",
    "similarity_by_state",
    "ValidatingProbability",
    "validating_probabilities",
    "TrialSummary",
    "SweepPoint",
    "Sweeps",
    "run_sweeps",
    "Claim",
    "paper_claims",
    "Reproduction",
    "run_reproduce",
    "trial_seeds",
    "to_jsonable",
]

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class ExperimentParams:
    """Settings of the transfer experiments.

    Attributes:
        trials: independent repetitions averaged in the sweeps (paper: 10).
        episodes: validating-test transfer episodes per trial and setting in the sweeps
            (20: see the module docstring for the time budget).
        generations_sweep: generation counts for Fig. 4 (population fixed).
        population_sweep: population sizes for Fig. 5 (generations fixed).
        exhaustive_length: histories up to this length are enumerated to find
            the true optimum of the offset search.
        check_length: PSR == POMDP is checked on all tests and histories up to this
            length; ``None`` (the default) picks the longest lengths whose table has at
            most :data:`psrverify.checks.DEFAULT_BUDGET` predictions.
        seed: the default seed of every random choice.
        check_episodes: validating-test transfer episodes in ``check``.
        reference_episodes: episodes per trial of each reference policy in the sweeps
            (target Q-learning, core-test projection, random, PBVI: they are cheap).
        pbvi_points: belief points of the PBVI reference policy.
        batch: validating-test transfer episodes run in lockstep (one vectorised search
            for all of them at every step).
    """

    trials: int = 10
    episodes: int = 20
    generations_sweep: tuple[int, ...] = (1, 5, 10, 20, 30, 50)
    population_sweep: tuple[int, ...] = (5, 10, 20, 30, 50, 80)
    exhaustive_length: int = 3
    check_length: int | None = None
    seed: int = 0
    check_episodes: int = 50
    reference_episodes: int = 100
    pbvi_points: int = 100
    batch: int = 50


def to_jsonable(value: object) -> object:
    """A result value as JSON-ready data: dataclasses as dicts, Fractions as their text
    (exact), tuples as lists, numpy scalars as Python numbers, :class:`Return` and
    :class:`TrialSummary` in their ``to_dict`` shape."""
    if isinstance(value, (Return, TrialSummary)):
        return value.to_dict()
    if isinstance(value, Fraction):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        out = {f: to_jsonable(getattr(value, f)) for f in value.__dataclass_fields__}  # type: ignore[attr-defined]
        for name in ("gap", "value"):
            if isinstance(getattr(type(value), name, None), property):
                out[name] = to_jsonable(getattr(value, name))
        return out
    return value


# ===================================================================== setup
@dataclass(frozen=True, eq=False)
class TaskModel:
    """One task as the experiments use it (picklable: exact model, float PSR, rewards)."""

    name: str
    role: str | None
    pomdp: POMDP
    exact_psr: LinearPSR
    psr: FloatPSR
    rewards: np.ndarray
    terminal: np.ndarray

    def describe(self, steps: Encoded) -> str:
        return self.pomdp.describe(steps)


@dataclass(frozen=True, eq=False)
class TransferSetup:
    """Everything the transfer algorithms need about a spec, computed once.

    Attributes:
        spec_name: the spec's name.
        target, sources: the tasks (sources in spec order).
        validating_tests, validating_texts: the validating tests V (name pairs; as written).
        target_validating: M^T_V, ``[r_T, |V|]``.
        source_validating: M^{S_i}_V per source.
        core_projections: M^T_{Q^{S_i}} per source, ``[r_T, r_{S_i}]``.
        probe_state: the target state of the paper's red dot, or None.
        planning, genetic, experiment: the spec's parameters.
    """

    spec_name: str
    target: TaskModel
    sources: tuple[TaskModel, ...]
    validating_tests: tuple[Steps, ...]
    validating_texts: tuple[str, ...]
    target_validating: np.ndarray
    source_validating: tuple[np.ndarray, ...]
    core_projections: tuple[np.ndarray, ...]
    probe_state: str | None
    planning: QLearningParams
    genetic: GeneticParams
    experiment: ExperimentParams

    @property
    def tasks(self) -> tuple[TaskModel, ...]:
        return (*self.sources, self.target)

    def target_controller(self, q: Mapping[str, CMACQ]) -> PSRGreedyController:
        """Greedy on the target's own CMAC Q (the 'regular approach' of sec. 5)."""
        return PSRGreedyController(self.target.psr, q[self.target.name])

    def core_controller(self, q: Mapping[str, CMACQ]) -> CoreTestProjectionController:
        """Algorithm 2 with every source's Q."""
        sources = [
            ProjectedSource(s.name, m, q[s.name], action_map(s.pomdp, self.target.pomdp))
            for s, m in zip(self.sources, self.core_projections)
        ]
        return CoreTestProjectionController(self.target.psr, sources)

    def validating_sources(self, q: Mapping[str, CMACQ], params: GeneticParams | None = None) -> tuple[ValidatingSource, ...]:
        params = params or self.genetic
        return tuple(
            ValidatingSource(
                s.name,
                OffsetProblem.create(s.psr, m, params),
                q[s.name],
                action_map(s.pomdp, self.target.pomdp),
            )
            for s, m in zip(self.sources, self.source_validating)
        )

    def validating_controller(
        self,
        q: Mapping[str, CMACQ],
        params: GeneticParams | None = None,
        *,
        exhaustive_length: int | None = None,
    ) -> ValidatingTestProjectionController:
        """Algorithm 3 with every source's Q (``params`` default: the spec's)."""
        params = params or self.genetic
        return ValidatingTestProjectionController(
            self.target.psr,
            self.target_validating,
            self.validating_sources(q, params),
            params,
            exhaustive_length=exhaustive_length,
        )

    def run_validating(
        self,
        q: Mapping[str, CMACQ],
        episodes: int,
        rng: np.random.Generator,
        params: GeneticParams | None = None,
        progress: Progress | None = None,
    ) -> BatchedRun:
        """Algorithm 3 in the target, ``experiment.batch`` episodes in lockstep."""
        return run_validating_episodes(
            self.validating_controller(q, params),
            self.target.pomdp,
            rewards=self.target.rewards,
            terminal=self.target.terminal,
            episodes=episodes,
            max_steps=self.planning.episode_steps,
            rng=rng,
            batch=self.experiment.batch,
            progress=progress,
        )

    def run(
        self,
        controller: Controller,
        episodes: int,
        rng: np.random.Generator,
        progress: Progress | None = None,
    ) -> Return:
        """Episodes of ``controller`` in the target (end at the pellet or after ``episode_steps``)."""
        return run_episodes(
            self.target.pomdp,
            controller,
            rewards=self.target.rewards,
            terminal=self.target.terminal,
            episodes=episodes,
            max_steps=self.planning.episode_steps,
            rng=rng,
            progress=progress,
        )


def _task_model(task: object, psr: LinearPSR) -> TaskModel:
    if task.rewards is None or task.terminal is None:  # type: ignore[attr-defined]
        raise SpecError(
            f"task {task.name!r} has no rewards per observation: transfer needs Pocman tasks "  # type: ignore[attr-defined]
            "(maze:), whose observations carry the reward"
        )
    return TaskModel(
        name=task.name,  # type: ignore[attr-defined]
        role=task.role,  # type: ignore[attr-defined]
        pomdp=task.pomdp,  # type: ignore[attr-defined]
        exact_psr=psr,
        psr=psr.to_float(),
        rewards=np.asarray(task.rewards, dtype=np.float64),  # type: ignore[attr-defined]
        terminal=np.asarray(task.terminal, dtype=bool),  # type: ignore[attr-defined]
    )


def prepare(spec: object, psrs: Mapping[str, LinearPSR] | None = None) -> TransferSetup:
    """A :class:`TransferSetup` from a loaded spec (``psrs``: already built exact PSRs by task name;
    the others are built here by complete discovery)."""
    target = spec.target  # type: ignore[attr-defined]
    sources = spec.sources  # type: ignore[attr-defined]
    if target is None or not sources:
        raise SpecError(f"spec {spec.name!r} needs a target and at least one source for transfer")  # type: ignore[attr-defined]
    if not spec.validating_tests:  # type: ignore[attr-defined]
        raise SpecError(f"spec {spec.name!r} lists no validating_tests (Algorithm 3 needs them)")  # type: ignore[attr-defined]
    built = dict(psrs or {})
    for task in (*sources, target):
        if task.name not in built:
            built[task.name] = build_psr(task.pomdp)
    tmodel = _task_model(target, built[target.name])
    smodels = tuple(_task_model(s, built[s.name]) for s in sources)
    tests = tuple(spec.validating_tests)  # type: ignore[attr-defined]
    return TransferSetup(
        spec_name=spec.name,  # type: ignore[attr-defined]
        target=tmodel,
        sources=smodels,
        validating_tests=tests,
        validating_texts=tuple(spec.validating_test_texts) or tuple(format_paper(t) for t in tests),  # type: ignore[attr-defined]
        target_validating=validating_matrix(tmodel.pomdp, tmodel.exact_psr, tests),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in smodels),
        core_projections=tuple(
            core_test_projection_matrix(s.pomdp, s.exact_psr, tmodel.pomdp, tmodel.exact_psr) for s in smodels
        ),
        probe_state=spec.probe_state,  # type: ignore[attr-defined]
        planning=spec.planning,  # type: ignore[attr-defined]
        genetic=spec.genetic,  # type: ignore[attr-defined]
        experiment=spec.experiment,  # type: ignore[attr-defined]
    )


def train_all(
    setup: TransferSetup, rng: np.random.Generator, progress: Progress | None = None
) -> dict[str, CMACQ]:
    """CMAC Q-learning (sec. 5) in every task, sources first then the target, from ``rng``."""
    out = {}
    tasks = setup.tasks
    for i, task in enumerate(tasks):
        out[task.name] = train_q(task.psr, task.pomdp, task.rewards, task.terminal, setup.planning, rng)
        if progress is not None:
            progress(i + 1, len(tasks))
    return out


def trial_seeds(seed: int, trials: int) -> list[np.random.SeedSequence]:
    """One independent :class:`numpy.random.SeedSequence` per trial."""
    return np.random.SeedSequence(seed).spawn(trials)


# ===================================================================== check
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
    """

    target_q_learning: Return
    core_test_projection: Return
    validating_test_projection: Return
    random: Return
    decision_ms: float
    fitness: str
    sources_chosen: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """The ``"transfer"`` object of the ``check --json`` output (DESIGN.md)."""
        return {
            "target_q_learning": self.target_q_learning.to_dict(),
            "core_test_projection": self.core_test_projection.to_dict(),
            "validating_test_projection": self.validating_test_projection.to_dict(),
            "random": self.random.to_dict(),
            "decision_ms": self.decision_ms,
            "fitness": self.fitness,
            "sources_chosen": dict(self.sources_chosen),
        }


def run_check_transfer(
    spec: object,
    rng: np.random.Generator,
    *,
    setup: TransferSetup | None = None,
    q: Mapping[str, CMACQ] | None = None,
    progress: Progress | None = None,
) -> CheckTransfer:
    """Target Q-learning, core-test projection and validating-test projection returns.

    ``q`` may hold already trained Q-functions by task name (missing ones are
    trained here, from ``rng``); ``progress(done, total)`` counts episodes.
    """
    setup = setup or prepare(spec)
    q = dict(q or {})
    missing = [t for t in setup.tasks if t.name not in q]
    for task in missing:
        q[task.name] = train_q(task.psr, task.pomdp, task.rewards, task.terminal, setup.planning, rng)
    cheap = setup.planning.episodes
    slow = setup.experiment.check_episodes
    total = 3 * cheap + slow

    def tick(base: int) -> Progress | None:
        if progress is None:
            return None
        return lambda d, _t: progress(base + d, total)

    target_q = setup.run(setup.target_controller(q), cheap, rng, tick(0))
    core = setup.run(setup.core_controller(q), cheap, rng, tick(cheap))
    rand = setup.run(RandomController(setup.target.pomdp.n_actions), cheap, rng, tick(2 * cheap))
    validating = setup.run_validating(q, slow, rng, progress=tick(3 * cheap))
    return CheckTransfer(
        target_q_learning=target_q,
        core_test_projection=core,
        validating_test_projection=validating.result,
        random=rand,
        decision_ms=validating.decision_ms,
        fitness=setup.genetic.fitness,
        sources_chosen=dict(zip((s.name for s in setup.sources), validating.sources_chosen)),
    )


# ================================================================ similarity
@dataclass(frozen=True)
class SourceMatch:
    """One source's best offset against one target configuration (Algorithm 3, steps 2-3).

    Attributes:
        source: the source's name.
        offset: H_o in the paper's notation; ``history`` in the source's indices.
        similarity: the fitness of H_o (Eq. (s2) in the variant used): what picks the source.
        probability: P(H_o) from the source's start.
        dot: chi^S · chi^T (the paper's "distance"); cosine: cos(chi^S, chi^T).
        correlation: Pearson correlation of chi^S and chi^T (the paper's "0.902 / 0.001").
        projection: chi^S(V, H_o).
        action: the source's greedy action at b^S(H_o).
        exhaustive_offset, exhaustive_similarity: the true optimum over all possible
            histories up to ``exhaustive_length`` (the genetic search's gap is their difference).
        exhaustive_length: that length.
    """

    source: str
    offset: str
    history: Encoded
    similarity: float
    probability: float
    dot: float
    cosine: float
    correlation: float
    projection: tuple[float, ...]
    action: str
    exhaustive_offset: str
    exhaustive_similarity: float
    exhaustive_length: int

    @property
    def gap(self) -> float:
        """How far the genetic search fell short of the exhaustive optimum (negative: it found a
        better, longer history than any the enumeration reached)."""
        return self.exhaustive_similarity - self.similarity


@dataclass(frozen=True)
class StateSimilarity:
    """The transfer decision for one target configuration.

    Attributes:
        state: what the target belief is (a state name such as ``r3c1``, or ``start``).
        label: its number in the figures (the maze's state label), or ``start``.
        prediction: the target's prediction vector P(Q^T | b) = b U_Q (exact, then rounded).
        chi_target: chi^T(V | b) = b u_v for each validating test (from the POMDP, exact then rounded).
        psr_consistent: whether the PSR's projection P(Q|b) @ M^T_V gives the same
            (it need not when b lies outside the span of reachable beliefs).
        matches: one per source.
        chosen: the source picked (highest similarity); action: its action.
    """

    state: str
    label: str
    prediction: tuple[float, ...]
    chi_target: tuple[float, ...]
    psr_consistent: bool
    matches: tuple[SourceMatch, ...]
    chosen: str
    action: str


@dataclass(frozen=True)
class SimilarityByState:
    """Fig. 3: the similarity of each source to each target state, in one fitness variant."""

    fitness: str
    sources: tuple[str, ...]
    states: tuple[StateSimilarity, ...]


def _exact_belief_terms(pomdp: POMDP, belief: Sequence[Fraction], tests: Sequence[Encoded]) -> tuple[Fraction, ...]:
    out = []
    for t in tests:
        u = pomdp.outcome_vector(t)
        out.append(sum((b * x for b, x in zip(belief, u) if b), Fraction(0)))
    return tuple(out)


def similarity_at(
    setup: TransferSetup,
    q: Mapping[str, CMACQ],
    belief: Sequence[Fraction],
    rng: np.random.Generator,
    *,
    state: str,
    label: str,
    params: GeneticParams | None = None,
) -> StateSimilarity:
    """Algorithm 3's decision for an exact target belief (offsets by the genetic search,
    with the exhaustive optimum up to ``exhaustive_length`` beside them)."""
    params = params or setup.genetic
    target = setup.target
    v_tests = encode_tests(target.pomdp, setup.validating_tests, what="validating test")
    prediction = np.array([float(x) for x in _exact_belief_terms(target.pomdp, belief, target.exact_psr.core_tests)])
    chi = np.array([float(x) for x in _exact_belief_terms(target.pomdp, belief, v_tests)])
    consistent = bool(np.allclose(prediction @ setup.target_validating, chi, rtol=1e-9, atol=1e-12))
    controller = setup.validating_controller(q, params)
    decision = controller.decide_projection(chi, rng)
    matches = []
    for source, vs, offset in zip(setup.sources, controller.sources, decision.offsets):
        length = min(setup.experiment.exhaustive_length, vs.problem.max_length)
        ex = exhaustive_offset(
            vs.problem, chi, length=length, variant=params.fitness, min_probability=params.min_probability
        ).best
        matches.append(
            SourceMatch(
                source=source.name,
                offset=source.describe(offset.history),
                history=offset.history,
                similarity=offset.fitness,
                probability=offset.probability,
                dot=offset.dot,
                cosine=offset.cosine,
                correlation=correlation(offset.projection, chi),
                projection=tuple(float(x) for x in offset.projection),
                action=source.pomdp.actions[vs.q.greedy(offset.prediction)],
                exhaustive_offset=source.describe(ex.history),
                exhaustive_similarity=ex.fitness,
                exhaustive_length=length,
            )
        )
    return StateSimilarity(
        state=state,
        label=label,
        prediction=tuple(prediction.tolist()),
        chi_target=tuple(chi.tolist()),
        psr_consistent=consistent,
        matches=tuple(matches),
        chosen=setup.sources[decision.source].name,
        action=target.pomdp.actions[decision.action],
    )


def _corner(pomdp: POMDP, state: int) -> tuple[Fraction, ...]:
    return tuple(Fraction(int(i == state)) for i in range(pomdp.n_states))


def similarity_by_state(
    setup: TransferSetup,
    q: Mapping[str, CMACQ],
    rng: np.random.Generator,
    *,
    params: GeneticParams | None = None,
) -> SimilarityByState:
    """Fig. 3: for every target state, the belief concentrated on it and Algorithm 3's decision."""
    params = params or setup.genetic
    pomdp = setup.target.pomdp
    labels = pomdp.state_labels or tuple(str(i + 1) for i in range(pomdp.n_states))
    rows = tuple(
        similarity_at(setup, q, _corner(pomdp, s), rng, state=pomdp.states[s], label=labels[s], params=params)
        for s in range(pomdp.n_states)
    )
    return SimilarityByState(fitness=params.fitness, sources=tuple(s.name for s in setup.sources), states=rows)


@dataclass(frozen=True)
class ValidatingProbability:
    """P(v | start) of one validating test in one task, exactly (DESIGN gap 4)."""

    test: str
    task: str
    probability: Fraction

    @property
    def value(self) -> float:
        return float(self.probability)


def validating_probabilities(setup: TransferSetup) -> tuple[ValidatingProbability, ...]:
    """Every validating test's exact probability from the start state of every task (target first)."""
    out = []
    for task in (setup.target, *setup.sources):
        encoded = encode_tests(task.pomdp, setup.validating_tests, what="validating test")
        for text, test in zip(setup.validating_texts, encoded):
            out.append(ValidatingProbability(text, task.name, task.pomdp.probability(test)))
    return tuple(out)


# ==================================================================== sweeps
@dataclass(frozen=True)
class TrialSummary:
    """A method's return averaged over trials: mean of the per-trial mean returns and the
    Student-t 95 % interval across trials (so Q-learning's variability counts)."""

    mean: float
    ci95: tuple[float, float]
    trials: int
    episodes: int
    trial_means: tuple[float, ...]

    @classmethod
    def from_trials(
        cls, means: Sequence[float], episodes: int, returns: Sequence[float] | None = None
    ) -> TrialSummary:
        """From per-trial means; with a single trial the interval is the per-episode one of
        its ``returns`` (zero width if they are not given)."""
        values = np.asarray(means, dtype=np.float64)
        n = values.shape[0]
        if n == 0:
            raise SpecError("a trial summary needs at least one trial")
        mean = float(values.mean())
        if n == 1:
            if returns is not None and len(returns) >= 2:
                ci = Return.from_returns(returns).ci95
                return cls(mean, (float(ci[0]), float(ci[1])), 1, episodes, (mean,))
            return cls(mean, (mean, mean), 1, episodes, (mean,))
        sd = float(values.std(ddof=1))
        half = float(stats.t.ppf(0.975, n - 1)) * sd / np.sqrt(n) if sd > 0 else 0.0
        return cls(mean, (float(mean - half), float(mean + half)), n, episodes, tuple(values.tolist()))

    def to_dict(self) -> dict[str, object]:
        return {
            "mean": self.mean,
            "ci95": [self.ci95[0], self.ci95[1]],
            "episodes": self.episodes * self.trials,
            "trials": self.trials,
            "trial_means": list(self.trial_means),
        }


@dataclass(frozen=True)
class SweepPoint:
    """Validating-test transfer at one (population, generations) setting."""

    population: int
    generations: int
    result: TrialSummary


@dataclass(frozen=True)
class Sweeps:
    """Figs. 4 and 5 with their references (returns in the target).

    Attributes:
        generations: return against generations at population ``fixed_population`` (Fig. 4).
        population: return against population at ``fixed_generations`` generations (Fig. 5).
        variants: validating-test transfer at the fixed setting for each fitness variant.
        target_q_learning, core_test_projection, random, pbvi: the references.
        mdp_expected_return: the MDP bound's exact expected return from the start.
        decision_ms: Algorithm 3's milliseconds per decision at the fixed setting (amortised
            over the episodes run in lockstep; median over trials).
        workers, seconds: how it was run.
    """

    fitness: str
    fixed_population: int
    fixed_generations: int
    generations: tuple[SweepPoint, ...]
    population: tuple[SweepPoint, ...]
    variants: tuple[tuple[str, TrialSummary], ...]
    target_q_learning: TrialSummary
    core_test_projection: TrialSummary
    random: TrialSummary
    pbvi: TrialSummary
    mdp_expected_return: float
    decision_ms: float
    episodes: int
    trials: int
    workers: int
    seconds: float

    def at(self, population: int, generations: int, fitness: str | None = None) -> TrialSummary | None:
        """The result at one setting (in the sweeps' variant unless ``fitness`` is given), or None."""
        fitness = fitness or self.fitness
        if fitness == self.fitness:
            for p in (*self.generations, *self.population):
                if (p.population, p.generations) == (population, generations):
                    return p.result
        if (population, generations) == (self.fixed_population, self.fixed_generations):
            return dict(self.variants).get(fitness)
        return None


@dataclass(frozen=True)
class _Job:
    index: int
    trial: int
    kind: str  # "baselines" or "validating"
    population: int
    generations: int
    fitness: str
    train: np.random.SeedSequence
    evaluate: np.random.SeedSequence


_WORKER_SETUP: TransferSetup | None = None


def _init_worker(setup: TransferSetup) -> None:
    global _WORKER_SETUP
    _WORKER_SETUP = setup


def _run_job(job: _Job, setup: TransferSetup | None = None) -> tuple[_Job, dict[str, object]]:
    setup = setup or _WORKER_SETUP
    if setup is None:
        raise RuntimeError("sweep worker used before _init_worker")
    q = train_all(setup, np.random.default_rng(job.train))
    rng = np.random.default_rng(job.evaluate)
    if job.kind == "baselines":
        episodes = setup.experiment.reference_episodes
        target = setup.target
        policy = pbvi(
            target.pomdp,
            rewards=target.rewards,
            terminal=target.terminal,
            horizon=setup.planning.episode_steps,
            rng=rng,
            points=setup.experiment.pbvi_points,
        )
        return job, {
            "target_q_learning": setup.run(setup.target_controller(q), episodes, rng),
            "core_test_projection": setup.run(setup.core_controller(q), episodes, rng),
            "random": setup.run(RandomController(target.pomdp.n_actions), episodes, rng),
            "pbvi": setup.run(PBVIController(target.pomdp, policy), episodes, rng),
        }
    params = replace(setup.genetic, population=job.population, generations=job.generations, fitness=job.fitness)
    run = setup.run_validating(q, setup.experiment.episodes, rng, params)
    return job, {"validating": run.result, "decision_ms": run.decision_ms}


def _settings(setup: TransferSetup) -> list[tuple[int, int, str]]:
    """The distinct (population, generations, fitness) settings of the sweeps, in a fixed order."""
    g = setup.genetic
    out: list[tuple[int, int, str]] = []
    for gens in setup.experiment.generations_sweep:
        out.append((g.population, gens, g.fitness))
    for pop in setup.experiment.population_sweep:
        out.append((pop, g.generations, g.fitness))
    for variant in FITNESS_VARIANTS:
        out.append((g.population, g.generations, variant))
    seen: set[tuple[int, int, str]] = set()
    unique = []
    for s in out:
        if s not in seen:
            seen.add(s)
            unique.append(s)
    return unique


def run_sweeps(
    setup: TransferSetup,
    *,
    seed: int,
    workers: int = 1,
    progress: Progress | None = None,
) -> Sweeps:
    """Figs. 4 and 5 (module docstring): ``trials`` trials, each training every task's Q from its
    own seed and running ``episodes`` episodes per method and setting; ``workers`` processes."""
    t0 = time.perf_counter()
    exp = setup.experiment
    if exp.trials < 1:
        raise SpecError(f"the sweeps need at least 1 trial, got {exp.trials}")
    settings = _settings(setup)
    jobs: list[_Job] = []
    for t, trial_seq in enumerate(trial_seeds(seed, exp.trials)):
        train_seq, eval_seq = trial_seq.spawn(2)
        eval_seqs = eval_seq.spawn(len(settings) + 1)
        g = setup.genetic
        jobs.append(_Job(len(jobs), t, "baselines", g.population, g.generations, g.fitness, train_seq, eval_seqs[0]))
        for j, (pop, gens, variant) in enumerate(settings):
            jobs.append(_Job(len(jobs), t, "validating", pop, gens, variant, train_seq, eval_seqs[j + 1]))
    results: list[tuple[_Job, dict[str, object]]] = []
    if workers <= 1:
        for i, job in enumerate(jobs):
            results.append(_run_job(job, setup))
            if progress is not None:
                progress(i + 1, len(jobs))
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(setup,)) as pool:
            futures = [pool.submit(_run_job, job) for job in jobs]
            for i, future in enumerate(as_completed(futures)):
                results.append(future.result())
                if progress is not None:
                    progress(i + 1, len(jobs))
    results.sort(key=lambda r: r[0].index)

    def summary(kind: str, key: str, setting: tuple[int, int, str] | None = None) -> TrialSummary:
        runs: list[Return] = [
            values[key]  # type: ignore[misc]
            for job, values in results
            if job.kind == kind and (setting is None or (job.population, job.generations, job.fitness) == setting)
        ]
        episodes = exp.episodes if kind == "validating" else exp.reference_episodes
        return TrialSummary.from_trials([r.mean for r in runs], episodes, runs[0].returns if len(runs) == 1 else None)

    g = setup.genetic
    fixed = (g.population, g.generations, g.fitness)
    latency = [
        float(values["decision_ms"])  # type: ignore[arg-type]
        for job, values in results
        if job.kind == "validating" and (job.population, job.generations, job.fitness) == fixed
    ]
    target = setup.target
    bound = mdp_bound(
        target.pomdp, rewards=target.rewards, terminal=target.terminal, horizon=setup.planning.episode_steps
    )
    return Sweeps(
        fitness=g.fitness,
        fixed_population=g.population,
        fixed_generations=g.generations,
        generations=tuple(
            SweepPoint(g.population, n, summary("validating", "validating", (g.population, n, g.fitness)))
            for n in exp.generations_sweep
        ),
        population=tuple(
            SweepPoint(p, g.generations, summary("validating", "validating", (p, g.generations, g.fitness)))
            for p in exp.population_sweep
        ),
        variants=tuple(
            (v, summary("validating", "validating", (g.population, g.generations, v))) for v in FITNESS_VARIANTS
        ),
        target_q_learning=summary("baselines", "target_q_learning"),
        core_test_projection=summary("baselines", "core_test_projection"),
        random=summary("baselines", "random"),
        pbvi=summary("baselines", "pbvi"),
        mdp_expected_return=bound.expected_return,
        decision_ms=float(np.median(latency)) if latency else float("nan"),
        episodes=exp.episodes,
        trials=exp.trials,
        workers=max(1, workers),
        seconds=time.perf_counter() - t0,
    )


# ==================================================================== claims
@dataclass(frozen=True)
class Claim:
    """One statement of the paper next to what was measured.

    ``holds`` is True/False where the comparison is meaningful, None where it is
    informational (the paper gives no number, or the measurement is missing).
    """

    name: str
    paper_value: str
    measured: str
    holds: bool | None
    note: str = ""


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def _ci(r: TrialSummary | Return) -> str:
    return f"{r.mean:.2f} [{r.ci95[0]:.2f}, {r.ci95[1]:.2f}]"


def _shortest_to_pellet(task: TaskModel) -> int | None:
    """Fewest steps with positive probability from a start state to a terminal observation."""
    pomdp = task.pomdp
    starts = [s for s, p in enumerate(pomdp.start) if p]
    steps = pomdp.step_matrices
    seen = set(starts)
    frontier = deque((s, 0) for s in starts)
    while frontier:
        s, d = frontier.popleft()
        for a in range(pomdp.n_actions):
            for o in range(pomdp.n_observations):
                for s2, p in enumerate(steps[a][o][s]):
                    if not p:
                        continue
                    if task.terminal[o]:
                        return d + 1
                    if s2 not in seen:
                        seen.add(s2)
                        frontier.append((s2, d + 1))
    return None


def _is_set2(setup: TransferSetup) -> bool:
    return setup.spec_name.lower().replace("-", "").replace("_", "") == "set2"


def paper_claims(
    setup: TransferSetup,
    *,
    start: StateSimilarity,
    probe: StateSimilarity | None,
    probabilities: Sequence[ValidatingProbability],
    sweeps: Sweeps | None = None,
    check: CheckTransfer | None = None,
    by_variant: Mapping[str, tuple[StateSimilarity, StateSimilarity | None]] | None = None,
) -> tuple[Claim, ...]:
    """The paper's claims (sec. 4.3, 5) next to the measurements.  SET-2's numbers
    (offsets, correlations, similarities, actions) are only compared for a spec named set2."""
    claims: list[Claim] = []
    set2 = _is_set2(setup)
    ranks = [s.exact_psr.rank for s in setup.sources]
    if set2:
        claims.append(
            Claim(
                "SET-2 core tests (sources, target)",
                "4 and 8",
                f"{', '.join(map(str, ranks))} and {setup.target.exact_psr.rank}",
                all(r == 4 for r in ranks) and setup.target.exact_psr.rank == 8,
                "exact complete discovery",
            )
        )
    else:
        set1 = setup.spec_name.lower().replace("-", "").replace("_", "") == "set1"
        claims.append(
            Claim(
                "core tests (sources, target)",
                "target: 6 free cells (SET-1)" if set1 else "not stated",
                f"{', '.join(map(str, ranks))} and {setup.target.exact_psr.rank} "
                f"(target states {setup.target.pomdp.n_states})",
                setup.target.pomdp.n_states == 6 if set1 else None,
            )
        )
    # Returns: core-test projection against target Q-learning and random; transfer against Q-learning.
    ref_q = sweeps.target_q_learning if sweeps else (check.target_q_learning if check else None)
    ref_core = sweeps.core_test_projection if sweeps else (check.core_test_projection if check else None)
    ref_rand = sweeps.random if sweeps else (check.random if check else None)
    transfer = (
        sweeps.at(sweeps.fixed_population, sweeps.fixed_generations)
        if sweeps
        else (check.validating_test_projection if check else None)
    )
    if ref_q and ref_core and ref_rand:
        claims.append(
            Claim(
                "core-test projection does not work well",
                "does not work well (sec. 4.3.1)",
                f"core-test {_ci(ref_core)}; target Q-learning {_ci(ref_q)}; random {_ci(ref_rand)}",
                ref_core.ci95[1] < ref_q.ci95[0],
                "holds = its interval lies below target Q-learning's",
            )
        )
    if ref_q and transfer:
        overlap = transfer.ci95[1] >= ref_q.ci95[0] and ref_q.ci95[1] >= transfer.ci95[0]
        claims.append(
            Claim(
                "validating-test transfer converges to the Q-learning return",
                "about 1.9, the Q-learning return (Figs. 4-5, population 50, 30 generations)",
                f"transfer {_ci(transfer)}; target Q-learning {_ci(ref_q)}",
                overlap,
                f"fitness {setup.genetic.fitness}; holds = the intervals overlap",
            )
        )
    if set2 and len(start.matches) >= 2:
        m1, m2 = start.matches[0], start.matches[1]
        claims.append(
            Claim(
                "projection correlation at the start (source-1 / source-2)",
                "0.902 / 0.001",
                f"correlation {m1.correlation:.3f} / {m2.correlation:.3f}; "
                f"dot {_fmt(m1.dot)} / {_fmt(m2.dot)}; cosine {m1.cosine:.3f} / {m2.cosine:.3f}",
                bool(m1.correlation >= 0.8 and abs(m2.correlation) <= 0.1),
                "DESIGN gap 3: the paper reports a correlation, the algorithm uses the dot product; "
                "holds = source-1 >= 0.8 and |source-2| <= 0.1",
            )
        )
        claims.append(
            Claim(
                "history offsets at the start (source-1 / source-2)",
                "(N0-1) / (E2-1)",
                f"{m1.offset} / {m2.offset} (exhaustive up to {m1.exhaustive_length}: "
                f"{m1.exhaustive_offset} / {m2.exhaustive_offset})",
                m1.offset == "(N0-1)" and m2.offset == "(E2-1)",
            )
        )
        claims.append(
            Claim(
                "action at the start",
                "South (from source-1)",
                f"{start.action} (from {start.chosen})",
                start.action == "S" and start.chosen == setup.sources[0].name,
            )
        )
    if set2 and probe is not None and len(probe.matches) >= 2:
        m1, m2 = probe.matches[0], probe.matches[1]
        claims.append(
            Claim(
                "history offsets at the red dot (source-1 / source-2)",
                "(S2-1)^2 / (N2-1)(W2-1)(N0-1)",
                f"{m1.offset} / {m2.offset} (exhaustive up to {m1.exhaustive_length}: "
                f"{m1.exhaustive_offset} / {m2.exhaustive_offset})",
                m1.offset == "(S2-1)^2" and m2.offset == "(N2-1)(W2-1)(N0-1)",
                f"red dot = probe_state {setup.probe_state}",
            )
        )
        claims.append(
            Claim(
                "action at the red dot (both sources after their offsets)",
                "East (East / East)",
                f"{probe.action} (from {probe.chosen}; {m1.action} / {m2.action})",
                probe.action == "E" and m1.action == "E" and m2.action == "E",
            )
        )
        others = ""
        if by_variant:
            parts = []
            for variant, (_, vprobe) in by_variant.items():
                if vprobe is not None and len(vprobe.matches) >= 2:
                    parts.append(
                        f"{variant}: {_fmt(vprobe.matches[0].similarity)} / {_fmt(vprobe.matches[1].similarity)}"
                    )
            others = "; ".join(parts)
        claims.append(
            Claim(
                "similarities at the red dot (source-1 / source-2)",
                "0.73 / 0.42",
                f"{_fmt(m1.similarity)} / {_fmt(m2.similarity)} ({setup.genetic.fitness})"
                + (f"; {others}" if others else ""),
                abs(m1.similarity - 0.73) <= 0.05 and abs(m2.similarity - 0.42) <= 0.05,
                "holds = both within 0.05 in the default fitness variant",
            )
        )
    # Return bounds: +2 best, -100 worst.
    shortest = _shortest_to_pellet(setup.target)
    step_reward = float(np.max(setup.target.rewards[~setup.target.terminal]))
    pellet_reward = float(np.max(setup.target.rewards[setup.target.terminal]))
    horizon = setup.planning.episode_steps
    worst = horizon * float(np.min(setup.target.rewards[~setup.target.terminal]))
    best = None if shortest is None else (shortest - 1) * step_reward + pellet_reward
    mdp = sweeps.mdp_expected_return if sweeps else None
    claims.append(
        Claim(
            "return bounds (best / worst)",
            "+2 / -100",
            (f"{best:+g} ({shortest} moves)" if best is not None else "pellet unreachable")
            + f" / {worst:+g}"
            + (f"; MDP bound's exact expected return {mdp:.3f}" if mdp is not None else ""),
            best == 2 and worst == -100,
            "best = shortest noise-free path; the MDP bound sees the state",
        )
    )
    target_probs = [p for p in probabilities if p.task == setup.target.name]
    if target_probs:
        claims.append(
            Claim(
                "validating tests' probabilities from the target's start",
                "not given" + (" (DESIGN gap 4: the fourth needs sensor noise or a slip)" if set2 else ""),
                "; ".join(f"{p.test}: {p.probability} ({p.value:.3g})" for p in target_probs),
                None,
                "exact fractions from the POMDP",
            )
        )
    return tuple(claims)


# ================================================================= reproduce
@dataclass(frozen=True)
class Reproduction:
    """Everything ``reproduce`` measures for one spec.

    Attributes:
        similarity: Fig. 3 in each fitness variant (the spec's variant first).
        start, probe: the decisions at the start belief and at the probe state
            (the paper's red dot), in the spec's variant.
        by_variant: the same two decisions in every variant.
        probabilities: the validating tests' exact probabilities from each task's start.
        sweeps: Figs. 4 and 5 with references.
        claims: the claims table.
    """

    spec_name: str
    seed: int
    similarity: tuple[SimilarityByState, ...]
    start: StateSimilarity
    probe: StateSimilarity | None
    by_variant: tuple[tuple[str, StateSimilarity, StateSimilarity | None], ...]
    probabilities: tuple[ValidatingProbability, ...]
    sweeps: Sweeps
    claims: tuple[Claim, ...]
    seconds: float = field(default=0.0)

    def to_dict(self) -> dict[str, object]:
        """Everything as JSON-ready data (:func:`to_jsonable`)."""
        return to_jsonable(self)  # type: ignore[return-value]


def _variant_order(default: str) -> tuple[str, ...]:
    return (default, *(v for v in FITNESS_VARIANTS if v != default))


def run_reproduce(
    spec: object,
    seed: int | None = None,
    workers: int = 1,
    progress: Progress | None = None,
    *,
    setup: TransferSetup | None = None,
) -> Reproduction:
    """The paper's analyses and sweeps for a spec (``seed`` default: ``experiment.seed``).

    The analyses (Fig. 3, the start and the probe state, in every fitness variant)
    use one Q-learning run of every task from the seed; the sweeps train their own,
    one per trial.  ``progress(done, total)`` counts the sweeps' jobs.
    """
    t0 = time.perf_counter()
    setup = setup or prepare(spec)
    seed = setup.experiment.seed if seed is None else seed
    analysis_seq, sweep_seed = np.random.SeedSequence(seed).spawn(2)
    train_seq, search_seq = analysis_seq.spawn(2)
    q = train_all(setup, np.random.default_rng(train_seq))
    target = setup.target
    probe_index = target.pomdp.states.index(setup.probe_state) if setup.probe_state else None
    labels = target.pomdp.state_labels or tuple(str(i + 1) for i in range(target.pomdp.n_states))
    similarity = []
    by_variant = []
    for variant, variant_seq in zip(_variant_order(setup.genetic.fitness), search_seq.spawn(len(FITNESS_VARIANTS))):
        params = replace(setup.genetic, fitness=variant)
        rng = np.random.default_rng(variant_seq)
        similarity.append(similarity_by_state(setup, q, rng, params=params))
        at_start = similarity_at(setup, q, target.pomdp.start, rng, state="start", label="start", params=params)
        at_probe = (
            similarity_at(
                setup,
                q,
                _corner(target.pomdp, probe_index),
                rng,
                state=setup.probe_state,  # type: ignore[arg-type]
                label=labels[probe_index],
                params=params,
            )
            if probe_index is not None
            else None
        )
        by_variant.append((variant, at_start, at_probe))
    sweeps = run_sweeps(setup, seed=int(sweep_seed.generate_state(1)[0]), workers=workers, progress=progress)
    probabilities = validating_probabilities(setup)
    _, start, probe = by_variant[0]
    claims = paper_claims(
        setup,
        start=start,
        probe=probe,
        probabilities=probabilities,
        sweeps=sweeps,
        by_variant={v: (s, p) for v, s, p in by_variant},
    )
    return Reproduction(
        spec_name=setup.spec_name,
        seed=seed,
        similarity=tuple(similarity),
        start=start,
        probe=probe,
        by_variant=tuple(by_variant),
        probabilities=probabilities,
        sweeps=sweeps,
        claims=claims,
        seconds=time.perf_counter() - t0,
    )
