"""psrverify.validation helpers and the params classes that use them (each bound, each message)."""

import subprocess
import sys
from fractions import Fraction as F

import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.params import FITNESS_VARIANTS, ExperimentParams, GeneticParams, QLearningParams
from psrverify.validation import (
    SEED_BOUND,
    check_bool,
    check_float,
    check_fraction,
    check_int,
    check_one_of,
    check_seed,
    check_type,
    is_exact,
    is_integer,
    is_number,
)


# ------------------------------------------------------------ validation
@pytest.mark.parametrize("value", [8, 1, np.int64(3), 10**30])
def test_check_int_accepts_integers_within_bounds(value):
    check_int("tilings", value, min_value=1)


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (0, {"min_value": 1}, "tilings=0 must be at least 1"),
        (9, {"max_value": 8}, "tilings=9 must be at most 8"),
        (9, {"min_value": 1, "max_value": 8}, r"tilings=9 must be at most 8 \(in \[1, 8\]\)"),
        (8.0, {}, "tilings=8.0 must be an integer, got float"),
        (True, {}, "tilings=True must be an integer, got bool"),
        ("8", {}, "tilings='8' must be an integer, got str"),
        (F(8), {}, "must be an integer, got Fraction"),
    ],
)
def test_check_int_messages(value, kwargs, message):
    with pytest.raises(InvalidArgument, match=message):
        check_int("tilings", value, **kwargs)


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (0.0, {"min_value": 0, "exclude_min": True}, r"alpha=0.0 must be greater than 0"),
        (-0.1, {"min_value": 0}, r"alpha=-0.1 must be at least 0"),
        (1.0, {"max_value": 1, "exclude_max": True}, r"alpha=1.0 must be less than 1"),
        (1.5, {"max_value": 1}, r"alpha=1.5 must be at most 1"),
        (1.5, {"min_value": 0, "max_value": 1, "exclude_min": True}, r"at most 1 \(in \(0, 1\]\)"),
        (-1, {"min_value": 0, "max_value": 1, "exclude_max": True}, r"at least 0 \(in \[0, 1\)\)"),
        (float("nan"), {}, "alpha=nan must be a finite number"),
        (float("inf"), {"min_value": 0}, "alpha=inf must be a finite number"),
        (True, {}, "must be a float or an int, got bool"),
        (F(1, 2), {}, "must be a float or an int, got Fraction"),
        ("0.5", {}, "must be a float or an int, got str"),
        (None, {}, "alpha=None must be a float or an int, got NoneType"),
    ],
)
def test_check_float_messages(value, kwargs, message):
    with pytest.raises(InvalidArgument, match=message):
        check_float("alpha", value, **kwargs)


def test_check_float_accepts_the_ends_of_closed_intervals_and_ints():
    check_float("gamma", 0.0, min_value=0, max_value=1)
    check_float("gamma", 1, min_value=0, max_value=1)
    check_float("gamma", np.float32(0.5), min_value=0, max_value=1)
    check_float("w", 1e-300, min_value=0, exclude_min=True)


def test_check_fraction():
    check_fraction("p", F(1, 2), min_value=0, max_value=1)
    check_fraction("p", 1, min_value=0, max_value=1)
    with pytest.raises(InvalidArgument, match=r"p=0.5 must be an exact number .* got float"):
        check_fraction("p", 0.5)
    with pytest.raises(InvalidArgument, match=r"p=Fraction\(3, 2\) must be at most 1"):
        check_fraction("p", F(3, 2), max_value=1)
    with pytest.raises(InvalidArgument, match="must be greater than 0"):
        check_fraction("p", F(0), min_value=0, exclude_min=True)


def test_check_one_of_bool_and_type():
    check_one_of("fitness", "paper", FITNESS_VARIANTS)
    with pytest.raises(InvalidArgument, match="fitness='prodcut' must be one of paper, product, cosine, distance; did you mean 'product'"):
        check_one_of("fitness", "prodcut", FITNESS_VARIANTS)
    check_bool("flag", False)
    with pytest.raises(InvalidArgument, match="flag=1 must be True or False, got int"):
        check_bool("flag", 1)
    with pytest.raises(InvalidArgument, match=r"xs=\[1\] must be a tuple, got list"):
        check_type("xs", [1], tuple, "a tuple")


def test_check_seed_takes_the_63_bit_range():
    assert check_seed("seed", 0) == 0 and check_seed("seed", np.int64(SEED_BOUND - 1)) == 2**63 - 1
    with pytest.raises(InvalidArgument, match="seed=-1 must be at least 0"):
        check_seed("seed", -1)
    with pytest.raises(InvalidArgument, match=r"seed=9223372036854775808 must be below 2\*\*63"):
        check_seed("seed", SEED_BOUND)
    with pytest.raises(InvalidArgument, match="seed=True must be an integer, got bool"):
        check_seed("seed", True)


def test_checks_return_the_value_in_its_plain_type():
    assert type(check_int("n", np.int64(3))) is int and check_int("n", np.int64(3)) == 3
    assert type(check_float("x", np.float32(0.5))) is float and check_float("x", 2) == 2.0
    assert check_fraction("p", np.int64(1)) == F(1) and type(check_fraction("p", 1)) is F
    assert check_bool("flag", True) is True


@pytest.mark.parametrize(
    ("value", "integer", "number", "exact"),
    [
        (3, True, True, True),
        (np.int64(3), True, True, True),
        (np.uint8(3), True, True, True),
        (True, False, False, False),
        (np.bool_(True), False, False, False),
        (F(1, 2), False, True, True),
        (0.5, False, True, False),
        (np.float64(0.5), False, True, False),
        ("3", False, False, False),
        (None, False, False, False),
    ],
)
def test_what_counts_as_an_integer_a_number_and_an_exact_number(value, integer, number, exact):
    assert (is_integer(value), is_number(value), is_exact(value)) == (integer, number, exact)


def test_numpy_integers_pass_where_an_integer_is_expected():
    from psrverify.cassandra import dumps, loads
    from psrverify.executor import InProcessExecutor, executor_for
    from psrverify.experiments.confirm import sample_indices
    from psrverify.limits import Limits
    from psrverify.planning.evaluation import check_episodes
    from psrverify.planning.tiles import TileCoder

    assert isinstance(executor_for(np.int64(1)), InProcessExecutor)
    assert Limits(max_length=np.int64(5)).max_length == 5
    assert check_episodes(np.int64(3)) == 3
    assert len(sample_indices(10, np.int64(2), np.random.default_rng(0))) == 2
    assert TileCoder(np.int64(2), np.int64(3)).n_actions == 3
    text = "discount: 0.95\nvalues: reward\nstates: 1\nactions: 1\nobservations: 1\nT: 0 : 0 : 0 1\nO: 0 : 0 : 0 1\n"
    model = loads(text)
    assert dumps(model, decimals=np.int64(3)) == dumps(model, decimals=3)


def test_long_values_are_clipped_in_messages():
    with pytest.raises(InvalidArgument) as info:
        check_int("n", "9" * 5000)
    assert len(str(info.value)) < 200 and "characters" in str(info.value)


# ------------------------------------------------------------ params
def test_defaults_construct_and_keep_the_paper_values():
    q, g, e = QLearningParams(), GeneticParams(), ExperimentParams()
    assert (q.tilings, q.alpha, q.episodes, q.episode_steps) == (8, 0.1, 200, 100)
    assert (g.population, g.generations, g.fitness) == (50, 30, "product")
    assert (e.trials, e.generations_sweep) == (10, (1, 5, 10, 20, 30, 50))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"alpha": -5}, r"QLearningParams.alpha=-5 must be greater than 0"),
        ({"alpha": 0}, r"alpha=0 must be greater than 0"),
        ({"alpha": 1.01}, r"alpha=1.01 must be at most 1"),
        ({"gamma": -0.1}, r"gamma=-0.1 must be at least 0"),
        ({"tilings": 0}, r"tilings=0 must be at least 1"),
        ({"levels": 0}, r"levels=0 must be at least 1"),
        ({"offset": -0.5}, r"offset=-0.5 must be at least 0"),
        ({"init_scale": -1.0}, r"init_scale=-1.0 must be at least 0"),
        ({"trajectories": 0}, r"trajectories=0"),
        ({"trajectory_length": 0}, r"trajectory_length=0"),
        ({"epochs": 0}, r"epochs=0"),
        ({"memory": 0}, r"memory=0"),
        ({"episodes": 1}, r"episodes=1 must be at least 2"),
        ({"episode_steps": 0}, r"episode_steps=0"),
        ({"tilings": 2.5}, r"tilings=2.5 must be an integer"),
        ({"alpha": float("nan")}, r"alpha=nan must be a finite number"),
    ],
)
def test_qlearning_params_validate_themselves(changes, message):
    with pytest.raises(InvalidArgument, match=message):
        QLearningParams(**changes)


def test_qlearning_params_edges_that_are_valid():
    QLearningParams(alpha=1, gamma=0, init_scale=0, offset=0.0, levels=3, episodes=2)
    QLearningParams(alpha=1e-300, gamma=1.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"population": 1}, r"GeneticParams.population=1 must be at least 2"),
        ({"generations": -1}, r"generations=-1 must be at least 0"),
        ({"max_length": -1}, r"max_length=-1"),
        ({"crossover": 1.5}, r"crossover=1.5 must be at most 1 \(in \[0, 1\]\)"),
        ({"mutation": -0.1}, r"mutation=-0.1 must be at least 0"),
        ({"indel": 2}, r"indel=2"),
        ({"append": 2}, r"append=2"),
        ({"rejection": 2}, r"rejection=2"),
        ({"reinit": 2}, r"reinit=2"),
        ({"fitness": "cosin"}, r"did you mean 'cosine'"),
        ({"short_cut_weight": 0}, r"short_cut_weight=0 must be greater than 0"),
        ({"min_probability": 1.0}, r"min_probability=1.0 must be less than 1 \(in \[0, 1\)\)"),
        ({"min_probability": -1e-3}, r"min_probability=-0.001 must be at least 0"),
    ],
)
def test_genetic_params_validate_themselves(changes, message):
    with pytest.raises(InvalidArgument, match=message):
        GeneticParams(**changes)


def test_genetic_params_numpy_integers_and_edges():
    GeneticParams(population=np.int64(2), generations=0, max_length=0, crossover=0.0, min_probability=0.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"trials": 0}, r"ExperimentParams.trials=0 must be at least 1"),
        ({"episodes": 1}, r"episodes=1 must be at least 2"),
        ({"check_episodes": 1}, r"check_episodes=1"),
        ({"reference_episodes": 1}, r"reference_episodes=1"),
        ({"pbvi_points": 0}, r"pbvi_points=0"),
        ({"batch": 0}, r"batch=0"),
        ({"exhaustive_length": -1}, r"exhaustive_length=-1"),
        ({"check_length": 0}, r"check_length=0"),
        ({"seed": -1}, r"seed=-1 must be at least 0"),
        ({"generations_sweep": ()}, r"generations_sweep=\(\) must list at least one value"),
        ({"generations_sweep": (1, 0)}, r"generations_sweep\[1\]=0 must be at least 1"),
        ({"population_sweep": (5, 1)}, r"population_sweep\[1\]=1 must be at least 2"),
        ({"population_sweep": [5]}, r"population_sweep=\[5\] must be a tuple of integers"),
    ],
)
def test_experiment_params_validate_themselves(changes, message):
    with pytest.raises(InvalidArgument, match=message):
        ExperimentParams(**changes)


def test_old_import_locations_re_export_the_same_classes():
    from psrverify import experiments
    from psrverify.planning import qlearning
    from psrverify.transfer import genetic

    assert qlearning.QLearningParams is QLearningParams
    assert genetic.GeneticParams is GeneticParams and genetic.FITNESS_VARIANTS is FITNESS_VARIANTS
    assert experiments.ExperimentParams is ExperimentParams


def test_reading_a_spec_imports_no_algorithm():
    """Dependencies run one way: spec -> params, never spec -> experiments/planning/transfer."""
    code = (
        "import sys, psrverify.spec, psrverify.params\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('psrverify.experiments', 'psrverify.planning',"
        " 'psrverify.transfer', 'psrverify.psr', 'scipy')))\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# -- upper bounds: what cannot run is refused, the paper's values pass with a margin

def test_the_papers_values_are_far_below_every_bound():
    from psrverify import params as P

    q, g, e = QLearningParams(), GeneticParams(), ExperimentParams()  # the paper's values (set1/set2 use them)
    assert q.trajectories * (q.trajectory_length + 1) * q.tilings * 50 <= P.MAX_TILE_LOOKUPS  # 40,800
    assert q.epochs * q.trajectories * q.trajectory_length * 100 <= P.MAX_UPDATES  # 5,000
    assert q.episodes * q.episode_steps * 50 <= P.MAX_EVALUATION_STEPS  # 20,000
    largest = max(e.population_sweep)  # Fig. 5's 80: 31*80 + (80 + 30*8)*11 = 6,000 entries a lane
    assert (g.generations + 1) * largest + (largest + g.generations * 8) * (g.max_length + 1) == 6000
    assert 6000 * 40 <= P.MAX_SEARCH_ENTRIES
    assert e.trials * 100 <= P.MAX_TRIALS and q.tilings * 8 == P.MAX_TILINGS


@pytest.mark.parametrize(
    "cls, changes, message",
    [
        (GeneticParams, {"population": 10**8}, r"GeneticParams.population=100000000 asks for too much: .* is 7,500,000,000, more than 262,144"),  # 31e8 + (1e8 + 30e7) 11
        (GeneticParams, {"generations": 10**6}, r"GeneticParams.generations=1000000 asks for too much"),
        (GeneticParams, {"max_length": 10**5, "population": 50}, r"GeneticParams.max_length=100000 asks for too much"),
        (QLearningParams, {"tilings": 10**6}, r"QLearningParams.tilings=1000000 must be at most 64"),
        (QLearningParams, {"memory": 10**40}, r"QLearningParams.memory=10+ must be at most 16777216"),
        (QLearningParams, {"trajectory_length": 10**9}, r"QLearningParams.trajectory_length=1000000000 asks for too much: trajectories x \(trajectory_length \+ 1\) x tilings"),
        (QLearningParams, {"trajectories": 10**5}, r"QLearningParams.trajectories=100000 asks for too much: trajectories x"),
        (QLearningParams, {"epochs": 10**4}, r"QLearningParams.epochs=10000 asks for too much: epochs x trajectories x trajectory_length \(Q-learning updates\) is 50,000,000"),
        (QLearningParams, {"episodes": 10**9}, r"QLearningParams.episodes=1000000000 asks for too much: episodes x episode_steps"),
        (QLearningParams, {"episode_steps": 10**5}, r"QLearningParams.episode_steps=100000 asks for too much"),
        (ExperimentParams, {"trials": 10**8}, r"ExperimentParams.trials=100000000 must be at most 1000"),
        (ExperimentParams, {"episodes": 10**6}, r"ExperimentParams.episodes=1000000 must be at most 100000"),
        (ExperimentParams, {"batch": 10**6}, r"ExperimentParams.batch=1000000 must be at most 1000"),
    ],
)
def test_parameters_that_ask_for_the_impossible_are_refused_naming_the_field(cls, changes, message):
    with pytest.raises(InvalidArgument, match=message):
        cls(**changes)


def test_just_under_a_budget_passes_and_just_over_is_refused():
    # 2**17 trajectories x (1 + 1) steps x 8 tilings = 2**21 tile slots (the bound), one trajectory more is over.
    QLearningParams(trajectories=2**17, trajectory_length=1, tilings=8, epochs=1)
    with pytest.raises(InvalidArgument, match="trajectories=131073 asks for too much"):
        QLearningParams(trajectories=2**17 + 1, trajectory_length=1, tilings=8)
