"""Task models and training for the transfer experiments (paper sec. 5).

:func:`prepare` turns a spec into a :class:`TransferSetup`: every task's exact
and float PSR, the validating-test matrices M^K_V and the core-test projection
matrices M^T_{Q^S}, the spec's parameters and its ``paper:`` block.
:func:`train_all` trains every task's CMAC Q-function.

Randomness: every function takes a seed or a ``numpy.random.Generator``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from psrverify.params import ChoiceParams, ExperimentParams  # ExperimentParams re-exported: it lives in psrverify.params
from psrverify.errors import InvalidArgument, SpecError
from psrverify.notation import Steps, format_paper
from psrverify.planning.bounds import MDPBound, mdp_bound
from psrverify.planning.evaluation import (
    BatchController,
    Controller,
    PSRGreedyController,
    Return,
    run_batched_episodes,
    run_episodes,
)
from psrverify.planning.qlearning import CMACQ, QLearningParams, train_q
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.build import build_psr
from psrverify.psr.model import FloatPSR, LinearPSR
from psrverify.transfer.core_tests import CoreTestProjectionController, ProjectedSource
from psrverify.transfer.genetic import GeneticParams
from psrverify.transfer.belief_offsets import BeliefOffsetProblem
from psrverify.transfer.choice import ChoiceSource, ValidatingChoice, choose_validating_tests, maze_optimal_actions
from psrverify.transfer.mapping import MappingChoice
from psrverify.transfer.offsets import OffsetProblem
from psrverify.transfer.projection import action_map, core_test_projection_matrix, encode_tests, validating_matrix
from psrverify.transfer.validating import (
    BatchedRun,
    QMDPSourcePolicy,
    ValidatingSource,
    ValidatingTestProjectionController,
    run_validating_episodes,
    run_validating_trials,
)

if TYPE_CHECKING:
    from psrverify.spec import Spec, Task

__all__ = [
    "ExperimentParams",
    "PAPER_TRIALS",
    "Progress",
    "SOURCE_POLICIES",
    "TaskModel",
    "TransferSetup",
    "apply_choice",
    "choose_tests",
    "prepare",
    "spec_with_chosen_tests",
    "train_all",
    "trial_seeds",
    "with_validating_tests",
]

Progress = Callable[[int, int], None]

#: Trials per point in the paper's sweeps (sec. 5); a run with fewer is *reduced* and its
#: verdicts are marked indicative.
PAPER_TRIALS = 10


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
    #: The Pocman maze and parameters it was built from (None for other models).
    maze: Maze | None = None
    pocman: PocmanParams | None = None
    #: For a source: ``"identity"`` or ``"auto"`` (the spec's ``mapping:``).
    mapping: str = "identity"

    def describe(self, steps: Encoded) -> str:
        return self.pomdp.describe(steps)

    @cached_property
    def optimal_actions(self) -> tuple[tuple[str, ...], ...]:
        """Every optimal action of each state (the exact maze MDP; ``()`` at the pellet), named
        as :attr:`pomdp` names them (after a mapping: the target's names of the same indices)."""
        actions = _optimal_actions(self.name, self.role, self.maze, self.pocman)
        if self.pomdp.actions == DIRECTIONS:
            return actions
        rename = dict(zip(DIRECTIONS, self.pomdp.actions))  # a maze's POMDP has the actions N, E, S, W
        return tuple(tuple(rename[a] for a in row) for row in actions)


def _optimal_actions(
    name: str, role: str | None, maze: Maze | None, pocman: PocmanParams | None
) -> tuple[tuple[str, ...], ...]:
    """A task's exact optimal actions per state; a task without a maze has no exactly solved
    policy: a :class:`SpecError`."""
    if maze is None or pocman is None:
        raise SpecError(
            f"{role or 'task'} {name!r} has no maze: its optimal actions cannot be solved exactly, "
            "so validating tests cannot be chosen from it (validating_tests: auto needs Pocman tasks)"
        )
    return maze_optimal_actions(maze, pocman)


#: Step 4 of Algorithm 3: the source's own CMAC Q-learning (the paper), or the QMDP control.
SOURCE_POLICIES = ("q_learning", "qmdp")


@dataclass(frozen=True, eq=False)
class TransferSetup:
    """Everything the transfer algorithms need about a spec, computed once (picklable).

    Attributes:
        spec_name: the spec's name; spec_path: where it was read from.
        target, sources: the tasks (sources in spec order).
        validating_tests, validating_texts: the validating tests V (name pairs; as written).
        target_validating: M^T_V, ``[r_T, |V|]``.
        source_validating: M^{S_i}_V per source.
        core_projections: M^T_{Q^{S_i}} per source, ``[r_T, r_{S_i}]``.
        probe_state: the target state of the paper's red dot, or None.
        mappings: per source, the mapping it was relabelled by (or None).
        planning, genetic, experiment: the spec's parameters.
        paper: the spec's ``paper:`` block (the figures the claims compare with).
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
    paper: Mapping[str, object] = field(default_factory=dict)
    spec_path: str = ""
    #: ``"file:line: paper.x"`` of every key of the ``paper:`` block (for error messages).
    paper_where: Mapping[str, str] = field(default_factory=dict)
    #: Each source's chosen mapping into the target's letters (None: matched by name), from
    #: :func:`psrverify.experiments.mapping.map_sources`; empty = all None.
    mappings: tuple[MappingChoice | None, ...] = ()
    #: The spec's hand-coded validating tests (kept when the tests in use were chosen).
    hand_coded_tests: tuple[Steps, ...] = ()
    hand_coded_texts: tuple[str, ...] = ()
    #: How the tests are chosen when the spec says ``auto`` (None: the spec lists them).
    choice_params: ChoiceParams | None = None
    #: The choice that gave the tests in use (None: the hand-coded tests), and its cost.
    validating_choice: ValidatingChoice | None = None
    choice_seconds: float = 0.0

    def where_in_spec(self, key_path: str) -> str:
        """The location of ``key_path`` (or of its nearest enclosing key) in the spec file."""
        path = key_path
        while path:
            if path in self.paper_where:
                return self.paper_where[path]
            path = path.rpartition(".")[0]
        return f"{self.spec_path}: {key_path}"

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

    def source_bound(self, source: TaskModel) -> MDPBound:
        """The MDP values of a source over the episode horizon (for the QMDP control)."""
        return mdp_bound(source.pomdp, rewards=source.rewards, terminal=source.terminal, horizon=self.planning.episode_steps)

    def validating_controller(
        self,
        q: Mapping[str, CMACQ],
        params: GeneticParams | None = None,
        *,
        exhaustive_length: int | None = None,
        source_policy: str = "q_learning",
        offsets: str = "history",
    ) -> ValidatingTestProjectionController:
        """Algorithm 3 with every source's Q (``params`` default: the spec's).

        Controls: ``exhaustive_length`` takes the exhaustive optimum offsets instead of the
        genetic search's; ``source_policy="qmdp"`` acts with QMDP on the source's belief
        after the offset instead of the source's Q-learning.  ``offsets="belief"`` takes the
        optimal source belief over the simplex of its states instead of a history offset
        (:mod:`psrverify.transfer.belief_offsets`)."""
        params = params or self.genetic
        if source_policy not in SOURCE_POLICIES:
            raise InvalidArgument(f"source_policy must be one of {', '.join(SOURCE_POLICIES)}, got {source_policy!r}")
        sources = tuple(
            ValidatingSource(
                s.name,
                OffsetProblem.create(s.psr, m, params),
                q[s.name],
                action_map(s.pomdp, self.target.pomdp),
                QMDPSourcePolicy(s.pomdp.to_float(), self.source_bound(s)) if source_policy == "qmdp" else None,
                self.belief_problem(s) if offsets == "belief" else None,
            )
            for s, m in zip(self.sources, self.source_validating)
        )
        return ValidatingTestProjectionController(
            self.target.psr,
            self.target_validating,
            sources,
            params,
            exhaustive_length=exhaustive_length,
            offsets=offsets,
        )

    def belief_problem(self, source: TaskModel) -> BeliefOffsetProblem:
        """A source's states' exact predictions of its core tests and the validating tests."""
        tests = encode_tests(source.pomdp, self.validating_tests, what="validating test")
        return BeliefOffsetProblem.create(source.pomdp, source.exact_psr.core_tests, tests)

    def run_validating(
        self,
        q: Mapping[str, CMACQ],
        episodes: int,
        rng: np.random.Generator,
        params: GeneticParams | None = None,
        progress: Progress | None = None,
        *,
        exhaustive_length: int | None = None,
        source_policy: str = "q_learning",
        offsets: str = "history",
    ) -> BatchedRun:
        """Algorithm 3 in the target, ``experiment.batch`` episodes in lockstep."""
        controller = self.validating_controller(
            q, params, exhaustive_length=exhaustive_length, source_policy=source_policy, offsets=offsets
        )
        return run_validating_episodes(
            controller,
            self.target.pomdp,
            rewards=self.target.rewards,
            terminal=self.target.terminal,
            episodes=episodes,
            max_steps=self.planning.episode_steps,
            rng=rng,
            batch=self.experiment.batch,
            progress=progress,
        )

    def run_validating_trials(
        self,
        qs: Sequence[Mapping[str, CMACQ]],
        episodes: int,
        rng: np.random.Generator,
        *,
        offsets: str = "history",
    ) -> tuple[BatchedRun, ...]:
        """Algorithm 3 with the spec's search for several trials at once (one per Q-function
        set of ``qs``): ``episodes`` episodes each, all ``experiment.batch`` at a time in
        lockstep, one search per step for every trial's episodes (each trial acts with its
        own source Q).  The sources' offset problems are built once and shared."""
        first = self.validating_controller(qs[0], offsets=offsets)
        controllers = [first] + [
            ValidatingTestProjectionController(
                self.target.psr,
                self.target_validating,
                tuple(replace(s, q=q[s.name]) for s in first.sources),
                first.params,
                offsets=offsets,
            )
            for q in qs[1:]
        ]
        return run_validating_trials(
            controllers,
            self.target.pomdp,
            rewards=self.target.rewards,
            terminal=self.target.terminal,
            episodes=episodes,
            max_steps=self.planning.episode_steps,
            rng=rng,
            batch=self.experiment.batch,
        )

    def run_batched(
        self, controllers: Sequence[BatchController], episodes: int, rng: np.random.Generator
    ) -> tuple[Return, ...]:
        """:meth:`run` for controllers on the target's PSR state (one per trial), all their
        episodes in lockstep (:func:`~psrverify.planning.evaluation.run_batched_episodes`)."""
        return run_batched_episodes(
            self.target.pomdp,
            self.target.psr,
            controllers,
            rewards=self.target.rewards,
            terminal=self.target.terminal,
            episodes=episodes,
            max_steps=self.planning.episode_steps,
            rng=rng,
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


def _task_model(task: Task, psr: LinearPSR) -> TaskModel:
    if task.rewards is None or task.terminal is None:
        raise SpecError(
            f"task {task.name!r} has no rewards per observation: transfer needs Pocman tasks "
            "(maze:), whose observations carry the reward"
        )
    return TaskModel(
        name=task.name,
        role=task.role,
        pomdp=task.pomdp,
        exact_psr=psr,
        psr=psr.to_float(),
        rewards=np.asarray(task.rewards, dtype=np.float64),
        terminal=np.asarray(task.terminal, dtype=bool),
        maze=task.maze,
        pocman=task.pocman,
        mapping=task.mapping,
    )


def _plain(value: object) -> object:
    """``value`` with every (read-only) mapping made a dict, so that the setup pickles (the
    spec freezes its ``paper:`` block as ``MappingProxyType``)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


def prepare(spec: Spec, psrs: Mapping[str, LinearPSR] | None = None) -> TransferSetup:
    """A :class:`TransferSetup` from a loaded spec (``psrs``: already built exact PSRs by task name;
    the others are built here by complete discovery).  When the spec says
    ``validating_tests: auto`` the tests in use are chosen (:func:`apply_choice`) and the
    hand-coded ones, if listed, are kept beside them."""
    target = spec.target
    sources = spec.sources
    if target is None or not sources:
        raise SpecError(f"spec {spec.name!r} needs a target and at least one source for transfer")
    if not spec.validating_tests and spec.validating_auto is None:
        raise SpecError(f"spec {spec.name!r} lists no validating_tests (Algorithm 3 needs them; or say 'auto')")
    built = dict(psrs or {})
    for task in (*sources, target):
        if task.name not in built:
            built[task.name] = build_psr(task.pomdp)
    tmodel = _task_model(target, built[target.name])
    smodels = tuple(_task_model(s, built[s.name]) for s in sources)
    tests = tuple(spec.validating_tests)
    texts = tuple(spec.validating_test_texts) or tuple(format_paper(t) for t in tests)
    setup = TransferSetup(
        spec_name=spec.name,
        target=tmodel,
        sources=smodels,
        validating_tests=tests,
        validating_texts=texts,
        target_validating=validating_matrix(tmodel.pomdp, tmodel.exact_psr, tests),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in smodels),
        core_projections=tuple(
            core_test_projection_matrix(s.pomdp, s.exact_psr, tmodel.pomdp, tmodel.exact_psr) for s in smodels
        ),
        probe_state=spec.probe_state,
        planning=spec.planning,
        genetic=spec.genetic,
        experiment=spec.experiment,
        paper={str(k): _plain(v) for k, v in spec.paper.items()},
        spec_path=str(spec.path),
        paper_where={key: spec.where(key) for key in spec.lines if key == "paper" or key.startswith("paper.")},
        hand_coded_tests=tests,
        hand_coded_texts=texts,
        choice_params=spec.validating_auto,
    )
    return setup if spec.validating_auto is None else apply_choice(setup, spec.validating_auto)


def choose_tests(setup: TransferSetup, params: ChoiceParams | None = None, *, oracle: bool = False) -> ValidatingChoice:
    """Validating tests chosen from the sources' models and exact optimal actions and the
    target's model (:mod:`psrverify.transfer.choice`; ``params`` default: the setup's, else
    :class:`ChoiceParams`).  ``oracle=True`` is the yardstick that also reads the target's
    optimal actions: for reports beside the honest choice, never for transfer."""
    params = params or setup.choice_params or ChoiceParams()
    sources = tuple(ChoiceSource(s.name, s.pomdp, s.optimal_actions) for s in setup.sources)
    return choose_validating_tests(
        sources,
        setup.target.pomdp,
        max_length=params.max_length,
        count=params.count,
        criterion="oracle" if oracle else params.criterion,
        target_length=params.target_length,
        target_optimal=setup.target.optimal_actions if oracle else None,
    )


def spec_with_chosen_tests(spec: Spec, params: ChoiceParams | None = None) -> Spec:
    """``spec`` with its validating tests replaced by the chosen ones (:func:`choose_tests` on
    the spec's own design; ``params`` default: the spec's, else :class:`ChoiceParams`): what
    ``designs --validating auto`` screens every design with."""
    params = params or spec.validating_auto or ChoiceParams()
    target = spec.target
    if target is None or not spec.sources:
        raise SpecError(f"spec {spec.name!r} needs a target and at least one source to choose validating tests")
    sources = tuple(ChoiceSource(t.name, t.pomdp, _optimal_actions(t.name, t.role, t.maze, t.pocman)) for t in spec.sources)
    choice = choose_validating_tests(
        sources, target.pomdp, max_length=params.max_length, count=params.count, criterion=params.criterion,
        target_length=params.target_length,
    )
    return replace(spec, validating_tests=choice.tests, validating_test_texts=choice.texts, validating_auto=None)


def apply_choice(setup: TransferSetup, params: ChoiceParams | None = None) -> TransferSetup:
    """``setup`` with the chosen validating tests in use (:func:`choose_tests`), the choice and
    its cost in seconds recorded; the hand-coded tests stay in ``hand_coded_tests``."""
    params = params or setup.choice_params or ChoiceParams()
    start = time.perf_counter()
    choice = choose_tests(setup, params)
    seconds = time.perf_counter() - start
    chosen = with_validating_tests(setup, choice.tests, choice.texts)
    return replace(chosen, choice_params=params, validating_choice=choice, choice_seconds=seconds)


def with_validating_tests(setup: TransferSetup, tests: tuple[Steps, ...], texts: tuple[str, ...]) -> TransferSetup:
    """``setup`` with validating tests ``tests`` (in the target's letters; ``texts`` as shown):
    M^T_V and every source's M^{S_i}_V recomputed exactly (a source's letters are the
    target's names, after any mapping :func:`~psrverify.experiments.methods.method_setup` applied)."""
    if len(tests) != len(texts) or not tests:
        raise InvalidArgument(f"validating tests need one text each and at least one test, got {len(tests)} / {len(texts)}")
    return replace(
        setup,
        validating_tests=tests,
        validating_texts=texts,
        target_validating=validating_matrix(setup.target.pomdp, setup.target.exact_psr, tests),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in setup.sources),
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

