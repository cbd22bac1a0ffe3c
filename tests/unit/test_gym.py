"""psrverify.gym: tasks as Gymnasium environments, checked against the episode runner."""

import warnings
from fractions import Fraction

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from psrverify.errors import InvalidArgument  # noqa: E402
from psrverify.gym import REGISTERED, PredictionObservation, TaskEnv, make, reward_function  # noqa: E402
from psrverify.planning.evaluation import RandomController, run_episodes  # noqa: E402
from psrverify.spec import load_model  # noqa: E402

MODELS = ["specs/examples/tiny-maze.yaml", "specs/examples/tiger-explicit.yaml", "data/pomdp-files/tiger.aaai.POMDP"]


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("observation", ["index", "psr"])
def test_check_env_passes_without_warnings(model, observation):
    env = make(model, observation=observation)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # The only note allowed: the checker sees that the PSR observation is a wrapper.
    notes = [str(w.message) for w in caught if "different from the unwrapped" not in str(w.message)]
    assert notes == []


def test_registered_ids_make_the_paper_mazes():
    assert "psrverify/SET2-target-v0" in gymnasium.registry
    env = gymnasium.make("psrverify/SET2-target-v0")
    assert env.unwrapped.model.n_states == 8  # paper: SET-2's target has 8 free cells
    assert env.observation_space.n == env.unwrapped.model.n_observations + 1
    assert set(REGISTERED) <= set(gymnasium.registry)


def test_module_prefixed_id_works_in_a_fresh_interpreter():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    code = "import gymnasium; e = gymnasium.make('psrverify.gym:psrverify/SET1-target-v0'); print(e.unwrapped.model.n_states)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd="/",
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(root)}, check=True).stdout
    assert out.split()[-1] == "6"  # paper: SET-1's target has 6 free cells


def _gym_returns(env: TaskEnv, seed: int, episodes: int) -> list[float]:
    returns = []
    env.reset(seed=seed)
    first = True
    for _ in range(episodes):
        if not first:
            env.reset()
        first = False
        total, done = 0.0, False
        while not done:
            action = int(env.np_random.integers(env.model.n_actions))  # RandomController.act's draw
            _, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    return returns


@pytest.mark.parametrize("spec", ["specs/examples/tiny-maze.yaml", "specs/set2.yaml"])
@pytest.mark.parametrize("seed", [0, 7, 12345])
def test_random_returns_equal_run_episodes_on_the_same_seed(spec, seed):
    loaded = load_model(spec)
    task = loaded.target or loaded.tasks[0]
    env = TaskEnv(task, max_steps=30)
    expected = run_episodes(
        task.pomdp,
        RandomController(task.pomdp.n_actions),
        rewards=np.asarray(task.rewards),
        terminal=np.asarray(task.terminal),
        episodes=20,
        max_steps=30,
        rng=np.random.default_rng(seed),
    )
    got = _gym_returns(env, seed, 20)
    assert tuple(got) == expected.returns
    assert len(set(got)) > 1  # episodes differ: the stream really advances


def test_pellet_terminates_and_the_step_limit_truncates():
    task = load_model("specs/examples/tiny-maze.yaml").tasks[0]
    env = TaskEnv(task, max_steps=3)
    ends = set()
    env.reset(seed=1)
    for _ in range(200):
        steps, done = 0, False
        env.reset()
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            steps += 1
            done = terminated or truncated
        assert steps <= 3
        if terminated:
            assert reward == max(task.rewards)  # the pellet's reward ends the episode
        else:
            assert truncated and steps == 3
        ends.add((terminated, truncated))
    assert ends == {(True, False), (False, True)}


def test_tiger_rewards_come_from_the_file():
    env = make("data/pomdp-files/tiger.aaai.POMDP")
    model = env.model
    rewards = reward_function(model)
    listen = model.actions.index("listen")
    everything = range(model.n_states), range(model.n_states), range(model.n_observations)
    assert {rewards(listen, s, s2, o) for s in everything[0] for s2 in everything[1] for o in everything[2]} == {-1.0}
    env.reset(seed=0)
    _, reward, terminated, truncated, _ = env.step(listen)
    assert reward == -1.0 and not terminated and not truncated
    opened = {env.step(model.actions.index("open-left"))[1] for _ in range(50)}
    assert opened == {10.0, -100.0}


def test_exact_prediction_vector_matches_the_psr():
    env = make("specs/examples/tiny-maze.yaml", observation="psr", exact=True)
    assert isinstance(env, PredictionObservation)
    observation, _ = env.reset(seed=5)
    assert observation == tuple(env.psr.initial)
    history = []
    for _ in range(6):
        action = int(env.action_space.sample())
        observation, _, terminated, truncated, _ = env.step(action)
        history.append((action, env.unwrapped.model.observations.index(_last_name(env))))
        assert all(isinstance(v, Fraction) for v in observation)
        assert observation == tuple(env.psr.prediction_after(tuple(history)))
        if terminated or truncated:
            break


def _last_name(env):
    return env.unwrapped.model.observations[env.unwrapped._last[1]]


def test_float_prediction_is_a_box_in_unit_interval():
    env = make("specs/set2.yaml", observation="psr", max_steps=20)
    observation, _ = env.reset(seed=2)
    assert observation.dtype == np.float64 and observation.shape == (8,)
    assert env.observation_space.contains(observation)


def test_bad_arguments_are_invalid_argument():
    with pytest.raises(InvalidArgument, match="observation must be 'index', 'psr' or 'belief'"):
        make("specs/examples/tiny-maze.yaml", observation="beliefs")
    with pytest.raises(InvalidArgument, match="max_steps"):
        make("specs/examples/tiny-maze.yaml", max_steps=0)
    env = make("specs/examples/tiny-maze.yaml")
    env.reset(seed=0)
    with pytest.raises(InvalidArgument, match="action must be an integer"):
        env.step(99)


def test_the_belief_observation_is_the_exact_belief_in_floats():
    from fractions import Fraction

    env = make("tiger.aaai", observation="belief", reveal_state=True)
    model = env.unwrapped.model
    observation, info = env.reset(seed=3)
    exact = list(model.start)
    assert np.allclose(observation, [float(x) for x in exact]) and "state" in info
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = int(rng.integers(model.n_actions))
        observation, _, terminated, truncated, info = env.step(action)
        o = model.observations.index(info["observation_name"])
        # Independent: Bayes' rule on the exact model, b'(s') = sum_s b(s) T(s'|s,a) O(o|a,s') / P(o).
        after = [sum((exact[s] * model.transition[action].to_dense()[s][s2] for s in range(model.n_states)), Fraction(0))
                 * model.observation[action].to_dense()[s2][o] for s2 in range(model.n_states)]
        exact = [x / sum(after) for x in after]
        assert np.allclose(observation, [float(x) for x in exact], atol=1e-12)
        assert env.observation_space.contains(observation)
        if terminated or truncated:
            observation, _ = env.reset()
            exact = list(model.start)


def test_the_hidden_state_is_in_info_only_when_asked_for():
    env = make("tiny-maze")
    _, info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(0)
    assert "state" not in info and "state" not in step_info and "observation_name" in step_info
    revealing = make("tiny-maze", reveal_state=True)
    _, info = revealing.reset(seed=0)
    assert isinstance(info["state"], int)


def test_every_shipped_model_is_a_registered_gymnasium_id():
    import gymnasium

    from psrverify import data

    ids = {i for i in gymnasium.registry if i.startswith("psrverify/")}
    for name in data.names():
        if name in ("set1", "set2"):
            continue
        assert f"psrverify/{name}-v0" in ids, name
    assert {"psrverify/SET2-target-v0", "psrverify/tiger.aaai-v0", "psrverify/hallway-v0"} <= ids
    env = gymnasium.make("psrverify/tiger.aaai-v0")
    env.reset(seed=0)
    env.step(0)
