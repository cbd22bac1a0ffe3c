"""The hyper-parameters of planning, the offset search and the experiments, valid once built.

A leaf module (it imports only :mod:`psrverify.errors` and
:mod:`psrverify.validation`), so that reading a spec does not import the
algorithms.  Each class checks its fields in ``__post_init__`` and raises
:class:`~psrverify.errors.InvalidArgument` naming the field, its value and the
bound; the spec reader turns that into a ``SpecError`` at the field's line.

>>> QLearningParams(alpha=-5)
Traceback (most recent call last):
...
psrverify.errors.InvalidArgument: QLearningParams.alpha=-5 must be greater than 0 (in (0, 1])
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from psrverify.errors import InvalidArgument
from psrverify.validation import check_float, check_int, check_one_of, check_type

__all__ = [
    "QLearningParams",
    "GeneticParams",
    "ExperimentParams",
    "ChoiceParams",
    "FITNESS_VARIANTS",
    "CHOICE_CRITERIA",
    "MAX_TILINGS",
    "MAX_MEMORY",
    "MAX_TILE_LOOKUPS",
    "MAX_UPDATES",
    "MAX_EVALUATION_STEPS",
    "MAX_SEARCH_ENTRIES",
    "MAX_TRIALS",
    "MAX_EPISODES",
]

# Upper bounds: a spec may not ask for what cannot run.  Each bound is an estimate of memory or
# time, far above the paper's values (specs/set1.yaml, specs/set2.yaml), measured on this
# machine where stated; a spec past one is refused at the key's line, before any work.
#
#: Tilings (paper: 8): each tile lookup costs ``tilings`` slots (see :data:`MAX_TILE_LOOKUPS`).
MAX_TILINGS = 64
#: Stored tiles (default 2**20): the weights are one float64 array of ``memory`` entries,
#: allocated at once: 2**24 tiles = 128 MiB per task (a training stores at most
#: trajectories x (trajectory_length + 1) x actions x tilings tiles: 163,200 for the paper's).
MAX_MEMORY = 1 << 24
#: Tile slots a training looks up and holds at once: trajectories x (trajectory_length + 1) x
#: tilings (per action).  Measured: 404,000 steps x 8 tilings (3.2M) with 4 actions peaked at
#: 1.06 GB and took 55 s for 3 tasks, about 80 bytes a slot per action; 2**21 (2.1M) is about
#: 0.7 GB with 4 actions.  The paper's: 100 x 51 x 8 = 40,800 (51x below).
MAX_TILE_LOOKUPS = 1 << 21
#: Q-learning updates of a training: epochs x trajectories x trajectory_length (paper: 5,000).
#: Measured about 40 us an update under load: 10**6 is about 40 s a task and trial.
MAX_UPDATES = 10**6
#: Steps of one policy's evaluation: episodes x episode_steps (default 200 x 100 = 20,000);
#: an episode step is a few Python calls (tens of us): 10**6 is about a minute a policy.
MAX_EVALUATION_STEPS = 10**6
#: Entries one lane of the offset search holds (fitness traces, the random histories drawn up
#: front, as padded rows): (generations + 1) x population + (population + generations x k) x
#: (max_length + 1), k = round(reinit x population).  A search runs one lane per source and
#: lockstep episode (``experiment.batch``, 50: 100 lanes for two sources), 8 bytes an entry:
#: 2**18 entries is 2 MiB a lane, 200 MiB for 100 lanes.  The paper's (50, 30, 10, 0.1):
#: 1,550 + 200 x 11 = 3,750 (70x below); its Fig. 5 sweep's largest (80): 6,000.
MAX_SEARCH_ENTRIES = 1 << 18
#: Trials (paper: 10): each trains every task and runs the offset searches (about a minute
#: for SET-2): 1,000 trials is more than half a day.
MAX_TRIALS = 1000
#: Episodes of one setting (Algorithm 3's, the references', ``check``'s; paper-like: 20-100).
MAX_EPISODES = 10**5
#: Episodes run in lockstep, belief points of PBVI, and the longest exhaustive offset length
#: and check length: enough for any spec, small enough that none asks for the impossible.
MAX_BATCH = 1000
MAX_PBVI_POINTS = 10**4
MAX_EXHAUSTIVE_LENGTH = 8
MAX_CHECK_LENGTH = 64


def _check_budget(obj: object, name: str, factors: tuple[str, ...], total: int, limit: int, what: str) -> None:
    """Refuse ``total`` (a product of the fields ``factors``) over ``limit``, naming the field
    furthest above its default (the one most likely to be the typo)."""
    if total <= limit:
        return
    defaults = {f.name: f.default for f in fields(obj)}  # type: ignore[arg-type]

    def above(field: str) -> float:
        default = defaults[field]
        return getattr(obj, field) / (default if isinstance(default, int) and default > 0 else 1)

    worst = max(factors, key=above)
    raise InvalidArgument(
        f"{name}{worst}={getattr(obj, worst)} asks for too much: {what} is {total:,}, more than {limit:,}"
    )

#: ``paper``: Eq. (s1) literally, P(h^s) / (chi^S . chi^T); ``product``:
#: P(h^s) * (chi^S . chi^T), what the text says the offset should maximise;
#: ``cosine``: P(h^s) * cos(chi^S, chi^T); ``distance``: P(h^s) / (1 + ||chi^S - chi^T||)
#: (the "distance" and "equal probability" reading of Eq. s1).
FITNESS_VARIANTS = ("paper", "product", "cosine", "distance")


@dataclass(frozen=True)
class QLearningParams:
    """Every hyper-parameter of CMAC Q-learning and its evaluation (paper sec. 5).

    Attributes:
        tilings: number r of overlapping tilings (paper: 8).
        levels: quantisation levels per prediction-vector component; ``None``
            means one level per core test (step 1/|Q|, paper: 0.125 for 8).
        offset: offset between successive tilings; ``None`` means step/tilings
            (paper: 0.015625 for 8 core tests and 8 tilings).
        alpha: learning rate; each tiling's weight moves by ``alpha / tilings``.
        gamma: discount factor of the Q-learning target (not given by the paper).
        init_scale: initial weights are uniform in ``[-init_scale, init_scale]``.
        trajectories: training trajectories under the uniformly random policy (paper: 100).
        trajectory_length: steps per training trajectory (paper: 50).
        epochs: passes over the training trajectories (paper: 1).
        memory: at most this many distinct tiles are stored per task.
        episodes: evaluation episodes per policy (the paper used 10 trials).
        episode_steps: an evaluation episode ends at the pellet or after this many steps (paper: 100).
    """

    tilings: int = 8
    levels: int | None = None
    offset: float | None = None
    alpha: float = 0.1
    gamma: float = 0.95
    init_scale: float = 0.01
    trajectories: int = 100
    trajectory_length: int = 50
    epochs: int = 1
    memory: int = 1 << 20
    episodes: int = 200
    episode_steps: int = 100

    def __post_init__(self) -> None:
        name = "QLearningParams."
        check_int(name + "tilings", self.tilings, min_value=1, max_value=MAX_TILINGS)
        if self.levels is not None:
            check_int(name + "levels", self.levels, min_value=1, max_value=1 << 16)
        if self.offset is not None:
            check_float(name + "offset", self.offset, min_value=0)
        check_float(name + "alpha", self.alpha, min_value=0, max_value=1, exclude_min=True)
        check_float(name + "gamma", self.gamma, min_value=0, max_value=1)
        check_float(name + "init_scale", self.init_scale, min_value=0)
        for field in ("trajectories", "trajectory_length", "epochs", "episode_steps"):
            check_int(name + field, getattr(self, field), min_value=1)
        check_int(name + "memory", self.memory, min_value=1, max_value=MAX_MEMORY)
        check_int(name + "episodes", self.episodes, min_value=2)  # a confidence interval needs two
        steps = self.trajectories * (self.trajectory_length + 1)
        _check_budget(self, name, ("trajectories", "trajectory_length", "tilings"), steps * self.tilings,
                      MAX_TILE_LOOKUPS, "trajectories x (trajectory_length + 1) x tilings (tile slots a training holds)")
        _check_budget(self, name, ("epochs", "trajectories", "trajectory_length"),
                      self.epochs * self.trajectories * self.trajectory_length, MAX_UPDATES,
                      "epochs x trajectories x trajectory_length (Q-learning updates)")
        _check_budget(self, name, ("episodes", "episode_steps"), self.episodes * self.episode_steps,
                      MAX_EVALUATION_STEPS, "episodes x episode_steps (steps of one policy's evaluation)")


@dataclass(frozen=True)
class GeneticParams:
    """Hyper-parameters of the history-offset search (paper sec. 4.3.2 and 5).

    Attributes:
        population: individuals per generation (paper: 50).
        generations: generations per search (paper: 30).
        max_length: longest history offset; also capped by the task's rank (paper: 10).
        crossover: probability that a chosen pair is crossed over (paper: 0.8).
        mutation: probability that a child is mutated (paper: 0.15).
        indel: within a mutation, probability of an insertion/deletion instead of a tweak (paper: 0.5).
        append: probability of appending a random or repeated last pair to a child.
        rejection: probability that the fitter child of a comparison survives (paper: 0.9).
        reinit: fraction of the population replaced by random histories each generation.
        fitness: one of :data:`FITNESS_VARIANTS`; the documented default is ``product``.
        short_cut_weight: how much more a crossover cut point in ``1..min(len)`` weighs
            than one in ``min(len)+1..max(len)`` (the paper favours short children
            without saying by how much).
        min_probability: a history is possible iff its float-PSR probability exceeds this.
    """

    population: int = 50
    generations: int = 30
    max_length: int = 10
    crossover: float = 0.8
    mutation: float = 0.15
    indel: float = 0.5
    append: float = 0.1
    rejection: float = 0.9
    reinit: float = 0.1
    fitness: str = "product"
    short_cut_weight: float = 2.0
    min_probability: float = 1e-12

    def __post_init__(self) -> None:
        name = "GeneticParams."
        check_int(name + "population", self.population, min_value=2)
        check_int(name + "generations", self.generations, min_value=0)
        check_int(name + "max_length", self.max_length, min_value=0)
        for field in ("crossover", "mutation", "indel", "append", "rejection", "reinit"):
            check_float(name + field, getattr(self, field), min_value=0, max_value=1)
        P, G = self.population, self.generations
        entries = (G + 1) * P + (P + G * int(round(self.reinit * P))) * (self.max_length + 1)
        _check_budget(self, name, ("population", "generations", "max_length"), entries, MAX_SEARCH_ENTRIES,
                      "(G + 1) P + (P + G round(reinit P)) (max_length + 1) for population P, generations G "
                      "(what an offset search holds a lane)")
        check_one_of(name + "fitness", self.fitness, FITNESS_VARIANTS)
        check_float(name + "short_cut_weight", self.short_cut_weight, min_value=0, exclude_min=True)
        check_float(name + "min_probability", self.min_probability, min_value=0, max_value=1, exclude_max=True)


@dataclass(frozen=True)
class ExperimentParams:
    """Settings of the transfer experiments.

    Attributes:
        trials: independent repetitions averaged in the sweeps (paper: 10).
        episodes: validating-test transfer episodes per trial and setting in the sweeps
            (20: see :mod:`psrverify.experiments` for the time budget).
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

    def __post_init__(self) -> None:
        name = "ExperimentParams."
        check_int(name + "trials", self.trials, min_value=1, max_value=MAX_TRIALS)
        for field in ("episodes", "check_episodes", "reference_episodes"):
            check_int(name + field, getattr(self, field), min_value=2, max_value=MAX_EPISODES)
        check_int(name + "pbvi_points", self.pbvi_points, min_value=1, max_value=MAX_PBVI_POINTS)
        check_int(name + "batch", self.batch, min_value=1, max_value=MAX_BATCH)
        check_int(name + "exhaustive_length", self.exhaustive_length, min_value=0, max_value=MAX_EXHAUSTIVE_LENGTH)
        if self.check_length is not None:
            check_int(name + "check_length", self.check_length, min_value=1, max_value=MAX_CHECK_LENGTH)
        check_int(name + "seed", self.seed, min_value=0)
        for field, low in (("generations_sweep", 1), ("population_sweep", 2)):
            values = getattr(self, field)
            check_type(name + field, values, tuple, "a tuple of integers")
            if not values:
                raise InvalidArgument(f"{name}{field}=() must list at least one value")
            for i, value in enumerate(values):
                check_int(f"{name}{field}[{i}]", value, min_value=low)


#: The criteria a spec may name for choosing validating tests (``psrverify.transfer.choice``;
#: its ``oracle`` yardstick is never the method, so a spec cannot ask for it).
CHOICE_CRITERIA = ("separation", "margin")


@dataclass(frozen=True)
class ChoiceParams:
    """How validating tests are chosen automatically (``validating_tests: {auto: ...}``,
    :func:`psrverify.transfer.choice.choose_validating_tests`).

    Attributes:
        max_length: candidate tests have 1 to this many steps.
        count: how many tests are chosen.
        criterion: one of :data:`CHOICE_CRITERIA`.
        target_length: the target beliefs that break ties are those reachable in this many steps.
    """

    max_length: int = 3
    count: int = 4
    criterion: str = "separation"
    target_length: int = 1

    def __post_init__(self) -> None:
        name = "ChoiceParams."
        check_int(name + "max_length", self.max_length, min_value=1, max_value=6)
        check_int(name + "count", self.count, min_value=1, max_value=64)
        check_one_of(name + "criterion", self.criterion, CHOICE_CRITERIA)
        check_int(name + "target_length", self.target_length, min_value=0, max_value=3)
