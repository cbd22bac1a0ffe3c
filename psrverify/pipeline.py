"""What ``check`` does, as plain functions on values: spec -> verified PSRs -> results.

Nothing here formats output (that is :mod:`psrverify.report`); long steps
call an optional ``progress(description, done, total)`` callback.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from psrverify.checks import (
    CheckResult,
    check_adl_complete,
    check_float_matches_exact,
    check_psr_equals_pomdp,
    check_rank_at_most_states,
    prediction_table,
)
from psrverify.planning.qlearning import QLearningParams
from psrverify.pomdp import POMDP
from psrverify.psr.adl import adl
from psrverify.psr.closure import DEFAULT_FLOAT_TOLERANCE, Discovery, discover, discover_float
from psrverify.psr.model import LinearPSR, build_psr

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
]

#: ``progress(description, done, total)``; the CLI draws it with rich.
Progress = Callable[[str, int, int], None]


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


def verify_task(
    pomdp: POMDP,
    *,
    role: str | None,
    rng: np.random.Generator,
    history_length: int | None = None,
    test_length: int | None = None,
    samples: int = 30,
) -> TaskVerification:
    """Discover the task's PSR three ways (complete exact, the paper's ADL, float) and check it."""
    seconds: dict[str, float] = {}

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        value = fn()
        seconds[name] = time.perf_counter() - t0
        return value

    found = timed("complete_discovery", lambda: discover(pomdp))
    paper = timed("adl", lambda: adl(pomdp))
    floating = timed("float_discovery", lambda: discover_float(pomdp))
    psr = timed("build_psr", lambda: build_psr(pomdp))

    def run_checks() -> tuple[CheckResult, ...]:
        table = prediction_table(pomdp, psr, history_length=history_length, test_length=test_length)
        return (
            check_psr_equals_pomdp(pomdp, psr, table, rng=rng, samples=samples),
            check_adl_complete(found.rank, paper.discovery.rank, len(paper.rounds)),
            check_float_matches_exact(pomdp, psr, table, floating.rank, DEFAULT_FLOAT_TOLERANCE),
            check_rank_at_most_states(found.rank, pomdp.n_states),
        )

    checks = timed("checks", run_checks)
    return TaskVerification(
        name=pomdp.name,
        role=role,
        pomdp=pomdp,
        discovery=found,
        adl_rank=paper.discovery.rank,
        adl_rounds=len(paper.rounds),
        float_rank=floating.rank,
        psr=psr,
        checks=checks,
        seconds=seconds,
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

    def bar(label: str):
        return None if progress is None else (lambda done, total: progress(f"{task.name}: {label}", done, total))

    t0 = time.perf_counter()
    q = train_q(fpsr, task.pomdp, rewards, terminal, params, rng, progress=bar("Q-learning"))
    training = time.perf_counter() - t0
    bound = mdp_bound(task.pomdp, rewards=rewards, terminal=terminal, horizon=params.episode_steps)
    belief_policy = pbvi(task.pomdp, rewards=rewards, terminal=terminal, horizon=params.episode_steps, rng=rng)
    controllers = {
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

    @property
    def passed(self) -> bool:
        return all(t.passed for t in self.tasks)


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
    task_seeds = np.random.SeedSequence(seed).spawn(len(spec.tasks) + 1)
    verified = []
    plans: dict[str, PlanningResult] = {}
    q_functions: dict[str, Any] = {}
    for i, task in enumerate(spec.tasks):
        if progress is not None:
            progress("verifying PSRs", i, len(spec.tasks))
        # Separate streams: the sampled checks (fewer with --quick) never change training.
        verify_seq, plan_seq = task_seeds[i].spawn(2)
        result = verify_task(
            task.pomdp,
            role=task.role,
            rng=np.random.default_rng(verify_seq),
            history_length=length if length is not None else spec.experiment.check_length,
            test_length=length if length is not None else spec.experiment.check_length,
            samples=10 if quick else 30,
        )
        verified.append(result)
        if planning and task.rewards is not None:
            plans[task.name], q_functions[task.name] = plan_task(
                task,
                result.psr,
                spec.planning,
                np.random.default_rng(plan_seq),
                progress=progress,
            )
    if progress is not None:
        progress("verifying PSRs", len(spec.tasks), len(spec.tasks))
    transfer = None
    if planning and spec.target is not None and spec.sources and spec.target.rewards is not None:
        from psrverify.experiments import prepare, run_check_transfer

        transfer = run_check_transfer(
            spec,
            np.random.default_rng(task_seeds[-1]),
            setup=prepare(spec, {t.name: t.psr for t in verified}),
            q=q_functions,
            progress=None if progress is None else (lambda d, t: progress("transfer in the target", d, t)),
            reduced=quick,
        )
    return CheckRun(
        source=str(spec.path),
        spec=spec,
        seed=seed,
        tasks=tuple(verified),
        planning=plans,
        transfer=transfer,
    )
