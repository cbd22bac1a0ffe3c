"""Figs. 4 and 5: return against generations and against population, with references.

:func:`run_sweeps` splits the work into jobs, one per trial and setting (plus one
for the references of each trial), whose seeds come from
``numpy.random.SeedSequence(seed).spawn``; :func:`run_sweep_job` is a pure function
of (setup, job), so the results do not depend on how or where the jobs run
(:mod:`psrverify.executor`: in-process, local worker processes, or a Dask cluster).
A trial trains every task's CMAC Q-function from its own seed; each job of the
trial retrains it from that seed (0.1 s a task) rather than shipping it.

Episode counts (measured on SET-2, 2 cores, ``OPENBLAS_NUM_THREADS=1``): one
Algorithm 3 decision alone at the paper's settings (2 sources, population 50,
30 generations) takes about 10 ms; with 50 episodes in lockstep
(:func:`~psrverify.transfer.validating.run_validating_episodes`) about 3 ms
each.  On SET-2 transfer fails, so every episode runs its 100 steps: one
decision at each of the sweeps' settings costs about 30 ms together, i.e.
about 3 s per episode of every setting.  Hence the defaults:
``ExperimentParams.episodes`` = 20 validating-test episodes per trial and
setting (10 trials: 200 episodes per point), ``reference_episodes`` = 100 for
the cheap references.  Set ``OPENBLAS_NUM_THREADS=1`` before numpy loads:
worker processes inherit the parent's BLAS threads.

Partial sweeps: the jobs are ordered setting by setting (every trial of the
references, then of each setting, then of each control), so settings finish one
after the other.  With ``keep_partial=True`` an interrupt or a failed job ends
:func:`run_sweeps` with the settings all of whose trials finished
(:attr:`Sweeps.finished`), the others named in :attr:`Sweeps.missing` and the
reason in :attr:`Sweeps.stopped`; a setting with some of its trials is left out,
so every number reported is over all ``trials``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

from psrverify.errors import InvalidArgument
from psrverify.executor import Executor, executor_for
from psrverify.experiments.setup import Progress, TransferSetup, train_all, trial_seeds
from psrverify.experiments.stopping import STOPS, Stopped, stop_workers
from psrverify.planning.bounds import PBVIController, mdp_bound, pbvi
from psrverify.planning.evaluation import RandomController, Return
from psrverify.transfer.genetic import FITNESS_VARIANTS
from psrverify.validation import is_integer

__all__ = [
    "TrialSummary",
    "SweepPoint",
    "Sweeps",
    "CONTROLS",
    "SweepJob",
    "sweep_jobs",
    "run_sweep_job",
    "run_sweeps",
    "unstarted_sweeps",
]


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
            raise InvalidArgument("a trial summary needs at least one trial")
        mean = float(values.mean())
        if n == 1:
            if returns is not None and len(returns) >= 2:
                ci = Return.from_returns(returns).ci95
                return cls(mean, (float(ci[0]), float(ci[1])), 1, episodes, (mean,))
            return cls(mean, (mean, mean), 1, episodes, (mean,))
        sd = float(values.std(ddof=1))
        half = float(stats.t.ppf(0.975, n - 1)) * sd / np.sqrt(n) if sd > 0 else 0.0
        return cls(mean, (float(mean - half), float(mean + half)), n, episodes, tuple(values.tolist()))


@dataclass(frozen=True)
class SweepPoint:
    """Validating-test transfer at one (population, generations) setting."""

    population: int
    generations: int
    result: TrialSummary


@dataclass(frozen=True)
class Sweeps:
    """Figs. 4 and 5 with their references (returns in the target), or the part of them that finished.

    Attributes:
        generations: return against generations at population ``fixed_population`` (Fig. 4).
        population: return against population at ``fixed_generations`` generations (Fig. 5).
        variants: validating-test transfer at the fixed setting for each fitness variant.
        target_q_learning, core_test_projection, random, pbvi: the references (None: not finished).
        controls: Algorithm 3 at the fixed setting with one part replaced (:data:`CONTROLS`).
        mdp_expected_return: the MDP bound's exact expected return from the start (None: not computed).
        decision_ms: Algorithm 3's milliseconds per decision at the fixed setting (amortised
            over the episodes run in lockstep; median over trials; NaN if none ran).
        workers, seconds, scheduler: how it was run (``workers`` 0: unknown, a Dask cluster).
        generations_sweep, population_sweep: the sweeps' planned settings (``()``: the points
            present are the whole sweep).
        finished, missing: the settings all of whose trials finished, and the others (with how
            many of their trials finished); ``missing`` is empty for a complete run.
        stopped: why the sweeps ended early (None: they ran to the end).
    """

    fitness: str
    fixed_population: int
    fixed_generations: int
    generations: tuple[SweepPoint, ...]
    population: tuple[SweepPoint, ...]
    variants: tuple[tuple[str, TrialSummary], ...]
    target_q_learning: TrialSummary | None
    core_test_projection: TrialSummary | None
    random: TrialSummary | None
    pbvi: TrialSummary | None
    controls: tuple[tuple[str, TrialSummary], ...]
    mdp_expected_return: float | None
    decision_ms: float
    episodes: int
    trials: int
    workers: int
    seconds: float
    scheduler: str | None = None
    generations_sweep: tuple[int, ...] = ()
    population_sweep: tuple[int, ...] = ()
    finished: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    stopped: Stopped | None = None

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

    @property
    def complete(self) -> bool:
        """Every setting of every trial finished."""
        return self.stopped is None and not self.missing

    @property
    def references_complete(self) -> bool:
        return None not in (self.target_q_learning, self.core_test_projection, self.random, self.pbvi)

    @property
    def generations_complete(self) -> bool:
        """Fig. 4 has every planned point (and at least one)."""
        got = tuple(p.generations for p in self.generations)
        return bool(got) and (not self.generations_sweep or got == self.generations_sweep)

    @property
    def population_complete(self) -> bool:
        """Fig. 5 has every planned point (and at least one)."""
        got = tuple(p.population for p in self.population)
        return bool(got) and (not self.population_sweep or got == self.population_sweep)


@dataclass(frozen=True)
class SweepJob:
    """One job of the sweeps: a trial's references (``kind="baselines"``) or Algorithm 3 at one
    (population, generations, fitness) setting (``kind="validating"``).  ``train`` seeds the
    trial's Q-learning (shared by the trial's jobs), ``evaluate`` this job's episodes."""

    index: int
    trial: int
    kind: str  # "baselines", "validating" or "control"
    population: int
    generations: int
    fitness: str
    train: np.random.SeedSequence
    evaluate: np.random.SeedSequence
    control: str = ""

    def __repr__(self) -> str:
        what = "references" if self.kind == "baselines" else f"{self.fitness} P={self.population} G={self.generations}"
        return f"trial {self.trial}, {what}" + (f", control {self.control}" if self.control else "")


def run_sweep_job(setup: TransferSetup, job: SweepJob) -> dict[str, object]:
    """Run one :class:`SweepJob`: a pure function of (setup, job)."""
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
        return {
            "target_q_learning": setup.run(setup.target_controller(q), episodes, rng),
            "core_test_projection": setup.run(setup.core_controller(q), episodes, rng),
            "random": setup.run(RandomController(target.pomdp.n_actions), episodes, rng),
            "pbvi": setup.run(PBVIController(target.pomdp, policy), episodes, rng),
        }
    params = replace(setup.genetic, population=job.population, generations=job.generations, fitness=job.fitness)
    if job.kind == "control":
        run = setup.run_validating(
            q,
            setup.experiment.episodes,
            rng,
            params,
            source_policy="qmdp" if job.control == "qmdp_source" else "q_learning",
            exhaustive_length=setup.experiment.exhaustive_length if job.control == "exhaustive_offsets" else None,
        )
        return {"validating": run.result, "decision_ms": run.decision_ms}
    run = setup.run_validating(q, setup.experiment.episodes, rng, params)
    return {"validating": run.result, "decision_ms": run.decision_ms}


#: The controls of the sweeps (DESIGN gap 5), at the fixed setting: Algorithm 3 with QMDP on
#: the source instead of its Q-learning, and with the exhaustive optimum offsets.
CONTROLS = ("qmdp_source", "exhaustive_offsets")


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
    return list(dict.fromkeys(out))


def _key(job: SweepJob) -> tuple[str, int, int, str, str]:
    return (job.kind, job.population, job.generations, job.fitness, job.control)


def _setting_name(key: tuple[str, int, int, str, str]) -> str:
    kind, population, generations, fitness, control = key
    if kind == "baselines":
        return "references (target Q-learning, core-test projection, random, PBVI)"
    where = f"{fitness} fitness, population {population}, {generations} generations"
    return f"control {control} ({where})" if kind == "control" else f"Algorithm 3, {where}"


def sweep_jobs(setup: TransferSetup, seed: int, *, controls: bool = True) -> list[SweepJob]:
    """Every job of the sweeps, each with its own seeds (``trials`` x (1 + settings + controls)),
    setting by setting: every trial of the references first, then of each setting, then of
    each control (the order changes no seed: the seeds are drawn per trial)."""
    exp = setup.experiment
    if not is_integer(exp.trials) or exp.trials < 1:
        raise InvalidArgument(f"the sweeps need at least 1 trial, got {exp.trials!r}")
    settings = _settings(setup)
    g = setup.genetic
    per_trial: list[list[tuple[str, int, int, str, np.random.SeedSequence, np.random.SeedSequence, str]]] = []
    for trial_seq in trial_seeds(seed, exp.trials):
        train_seq, eval_seq = trial_seq.spawn(2)
        # Children are numbered: the controls' seeds come after the settings' and change none of them.
        eval_seqs = eval_seq.spawn(len(settings) + 1 + (len(CONTROLS) if controls else 0))
        slots = [("baselines", g.population, g.generations, g.fitness, train_seq, eval_seqs[0], "")]
        slots += [
            ("validating", pop, gens, variant, train_seq, eval_seqs[j + 1], "")
            for j, (pop, gens, variant) in enumerate(settings)
        ]
        if controls:
            slots += [
                ("control", g.population, g.generations, g.fitness, train_seq, eval_seqs[len(settings) + 1 + k], name)
                for k, name in enumerate(CONTROLS)
            ]
        per_trial.append(slots)
    jobs: list[SweepJob] = []
    for slot in range(len(per_trial[0])):
        for t, slots in enumerate(per_trial):
            kind, pop, gens, variant, train, evaluate, control = slots[slot]
            jobs.append(SweepJob(len(jobs), t, kind, pop, gens, variant, train, evaluate, control))
    return jobs


def run_sweeps(
    setup: TransferSetup,
    *,
    seed: int,
    workers: int = 1,
    scheduler: str | None = None,
    executor: Executor | None = None,
    progress: Progress | None = None,
    controls: bool = True,
    keep_partial: bool = False,
) -> Sweeps:
    """Figs. 4 and 5 (module docstring): ``trials`` trials, each training every task's Q from its
    own seed and running ``episodes`` episodes per method and setting, on ``workers`` local
    processes, the Dask cluster at ``scheduler``, or ``executor``; ``progress(done, total)``
    counts jobs over the whole sweep.  Same seed, same result, whatever runs it.

    ``keep_partial``: an interrupt or a failed job returns the settings that finished, with
    :attr:`Sweeps.stopped` saying why (otherwise it propagates)."""
    t0 = time.perf_counter()
    jobs = sweep_jobs(setup, seed, controls=controls)
    runner = executor if executor is not None else executor_for(workers, scheduler)
    target = setup.target
    bound = mdp_bound(
        target.pomdp, rewards=target.rewards, terminal=target.terminal, horizon=setup.planning.episode_steps
    )
    done: dict[int, dict[str, object]] = {}
    stopped: Stopped | None = None
    try:
        # closing(): an interrupt in progress() must stop the workers now, not when the
        # generator is garbage-collected.
        with closing(runner.stream(run_sweep_job, setup, jobs)) as stream:
            for index, values in stream:
                done[index] = values
                if progress is not None:
                    progress(len(done), len(jobs))
    except STOPS as exc:
        if not keep_partial:
            raise
        stopped = Stopped.of(exc, during="the sweeps")
        stop_workers()  # in case a second Ctrl-C cut the executor's own clean-up short
    return _assemble(
        setup,
        jobs,
        done,
        mdp=bound.expected_return,
        workers=runner.workers,
        seconds=time.perf_counter() - t0,
        scheduler=scheduler,
        stopped=stopped,
    )


def unstarted_sweeps(setup: TransferSetup, *, controls: bool = True, stopped: Stopped | None = None) -> Sweeps:
    """The sweeps of a run that stopped before any of their jobs finished: everything missing."""
    return _assemble(setup, sweep_jobs(setup, 0, controls=controls), {}, mdp=None, workers=0, seconds=0.0,
                     scheduler=None, stopped=stopped)


def _assemble(
    setup: TransferSetup,
    jobs: Sequence[SweepJob],
    done: dict[int, dict[str, object]],
    *,
    mdp: float | None,
    workers: int,
    seconds: float,
    scheduler: str | None,
    stopped: Stopped | None,
) -> Sweeps:
    """The :class:`Sweeps` of the finished jobs: a setting counts once all its trials finished."""
    exp = setup.experiment
    by_key = _by_setting(jobs)
    complete = {key for key, group in by_key.items() if all(j.index in done for j in group)}

    def summary(key: tuple[str, int, int, str, str], field: str) -> TrialSummary | None:
        if key not in complete:
            return None
        runs: list[Return] = [done[j.index][field] for j in by_key[key]]  # type: ignore[misc]
        episodes = exp.reference_episodes if key[0] == "baselines" else exp.episodes
        return TrialSummary.from_trials([r.mean for r in runs], episodes, runs[0].returns if len(runs) == 1 else None)

    def validating(population: int, generations: int, fitness: str) -> TrialSummary | None:
        return summary(("validating", population, generations, fitness, ""), "validating")

    g = setup.genetic
    base = ("baselines", g.population, g.generations, g.fitness, "")
    fixed = ("validating", g.population, g.generations, g.fitness, "")
    latency = [float(done[j.index]["decision_ms"]) for j in by_key.get(fixed, []) if j.index in done]  # type: ignore[arg-type]
    generations = [(n, validating(g.population, n, g.fitness)) for n in exp.generations_sweep]
    population = [(p, validating(p, g.generations, g.fitness)) for p in exp.population_sweep]
    variants = [(v, validating(g.population, g.generations, v)) for v in FITNESS_VARIANTS]
    control_results = [(name, summary(("control", *fixed[1:4], name), "validating")) for name in CONTROLS]
    has_controls = any(job.kind == "control" for job in jobs)
    return Sweeps(
        fitness=g.fitness,
        fixed_population=g.population,
        fixed_generations=g.generations,
        generations=tuple(SweepPoint(g.population, n, r) for n, r in generations if r is not None),
        population=tuple(SweepPoint(p, g.generations, r) for p, r in population if r is not None),
        variants=tuple((v, r) for v, r in variants if r is not None),
        target_q_learning=summary(base, "target_q_learning"),
        core_test_projection=summary(base, "core_test_projection"),
        random=summary(base, "random"),
        pbvi=summary(base, "pbvi"),
        controls=tuple((name, r) for name, r in control_results if r is not None) if has_controls else (),
        mdp_expected_return=mdp,
        decision_ms=float(np.median(latency)) if latency else float("nan"),
        episodes=exp.episodes,
        trials=exp.trials,
        workers=workers,
        seconds=seconds,
        scheduler=scheduler,
        generations_sweep=tuple(exp.generations_sweep),
        population_sweep=tuple(exp.population_sweep),
        finished=tuple(_setting_name(key) for key in by_key if key in complete),
        missing=_missing(by_key, done, complete),
        stopped=stopped,
    )


def _by_setting(jobs: Sequence[SweepJob]) -> dict[tuple[str, int, int, str, str], list[SweepJob]]:
    """The jobs grouped by setting (one job per trial), in the order of their first job."""
    by_key: dict[tuple[str, int, int, str, str], list[SweepJob]] = {}
    for job in jobs:
        by_key.setdefault(_key(job), []).append(job)
    return by_key


def _missing(
    by_key: Mapping[tuple[str, int, int, str, str], Sequence[SweepJob]],
    done: Mapping[int, object],
    complete: set[tuple[str, int, int, str, str]],
) -> tuple[str, ...]:
    """The settings some of whose trials did not finish, with how many did."""
    return tuple(
        f"{_setting_name(key)}: {sum(j.index in done for j in group)} of {len(group)} trials"
        for key, group in by_key.items()
        if key not in complete
    )
