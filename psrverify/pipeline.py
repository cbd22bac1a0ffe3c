"""What ``check`` does, as plain functions on values: spec -> verified PSRs -> results.

Nothing here formats output (that is :mod:`psrverify.report`); long steps
call an optional ``progress(description, done, total)`` callback.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from psrverify.checks import (
    CheckResult,
    PredictionTable,
    check_adl_complete,
    check_float_matches_exact,
    check_psr_equals_pomdp,
    check_psr_equals_pomdp_table,
    prediction_table,
)
from psrverify.facts import FactResult, check_facts
from psrverify.planning.qlearning import QLearningParams
from psrverify.pomdp import POMDP
from psrverify.psr.build import build_psr
from psrverify.psr.discovery.adl import adl
from psrverify.psr.discovery.closure import DEFAULT_FLOAT_TOLERANCE, Discovery, discover, discover_float
from psrverify.psr.equivalence import Equivalence, describe_steps, equivalent
from psrverify.psr.io import load_psr
from psrverify.psr.model import LinearPSR
from psrverify.spec import Spec

__all__ = [
    "TaskVerification",
    "verify_task",
    "PlanningResult",
    "plan_task",
    "CheckRun",
    "run_check",
    "quick_spec",
    "quick_reproduce_spec",
    "Progress",
    "PHASES",
    "EquivalenceSide",
    "EquivalenceRun",
    "split_model_argument",
    "load_equivalence_side",
    "run_equivalent",
]

#: ``progress(description, done, total)``; the CLI draws it with rich.
Progress = Callable[[str, int, int], None]

_T = TypeVar("_T")


class _Phases:
    """Runs named phases one after another: each one's time goes into :attr:`seconds`
    under its name, and ``progress(bar, 0, 1)`` / ``(bar, 1, 1)`` mark its start and end
    (``bar`` is the name, or ``prefix + name`` with underscores as spaces)."""

    def __init__(self, progress: Progress | None, prefix: str | None = None) -> None:
        self.progress = progress
        self.prefix = prefix
        self.seconds: dict[str, float] = {}

    def run(self, name: str, fn: Callable[[], _T]) -> _T:
        return self.run_reporting(name, lambda _tick: fn())

    def run_reporting(self, name: str, fn: Callable[[Callable[[int, int], None] | None], _T]) -> _T:
        """:meth:`run` for a phase that reports its own ``(done, total)`` on the phase's bar:
        ``fn`` gets the callback (None without a ``progress``)."""
        bar = name if self.prefix is None else self.prefix + name.replace("_", " ")
        progress = self.progress
        tick = None if progress is None else (lambda done, total: progress(bar, done, total))
        if progress is not None:
            progress(bar, 0, 1)
        t0 = time.perf_counter()
        value = fn(tick)
        self.seconds[name] = time.perf_counter() - t0
        if progress is not None:
            progress(bar, 1, 1)
        return value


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


#: The phases of :func:`verify_task`, in order (the keys of ``TaskVerification.seconds``).
PHASES = (
    "complete_discovery",
    "adl",
    "float_discovery",
    "build_psr",
    "proof",
    "table",
    "float_check",
)


def verify_task(
    pomdp: POMDP,
    *,
    role: str | None,
    rng: np.random.Generator,
    history_length: int | None = None,
    test_length: int | None = None,
    samples: int = 30,
    strict_lengths: bool = True,
    progress: Progress | None = None,
) -> TaskVerification:
    """Discover the task's PSR three ways (complete exact, the paper's ADL, float) and check it.

    ``rng`` feeds only the sampled pairs of the table check.  Table lengths beyond
    ``max_predictions`` are refused when ``strict_lengths`` (typed by the user), else cut down.  Each phase of
    :data:`PHASES` reports ``progress(f"{name}: {phase}", 0, 1)`` when it starts
    and ``(..., 1, 1)`` when it ends (one bar per phase); ``seconds`` holds each
    phase's time.
    """
    phases = _Phases(progress, prefix=f"{pomdp.name}: ")
    timed, reporting = phases.run, phases.run_reporting
    found = timed("complete_discovery", lambda: discover(pomdp))
    paper = reporting("adl", lambda tick: adl(pomdp, progress=tick))
    floating = timed("float_discovery", lambda: discover_float(pomdp))
    psr = reporting("build_psr", lambda tick: build_psr(pomdp, progress=tick))
    proof = reporting("proof", lambda tick: check_psr_equals_pomdp(pomdp, psr, progress=tick))

    def table_check(tick: Callable[[int, int], None] | None) -> tuple[PredictionTable, CheckResult]:
        table = prediction_table(
            pomdp, psr, history_length=history_length, test_length=test_length, strict=strict_lengths
        )
        return table, check_psr_equals_pomdp_table(pomdp, psr, table, rng=rng, samples=samples, progress=tick)

    table, by_table = reporting("table", table_check)
    float_check = timed(
        "float_check", lambda: check_float_matches_exact(pomdp, psr, table, floating.rank, DEFAULT_FLOAT_TOLERANCE)
    )
    return TaskVerification(
        name=pomdp.name,
        role=role,
        pomdp=pomdp,
        discovery=found,
        adl_rank=paper.discovery.rank,
        adl_rounds=len(paper.rounds),
        float_rank=floating.rank,
        psr=psr,
        checks=(proof, by_table, check_adl_complete(found.rank, paper.discovery.rank, len(paper.rounds)), float_check),
        seconds=phases.seconds,
    )


# ------------------------------------------------------------------ planning
@dataclass(frozen=True, eq=False)
class PlanningResult:
    """Returns of CMAC Q-learning beside its floor and ceiling, for one task.

    ``returns`` maps policy name (random, cmac_q, qmdp, pbvi, mdp) to a
    :class:`~psrverify.planning.evaluation.Return`; ``mdp_expected`` is the MDP
    bound's exact expected return and ``pbvi_bound`` PBVI's value at the start.
    """

    returns: dict[str, Any]
    mdp_expected: float
    pbvi_bound: float
    training_seconds: float
    updates: int
    episodes: int
    max_steps: int


def plan_task(
    task: Any,
    psr: LinearPSR,
    params: QLearningParams,
    rng: np.random.Generator,
    *,
    episodes: int | None = None,
    progress: Progress | None = None,
) -> tuple[PlanningResult, Any]:
    """Train CMAC Q-learning on the task (paper sec. 5) and evaluate it beside the reference policies.

    Returns the result and the trained Q-function (transfer reuses a source's).
    """
    from psrverify.planning.bounds import MDPController, PBVIController, QMDPController, mdp_bound, pbvi
    from psrverify.planning.evaluation import PSRGreedyController, RandomController, run_episodes
    from psrverify.planning.qlearning import train_q

    rewards = np.asarray(task.rewards, dtype=np.float64)
    terminal = np.asarray(task.terminal, dtype=bool)
    fpsr = psr.to_float()
    n_episodes = params.episodes if episodes is None else episodes

    def bar(label: str) -> Callable[[int, int], None] | None:
        return None if progress is None else (lambda done, total: progress(f"{task.name}: {label}", done, total))

    t0 = time.perf_counter()
    q = train_q(fpsr, task.pomdp, rewards, terminal, params, rng, progress=bar("Q-learning"))
    training = time.perf_counter() - t0
    bound = mdp_bound(task.pomdp, rewards=rewards, terminal=terminal, horizon=params.episode_steps)
    belief_policy = pbvi(task.pomdp, rewards=rewards, terminal=terminal, horizon=params.episode_steps, rng=rng)
    controllers: dict[str, Any] = {
        "random": RandomController(task.pomdp.n_actions),
        "cmac_q": PSRGreedyController(fpsr, q),
        "qmdp": QMDPController(task.pomdp, bound),
        "pbvi": PBVIController(task.pomdp, belief_policy),
        "mdp": MDPController(bound),
    }
    returns = {
        name: run_episodes(
            task.pomdp,
            controller,
            rewards=rewards,
            terminal=terminal,
            episodes=n_episodes,
            max_steps=params.episode_steps,
            rng=rng,
            progress=bar(f"evaluating {name}"),
        )
        for name, controller in controllers.items()
    }
    stats = getattr(q, "training", None)
    return (
        PlanningResult(
            returns=returns,
            mdp_expected=bound.expected_return,
            pbvi_bound=belief_policy.lower_bound,
            training_seconds=training,
            updates=int(getattr(stats, "updates", params.trajectories * params.trajectory_length * params.epochs)),
            episodes=n_episodes,
            max_steps=params.episode_steps,
        ),
        q,
    )


# --------------------------------------------------------------------- check
#: ``--quick``: evaluation episodes for planning and for the slow validating-test transfer.
QUICK_EPISODES, QUICK_TRANSFER_EPISODES = 30, 10


def quick_spec(spec: Any) -> Any:
    """The spec with fewer evaluation episodes (``--quick``); training is unchanged."""
    planning = dataclasses.replace(spec.planning, episodes=min(spec.planning.episodes, QUICK_EPISODES))
    experiment = dataclasses.replace(
        spec.experiment, check_episodes=min(spec.experiment.check_episodes, QUICK_TRANSFER_EPISODES)
    )
    return dataclasses.replace(spec, planning=planning, experiment=experiment)


def quick_reproduce_spec(spec: Any) -> Any:
    """``reproduce --quick``: two trials of tiny sweeps, for smoke tests (not for conclusions)."""
    experiment = dataclasses.replace(
        spec.experiment,
        trials=2,
        episodes=min(spec.experiment.episodes, 4),
        reference_episodes=min(spec.experiment.reference_episodes, 10),
        generations_sweep=tuple(sorted({1, min(5, spec.genetic.generations)})),
        population_sweep=tuple(sorted({5, min(10, spec.genetic.population)})),
        pbvi_points=min(spec.experiment.pbvi_points, 20),
    )
    genetic = dataclasses.replace(spec.genetic, population=min(spec.genetic.population, 10), generations=min(spec.genetic.generations, 5))
    return dataclasses.replace(spec, experiment=experiment, genetic=genetic)


@dataclass(frozen=True, eq=False)
class CheckRun:
    """The whole ``check`` of a spec: every task verified, planned and the transfer compared."""

    source: str
    spec: Any
    seed: int
    tasks: tuple[TaskVerification, ...]
    planning: dict[str, PlanningResult]
    transfer: Any | None
    #: The trained CMAC Q-functions by task name (transfer reuses the sources').
    q_functions: Mapping[str, Any] = field(default_factory=dict)
    #: The spec's machine-checked facts (:func:`psrverify.facts.check_facts`), each verified exactly.
    facts: tuple[FactResult, ...] = ()

    @property
    def passed(self) -> bool:
        return all(t.passed for t in self.tasks) and all(f.holds for f in self.facts)


def run_check(
    spec: Any,
    *,
    seed: int | None = None,
    quick: bool = False,
    length: int | None = None,
    planning: bool = True,
    progress: Progress | None = None,
) -> CheckRun:
    """Verify every task of ``spec``; where it has Pocman tasks, plan; where it has sources
    and a target, run both transfer algorithms.  Same seed, same results."""
    seed = spec.experiment.seed if seed is None else seed
    if quick:
        spec = quick_spec(spec)
    # Facts first: they are cheap, and a fact of an unknown kind is bad input to report
    # before minutes of work.
    facts = check_facts(spec) if isinstance(spec, Spec) else ()
    # Independent streams: the sampled checks never change training, and --quick
    # (fewer samples and episodes) leaves every Q-learning weight as it was.
    checks_root, training_root, transfer_root = np.random.SeedSequence(seed).spawn(3)
    check_seeds = checks_root.spawn(len(spec.tasks))
    training_seeds = training_root.spawn(len(spec.tasks))
    verified = []
    plans: dict[str, PlanningResult] = {}
    q_functions: dict[str, Any] = {}
    for i, task in enumerate(spec.tasks):
        if progress is not None:
            progress("verifying PSRs", i, len(spec.tasks))
        result = verify_task(
            task.pomdp,
            role=task.role,
            rng=np.random.default_rng(check_seeds[i]),
            history_length=length if length is not None else spec.experiment.check_length,
            test_length=length if length is not None else spec.experiment.check_length,
            samples=10 if quick else 30,
            strict_lengths=length is not None,
            progress=progress,
        )
        verified.append(result)
        if planning and task.rewards is not None:
            plans[task.name], q_functions[task.name] = plan_task(
                task,
                result.psr,
                spec.planning,
                np.random.default_rng(training_seeds[i]),
                progress=progress,
            )
    if progress is not None:
        progress("verifying PSRs", len(spec.tasks), len(spec.tasks))
    transfer = None
    if planning and spec.target is not None and spec.sources and spec.target.rewards is not None:
        from psrverify.experiments import prepare, run_check_transfer

        transfer = run_check_transfer(
            spec,
            np.random.default_rng(transfer_root),
            setup=prepare(spec, {t.name: t.psr for t in verified}),
            q=q_functions,
            progress=None if progress is None else (lambda d, t: progress("transfer in the target", d, t)),
            reduced=quick,
        )
    return CheckRun(
        facts=facts,
        source=str(spec.path),
        spec=spec,
        seed=seed,
        tasks=tuple(verified),
        planning=plans,
        transfer=transfer,
        q_functions=q_functions,
    )


# --------------------------------------------------------------- equivalent
@dataclass(frozen=True, eq=False)
class EquivalenceSide:
    """One model of ``equivalent``: what the user named, and the model read from it."""

    argument: str
    task: str
    model: POMDP | LinearPSR

    @property
    def kind(self) -> str:
        return "POMDP" if isinstance(self.model, POMDP) else "PSR"

    @property
    def size(self) -> int:
        """States of a POMDP, core tests of a PSR."""
        return self.model.n_states if isinstance(self.model, POMDP) else self.model.rank


@dataclass(frozen=True, eq=False)
class EquivalenceRun:
    """``psrverify equivalent A B``: both models, the verdict, and where the time went."""

    a: EquivalenceSide
    b: EquivalenceSide
    result: Equivalence
    seconds: Mapping[str, float]

    @property
    def passed(self) -> bool:
        return self.result.equivalent

    def describe(self, steps: Any) -> str:
        """A history or test of the counterexample (indices of model A) in A's names."""
        return describe_steps(steps, self.a.model.actions, self.a.model.observations)


def split_model_argument(argument: str) -> tuple[str, str | None]:
    """``spec.yaml:task`` -> (``spec.yaml``, ``task``); anything else -> (argument, None).

    Only a colon after a ``.yaml``/``.yml`` name splits, so other paths keep theirs.

    >>> split_model_argument("specs/set2.yaml:target")
    ('specs/set2.yaml', 'target')
    >>> split_model_argument("data/pomdp-files/hallway.POMDP")
    ('data/pomdp-files/hallway.POMDP', None)
    """
    path, colon, task = argument.rpartition(":")
    if colon and task and path.lower().endswith((".yaml", ".yml")):
        return path, task
    return argument, None


def load_equivalence_side(
    argument: str, *, task: str | None = None, renormalise: bool = False, option: str = "--task"
) -> EquivalenceSide:
    """Read one side of ``equivalent``: a ``.POMDP`` file, a YAML spec (its target, its only
    task, or ``spec.yaml:task`` / ``task``), or a saved PSR ``.json``."""
    from psrverify.errors import PsrVerifyError
    from psrverify.spec import load_model

    path, named = split_model_argument(argument)
    if task is not None and named is not None and task != named:
        raise PsrVerifyError(f"names task {named!r} but the option names {task!r}: give one", where=argument)
    chosen = task if task is not None else named
    if path.lower().endswith(".json"):
        if chosen is not None:
            raise PsrVerifyError("a saved PSR holds one model: it takes no task", where=argument)
        psr = load_psr(path)
        return EquivalenceSide(argument=argument, task=psr.name, model=psr)
    spec = load_model(path, renormalise=renormalise)
    picked = spec.task(chosen, option=option)
    return EquivalenceSide(argument=argument, task=picked.name, model=picked.pomdp)


def run_equivalent(
    a: str,
    b: str,
    *,
    task_a: str | None = None,
    task_b: str | None = None,
    renormalise: bool = False,
    progress: Progress | None = None,
) -> EquivalenceRun:
    """Prove two models equivalent or find their shortest distinguishing (history, test)."""
    phases = _Phases(progress)
    timed = phases.run
    side_a = timed("reading A", lambda: load_equivalence_side(a, task=task_a, renormalise=renormalise, option="--task-a"))
    side_b = timed("reading B", lambda: load_equivalence_side(b, task=task_b, renormalise=renormalise, option="--task-b"))
    result = phases.run_reporting("proof", lambda tick: equivalent(side_a.model, side_b.model, progress=tick))
    return EquivalenceRun(a=side_a, b=side_b, result=result, seconds=phases.seconds)
