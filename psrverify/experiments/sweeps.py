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
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

from psrverify.errors import InvalidArgument
from psrverify.executor import Executor, executor_for, run_jobs
from psrverify.experiments.setup import Progress, TransferSetup, train_all, trial_seeds
from psrverify.planning.bounds import PBVIController, mdp_bound, pbvi
from psrverify.planning.evaluation import RandomController, Return
from psrverify.transfer.genetic import FITNESS_VARIANTS

__all__ = [
    "TrialSummary",
    "SweepPoint",
    "Sweeps",
    "CONTROLS",
    "SweepJob",
    "sweep_jobs",
    "run_sweep_job",
    "run_sweeps",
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
        controls: Algorithm 3 at the fixed setting with one part replaced (:data:`CONTROLS`).
        mdp_expected_return: the MDP bound's exact expected return from the start.
        decision_ms: Algorithm 3's milliseconds per decision at the fixed setting (amortised
            over the episodes run in lockstep; median over trials).
        workers, seconds, scheduler: how it was run (``workers`` 0: unknown, a Dask cluster).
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
    controls: tuple[tuple[str, TrialSummary], ...]
    mdp_expected_return: float
    decision_ms: float
    episodes: int
    trials: int
    workers: int
    seconds: float
    scheduler: str | None = None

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


def sweep_jobs(setup: TransferSetup, seed: int, *, controls: bool = True) -> list[SweepJob]:
    """Every job of the sweeps, each with its own seeds (``trials`` x (1 + settings + controls))."""
    exp = setup.experiment
    if isinstance(exp.trials, bool) or not isinstance(exp.trials, int) or exp.trials < 1:
        raise InvalidArgument(f"the sweeps need at least 1 trial, got {exp.trials!r}")
    settings = _settings(setup)
    g = setup.genetic
    jobs: list[SweepJob] = []
    for t, trial_seq in enumerate(trial_seeds(seed, exp.trials)):
        train_seq, eval_seq = trial_seq.spawn(2)
        # Children are numbered: the controls' seeds come after the settings' and change none of them.
        eval_seqs = eval_seq.spawn(len(settings) + 1 + (len(CONTROLS) if controls else 0))
        jobs.append(SweepJob(len(jobs), t, "baselines", g.population, g.generations, g.fitness, train_seq, eval_seqs[0]))
        for j, (pop, gens, variant) in enumerate(settings):
            jobs.append(SweepJob(len(jobs), t, "validating", pop, gens, variant, train_seq, eval_seqs[j + 1]))
        if controls:
            for k, name in enumerate(CONTROLS):
                seq = eval_seqs[len(settings) + 1 + k]
                jobs.append(
                    SweepJob(len(jobs), t, "control", g.population, g.generations, g.fitness, train_seq, seq, name)
                )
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
) -> Sweeps:
    """Figs. 4 and 5 (module docstring): ``trials`` trials, each training every task's Q from its
    own seed and running ``episodes`` episodes per method and setting, on ``workers`` local
    processes, the Dask cluster at ``scheduler``, or ``executor``; ``progress(done, total)``
    counts jobs over the whole sweep.  Same seed, same result, whatever runs it."""
    t0 = time.perf_counter()
    exp = setup.experiment
    jobs = sweep_jobs(setup, seed, controls=controls)
    runner = executor if executor is not None else executor_for(workers, scheduler)
    outputs = run_jobs(run_sweep_job, setup, jobs, executor=runner, progress=progress)
    results = list(zip(jobs, outputs))

    def summary(
        kind: str, key: str, setting: tuple[int, int, str] | None = None, control: str = ""
    ) -> TrialSummary:
        runs: list[Return] = [
            values[key]  # type: ignore[misc]
            for job, values in results
            if job.kind == kind
            and job.control == control
            and (setting is None or (job.population, job.generations, job.fitness) == setting)
        ]
        episodes = exp.reference_episodes if kind == "baselines" else exp.episodes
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
        controls=tuple((name, summary("control", "validating", control=name)) for name in CONTROLS) if controls else (),
        mdp_expected_return=bound.expected_return,
        decision_ms=float(np.median(latency)) if latency else float("nan"),
        episodes=exp.episodes,
        trials=exp.trials,
        workers=runner.workers,
        seconds=time.perf_counter() - t0,
        scheduler=scheduler,
    )
