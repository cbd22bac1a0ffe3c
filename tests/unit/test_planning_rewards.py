"""Planning on a ``.POMDP`` file's rewards R(a, s, s', o) with its discount, checked against
exact finite-horizon value iteration over beliefs (Fractions, every reachable belief of the
observation-history tree enumerated, nothing pruned but probability-0 branches).

For every horizon h:  PBVI's value at the start  <=  V*_h(b0)  <=  QMDP's  <=  the MDP bound's.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from collections.abc import Callable
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify import cassandra
from psrverify.errors import InvalidArgument
from psrverify.planning.bounds import mdp_bound, pbvi
from psrverify.planning.evaluation import RandomController, run_episodes
from psrverify.planning.rewardmodel import HORIZON_TOLERANCE, RewardModel
from psrverify.pomdp import POMDP
from psrverify.rewards import Rewards
from psrverify.strategies import pomdps

ROOT = Path(__file__).resolve().parents[2]
FILES = ROOT / "data" / "pomdp-files"

# (file, horizon of the exact enumeration): each runs in well under a few seconds.
MODELS = [("tiger.aaai", 8), ("shuttle.95", 5), ("4x3.95", 3), ("cheese.95", 5)]


def _exact_solver(pomdp: POMDP) -> Callable[[tuple[Fraction, ...], int], Fraction]:
    """V*_h(b) by the Bellman recursion over beliefs, in Fractions, from the file's rules
    (reward rules looked up one (a, s, s', o) at a time, 'cost' negated)."""
    S, A, O = pomdp.n_states, pomdp.n_actions, pomdp.n_observations
    sign = -1 if pomdp.values == "cost" else 1
    gamma = Fraction(1) if pomdp.discount is None else Fraction(pomdp.discount)
    step = [[[[Fraction(0)] * S for _ in range(S)] for _ in range(O)] for _ in range(A)]
    rho = [[Fraction(0)] * S for _ in range(A)]
    for a in range(A):
        for s in range(S):
            for s2, p in pomdp.transition[a].row(s):
                for o, q in pomdp.observation_pairs(a, s, s2):
                    step[a][o][s][s2] += p * q
                    rho[a][s] += p * q * sign * pomdp.rewards.reward(a, s, s2, o)

    @lru_cache(maxsize=None)
    def value(belief: tuple[Fraction, ...], h: int) -> Fraction:
        if h == 0:
            return Fraction(0)
        best = None
        for a in range(A):
            total = sum((b * r for b, r in zip(belief, rho[a])), Fraction(0))
            for o in range(O):
                nxt = [sum((belief[s] * step[a][o][s][k] for s in range(S) if belief[s]), Fraction(0)) for k in range(S)]
                mass = sum(nxt, Fraction(0))
                if mass:
                    total += gamma * mass * value(tuple(x / mass for x in nxt), h - 1)
            best = total if best is None or total > best else best
        assert best is not None
        return best

    return value


@pytest.mark.parametrize("name,horizon", MODELS)
def test_pbvi_below_the_exact_optimum_below_qmdp_below_the_mdp_bound(name: str, horizon: int) -> None:
    pomdp = cassandra.load(FILES / f"{name}.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    value = _exact_solver(pomdp)
    start = tuple(pomdp.start)
    fstart = np.array([float(x) for x in start])
    for h in range(1, horizon + 1):
        optimum = float(value(start, h))
        bound = mdp_bound(pomdp, rewards=model, horizon=h)
        qmdp = float((fstart @ bound.q[h]).max())
        lower = pbvi(pomdp, rewards=model, horizon=h, rng=np.random.default_rng(h), points=50).lower_bound
        assert lower <= optimum + 1e-9, (name, h, lower, optimum)
        assert optimum <= qmdp + 1e-9, (name, h, optimum, qmdp)
        assert qmdp <= bound.expected_return + 1e-9
        assert bound.gamma == float(pomdp.discount or 1)


def test_the_exact_optimum_is_not_the_bounds_on_tiger() -> None:
    # The brackets can fail: listening has value, so the optimum is strictly below QMDP
    # (which assumes the state is known after one step) at h = 2, and PBVI finds it.
    pomdp = cassandra.load(FILES / "tiger.aaai.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    optimum = _exact_solver(pomdp)(tuple(pomdp.start), 2)
    # By hand: listen then open the likelier door: -1 + 0.75 * (0.85 * 10 + 0.15 * -100) = -5.875;
    # listen twice: -1 - 0.75 = -1.75 is the best of the three first moves.
    assert optimum == Fraction(-7, 4)
    bound = mdp_bound(pomdp, rewards=model, horizon=2)
    assert float((np.full(2, 0.5) @ bound.q[2]).max()) > -1.75 + 1
    assert pbvi(pomdp, rewards=model, horizon=2, rng=np.random.default_rng(0)).lower_bound == pytest.approx(-1.75)


@pytest.mark.parametrize("name,h", [("tiger.aaai", 4), ("shuttle.95", 3)])
def test_the_planning_horizon_values_are_within_the_tail_bound(name: str, h: int) -> None:
    # V*_H and V*_h differ by at most gamma^h max|R| / (1 - gamma) for any H > h.
    pomdp = cassandra.load(FILES / f"{name}.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    gamma = float(pomdp.discount or 1)
    big = model.horizon(100)
    assert gamma**big <= HORIZON_TOLERANCE < gamma ** (big - 1)
    assert model.tail_bound(big) == pytest.approx(gamma**big * model.rmax / (1 - gamma))
    optimum = float(_exact_solver(pomdp)(tuple(pomdp.start), h))
    tail = gamma**h * model.rmax / (1 - gamma)
    bound = mdp_bound(pomdp, rewards=model, horizon=big)
    qmdp = float((pomdp.to_float().start @ bound.q[big]).max())
    lower = pbvi(pomdp, rewards=model, horizon=big, rng=np.random.default_rng(1), points=50).lower_bound
    assert lower <= optimum + tail + 1e-9
    assert qmdp >= optimum - tail - 1e-9


def test_tiger_pbvi_reaches_the_converged_value() -> None:
    # SARSOP and converged pomdp-solve give 1.9334 for tiger.aaai (discount 0.75); the
    # 33-step values are within the tail bound 0.030 of the infinite-horizon ones.
    pomdp = cassandra.load(FILES / "tiger.aaai.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    horizon = model.horizon(100)
    assert horizon == 33 and model.tail_bound(horizon) == pytest.approx(0.0301357, rel=1e-5)
    lower = pbvi(pomdp, rewards=model, horizon=horizon, rng=np.random.default_rng(0)).lower_bound
    assert 1.93 <= lower <= 1.9334 + (model.tail_bound(horizon) or 0.0)


COST_FILE = """discount: 0.5
values: cost
states: 2
actions: 2
observations: 1
start: 1 0
T: * identity
O: * : * : * 1
R: 0 : 0 : * : * 3
R: 1 : * : * : * 1
"""


def test_costs_are_negated_and_returns_discounted() -> None:
    pomdp = cassandra.loads(COST_FILE)
    model = RewardModel.from_pomdp(pomdp)
    assert model.discount == 0.5 and model.table[0, 0, 0, 0] == -3.0 and model.table[1, 1, 1, 0] == -1.0
    # State 1 is absorbing and earns nothing under action 0 but costs 1 under action 1: not terminal.
    assert not model.terminal_states.any()
    # Always action 0 from state 0: -3 each step, discounted over 4 steps: -3 (1 + 1/2 + 1/4 + 1/8).
    class Zero(RandomController):
        def act(self, rng: np.random.Generator) -> int:
            return 0

    ret = run_episodes(pomdp, Zero(2), rewards=model, episodes=2, max_steps=4, rng=np.random.default_rng(0))
    assert ret.returns == (-5.625, -5.625) and ret.steps == (4, 4)
    bound = mdp_bound(pomdp, rewards=model, horizon=4)
    assert bound.expected_return == pytest.approx(-1.0 * (1 + 0.5 + 0.25 + 0.125))


def test_an_absorbing_rewardless_state_ends_episodes() -> None:
    text = COST_FILE.replace("R: 1 : * : * : * 1\n", "").replace("T: * identity", "T: 0 identity\nT: 1\n0 1\n0 1")
    pomdp = cassandra.loads(text)
    model = RewardModel.from_pomdp(pomdp)
    assert model.terminal_states.tolist() == [False, True]
    class One(RandomController):
        def act(self, rng: np.random.Generator) -> int:
            return 1

    ret = run_episodes(pomdp, One(2), rewards=model, episodes=2, max_steps=10, rng=np.random.default_rng(0))
    assert ret.steps == (1, 1) and ret.terminated == (True, True) and ret.returns == (0.0, 0.0)


def test_a_reward_model_takes_no_separate_terminal_flags() -> None:
    pomdp = cassandra.load(FILES / "tiger.aaai.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    with pytest.raises(InvalidArgument, match="terminal is part of a RewardModel"):
        mdp_bound(pomdp, rewards=model, terminal=np.zeros(2, dtype=bool), horizon=2)
    other = cassandra.loads(COST_FILE)
    with pytest.raises(InvalidArgument, match="shape"):
        mdp_bound(pomdp, rewards=RewardModel.from_pomdp(other), horizon=2)


def test_check_plans_on_tiger_and_prints_the_planning_table(tmp_path: Path) -> None:
    out = tmp_path / "tiger.json"
    result = subprocess.run(
        [sys.executable, "-m", "psrverify", "check", str(FILES / "tiger.aaai.POMDP"), "--quick", "--json", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)},
    )
    assert result.returncode == 0, result.stderr
    assert "Planning" in result.stdout
    row = next(line for line in result.stdout.splitlines() if line.startswith("│ tiger.aaai") and "±" in line)
    assert row.count("±") == 5  # random, CMAC-Q, QMDP, PBVI, MDP
    assert "discount 0.75" in result.stdout and "33 steps" in result.stdout
    data = json.loads(out.read_text())
    plan = data["tasks"][0]["planning"]
    assert plan["discount"] == 0.75 and plan["max_steps"] == 33
    assert plan["tail_bound"] == pytest.approx(0.0301357, rel=1e-5)
    assert plan["mdp_expected"] == pytest.approx(10 / 0.25 * (1 - 0.75**33))
    assert 1.93 <= plan["pbvi_bound"] <= 1.9334 + plan["tail_bound"]
    assert 1.9334 - plan["tail_bound"] <= plan["qmdp_bound"] <= plan["mdp_expected"]
    assert plan["random"]["mean"] < plan["pbvi"]["ci95"][1]


def test_a_file_whose_planning_stops_is_reported_not_fatal(monkeypatch: pytest.MonkeyPatch) -> None:
    # hallway's float PSR drifts under Eq. (1) (a step of probability -410): check says so and goes on.
    import psrverify.pipeline as pipeline
    from psrverify.errors import ModelError
    from psrverify.spec.load import load_model

    def drifting(*args: object, **kwargs: object) -> None:
        raise ModelError("step (1, 13) has probability -410 in the float PSR of 'tiger.aaai'")

    monkeypatch.setattr(pipeline, "plan_task", drifting)
    run = pipeline.run_check(load_model(FILES / "tiger.aaai.POMDP"), quick=True)
    assert run.planning == {} and "probability -410" in run.planning_skipped["tiger.aaai"]
    assert run.passed


def _random_policy_value(pomdp: POMDP, horizon: int, discount: Fraction | None = None) -> float:
    """The uniform random policy's expected discounted H-step return, by propagating the state
    distribution exactly (Fractions) with the file's rules."""
    S, A = pomdp.n_states, pomdp.n_actions
    gamma = Fraction(discount if discount is not None else pomdp.discount or 1)
    sign = -1 if pomdp.values == "cost" else 1
    dist, total, weight = list(pomdp.start), Fraction(0), Fraction(1)
    for _ in range(horizon):
        nxt = [Fraction(0)] * S
        for s in range(S):
            if not dist[s]:
                continue
            for a in range(A):
                for s2, p in pomdp.transition[a].row(s):
                    nxt[s2] += dist[s] * p / A
                    for o, q in pomdp.observation_pairs(a, s, s2):
                        total += weight * dist[s] * p * q / A * sign * pomdp.rewards.reward(a, s, s2, o)
        dist, weight = nxt, weight * gamma
    return float(total)


@pytest.mark.parametrize("name", ["tiger.aaai", "shuttle.95"])
def test_both_episode_runners_earn_the_random_policys_exact_discounted_value(name: str) -> None:
    from psrverify.planning.evaluation import run_batched_episodes
    from psrverify.psr.build import build_psr

    pomdp = cassandra.load(FILES / f"{name}.POMDP")
    model = RewardModel.from_pomdp(pomdp)
    horizon = 20
    exact = _random_policy_value(pomdp, horizon)
    one = run_episodes(pomdp, RandomController(pomdp.n_actions), rewards=model, episodes=400, max_steps=horizon,
                       rng=np.random.default_rng(3))
    (lockstep,) = run_batched_episodes(pomdp, build_psr(pomdp).to_float(), [RandomController(pomdp.n_actions)],
                                       rewards=model, episodes=400, max_steps=horizon, rng=np.random.default_rng(4))
    for ret in (one, lockstep):
        assert abs(ret.mean - exact) <= 4 * max(ret.half_width, 1e-9), (name, ret.mean, exact)
        assert set(ret.steps) == {horizon}
    for ret in (one, lockstep):  # tiger: the undiscounted sum is far off, so the discount is applied
        assert name != "tiger.aaai" or abs(ret.mean - _random_policy_value(pomdp, horizon, Fraction(1))) > 4 * ret.half_width


@pytest.mark.parametrize("seed", [0, 1])
def test_cmac_q_learns_from_the_files_rewards_with_its_discount(seed: int) -> None:
    from psrverify.params import QLearningParams
    from psrverify.planning.qlearning import train_q
    from psrverify.psr.build import build_psr

    pomdp = cassandra.load(FILES / "tiger.aaai.POMDP")
    psr = build_psr(pomdp).to_float()
    q = train_q(psr, pomdp, RewardModel.from_pomdp(pomdp), None, QLearningParams(), np.random.default_rng(seed))
    assert q.gamma == 0.75 and q.training is not None and q.training.terminal_updates == 0
    # At the uniform start, opening a door earns -45 on average and listening -1: listen.
    values = q.q_all(np.asarray(psr.initial))[0]
    assert int(np.argmax(values)) == pomdp.actions.index("listen")
    assert values.min() < -10


@st.composite
def _rewarded_pomdps(draw: st.DrawFn) -> POMDP:
    """A random rational POMDP with a few reward rules (wildcards too) and a discount."""
    model = draw(pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=6))
    index = lambda n: st.one_of(st.none(), st.integers(0, n - 1))  # noqa: E731
    rules = draw(
        st.lists(
            st.tuples(
                index(model.n_actions), index(model.n_states), index(model.n_states), index(model.n_observations),
                st.integers(-5, 5).map(Fraction),
            ),
            min_size=1,
            max_size=4,
        )
    )
    discount = draw(st.sampled_from([Fraction(1, 2), Fraction(9, 10), Fraction(1)]))
    values = draw(st.sampled_from(["reward", "cost"]))
    return dataclasses.replace(model, rewards=Rewards(tuple(rules)), discount=discount, values=values)


@settings(max_examples=40, deadline=None)
@given(_rewarded_pomdps(), st.integers(1, 3))
def test_the_bracket_holds_on_random_rewarded_pomdps(pomdp: POMDP, h: int) -> None:
    model = RewardModel.from_pomdp(pomdp)
    optimum = float(_exact_solver(pomdp)(tuple(pomdp.start), h))
    bound = mdp_bound(pomdp, rewards=model, horizon=h)
    qmdp = float((pomdp.to_float().start @ bound.q[h]).max())
    lower = pbvi(pomdp, rewards=model, horizon=h, rng=np.random.default_rng(0), points=20).lower_bound
    assert lower <= optimum + 1e-9 <= qmdp + 2e-9 <= bound.expected_return + 3e-9
