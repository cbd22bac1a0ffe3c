"""Reference episodes of many trials in lockstep (planning.evaluation.run_batched_episodes) against
the one-episode-at-a-time runner (run_episodes): identical returns where nothing is random
(deterministic maze, greedy controllers), the same distribution where it is."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from psrverify.experiments.setup import prepare, train_all
from psrverify.planning.evaluation import RandomController, run_batched_episodes
from psrverify.spec import load_spec

#: Two sources and a target in deterministic mazes (no sensor noise, no slips).
DETERMINISTIC = """\
name: deterministic
pocman: {sensors: [N, W], sensor_accuracy: 1, action_success: 1}
tasks:
  - {name: a, role: source, maze: "S.\\n.P"}
  - {name: b, role: source, maze: "P.\\n.S"}
  - {name: target, role: target, maze: "S..\\n.#P"}
validating_tests: ["(E1-1)", "(S0-1)"]
planning: {trajectories: 60, trajectory_length: 30, episode_steps: 25}
"""


@pytest.fixture(scope="module")
def deterministic(tmp_path_factory):
    path = tmp_path_factory.mktemp("det") / "det.yaml"
    path.write_text(DETERMINISTIC)
    setup = prepare(load_spec(path))
    return setup, [train_all(setup, np.random.default_rng(seed)) for seed in (1, 2, 3)]


@pytest.fixture(scope="module")
def noisy(corridor_spec):
    setup = prepare(load_spec(corridor_spec))
    return setup, [train_all(setup, np.random.default_rng(seed)) for seed in (1, 2)]


def _one_by_one(setup, controller, episodes, seed):
    return setup.run(controller, episodes, np.random.default_rng(seed))


@pytest.mark.parametrize("kind", ["target_controller", "core_controller"])
def test_greedy_controllers_return_exactly_what_run_episodes_returns(deterministic, kind):
    setup, qs = deterministic
    # Each runner gets its own copy: a tile lookup stores the tile (its slot, its initial weight).
    alone = [_one_by_one(setup, getattr(setup, kind)(copy.deepcopy(q)), 5, 0) for q in qs]
    together = setup.run_batched([getattr(setup, kind)(copy.deepcopy(q)) for q in qs], 5, np.random.default_rng(9))
    assert len(together) == len(qs)
    for a, b in zip(alone, together):
        assert (a.returns, a.steps, a.terminated) == (b.returns, b.steps, b.terminated)
    if kind == "target_controller":  # not a trivial agreement: the trained target reaches the pellet
        assert any(r.reached for r in together)


def test_random_and_greedy_returns_have_run_episodes_distribution(noisy):
    setup, qs = noisy
    n = 1500
    for make in (lambda q: RandomController(setup.target.pomdp.n_actions), setup.target_controller):
        alone = _one_by_one(setup, make(copy.deepcopy(qs[0])), n, 1)
        (together,) = setup.run_batched([make(copy.deepcopy(qs[0]))], n, np.random.default_rng(2))
        se = np.hypot(np.std(alone.returns), np.std(together.returns)) / np.sqrt(n)
        assert abs(alone.mean - together.mean) < 4 * se + 1e-9
        assert abs(np.mean(alone.steps) - np.mean(together.steps)) < 4 * np.hypot(
            np.std(alone.steps), np.std(together.steps)
        ) / np.sqrt(n) + 1e-9
        assert abs(alone.reached - together.reached) < 4 * np.sqrt(n * 0.25) * np.sqrt(2)


def test_batched_episodes_follow_the_episode_rules(noisy):
    setup, qs = noisy
    target = setup.target
    runs = run_batched_episodes(
        target.pomdp, target.psr, [RandomController(target.pomdp.n_actions)] * 2,
        rewards=target.rewards, terminal=target.terminal, episodes=200, max_steps=7, rng=np.random.default_rng(3),
    )
    for r in runs:
        assert r.episodes == 200 and max(r.steps) <= 7
        # Cut at 7 steps exactly when the pellet was not reached; a truncated episode earned -7.
        assert all(s == 7 for s, t in zip(r.steps, r.terminated) if not t)
        assert all(ret == -7.0 for ret, t in zip(r.returns, r.terminated) if not t)
        assert all(ret == 10.0 - (s - 1) for ret, s, t in zip(r.returns, r.steps, r.terminated) if t)
    assert runs[0].returns != runs[1].returns
