"""CMAC Q-learning: the update rule, tie-breaking, determinism, PSR states, convergence."""

from __future__ import annotations

import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.planning.qlearning import CMACQ, QLearningParams, psr_states, train_q
from psrverify.planning.tiles import TileCoder
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.pomdp import POMDP, from_arrays, simulate
from psrverify.psr.build import build_psr

#: Float PSR states along a trajectory agree with the exact ones to this absolute tolerance.
STATE_TOLERANCE = 1e-9
#: Deterministic two-state problem: learned Q within this of the hand-derived Q*.
Q_TOLERANCE = 1e-3


def two_state(*, b_terminal: bool) -> tuple[POMDP, np.ndarray, np.ndarray]:
    """States A, B; 'stay' keeps the state, 'switch' swaps it; the observation names the
    new state and carries its reward (inA: 0, inB: 1).  Start in A."""
    model = from_arrays(
        "two-state",
        [[[1, 0], [0, 1]], [[0, 1], [1, 0]]],
        [[[1, 0], [0, 1]]] * 2,
        [1, 0],
        states=["A", "B"],
        actions=["stay", "switch"],
        observations=["inA", "inB"],
    )
    return model, np.array([0.0, 1.0]), np.array([False, b_terminal])


def corridor_maze() -> tuple[POMDP, np.ndarray, np.ndarray]:
    model = build_pomdp(Maze.parse("S.S\n.#.\nS.P"), PocmanParams(sensors=("N", "W")), name="ring")
    k = model.n_observations // 2
    return model, np.array([-1.0] * k + [10.0] * k), np.array([False] * k + [True] * k)


def test_update_moves_each_active_tile_by_alpha_over_r() -> None:
    q = CMACQ(TileCoder(2, 2), alpha=0.4, gamma=0.5, init_scale=0.0, rng=np.random.default_rng(0))
    s, s2 = np.array([0.9, 0.1]), np.array([0.1, 0.9])
    assert q.update(s, 1, 2.0, s2, terminal=True) == pytest.approx(2.0)
    assert q.q_all(s)[0] == pytest.approx([0.0, 0.8])
    # Non-terminal: delta = r + gamma * max_a' Q(s', a') - Q(s, a) = 1 + 0.5 * 0.8 - 0.
    assert q.update(s2, 0, 1.0, s, terminal=False) == pytest.approx(1.4)
    assert q.q(s2[None], [0])[0] == pytest.approx(0.4 * 1.4)
    assert q.q_all(s)[0] == pytest.approx([0.0, 0.8])  # far-apart state untouched


def test_terminal_update_ignores_the_next_state() -> None:
    q = CMACQ(TileCoder(2, 2), alpha=1.0, gamma=0.9, init_scale=0.0, rng=np.random.default_rng(0))
    s, s2 = np.array([0.9, 0.1]), np.array([0.1, 0.9])
    q.weights[q.coder.indices(s2[None], [0])] = 5.0
    assert q.update(s, 0, 1.0, s2, terminal=True) == pytest.approx(1.0)
    assert q.update(s, 1, 1.0, s2, terminal=False) == pytest.approx(1.0 + 0.9 * 40.0)


def test_greedy_breaks_ties_by_lowest_action() -> None:
    q = CMACQ(TileCoder(3, 4), alpha=0.1, gamma=0.9, init_scale=0.0, rng=np.random.default_rng(0))
    state = np.array([0.2, 0.5, 0.8])
    assert q.greedy(state) == 0
    idx = q.coder.indices(np.repeat(state[None], 2, axis=0), [2, 3])
    q.weights[idx] = 1.0
    assert q.q_all(state)[0].tolist() == [0.0, 0.0, 8.0, 8.0]
    assert q.greedy(state) == 2


def test_initial_weights_are_seeded_and_bounded() -> None:
    make = lambda seed: CMACQ(  # noqa: E731
        TileCoder(2, 2, memory=1000), alpha=0.1, gamma=0.9, init_scale=0.05, rng=np.random.default_rng(seed)
    )
    a, b, c = make(1), make(1), make(2)
    assert np.array_equal(a.weights, b.weights) and not np.array_equal(a.weights, c.weights)
    assert np.abs(a.weights).max() <= 0.05 and np.abs(a.weights).max() > 0.04


def test_float_psr_states_along_a_trajectory_match_exact_ones() -> None:
    model, _, _ = corridor_maze()
    psr = build_psr(model)
    trajectory = simulate(model, 30, np.random.default_rng(3))
    states = psr_states(psr.to_float(), trajectory.steps)
    assert states.shape == (31, psr.rank)
    exact = psr.initial
    for t in range(31):
        if t:
            exact = psr.update(exact, *trajectory.steps[t - 1])
        assert np.abs(states[t] - np.array([float(x) for x in exact])).max() <= STATE_TOLERANCE
        if t % 10 == 0:  # and against the POMDP itself: P(q | h) for every core test
            history = trajectory.steps[:t]
            direct = [float(model.probability(q, history)) for q in psr.core_tests]
            assert np.abs(states[t] - direct).max() <= STATE_TOLERANCE


def small_params(**changes: object) -> QLearningParams:
    base = dict(memory=1 << 14)
    base.update(changes)
    return QLearningParams(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("b_terminal", "expected"),
    [
        # Hand-derived, gamma = 0.9: V(B) = 1 / (1 - 0.9) = 10, V(A) = 1 + 0.9 * 10 = 10.
        (False, {"A": [9.0, 10.0], "B": [10.0, 9.0]}),
        # inB ends the episode: Q(A, switch) = 1, Q(A, stay) = 0.9 * 1, Q(B, switch) = 0.9 * 1.
        (True, {"A": [0.9, 1.0], "B": [1.0, 0.9]}),
    ],
)
def test_q_learning_converges_on_two_state_problem(b_terminal: bool, expected: dict) -> None:
    model, rewards, terminal = two_state(b_terminal=b_terminal)
    psr = build_psr(model).to_float()
    params = small_params(alpha=0.5, gamma=0.9, epochs=2)
    q = train_q(psr, model, rewards, terminal, params, np.random.default_rng(0))
    in_a = psr.prediction_after(((0, 0),))
    in_b = psr.prediction_after(((1, 1),))
    assert np.abs(q.q_all(in_a)[0] - expected["A"]).max() <= Q_TOLERANCE
    assert np.abs(q.q_all(in_b)[0] - expected["B"]).max() <= Q_TOLERANCE
    assert q.training is not None and q.training.updates == 2 * 100 * 50
    assert (q.training.terminal_updates > 0) == b_terminal
    assert q.training.mean_abs_delta[1] < q.training.mean_abs_delta[0]


def _lockstep_trajectories(model: POMDP, n: int, length: int, rng: np.random.Generator) -> list[list[tuple[int, int]]]:
    """train_q's sampling: n trajectories in lockstep, uniform actions, the simulation core's draws."""
    fm = model.to_float()
    states = fm.sample_start(rng, n)
    steps: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for _ in range(length):
        actions = rng.integers(fm.n_actions, size=n)
        states, obs = fm.sample_steps(states, actions, rng)
        for i in range(n):
            steps[i].append((int(actions[i]), int(obs[i])))
    return steps


def test_train_q_equals_step_by_step_updates() -> None:
    # With zero initial weights the slot order is irrelevant, so the batched
    # training loop must give exactly what calling update() step by step gives.
    model, rewards, terminal = corridor_maze()
    psr = build_psr(model).to_float()
    params = small_params(init_scale=0.0, trajectories=5, trajectory_length=40)
    fast = train_q(psr, model, rewards, terminal, params, np.random.default_rng(4))
    rng = np.random.default_rng(4)
    slow = CMACQ.from_params(psr.rank, 4, params, rng)
    visited = []
    for steps in _lockstep_trajectories(model, params.trajectories, params.trajectory_length, rng):
        states = psr_states(psr, tuple(steps))
        visited.append(states)
        for t, (a, o) in enumerate(steps):
            slow.update(states[t], a, rewards[o], states[t + 1], bool(terminal[o]))
    points = np.vstack(visited)
    assert np.abs(fast.q_all(points)).max() > 0.1
    assert np.allclose(fast.q_all(points), slow.q_all(points), rtol=0, atol=1e-12)


@pytest.mark.parametrize("tilings", [8])
def test_replay_on_python_floats_is_the_numpy_replay_bit_for_bit(tilings: int) -> None:
    from psrverify.planning.qlearning import _replay_lists, _replay_numpy, _replays

    model, rewards, terminal = corridor_maze()
    psr = build_psr(model).to_float()
    params = small_params(trajectories=20, trajectory_length=30, epochs=2, tilings=tilings, offset=None)
    runs = []
    for replay in (_replay_numpy, _replay_lists):
        rng = np.random.default_rng(8)
        q = CMACQ.from_params(psr.rank, model.n_actions, params, rng)
        samples = _replays(q, psr, model.to_float(), params, rng)
        runs.append((q, replay(q, samples, rewards, terminal, params, None)))
    (a, stats_a), (b, stats_b) = runs
    assert stats_a == stats_b and stats_a[1] > 0  # some terminal updates
    assert np.array_equal(a.weights, b.weights)
    assert not np.array_equal(a.weights, CMACQ.from_params(psr.rank, 4, params, np.random.default_rng(8)).weights)


def test_training_is_deterministic_and_reports_progress() -> None:
    model, rewards, terminal = corridor_maze()
    psr = build_psr(model).to_float()
    params = small_params(trajectories=10, epochs=2)
    calls: list[tuple[int, int]] = []
    def progress(done: int, total: int) -> None:
        calls.append((done, total))

    a = train_q(psr, model, rewards, terminal, params, np.random.default_rng(5), progress=progress)
    b = train_q(psr, model, rewards, terminal, params, np.random.default_rng(5))
    c = train_q(psr, model, rewards, terminal, params, np.random.default_rng(6))
    assert np.array_equal(a.weights, b.weights) and not np.array_equal(a.weights, c.weights)
    assert calls == [(i, 20) for i in range(1, 21)]
    assert a.training is not None and a.training.tiles == a.coder.size and a.training.collisions == 0


def test_train_q_rejects_mismatched_task_arrays() -> None:
    model, rewards, terminal = corridor_maze()
    psr = build_psr(model).to_float()
    with pytest.raises(InvalidArgument, match="rewards"):
        train_q(psr, model, rewards[:-1], terminal, small_params(), np.random.default_rng(0))
    with pytest.raises(InvalidArgument, match="terminal"):
        train_q(psr, model, rewards, terminal.astype(int), small_params(), np.random.default_rng(0))
    with pytest.raises(InvalidArgument, match="trajectories"):
        train_q(psr, model, rewards, terminal, small_params(trajectories=0), np.random.default_rng(0))
