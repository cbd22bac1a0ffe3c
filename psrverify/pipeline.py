"""What ``check`` does, as plain functions on values: spec -> verified PSRs -> results.

Nothing here formats output (that is :mod:`psrverify.report`); long steps
call an optional ``progress(description, done, total)`` callback.
"""

from __future__ import annotations

import dataclasses
import time
from fractions import Fraction
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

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
from psrverify.errors import InvalidArgument, ModelError
from psrverify.facts import check_facts
from psrverify.params import QLearningParams
from psrverify.pomdp import POMDP
from psrverify.psr.build import build_psr
from psrverify.psr.discovery.adl import adl
from psrverify.psr.discovery.closure import DEFAULT_FLOAT_TOLERANCE, discover, discover_float
from psrverify.psr.equivalence import equivalent
from psrverify.psr.io import load_psr
from psrverify.psr.l2distance import DEFAULT_DISCOUNT, l2_distance
from psrverify.psr.model import FloatPSR, LinearPSR
from psrverify.results import CheckRun, CheckTransfer, DistanceRun, EquivalenceRun, LearnRun, EquivalenceSide, PlanningResult, TaskVerification
from psrverify.spec import Spec, Task
from psrverify.validation import check_one_of

if TYPE_CHECKING:
    from psrverify.planning.bounds import MDPBound, PBVIPolicy
    from psrverify.planning.evaluation import Controller
    from psrverify.planning.qlearning import CMACQ
    from psrverify.planning.rewardmodel import RewardModel

__all__ = [
    "verify_task",
    "plan_task",
    "task_reward_model",
    "run_check",
    "quick_spec",
    "quick_reproduce_spec",
    "Progress",
    "PHASES",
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
def plan_task(
    task: Task,
    psr: LinearPSR,
    params: QLearningParams,
    rng: np.random.Generator,
    *,
    episodes: int | None = None,
    progress: Progress | None = None,
) -> tuple[PlanningResult, CMACQ]:
    """Train CMAC Q-learning on the task (paper sec. 5) and evaluate it beside the reference policies.

    Returns the result and the trained Q-function (transfer reuses a source's).
    """
    from psrverify.planning.bounds import mdp_bound, pbvi
    from psrverify.planning.evaluation import run_episodes
    from psrverify.planning.qlearning import train_q

    model = task_reward_model(task)
    if model is None:
        raise InvalidArgument(f"plan_task needs a task with rewards (a Pocman task or a .POMDP file's R:), not {task.name!r}")
    horizon = model.horizon(params.episode_steps)
    fpsr = psr.to_float()
    n_episodes = params.episodes if episodes is None else episodes

    def bar(label: str) -> Callable[[int, int], None] | None:
        return None if progress is None else (lambda done, total: progress(f"{task.name}: {label}", done, total))

    t0 = time.perf_counter()
    q = train_q(fpsr, task.pomdp, model, None, params, rng, progress=bar("Q-learning"))
    training = time.perf_counter() - t0
    bound = mdp_bound(task.pomdp, rewards=model, horizon=horizon)
    belief_policy = pbvi(task.pomdp, rewards=model, horizon=horizon, rng=rng)
    returns = {
        name: run_episodes(
            task.pomdp,
            controller,
            rewards=model,
            episodes=n_episodes,
            max_steps=horizon,
            rng=rng,
            progress=bar(f"evaluating {name}"),
        )
        for name, controller in _policies(task.pomdp, fpsr, q, bound, belief_policy).items()
    }
    stats = q.training
    return (
        PlanningResult(
            returns=returns,
            mdp_expected=bound.expected_return,
            pbvi_bound=belief_policy.lower_bound,
            training_seconds=training,
            updates=stats.updates if stats is not None else params.trajectories * params.trajectory_length * params.epochs,
            episodes=n_episodes,
            max_steps=horizon,
            discount=model.discount,
            tail_bound=model.tail_bound(horizon),
            qmdp_bound=float((bound.q[horizon].T @ task.pomdp.to_float().start).max()),
        ),
        q,
    )


def _plan_into(
    plans: dict[str, PlanningResult],
    q_functions: dict[str, CMACQ],
    skipped: dict[str, str],
    task: Task,
    psr: LinearPSR,
    params: QLearningParams,
    seed: np.random.SeedSequence,
    progress: Progress | None,
) -> None:
    """:func:`plan_task` for ``check``: its result and Q-function stored by task name; a file's
    task whose float PSR drifts (hallway: a step of negative probability) stored in ``skipped``
    with the reason, not raised (a Pocman task's error is raised)."""
    try:
        plans[task.name], q_functions[task.name] = plan_task(
            task, psr, params, np.random.default_rng(seed), progress=progress
        )
    except ModelError as exc:
        if task.rewards is not None:
            raise
        skipped[task.name] = str(exc)


def _plans(task: Task) -> bool:
    """``check`` plans on Pocman tasks and on models with rewards whose dense step array
    ``|A|·|O|·|S|²`` (the planners' float64 mirror) is at most ``DENSE_FLOAT_LIMIT``."""
    from psrverify.pomdp.model import DENSE_FLOAT_LIMIT

    if task.rewards is not None:
        return True
    m = task.pomdp
    return bool(m.rewards) and m.n_actions * m.n_observations * m.n_states**2 <= DENSE_FLOAT_LIMIT


def task_reward_model(task: Task) -> RewardModel | None:
    """What ``check`` plans on: a Pocman task's per-observation rewards, else the task's
    ``.POMDP`` rewards ``R(a, s, s', o)`` when it has any (``None``: nothing to plan on)."""
    from psrverify.planning.rewardmodel import RewardModel

    pomdp = task.pomdp
    if task.rewards is not None and task.terminal is not None:
        return RewardModel.from_observations(
            pomdp.n_actions,
            pomdp.n_states,
            pomdp.n_observations,
            np.asarray(task.rewards, dtype=np.float64),
            np.asarray(task.terminal, dtype=bool),
        )
    if pomdp.rewards:
        return RewardModel.from_pomdp(pomdp)
    return None


def _policies(pomdp: POMDP, psr: FloatPSR, q: CMACQ, bound: MDPBound, belief_policy: PBVIPolicy) -> dict[str, Controller]:
    """CMAC Q-learning's controller between its floor (random) and its ceilings, by policy name."""
    from psrverify.planning.bounds import MDPController, PBVIController, QMDPController
    from psrverify.planning.evaluation import PSRGreedyController, RandomController

    return {
        "random": RandomController(pomdp.n_actions),
        "cmac_q": PSRGreedyController(psr, q),
        "qmdp": QMDPController(pomdp, bound),
        "pbvi": PBVIController(pomdp, belief_policy),
        "mdp": MDPController(bound),
    }


# --------------------------------------------------------------------- check
#: ``--quick``: evaluation episodes for planning and for the slow validating-test transfer.
QUICK_EPISODES, QUICK_TRANSFER_EPISODES = 30, 10


def quick_spec(spec: Spec) -> Spec:
    """The spec with fewer evaluation episodes (``--quick``); training is unchanged."""
    planning = dataclasses.replace(spec.planning, episodes=min(spec.planning.episodes, QUICK_EPISODES))
    experiment = dataclasses.replace(
        spec.experiment, check_episodes=min(spec.experiment.check_episodes, QUICK_TRANSFER_EPISODES)
    )
    return dataclasses.replace(spec, planning=planning, experiment=experiment)


def quick_reproduce_spec(spec: Spec) -> Spec:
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


def _verify(
    task: Task,
    rng: np.random.Generator,
    default_length: int | None,
    length: int | None,
    quick: bool,
    progress: Progress | None,
) -> TaskVerification:
    """One task's checks: bounded tables of ``length`` steps (default: the spec's ``check_length``)."""
    check_length = length if length is not None else default_length
    return verify_task(
        task.pomdp,
        role=task.role,
        rng=rng,
        history_length=check_length,
        test_length=check_length,
        samples=10 if quick else 30,
        strict_lengths=length is not None,
        progress=progress,
    )


def run_check(
    spec: Spec,
    *,
    seed: int | None = None,
    quick: bool = False,
    length: int | None = None,
    planning: bool = True,
    progress: Progress | None = None,
    mapping: str = "spec",
) -> CheckRun:
    """Verify every task of ``spec``; where it has Pocman tasks, plan; where it has sources
    and a target, run both transfer algorithms.  Same seed, same results.

    ``mapping`` (``check --mapping``): ``"spec"`` maps the sources whose ``mapping:`` is
    ``auto`` into the target's letters, ``"auto"`` every source, ``"identity"`` none
    (:func:`psrverify.experiments.mapping.map_sources`)."""
    seed = spec.experiment.seed if seed is None else seed
    if quick:
        spec = quick_spec(spec)
    # Facts first: they are cheap, and a fact of an unknown kind is bad input to report
    # before minutes of work.
    facts = check_facts(spec)
    # Independent streams: the sampled checks never change training, and --quick
    # (fewer samples and episodes) leaves every Q-learning weight as it was.
    checks_root, training_root, transfer_root = np.random.SeedSequence(seed).spawn(3)
    check_seeds = checks_root.spawn(len(spec.tasks))
    training_seeds = training_root.spawn(len(spec.tasks))
    verified = []
    plans: dict[str, PlanningResult] = {}
    skipped: dict[str, str] = {}
    q_functions: dict[str, CMACQ] = {}
    for i, task in enumerate(spec.tasks):
        if progress is not None:
            progress("verifying PSRs", i, len(spec.tasks))
        result = _verify(task, np.random.default_rng(check_seeds[i]), spec.experiment.check_length, length, quick, progress)
        verified.append(result)
        if planning and _plans(task):
            _plan_into(plans, q_functions, skipped, task, result.psr, spec.planning, training_seeds[i], progress)
    if progress is not None:
        progress("verifying PSRs", len(spec.tasks), len(spec.tasks))
    transfer = None
    if planning and spec.target is not None and spec.sources and spec.target.rewards is not None:
        transfer = _check_transfer(
            spec, verified, q_functions, np.random.default_rng(transfer_root), quick, progress, mapping
        )
    return CheckRun(
        facts=facts,
        source=str(spec.path),
        spec=spec,
        seed=seed,
        tasks=tuple(verified),
        planning=plans,
        planning_skipped=skipped,
        transfer=transfer,
        q_functions=q_functions,
    )


def _check_transfer(
    spec: Spec,
    verified: list[TaskVerification],
    q_functions: dict[str, CMACQ],
    rng: np.random.Generator,
    quick: bool,
    progress: Progress | None,
    mapping: str = "spec",
) -> CheckTransfer:
    """Both transfer algorithms in the target, reusing the PSRs and Q-functions of the check
    (each source relabelled by its mapping first, ``mapping`` as in :func:`run_check`)."""
    from psrverify.experiments import prepare, run_check_transfer
    from psrverify.experiments.mapping import map_sources

    return run_check_transfer(
        spec,
        rng,
        setup=map_sources(prepare(spec, {t.name: t.psr for t in verified}), mapping),
        q=q_functions,
        progress=None if progress is None else (lambda d, t: progress("transfer in the target", d, t)),
        reduced=quick,
    )


# --------------------------------------------------------------- equivalent
def split_model_argument(argument: str) -> tuple[str, str | None]:
    """``spec.yaml:task`` -> (``spec.yaml``, ``task``); anything else -> (argument, None).

    Only a colon after a ``.yaml``/``.yml`` name splits, so other paths keep theirs.

    >>> split_model_argument("specs/set2.yaml:target")
    ('specs/set2.yaml', 'target')
    >>> split_model_argument("data/pomdp-files/hallway.POMDP")
    ('data/pomdp-files/hallway.POMDP', None)
    """
    from psrverify.data import resolve

    path, colon, task = argument.rpartition(":")
    if colon and task and str(resolve(path)).lower().endswith((".yaml", ".yml")):
        return path, task  # also a shipped spec by name: set2:target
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
        from psrverify.psr.io import load_any_psr

        saved = load_any_psr(path)
        if not isinstance(saved, LinearPSR):
            from psrverify.psr.automaton import automaton_of_float

            fpsr, actions, observations, _ = saved
            return EquivalenceSide(argument=argument, task=fpsr.name, model=automaton_of_float(fpsr, actions, observations))
        psr = saved
        return EquivalenceSide(argument=argument, task=psr.name, model=psr)
    spec = load_model(path, renormalise=renormalise)
    picked = spec.task(chosen, option=option)
    sensors = None if picked.pocman is None else picked.pocman.sensors
    return EquivalenceSide(argument=argument, task=picked.name, model=picked.pomdp, sensors=sensors)


def _decidable(side: EquivalenceSide) -> POMDP | LinearPSR:
    """The side's model, if ``equivalent`` decides it exactly (not a float PSR)."""
    if isinstance(side.model, (POMDP, LinearPSR)):
        return side.model
    from psrverify.errors import PsrVerifyError

    raise PsrVerifyError(
        "a float PSR's equality is not decided exactly here: measure how far it is with 'psrverify distance'",
        where=side.argument,
    )


def run_equivalent(
    a: str,
    b: str,
    *,
    task_a: str | None = None,
    task_b: str | None = None,
    renormalise: bool = False,
    mapping: str = "identity",
    progress: Progress | None = None,
) -> EquivalenceRun:
    """Prove two models equivalent or find their shortest distinguishing (history, test).

    ``mapping="auto"`` searches for an action/observation mapping under which they are
    equivalent (:func:`psrverify.psr.mapping.find_mapping`); ``"identity"`` matches names.
    """
    check_one_of("mapping", mapping, ("identity", "auto"))
    phases = _Phases(progress)
    timed = phases.run
    side_a = timed("reading A", lambda: load_equivalence_side(a, task=task_a, renormalise=renormalise, option="--task-a"))
    side_b = timed("reading B", lambda: load_equivalence_side(b, task=task_b, renormalise=renormalise, option="--task-b"))
    model_a, model_b = _decidable(side_a), _decidable(side_b)
    if mapping == "auto":
        from psrverify.psr.mapping import find_mapping

        sensors = None if side_a.sensors is None or side_b.sensors is None else (side_a.sensors, side_b.sensors)
        search = phases.run_reporting(
            "mapping search", lambda tick: find_mapping(model_a, model_b, sensors=sensors, progress=tick)
        )
        return EquivalenceRun(a=side_a, b=side_b, result=search.verdict, seconds=phases.seconds, mapping=search)
    result = phases.run_reporting("proof", lambda tick: equivalent(model_a, model_b, progress=tick))
    return EquivalenceRun(a=side_a, b=side_b, result=result, seconds=phases.seconds)


def run_distance(
    a: str,
    b: str,
    *,
    task_a: str | None = None,
    task_b: str | None = None,
    renormalise: bool = False,
    discount: Fraction = DEFAULT_DISCOUNT,
    exact: bool | None = None,
    progress: Progress | None = None,
) -> DistanceRun:
    """The discounted L2 distance of two models (:func:`psrverify.psr.l2distance.l2_distance`),
    each read as ``equivalent`` reads it (:func:`load_equivalence_side`)."""
    phases = _Phases(progress)
    side_a = phases.run("reading A", lambda: load_equivalence_side(a, task=task_a, renormalise=renormalise, option="--task-a"))
    side_b = phases.run("reading B", lambda: load_equivalence_side(b, task=task_b, renormalise=renormalise, option="--task-b"))
    for what, names_a, names_b in (("actions", side_a.model.actions, side_b.model.actions),
                                   ("observations", side_a.model.observations, side_b.model.observations)):
        if sorted(names_a) != sorted(names_b):
            from psrverify.errors import PsrVerifyError

            raise PsrVerifyError(
                f"has {what} {sorted(names_b)[:8]}, A has {sorted(names_a)[:8]}: the distance compares models over the "
                "same action and observation names",
                where=b,
            )
    result = phases.run("distance", lambda: l2_distance(side_a.model, side_b.model, discount=discount, exact=exact))
    return DistanceRun(a=side_a, b=side_b, result=result, seconds=phases.seconds)


def run_learn(
    model: str,
    *,
    task: str | None = None,
    renormalise: bool = False,
    episodes: int,
    length: int,
    method: str = "spectral",
    rank: int | None = None,
    basis: str = "data",
    basis_length: int = 2,
    seed: int = 0,
    test_length: int = 4,
    discount: Fraction = DEFAULT_DISCOUNT,
    progress: Progress | None = None,
) -> LearnRun:
    """Sample ``episodes`` trajectories of ``length`` steps from the model (uniform policy,
    ``seed``), learn a PSR (:func:`psrverify.psr.learning.learn_psr`) and verify it against the
    model (:func:`psrverify.psr.learning_checks.check_learned`)."""
    from psrverify.errors import PsrVerifyError
    from psrverify.psr.discovery.closure import discover
    from psrverify.psr.learning import learn_psr, sample_trajectories
    from psrverify.psr.learning_checks import check_learned

    phases = _Phases(progress)
    side = phases.run("reading the model", lambda: load_equivalence_side(model, task=task, renormalise=renormalise))
    truth = side.model
    if not isinstance(truth, POMDP):
        raise PsrVerifyError("learning samples a POMDP: give a .POMDP file or a spec task", where=model)
    rng = np.random.default_rng(seed)
    samples = phases.run("sampling", lambda: sample_trajectories(truth, episodes, length, rng))
    learned = phases.run("learning", lambda: learn_psr(truth, samples, method=method, rank=rank, basis=basis,
                                                       basis_length=basis_length))
    true_rank = phases.run("discovery", lambda: discover(truth).rank)
    check = phases.run("verification", lambda: check_learned(truth, learned, true_rank=true_rank,
                                                             max_length=test_length, discount=discount))
    return LearnRun(side=side, learned=learned, check=check, seed=seed, seconds=phases.seconds)
