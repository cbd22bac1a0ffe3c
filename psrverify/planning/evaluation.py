"""Evaluating a controller in a task: episode returns with a 95 % interval.

The true state is simulated from the exact model's float mirror.  An episode
starts from the start distribution and ends at a terminal observation (the
pellet) or state or after ``max_steps`` steps; each step ``(a, s, s', o)`` earns
``R[a, s, s', o]`` (:class:`~psrverify.planning.rewardmodel.RewardModel`; Pocman:
the reward its observation carries) and the return is ``Σ_t gamma^t r_t`` with
the model's discount, the plain sum when it has none (Pocman: undiscounted).
A controller sees only actions and observations, unless it opts in to the true state by having an
``observe_state(state)`` method (:class:`StateObserver`, used by the MDP bound).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy import stats

from psrverify.errors import InvalidArgument, ModelError
from psrverify.planning.qlearning import CMACQ
from psrverify.planning.rewardmodel import RewardModel, reward_model
from psrverify.pomdp import POMDP, FloatPOMDP
from psrverify.psr.model import FloatPSR
from psrverify.validation import check_int

__all__ = [
    "Return",
    "Controller",
    "StateObserver",
    "RandomController",
    "PSRGreedyController",
    "EpisodeRules",
    "check_episodes",
    "run_episodes",
    "BatchController",
    "run_batched_episodes",
]


@dataclass(frozen=True)
class Return:
    """Mean return (discounted by the model's discount, if any) of ``episodes`` episodes and
    its 95 % confidence interval.

    ``ci95`` is the Student-t interval ``mean ± t(0.975, n-1) · s / sqrt(n)``
    (``s`` the sample standard deviation); it is ``(mean, mean)`` when every
    episode returned the same.  As Gymnasium keeps *terminated* and *truncated*
    apart, ``steps[i]`` is how many steps episode ``i`` took and ``terminated[i]``
    whether it reached a terminal observation (the pellet) rather than being cut
    at ``max_steps`` (empty when the runner did not say).

    >>> Return.from_returns([1.0, 3.0]).mean
    2.0
    """

    mean: float
    ci95: tuple[float, float]
    episodes: int
    returns: tuple[float, ...]
    steps: tuple[int, ...] = ()
    terminated: tuple[bool, ...] = ()

    @classmethod
    def from_returns(
        cls,
        returns: Sequence[float],
        *,
        steps: Sequence[int] = (),
        terminated: Sequence[bool] = (),
    ) -> Return:
        values = np.asarray(returns, dtype=np.float64)
        n = values.shape[0]
        if n < 2:
            raise InvalidArgument(f"a confidence interval needs at least 2 episodes, got {n}")
        if (steps and len(steps) != n) or (terminated and len(terminated) != n):
            raise InvalidArgument(
                f"steps ({len(steps)}) and terminated ({len(terminated)}) need one entry per episode ({n})"
            )
        mean = float(values.mean())
        sd = float(values.std(ddof=1))
        half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if sd > 0 else 0.0
        return cls(
            mean=mean,
            ci95=(mean - half, mean + half),
            episodes=n,
            returns=tuple(values.tolist()),
            steps=tuple(int(s) for s in steps),
            terminated=tuple(bool(x) for x in terminated),
        )

    @property
    def half_width(self) -> float:
        return (self.ci95[1] - self.ci95[0]) / 2

    @property
    def truncated(self) -> tuple[bool, ...]:
        """Per episode: cut at ``max_steps`` without reaching a terminal observation."""
        return tuple(not x for x in self.terminated)

    @property
    def reached(self) -> int:
        """Episodes that reached a terminal observation (the pellet)."""
        return sum(self.terminated)


@dataclass(frozen=True, eq=False)
class EpisodeRules:
    """The rules every episode runner follows (:func:`run_episodes` and the lockstep
    runner of Algorithm 3): start from the start distribution; each step ``(a, s, s', o)``
    earns ``R[a, s, s', o]`` of the :class:`~psrverify.planning.rewardmodel.RewardModel`
    (Pocman: the reward its observation carries); an episode *terminates* at a terminal
    observation (the pellet) or state, or is *truncated* after ``max_steps`` steps; the next
    episode starts afresh (the model's own reset after the pellet is never reached inside an
    episode).  The return is ``Σ_{t < T} gamma^t r_t`` with the model's discount, the plain
    sum when it has none (Pocman).

    Build it with :meth:`create`, which checks the arguments.
    """

    model: FloatPOMDP
    reward_model: RewardModel
    max_steps: int

    @classmethod
    def create(
        cls,
        pomdp: POMDP | FloatPOMDP,
        *,
        rewards: np.ndarray | RewardModel,
        terminal: np.ndarray | None = None,
        max_steps: int,
    ) -> EpisodeRules:
        fm = pomdp.to_float() if isinstance(pomdp, POMDP) else pomdp
        model = reward_model(fm, rewards, terminal)
        max_steps = check_int("max_steps", max_steps, min_value=1)
        return cls(model=fm, reward_model=model, max_steps=max_steps)

    @property
    def rewards(self) -> np.ndarray:
        """Pocman's per-observation rewards (the lockstep transfer runner knows only those)."""
        if self.reward_model.by_observation is None:
            raise InvalidArgument("these episode rules have rewards R(a, s, s', o), not per observation")
        return self.reward_model.by_observation

    @property
    def terminal(self) -> np.ndarray:
        return self.reward_model.terminal_observations


def check_episodes(episodes: int) -> int:
    """An episode count that a :class:`Return` can summarise (at least 2)."""
    return check_int("episodes", episodes, min_value=2)


@runtime_checkable
class Controller(Protocol):
    """Chooses actions from what it has seen since :meth:`reset`."""

    def reset(self) -> None: ...

    def act(self, rng: np.random.Generator) -> int: ...

    def observe(self, action: int, observation: int) -> None: ...


@runtime_checkable
class StateObserver(Protocol):
    """A controller that is also told the true state (after reset and after every step)."""

    def observe_state(self, state: int) -> None: ...


class RandomController:
    """Uniformly random actions (the floor every policy should beat)."""

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions

    def reset(self) -> None:
        pass

    def act(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.n_actions))

    def observe(self, action: int, observation: int) -> None:
        pass

    def act_batch(self, predictions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One uniform action per row (``rng.integers(|A|, size=N)``)."""
        return np.asarray(rng.integers(self.n_actions, size=predictions.shape[0]))


class PSRGreedyController:
    """Greedy on a CMAC Q over the PSR state, which Eq. (1) keeps up to date."""

    def __init__(self, psr: FloatPSR, q: CMACQ) -> None:
        if psr.rank != q.coder.dims or psr.n_actions != q.n_actions:
            raise InvalidArgument(
                f"the Q-function is for {q.coder.dims} core tests and {q.n_actions} actions, "
                f"the PSR {psr.name!r} has {psr.rank} and {psr.n_actions}"
            )
        self.psr = psr
        self.q = q
        self.prediction = psr.initial

    def reset(self) -> None:
        self.prediction = self.psr.initial

    def act(self, rng: np.random.Generator) -> int:
        return self.q.greedy(self.prediction)

    def observe(self, action: int, observation: int) -> None:
        self.prediction = self.psr.update(self.prediction, action, observation)

    def act_batch(self, predictions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:meth:`act` at every row of ``predictions [N, r]`` (ties to the lowest action)."""
        return np.argmax(self.q.q_all(predictions), axis=1)


def run_episodes(
    pomdp: POMDP | FloatPOMDP,
    controller: Controller,
    *,
    rewards: np.ndarray | RewardModel,
    terminal: np.ndarray | None = None,
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
) -> Return:
    """Run ``episodes`` episodes of at most ``max_steps`` steps (:class:`EpisodeRules`);
    ``progress(done, total)`` after each."""
    rules = EpisodeRules.create(pomdp, rewards=rewards, terminal=terminal, max_steps=max_steps)
    check_episodes(episodes)
    fm, model = rules.model, rules.reward_model
    observer = controller if isinstance(controller, StateObserver) else None
    returns = []
    lengths = []
    ended = []
    for episode in range(episodes):
        controller.reset()
        state = fm.sample_start(rng)
        if observer is not None:
            observer.observe_state(state)
        total, weight = 0.0, 1.0
        steps = 0
        terminated = False
        while steps < rules.max_steps and not terminated:
            action = int(controller.act(rng))
            before = state
            state, obs = fm.sample_step(state, action, rng)
            if model.discount is None:
                total += model.step_reward(action, before, state, obs)
            else:
                total += weight * model.step_reward(action, before, state, obs)
                weight *= model.discount
            steps += 1
            controller.observe(action, obs)
            if observer is not None:
                observer.observe_state(state)
            terminated = bool(model.terminal_observations[obs] or model.terminal_states[state])
        returns.append(total)
        lengths.append(steps)
        ended.append(terminated)
        if progress is not None:
            progress(episode + 1, episodes)
    return Return.from_returns(returns, steps=lengths, terminated=ended)


@runtime_checkable
class BatchController(Protocol):
    """A controller whose action depends only on the PSR's prediction vector (and ``rng``),
    so that many episodes can run in lockstep: :func:`run_batched_episodes`."""

    def act_batch(self, predictions: np.ndarray, rng: np.random.Generator) -> np.ndarray: ...


def run_batched_episodes(
    pomdp: POMDP | FloatPOMDP,
    psr: FloatPSR,
    controllers: Sequence[BatchController],
    *,
    rewards: np.ndarray | RewardModel,
    terminal: np.ndarray | None = None,
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
) -> tuple[Return, ...]:
    """:func:`run_episodes` for controllers that act on ``psr``'s prediction vector: ``episodes``
    episodes of each controller (e.g. one per trial), all in lockstep, the prediction vectors
    carried by Eq. (1) for every episode at once.  Same rules (:class:`EpisodeRules`); one
    :class:`Return` per controller."""
    rules = EpisodeRules.create(pomdp, rewards=rewards, terminal=terminal, max_steps=max_steps)
    check_episodes(episodes)
    if not controllers:
        raise InvalidArgument("run_batched_episodes needs at least one controller")
    fm, model = rules.model, rules.reward_model
    n = len(controllers) * episodes
    owner = np.repeat(np.arange(len(controllers)), episodes)
    states = fm.sample_start(rng, n)
    prediction = np.tile(np.asarray(psr.initial, dtype=np.float64), (n, 1))
    totals, steps, alive = np.zeros(n), np.zeros(n, dtype=np.int64), np.ones(n, dtype=bool)
    weight = 1.0
    actions = np.zeros(n, dtype=np.int64)
    for _ in range(rules.max_steps):
        live = np.flatnonzero(alive)
        if not live.size:
            break
        for t, controller in enumerate(controllers):
            rows = live[owner[live] == t]
            if rows.size:
                actions[rows] = controller.act_batch(prediction[rows], rng)
        act = actions[live]
        nxt, obs = fm.sample_steps(states[live], act, rng)
        earned = model.step_rewards(act, states[live], nxt, obs)
        states[live] = nxt
        if model.discount is None:
            totals[live] += earned
        else:
            totals[live] += weight * earned
            weight *= model.discount
        steps[live] += 1
        step_p = np.einsum("nr,nr->n", prediction[live], psr.m[act, obs])
        if np.any(step_p <= 0.0):
            bad = int(np.flatnonzero(step_p <= 0.0)[0])
            raise ModelError(
                f"step ({act[bad]}, {obs[bad]}) has probability {step_p[bad]:.3g} in the float PSR of {psr.name!r}"
            )
        prediction[live] = np.einsum("nr,nrs->ns", prediction[live], psr.M[act, obs]) / step_p[:, None]
        alive[live[model.ends(nxt, obs)]] = False
    return tuple(
        Return.from_returns(totals[owner == t].tolist(), steps=steps[owner == t].tolist(), terminated=(~alive[owner == t]).tolist())
        for t in range(len(controllers))
    )
