"""Projections, core-test projection (Algorithm 2) and validating-test projection (Algorithm 3)."""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import InvalidArgument, ModelError
from psrverify.experiments import prepare, train_all
from psrverify.notation import parse_paper
from psrverify.planning.evaluation import PSRGreedyController, RandomController, run_episodes
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.pomdp import from_arrays, simulate
from psrverify.psr.build import build_psr
from psrverify.spec import load_spec
from psrverify.transfer.belief_offsets import distance_belief_offset, optimality_holds, product_belief_offset
from psrverify.transfer.core_tests import CoreTestProjectionController, ProjectedSource
from psrverify.transfer.exhaustive import exhaustive_offset
from psrverify.transfer.projection import (
    core_test_projection_matrix,
    correlation,
    encode_tests,
    projection,
    projection_matrix,
    validating_matrix,
)
from psrverify.transfer.validating import run_validating_episodes

# An L-shaped corridor: East, then South twice to the pellet.  Sensors W, E tell the
# corner (reading 1), the top-right cell (2) and the vertical corridor (0) apart.
L_MAZE = "S.\n#.\n#P"
COPY_SPEC = f"""\
name: copy
pocman:
  sensors: [W, E]
tasks:
  - name: source
    role: source
    maze: |
{chr(10).join('      ' + row for row in L_MAZE.splitlines())}
  - name: target
    role: target
    maze: |
{chr(10).join('      ' + row for row in L_MAZE.splitlines())}
validating_tests:
  - (E2-1)
  - (S0-1)
  - (S0+10)
  - (W1-1)
probe_state: r2c2
planning:
  episode_steps: 30
genetic:
  population: 30
  generations: 10
experiment:
  exhaustive_length: 3
"""


@pytest.fixture(scope="module")
def copy_spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("specs") / "copy.yaml"
    path.write_text(COPY_SPEC)
    return path


@pytest.fixture(scope="module")
def copy_setup(copy_spec):
    setup = prepare(load_spec(copy_spec))
    q = train_all(setup, np.random.default_rng(0))
    return setup, q


# -------------------------------------------------------------- projections
def test_projection_is_the_exact_test_probability():
    pomdp = build_pomdp(Maze.parse("S..\n.#P"), PocmanParams(sensors=("N", "W")), name="maze")
    psr = build_psr(pomdp)
    tests = [parse_paper(t) for t in ("(E1-1)", "(S2-1)(E1-1)", "(E1-1)(E1-1)(S0+10)", "(W0-1)^2")]
    matrix = projection_matrix(psr.to_float(), encode_tests(pomdp, tests))
    rng = np.random.default_rng(0)
    for _ in range(10):
        history = simulate(pomdp, int(rng.integers(0, 6)), rng).steps
        chi = projection(psr.to_float().prediction_after(history), matrix)
        exact = [pomdp.probability(pomdp.encode(t), history) for t in tests]
        np.testing.assert_allclose(chi, [float(x) for x in exact], rtol=1e-9, atol=1e-13)
    # Exact m_t (Eq. (2) in Fractions) and float Eq. (2) agree.
    np.testing.assert_allclose(validating_matrix(pomdp, psr, tests), matrix, rtol=1e-10, atol=1e-14)


def test_unknown_names_are_reported_with_the_task():
    pomdp = build_pomdp(Maze.parse("SP"), PocmanParams(sensors=("W", "E")), name="corridor")
    with pytest.raises(ModelError, match="validating test 1 cannot be projected onto task 'corridor'"):
        encode_tests(pomdp, [(("X", "1-1"),)], what="validating test")


def test_correlation():
    assert correlation(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.5])) > 0.99
    assert correlation(np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0])) == pytest.approx(-1.0)
    assert np.isnan(correlation(np.array([1.0, 1.0]), np.array([0.0, 1.0])))


def _relabelled(pomdp, order):
    """The same process with the observations listed in another order (names kept)."""
    obs = [pomdp.observations[i] for i in order]
    observation = [[[row[i] for i in order] for row in per_a] for per_a in pomdp.observation]
    return from_arrays(
        pomdp.name + "-relabelled",
        pomdp.transition,
        observation,
        pomdp.start,
        states=pomdp.states,
        actions=pomdp.actions,
        observations=obs,
    )


def test_core_test_projection_maps_source_core_tests_by_name():
    """M^T_{Q^S} of a source whose observation indices differ from the target's: b_p must be
    the source's own prediction vector along the same (named) history."""
    target = build_pomdp(Maze.parse("S.\n.P"), PocmanParams(sensors=("N", "W")), name="target")
    order = list(reversed(range(target.n_observations)))
    source = _relabelled(target, order)
    t_psr, s_psr = build_psr(target), build_psr(source)
    matrix = core_test_projection_matrix(source, s_psr, target, t_psr)
    assert matrix.shape == (t_psr.rank, s_psr.rank)
    rng = np.random.default_rng(4)
    for _ in range(8):
        history = simulate(target, int(rng.integers(0, 5)), rng).steps
        b_t = t_psr.to_float().prediction_after(history)
        b_s = s_psr.to_float().prediction_after(source.encode(target.names(history)))
        np.testing.assert_allclose(b_t @ matrix, b_s, rtol=1e-9, atol=1e-12)


def test_core_test_projection_on_identical_tasks_is_the_target_state(copy_setup):
    setup, q = copy_setup
    (matrix,) = setup.core_projections
    np.testing.assert_allclose(matrix, np.eye(setup.target.psr.rank), atol=1e-12)
    controller = setup.core_controller(q)
    rng = np.random.default_rng(1)
    trajectory = simulate(setup.target.pomdp, 12, rng)
    controller.reset()
    for a, o in trajectory.steps:
        decision = controller.decide(controller.prediction)
        np.testing.assert_allclose(decision.projections[0], controller.prediction, atol=1e-12)
        assert decision.similarities[0] == pytest.approx(float(controller.prediction.sum()))
        assert decision.action == q["source"].greedy(controller.prediction)
        controller.observe(a, o)


def test_core_test_projection_picks_the_source_with_the_largest_sum(copy_setup):
    setup, q = copy_setup
    (matrix,) = setup.core_projections
    half = ProjectedSource("half", 0.5 * matrix, q["source"])
    full = ProjectedSource("full", matrix, q["source"])
    controller = CoreTestProjectionController(setup.target.psr, [half, full])
    decision = controller.decide(setup.target.psr.initial)
    assert decision.source == 1 and decision.similarities[0] == pytest.approx(0.5 * decision.similarities[1])


# ------------------------------------------------------ validating transfer
def test_validating_transfer_recovers_the_source_return_on_a_copy(copy_setup):
    setup, q = copy_setup
    source = setup.sources[0]
    rng = np.random.default_rng(2)
    own = run_episodes(
        source.pomdp,
        PSRGreedyController(source.psr, q[source.name]),
        rewards=source.rewards,
        terminal=source.terminal,
        episodes=200,
        max_steps=setup.planning.episode_steps,
        rng=rng,
    )
    floor = setup.run(RandomController(4), 200, rng)
    assert own.ci95[0] > floor.ci95[1] + 5  # the source policy is worth recovering
    transfer = setup.run_validating(q, 200, rng).result
    # Two samples of the same return: their 95 % intervals overlap.
    assert transfer.ci95[0] <= own.ci95[1] and own.ci95[0] <= transfer.ci95[1]
    assert transfer.ci95[0] > floor.ci95[1] + 5
    # The one-decision-at-a-time controller gives the same policy.
    single = setup.run(setup.validating_controller(q), 60, rng)
    assert single.ci95[0] <= own.ci95[1] and own.ci95[0] <= single.ci95[1]


def test_best_offset_is_maximal_at_the_start_of_a_copy(copy_setup):
    setup, q = copy_setup
    start = setup.target.psr.initial @ setup.target_validating
    for variant in ("cosine", "product"):
        controller = setup.validating_controller(q, replace(setup.genetic, fitness=variant))
        decision = controller.decide(setup.target.psr.initial, np.random.default_rng(0))
        (offset,) = decision.offsets
        problem = controller.sources[0].problem
        best = exhaustive_offset(problem, start, length=problem.max_length, variant=variant).best
        assert offset.fitness == pytest.approx(best.fitness, rel=1e-12)
        if variant == "cosine":
            # P(h) cos(chi^S, chi^T) <= 1, with 1 only for the empty offset here.
            assert offset.history == () and offset.fitness == pytest.approx(1.0)
        if offset.history == ():
            np.testing.assert_allclose(offset.projection, start, rtol=1e-9)
        assert decision.action == q["source"].greedy(offset.prediction)


def test_lockstep_runner_follows_the_episode_rules(copy_setup):
    setup, q = copy_setup
    target = setup.target

    def run_once():
        return run_validating_episodes(
            setup.validating_controller(q, replace(setup.genetic, population=8, generations=2)),
            target.pomdp,
            rewards=target.rewards,
            terminal=target.terminal,
            episodes=30,
            max_steps=5,
            rng=np.random.default_rng(3),
            batch=7,
        )

    run = run_once()
    returns = np.array(run.result.returns)
    assert run.result.episodes == 30
    # Returns are -k for k <= 5 steps without the pellet, or 10 - (k - 1) with it at step k.
    allowed = {-5.0} | {10.0 - (k - 1) for k in range(1, 6)}
    assert set(returns.tolist()) <= allowed
    assert run.decisions == sum(5 if r == -5 else int(11 - r) for r in returns)
    assert sum(run.sources_chosen) == run.decisions
    # Per-episode steps and ends, as run_episodes keeps them.
    assert run.decisions == sum(run.result.steps)
    assert [r > -5 for r in returns] == list(run.result.terminated)
    assert all(k == 5 for k, ended in zip(run.result.steps, run.result.terminated) if not ended)
    again = run_once()
    assert again.result.returns == run.result.returns  # same seed, same episodes


def test_exhaustive_controller_matches_exact_probabilities(copy_setup):
    """The offsets' probabilities are those of the exact POMDP."""
    setup, q = copy_setup
    controller = setup.validating_controller(q, exhaustive_length=2)
    rng = np.random.default_rng(5)
    pomdp = setup.sources[0].pomdp
    trajectory = simulate(setup.target.pomdp, 6, rng)
    controller.reset()
    for a, o in trajectory.steps:
        decision = controller.decide(controller.prediction, rng)
        (offset,) = decision.offsets
        assert len(offset.history) <= 2
        assert offset.probability == pytest.approx(float(pomdp.history_probability(offset.history)), rel=1e-10)
        assert pomdp.history_probability(offset.history) > Fraction(0)
        controller.observe(a, o)


# ------------------------------------------------ belief-space offsets (issue 18)
def test_belief_offsets_in_the_controller(copy_setup):
    """offsets="belief": the best state's PSR state, at least as fit as any history offset."""
    setup, q = copy_setup
    controller = setup.validating_controller(q, offsets="belief")
    history = setup.validating_controller(q, exhaustive_length=3)
    assert setup.validating_controller(q).offsets == "history"  # the default is unchanged
    rng = np.random.default_rng(7)
    problem = controller.sources[0].belief
    controller.reset()
    for a, o in simulate(setup.target.pomdp, 8, rng).steps:
        chi = controller.prediction @ controller.validating
        decision = controller.decide(controller.prediction, rng)
        (offset,) = decision.offsets
        exact = product_belief_offset(problem, [Fraction(float(x)) for x in chi])
        assert offset.history == () and offset.probability == 1.0
        assert offset.fitness == pytest.approx(float(exact.value), rel=1e-12)
        np.testing.assert_allclose(offset.prediction, [float(x) for x in exact.prediction], rtol=1e-12)
        assert decision.action == q["source"].greedy(offset.prediction)
        (best,) = history.decide(controller.prediction, rng).offsets
        assert offset.fitness >= best.fitness - 1e-12  # a history's belief lies in the simplex
        controller.observe(a, o)


def test_belief_offsets_distance_is_optimal_and_runs_in_lockstep(copy_setup):
    setup, q = copy_setup
    controller = setup.validating_controller(q, replace(setup.genetic, fitness="distance"), offsets="belief")
    chi = setup.target.psr.initial @ setup.target_validating
    (offset,) = controller.decide(setup.target.psr.initial, np.random.default_rng(0)).offsets
    problem = controller.sources[0].belief
    exact = distance_belief_offset(problem, [Fraction(float(x)) for x in chi])
    assert optimality_holds(problem, [Fraction(float(x)) for x in chi], exact)
    assert offset.fitness == pytest.approx(exact.fitness, rel=1e-12)
    run = setup.run_validating(q, 20, np.random.default_rng(1), offsets="belief")
    assert run.result.episodes == 20 and run.decisions == sum(run.result.steps)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"offsets": "beliefs"}, "did you mean 'belief'"),
        ({"offsets": "belief", "exhaustive_length": 2}, "exhaustive_length"),
        ({"offsets": "belief", "source_policy": "qmdp"}, "QMDP"),
    ],
)
def test_belief_offsets_refused(copy_setup, kwargs, word):
    setup, q = copy_setup
    with pytest.raises(InvalidArgument, match=word):
        setup.validating_controller(q, **kwargs)
    with pytest.raises(InvalidArgument, match="cosine"):
        setup.validating_controller(q, replace(setup.genetic, fitness="cosine"), offsets="belief")
