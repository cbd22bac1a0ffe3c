"""psrverify.gym against hostile use: a float PSR observation that stays valid, Gymnasium's
reset order, and make()'s arguments refused with InvalidArgument."""

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from psrverify.errors import InvalidArgument  # noqa: E402
from psrverify.gym import ResetNeeded, TaskEnv, make  # noqa: E402
from psrverify.spec import load_model  # noqa: E402

HALLWAY = "data/pomdp-files/hallway.POMDP"
MAZE = "specs/examples/tiny-maze.yaml"


def test_ten_thousand_float_psr_steps_on_hallway_stay_valid_predictions():
    # Eq. (1) iterated in float64 broke on every seed 0-4 within 17 steps (a probability of -9.8e6).
    env = make(HALLWAY, observation="psr")
    assert env.psr.rank == 57 and env.unwrapped.model.n_states == 60
    steps = 0
    for seed in range(5):
        env.reset(seed=seed)
        for _ in range(2000):
            observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
            raw = np.asarray(env._prediction)  # before the observation's clipping
            assert raw.min() >= -1e-9 and raw.max() <= 1 + 1e-9, (seed, steps, raw.min(), raw.max())
            assert env.observation_space.contains(observation)
            steps += 1
            if terminated or truncated:
                env.reset()
    assert steps == 10_000


@pytest.mark.parametrize(
    ("model", "length"), [(HALLWAY, 12), (MAZE, 30), ("specs/set2.yaml", 30), ("data/pomdp-files/tiger.aaai.POMDP", 30)]
)
def test_the_float_observation_is_the_exact_prediction_vector_rounded(model, length):
    env = make(model, observation="psr", max_steps=length)
    observation, _ = env.reset(seed=3)
    exact = env.psr.initial
    assert np.allclose(observation, [float(x) for x in exact], atol=1e-12, rtol=0)
    for _ in range(length):
        action = int(env.action_space.sample())
        observation, _, terminated, truncated, info = env.step(action)
        exact = env.psr.update(exact, action, env.unwrapped.model.observations.index(info["observation_name"]))
        assert all(isinstance(x, Fraction) for x in exact)
        assert np.allclose(observation, [float(x) for x in exact], atol=1e-9, rtol=0)
        if terminated or truncated:
            break


@pytest.mark.parametrize("observation", ["index", "psr"])
def test_step_before_reset_is_gymnasiums_reset_needed(observation):
    env = make(MAZE, observation=observation)
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"Cannot call env.step\(\) before calling env.reset\(\)"):
        env.step(0)
    with pytest.raises(InvalidArgument):  # the same error is psrverify's API misuse too
        env.step(0)
    env.reset(seed=0)
    env.step(0)  # fine once reset


def test_render_before_reset_is_reset_needed():
    env = make(MAZE, render_mode="ansi")
    with pytest.raises(ResetNeeded, match="render"):
        env.render()
    env.reset(seed=0)
    assert env.render().startswith(env.model.name)


@pytest.mark.parametrize("observation", ["index", "psr"])
def test_step_after_the_end_is_refused_until_reset(observation):
    env = make(MAZE, observation=observation, max_steps=3)
    env.reset(seed=1)
    ended = {}
    for _ in range(50):
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated
        kind = "terminated" if terminated else "truncated"
        with pytest.raises(gymnasium.error.ResetNeeded, match=f"after the episode (was )?{kind}") as err:
            env.step(0)
        ended[kind] = str(err.value)
        with pytest.raises(ResetNeeded):  # still refused: only reset clears it
            env.step(0)
        env.reset()
    assert set(ended) == {"terminated", "truncated"}, ended  # both ends were met
    assert "max_steps=3" in ended["truncated"]


def test_gymnasium_make_keeps_the_order_rules():
    env = gymnasium.make("psrverify/SET1-target-v0", max_steps=2)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    env.step(0)
    _, _, terminated, truncated, _ = env.step(0)
    assert terminated or truncated
    with pytest.raises(gymnasium.error.ResetNeeded, match="after the episode"):
        env.step(0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": 12345}, r"model must be the path of a spec \(.yaml\) or a .POMDP file .*got 12345 \(int\)"),
        ({"model": None}, r"model must be the path .*got None \(NoneType\)"),
        ({"model": b"specs/set2.yaml"}, r"model must be the path .*\(bytes\)"),
        ({"exact": "yes", "observation": "psr"}, r"exact='yes' must be True or False, got str"),
        ({"exact": 1, "observation": "psr"}, r"exact=1 must be True or False"),
        ({"exact": True}, r"exact=True needs observation='psr'"),
        ({"observation": "PSR"}, r"observation must be 'index', 'psr' or 'belief', got 'PSR'"),
        ({"observation": ["psr"]}, r"observation must be 'index', 'psr' or 'belief', got \['psr'\]"),
        ({"task": 3}, r"task=3 must be a task name"),
        ({"max_steps": "5"}, r"max_steps='5' must be an integer"),
        ({"max_steps": 0}, r"max_steps"),
        ({"renormalise": "no"}, r"renormalise='no' must be True or False"),
        ({"render_mode": "human"}, r"render_mode must be None or 'ansi', got 'human'"),
    ],
)
def test_make_refuses_bad_arguments_before_reading_the_model(kwargs, message, monkeypatch):
    import psrverify.gym as pg

    def never(*args, **kw):
        raise AssertionError("the model was read before the arguments were checked")

    monkeypatch.setattr(pg, "_task", never)
    with pytest.raises(InvalidArgument, match=message):
        make(**({"model": MAZE} | kwargs))


def test_make_takes_a_path_object_and_task_env_a_task_only():
    assert make(Path(MAZE)).model.n_states > 0
    with pytest.raises(InvalidArgument, match="task=.* must be a psrverify.spec.Task"):
        TaskEnv(MAZE)  # a path is make's job
    task = load_model(MAZE).tasks[0]
    assert TaskEnv(task).model is task.pomdp


def test_a_sparse_mirror_gives_the_same_float_observations():
    from psrverify.pomdp.model import float_mirror

    dense = make(HALLWAY, observation="psr")
    sparse = make(HALLWAY, observation="psr")
    sparse._mirror = float_mirror(sparse.unwrapped.model, sparse=True)  # what a large model's mirror is
    assert sparse._mirror.is_sparse and not dense._mirror.is_sparse
    first, _ = dense.reset(seed=4)
    assert np.array_equal(first, sparse.reset(seed=4)[0])
    for _ in range(100):
        action = int(dense.action_space.sample())
        got, want = sparse.step(action)[0], dense.step(action)[0]
        assert np.allclose(got, want, atol=1e-12, rtol=0)


def test_a_psr_of_another_model_is_refused():
    from psrverify.gym import PredictionObservation
    from psrverify.psr.build import build_psr

    tiger = make("data/pomdp-files/tiger.aaai.POMDP")
    maze = make(MAZE)
    with pytest.raises(InvalidArgument, match="was built from another model"):
        PredictionObservation(maze, psr=build_psr(tiger.model))
    assert PredictionObservation(tiger, psr=build_psr(tiger.model)).psr.rank == 2  # tiger: rank 2
    with pytest.raises(InvalidArgument, match="exact='no' must be True or False"):
        PredictionObservation(tiger, exact="no")
