"""Evaluation and reference policies: returns and their CI, the MDP / QMDP / PBVI bounds,
and CMAC Q-learning placed between the random floor and the MDP ceiling on a small maze."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

from psrverify.errors import ModelError, InvalidArgument
from psrverify.planning.bounds import (
    MDPController,
    PBVIController,
    QMDPController,
    belief_points,
    mdp_bound,
    pbvi,
)
from psrverify.planning.evaluation import (
    PSRGreedyController,
    RandomController,
    Return,
    StateObserver,
    run_episodes,
)
from psrverify.planning.qlearning import QLearningParams, train_q
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.report.json import return_json
from psrverify.pomdp import POMDP, from_arrays
from psrverify.psr.build import build_psr

EPISODES = 200
MAX_STEPS = 100


def pocman(picture: str, sensors: str, **params: object) -> tuple[POMDP, np.ndarray, np.ndarray]:
    settings = PocmanParams(sensors=tuple(sensors), **params)  # type: ignore[arg-type]
    model = build_pomdp(Maze.parse(picture), settings, name="t")
    k = model.n_observations // 2
    return model, np.array([-1.0] * k + [10.0] * k), np.array([False] * k + [True] * k)


class Always:
    """Always the same action; records the true states it is shown."""

    def __init__(self, action: int) -> None:
        self.action = action
        self.seen: list[int] = []

    def reset(self) -> None:
        self.seen.append(-1)

    def act(self, rng: np.random.Generator) -> int:
        return self.action

    def observe(self, action: int, observation: int) -> None:
        pass

    def observe_state(self, state: int) -> None:
        self.seen.append(state)


# ----------------------------------------------------------------- Return
def test_return_uses_the_t_interval() -> None:
    r = Return.from_returns([1.0, 2.0, 3.0])
    half = 4.30265272974946 / math.sqrt(3)  # t(0.975, 2) * s / sqrt(n), s = 1
    assert r.mean == 2.0 and r.episodes == 3 and r.returns == (1.0, 2.0, 3.0)
    # scipy's t quantile is accurate to ~1e-11 (1.11-1.16 give 4.3026527297, 1.17 4.30265272975):
    # 1e-9 still tells the t interval from the normal one (1.96) by eight orders of magnitude.
    assert r.ci95 == pytest.approx((2.0 - half, 2.0 + half), abs=1e-9)
    assert json.loads(json.dumps(return_json(r))) == {"mean": 2.0, "ci95": list(r.ci95), "episodes": 3}
    assert Return.from_returns([4.0, 4.0]).ci95 == (4.0, 4.0)
    with pytest.raises(InvalidArgument, match="2 episodes"):
        Return.from_returns([1.0])


# ------------------------------------------------------------ run_episodes
def test_episodes_end_at_the_pellet_or_after_max_steps() -> None:
    model, rewards, terminal = pocman("S.P", "WE", action_success=Fraction(1))
    kw = dict(rewards=rewards, terminal=terminal, episodes=5, max_steps=7, rng=np.random.default_rng(0))
    east = Always(1)
    assert run_episodes(model, east, **kw).returns == (9.0,) * 5  # -1, then +10 at the pellet
    assert east.seen[:4] == [-1, 0, 1, 2]  # reset, start cell, then the true cell after each step
    assert run_episodes(model, Always(3), **kw).returns == (-7.0,) * 5  # west into the wall


def test_return_keeps_terminated_and_truncated_apart() -> None:
    model, rewards, terminal = pocman("S.P", "WE", action_success=Fraction(1))
    kw = dict(rewards=rewards, terminal=terminal, episodes=4, max_steps=7, rng=np.random.default_rng(0))
    east = run_episodes(model, Always(1), **kw)
    assert east.steps == (2,) * 4 and east.terminated == (True,) * 4 and east.reached == 4
    west = run_episodes(model, Always(3), **kw)
    assert west.steps == (7,) * 4 and west.truncated == (True,) * 4 and west.reached == 0
    # An episode that reaches the pellet on its last allowed step terminated, not truncated.
    exact = run_episodes(model, Always(1), **{**kw, "max_steps": 2})
    assert exact.terminated == (True,) * 4
    with pytest.raises(InvalidArgument, match="one entry per episode"):
        Return.from_returns([1.0, 2.0], steps=[1])


def test_one_simulation_core_batched_and_scalar_draw_alike() -> None:
    model, _, _ = pocman("S.S\n.#.\nS.P", "NW")
    fm = model.to_float()
    states = fm.sample_start(np.random.default_rng(4), 200)
    one_by_one = [fm.sample_start(rng) for rng in [np.random.default_rng(4)] for _ in range(200)]
    assert states.tolist() == one_by_one
    assert set(states.tolist()) == {s for s, p in enumerate(model.start) if p}
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    actions = rng_a.integers(4, size=300)
    rng_b.integers(4, size=300)
    s_batch, o_batch = fm.sample_steps(states[:1].repeat(300), actions, rng_a)
    scalar = [fm.sample_step(int(states[0]), int(a), rng_b) for a in actions]
    assert list(zip(s_batch.tolist(), o_batch.tolist())) == scalar
    # Every draw has positive probability in the exact model.
    for (s2, o), a in zip(scalar, actions):
        assert model.step_matrices[a][o][int(states[0])][s2] > 0


def test_run_episodes_is_seeded_and_reports_progress() -> None:
    model, rewards, terminal = pocman("S.S\n.#.\nS.P", "NW")
    calls: list[tuple[int, int]] = []
    kw = dict(rewards=rewards, terminal=terminal, episodes=20, max_steps=50)
    def progress(done: int, total: int) -> None:
        calls.append((done, total))

    a = run_episodes(model, RandomController(4), rng=np.random.default_rng(1), progress=progress, **kw)
    b = run_episodes(model, RandomController(4), rng=np.random.default_rng(1), **kw)
    c = run_episodes(model, RandomController(4), rng=np.random.default_rng(2), **kw)
    assert a == b and a.returns != c.returns
    assert calls == [(i, 20) for i in range(1, 21)]
    with pytest.raises(InvalidArgument, match="episodes"):
        run_episodes(model, RandomController(4), rng=np.random.default_rng(1), **{**kw, "episodes": 1})


def test_only_state_observers_are_shown_the_state() -> None:
    assert isinstance(Always(0), StateObserver)
    assert not isinstance(RandomController(4), StateObserver)
    model, rewards, terminal = pocman("S.P", "WE")
    with pytest.raises(ModelError, match="true state"):
        MDPController(mdp_bound(model, rewards=rewards, terminal=terminal, horizon=3)).act(np.random.default_rng(0))


# ------------------------------------------------------------------ bounds
def test_mdp_values_match_hand_derivation_on_a_corridor() -> None:
    # S.P, moves succeed w.p. 9/10 (a slip north/south bumps into the wall and stays).
    model, rewards, terminal = pocman("S.P", "WE")
    one = mdp_bound(model, rewards=rewards, terminal=terminal, horizon=1)
    two = mdp_bound(model, rewards=rewards, terminal=terminal, horizon=2)
    assert one.q[1, 1, 1] == pytest.approx(0.9 * 10 + 0.1 * -1)  # east from the middle: 8.9
    assert one.expected_return == pytest.approx(-1.0)  # the pellet is two cells away
    assert two.expected_return == pytest.approx(-1 + 0.9 * 8.9 + 0.1 * -1)  # 6.91
    assert int(np.argmax(two.q[2, 0])) == 1  # go east


def test_policies_use_the_steps_to_go() -> None:
    # S0 -> A; at A 'quick' ends with +1, 'slow' goes to B, whose next step ends with +5.
    # With one step to go at A, quick is right; with two, slow.
    states = ["S0", "A", "B", "E1", "E5"]
    go = {"S0": "A", "B": "E5", "E1": "S0", "E5": "S0"}
    def row(target: str) -> list[int]:
        return [int(s == target) for s in states]
    transition = [[row(go.get(s, "E1" if a == 0 else "B")) for s in states] for a in range(2)]
    emit = {"E1": 1, "E5": 2}
    observation = [[[int(emit.get(s, 0) == o) for o in range(3)] for s in states]] * 2
    model = from_arrays("timing", transition, observation, row("S0"), states=states, actions=["quick", "slow"])
    rewards, terminal = np.array([0.0, 1.0, 5.0]), np.array([False, True, True])
    bound = mdp_bound(model, rewards=rewards, terminal=terminal, horizon=2)
    assert bound.q[1, 1].tolist() == [1.0, 0.0] and bound.q[2, 1].tolist() == [1.0, 5.0]
    assert bound.expected_return == 1.0
    assert mdp_bound(model, rewards=rewards, terminal=terminal, horizon=3).expected_return == 5.0
    kw = dict(rewards=rewards, terminal=terminal, episodes=3, max_steps=2, rng=np.random.default_rng(0))
    policy = pbvi(model, rewards=rewards, terminal=terminal, horizon=2, rng=np.random.default_rng(0), points=10)
    for controller in (MDPController(bound), QMDPController(model, bound), PBVIController(model, policy)):
        assert run_episodes(model, controller, **kw).returns == (1.0, 1.0, 1.0)


def test_pbvi_and_qmdp_reach_the_mdp_value_when_hiding_the_cell_costs_nothing() -> None:
    # A corridor with exact sensors (W,E readings 1, 3, 3, 2): the agent may not know
    # which middle cell it is in, but East is best in both, so the POMDP's value is the
    # MDP's, PBVI must find it, and QMDP and PBVI act exactly as the MDP policy does.
    model, rewards, terminal = pocman("S..P", "WE", sensor_accuracy=Fraction(1))
    bound = mdp_bound(model, rewards=rewards, terminal=terminal, horizon=12)
    policy = pbvi(model, rewards=rewards, terminal=terminal, horizon=12, rng=np.random.default_rng(0), points=30)
    assert policy.lower_bound == pytest.approx(bound.expected_return, abs=1e-9)
    kw = dict(rewards=rewards, terminal=terminal, episodes=50, max_steps=12)
    mdp = run_episodes(model, MDPController(bound), rng=np.random.default_rng(5), **kw)
    for controller in (QMDPController(model, bound), PBVIController(model, policy)):
        assert run_episodes(model, controller, rng=np.random.default_rng(5), **kw).returns == mdp.returns


def test_belief_points_are_distinct_beliefs_and_seeded() -> None:
    model, _, terminal = pocman("S.S\n.#.\nS.P", "NW")
    a = belief_points(model, np.random.default_rng(3), count=40, max_steps=30, terminal=terminal)
    b = belief_points(model, np.random.default_rng(3), count=40, max_steps=30, terminal=terminal)
    assert a.shape == (40, model.n_states) and np.array_equal(a, b)
    assert np.allclose(a.sum(axis=1), 1.0) and a.min() >= 0
    assert len({row.round(9).tobytes() for row in a}) == 40
    assert np.array_equal(a[0], model.to_float().start) and np.array_equal(a[1:9], np.eye(8))


@pytest.fixture(scope="module")
def ring() -> dict[str, object]:
    """An 8-cell ring around one wall, sensors N,W, three start cells; all policies evaluated."""
    model, rewards, terminal = pocman("S.S\n.#.\nS.P", "NW")
    psr = build_psr(model).to_float()
    q = train_q(psr, model, rewards, terminal, QLearningParams(), np.random.default_rng(0))
    bound = mdp_bound(model, rewards=rewards, terminal=terminal, horizon=MAX_STEPS)
    policy = pbvi(model, rewards=rewards, terminal=terminal, horizon=MAX_STEPS, rng=np.random.default_rng(0))
    controllers = {
        "random": RandomController(4),
        "cmac": PSRGreedyController(psr, q),
        "mdp": MDPController(bound),
        "qmdp": QMDPController(model, bound),
        "pbvi": PBVIController(model, policy),
    }
    out: dict[str, object] = {"bound": bound, "policy": policy}
    for name, controller in controllers.items():
        out[name] = run_episodes(
            model, controller, rewards=rewards, terminal=terminal,
            episodes=EPISODES, max_steps=MAX_STEPS, rng=np.random.default_rng(1),
        )
    return out


def test_cmac_beats_random_and_stays_under_the_mdp_bound(ring: dict) -> None:
    random, cmac, bound = ring["random"], ring["cmac"], ring["bound"]
    assert cmac.ci95[0] > random.ci95[1] + 10  # random ~ -16, CMAC ~ +6
    assert cmac.ci95[0] <= bound.expected_return


def test_mdp_expected_return_matches_its_simulation(ring: dict) -> None:
    simulated, bound = ring["mdp"], ring["bound"]
    assert simulated.ci95[0] <= bound.expected_return <= simulated.ci95[1]


def test_pbvi_at_least_qmdp_and_qmdp_above_random(ring: dict) -> None:
    pbvi_r, qmdp, random = ring["pbvi"], ring["qmdp"], ring["random"]
    assert pbvi_r.mean >= qmdp.mean - (pbvi_r.half_width + qmdp.half_width)
    assert qmdp.ci95[0] > random.ci95[1]
    policy, bound = ring["policy"], ring["bound"]
    assert pbvi_r.ci95[1] >= policy.lower_bound  # the lower bound is a policy's exact value
    assert policy.lower_bound < bound.expected_return - 0.1  # three starts: the cell is hidden
    for name in ("qmdp", "pbvi", "cmac"):
        assert ring[name].ci95[0] <= bound.expected_return
