"""Evaluating a controller in a task: undiscounted episode returns with a 95 % interval.

The true state is simulated from the exact model's float mirror.  An episode
starts from the start distribution and ends at a terminal observation (the
pellet) or after ``max_steps`` steps; its return is the plain sum of the
rewards the observations carry.  A controller sees only actions and
observations, unless it opts in to the true state by having an
``observe_state(state)`` method (:class:`StateObserver`, used by the MDP bound).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy import stats

from psrverify.errors import SpecError
from psrverify.planning.qlearning import CMACQ, task_arrays
from psrverify.pomdp import POMDP, FloatPOMDP
from psrverify.psr.model import FloatPSR

__all__ = [
    "Return",
    "Controller",
    "StateObserver",
    "RandomController",
    "PSRGreedyController",
    "run_episodes",
    "episode_arguments",
]


@dataclass(frozen=True)
class Return:
    """Mean undiscounted return of ``episodes`` episodes and its 95 % confidence interval.

    ``ci95`` is the Student-t interval ``mean ± t(0.975, n-1) · s / sqrt(n)``
    (``s`` the sample standard deviation); it is ``(mean, mean)`` when every
    episode returned the same.

    >>> Return.from_returns([1.0, 3.0]).to_dict()["mean"]
    2.0
    """

    mean: float
    ci95: tuple[float, float]
    episodes: int
    returns: tuple[float, ...]

    @classmethod
    def from_returns(cls, returns: Sequence[float]) -> Return:
        values = np.asarray(returns, dtype=np.float64)
        n = values.shape[0]
        if n < 2:
            raise SpecError(f"a confidence interval needs at least 2 episodes, got {n}")
        mean = float(values.mean())
        sd = float(values.std(ddof=1))
        half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if sd > 0 else 0.0
        return cls(mean=mean, ci95=(mean - half, mean + half), episodes=n, returns=tuple(values.tolist()))

    @property
    def half_width(self) -> float:
        return (self.ci95[1] - self.ci95[0]) / 2

    def to_dict(self) -> dict[str, object]:
        """The JSON shape of DESIGN.md: ``{"mean", "ci95": [lo, hi], "episodes"}``."""
        return {"mean": self.mean, "ci95": [self.ci95[0], self.ci95[1]], "episodes": self.episodes}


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


class PSRGreedyController:
    """Greedy on a CMAC Q over the PSR state, which Eq. (1) keeps up to date."""

    def __init__(self, psr: FloatPSR, q: CMACQ) -> None:
        if psr.rank != q.coder.dims or psr.n_actions != q.n_actions:
            raise SpecError(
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


def _sample_start(fm: FloatPOMDP, rng: np.random.Generator) -> int:
    # The rule of pomdp.simulate, so a start draw consumes the same random number.
    cdf = np.cumsum(fm.start)
    state = int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"))
    return min(state, fm.n_states - 1)


def episode_arguments(
    pomdp: POMDP | FloatPOMDP, rewards: np.ndarray, terminal: np.ndarray, episodes: int, max_steps: int
) -> tuple[FloatPOMDP, np.ndarray, np.ndarray]:
    """Check the arguments every episode runner shares; the float model and the reward arrays."""
    fm = pomdp.to_float() if isinstance(pomdp, POMDP) else pomdp
    rew, term = task_arrays(fm.n_observations, rewards, terminal)
    if not isinstance(episodes, int) or episodes < 2:
        raise SpecError(f"episodes must be an integer >= 2, got {episodes!r}")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise SpecError(f"max_steps must be a positive integer, got {max_steps!r}")
    return fm, rew, term


def run_episodes(
    pomdp: POMDP | FloatPOMDP,
    controller: Controller,
    *,
    rewards: np.ndarray,
    terminal: np.ndarray,
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
) -> Return:
    """Run ``episodes`` episodes of at most ``max_steps`` steps; ``progress(done, total)`` after each."""
    fm, rew, term = episode_arguments(pomdp, rewards, terminal, episodes, max_steps)
    cdf = fm.joint_cdf
    n_o = fm.n_observations
    sees_state = isinstance(controller, StateObserver)
    returns = []
    for episode in range(episodes):
        controller.reset()
        state = _sample_start(fm, rng)
        if sees_state:
            controller.observe_state(state)  # type: ignore[attr-defined]
        total = 0.0
        for _ in range(max_steps):
            action = int(controller.act(rng))
            flat = int(np.searchsorted(cdf[action, state], rng.random(), side="right"))
            state, obs = divmod(flat, n_o)
            total += rew[obs]
            controller.observe(action, obs)
            if sees_state:
                controller.observe_state(state)  # type: ignore[attr-defined]
            if term[obs]:
                break
        returns.append(total)
        if progress is not None:
            progress(episode + 1, episodes)
    return Return.from_returns(returns)
