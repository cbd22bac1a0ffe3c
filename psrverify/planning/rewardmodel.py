"""One reward model for every planner and the episode rules: ``R[a, s, s', o]``, termination, discount.

A :class:`RewardModel` is built either from a Pocman task's per-observation
rewards (:meth:`RewardModel.from_observations`: ``R[a, s, s', o] = rewards[o]``,
an episode terminates at a ``terminal`` observation, undiscounted) or from a
``.POMDP`` file's ``R: a : s : s' : o`` rules (:meth:`RewardModel.from_pomdp`:
``values: cost`` negated, the file's ``discount``, and terminal only the states
that are absorbing under every action and earn nothing there, so ending an
episode in one changes no return).

Memory: the Pocman table is a read-only broadcast view of ``rewards[o]`` (no
memory); a file's table is dense float64, ``|A|·|S|²·|O|`` entries, refused
beyond the ``max_entries`` limit (``--max-entries``, 20 million = 160 MB).

The horizon of a discounted model (:meth:`RewardModel.horizon`) is the smallest
``H >= 1`` with ``gamma^H <= HORIZON_TOLERANCE`` (at most :data:`MAX_HORIZON`);
the values of the planners are then discounted sums over ``H`` steps and differ
from the infinite-horizon ones by at most :meth:`RewardModel.tail_bound`
``= gamma^H · max|R| / (1 - gamma)``.

>>> import numpy as np
>>> m = RewardModel.from_observations(3, 2, 2, np.array([-1.0, 10.0]), np.array([False, True]))
>>> float(m.table[0, 1, 0, 1]), m.discount, m.gamma
(10.0, None, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psrverify import limits
from psrverify.errors import InvalidArgument
from psrverify.pomdp import POMDP, FloatPOMDP
from psrverify.rewards import Rewards

__all__ = [
    "RewardModel",
    "observation_arrays",
    "reward_model",
    "HORIZON_TOLERANCE",
    "MAX_HORIZON",
]

#: A discounted model's planning horizon H is the smallest with gamma^H <= this.
HORIZON_TOLERANCE = 1e-4
#: The longest planning horizon (gamma near 1 would ask for more).
MAX_HORIZON = 1000


def observation_arrays(
    n_observations: int, rewards: np.ndarray, terminal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Check and convert a task's per-observation ``rewards`` and ``terminal`` flags."""
    r = np.asarray(rewards, dtype=np.float64)
    t = np.asarray(terminal)
    if r.shape != (n_observations,):
        raise InvalidArgument(f"rewards must have one entry per observation ({n_observations}), got shape {r.shape}")
    if t.shape != (n_observations,) or t.dtype != np.bool_:
        raise InvalidArgument(
            f"terminal must be a bool array with one entry per observation ({n_observations}), "
            f"got shape {t.shape} dtype {t.dtype}"
        )
    if not np.all(np.isfinite(r)):
        raise InvalidArgument("rewards must be finite")
    return r, t


@dataclass(frozen=True, eq=False)
class RewardModel:
    """``R[a, s, s', o]`` (float64), where episodes end, and the discount.

    Attributes:
        table: ``R[a, s, s', o]``, shape ``(|A|, |S|, |S|, |O|)``.
        terminal_observations: ``[|O|]`` bool: an episode terminates on one.
        terminal_states: ``[|S|]`` bool: an episode terminates on entering one.
        discount: the model's discount, or ``None`` for undiscounted returns (Pocman).
        by_observation: Pocman's ``rewards[o]`` when the reward depends on ``o`` only
            (the planners then compute exactly as they did before this type existed).
    """

    table: np.ndarray
    terminal_observations: np.ndarray
    terminal_states: np.ndarray
    discount: float | None
    by_observation: np.ndarray | None = None

    @classmethod
    def from_observations(
        cls, n_actions: int, n_states: int, n_observations: int, rewards: np.ndarray, terminal: np.ndarray
    ) -> RewardModel:
        """A Pocman task's model: ``R[a, s, s', o] = rewards[o]``, terminal observations, undiscounted."""
        rew, term = observation_arrays(n_observations, rewards, terminal)
        table = np.broadcast_to(rew, (n_actions, n_states, n_states, n_observations))
        return cls(table, term, np.zeros(n_states, dtype=bool), None, rew)

    @classmethod
    def from_pomdp(cls, pomdp: POMDP) -> RewardModel:
        """A file's ``R:`` rules (``values: cost`` negated), its discount (``None`` when absent or 1)."""
        rewards = Rewards.coerce(pomdp.rewards)
        table = rewards.to_array(pomdp.n_actions, pomdp.n_states, pomdp.n_observations)
        if pomdp.values == "cost":
            table = -table
        discount = None if pomdp.discount is None or pomdp.discount == 1 else float(pomdp.discount)
        n_actions, n_states = pomdp.n_actions, pomdp.n_states
        absorbing = np.array(
            [all(pomdp.transition[a].get(s, s) == 1 for a in range(n_actions)) for s in range(n_states)], dtype=bool
        )
        idle = ~np.any(table[:, np.arange(pomdp.n_states), np.arange(pomdp.n_states), :] != 0, axis=(0, 2))
        return cls(table, np.zeros(pomdp.n_observations, dtype=bool), absorbing & idle, discount)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.table.shape)

    @property
    def gamma(self) -> float:
        """The planners' discount: the model's, else 1 (undiscounted)."""
        return 1.0 if self.discount is None else self.discount

    @property
    def rmax(self) -> float:
        """``max |R(a, s, s', o)|``."""
        return float(np.abs(self.by_observation if self.by_observation is not None else self.table).max(initial=0.0))

    def horizon(self, undiscounted: int) -> int:
        """The planning horizon: ``undiscounted`` steps without a discount, else the smallest
        ``H >= 1`` with ``gamma^H <= HORIZON_TOLERANCE``, at most :data:`MAX_HORIZON`."""
        if self.discount is None:
            return undiscounted
        if self.discount <= 0.0:
            return 1
        return max(1, min(MAX_HORIZON, math.ceil(math.log(HORIZON_TOLERANCE) / math.log(self.discount))))

    def tail_bound(self, horizon: int) -> float | None:
        """``gamma^H · max|R| / (1 - gamma)``: how far an H-step discounted value can be from
        the infinite-horizon one (``None`` when undiscounted)."""
        if self.discount is None:
            return None
        return float(self.discount**horizon * self.rmax / (1.0 - self.discount))

    def check_sizes(self, n_actions: int, n_states: int, n_observations: int) -> None:
        if self.shape != (n_actions, n_states, n_states, n_observations):
            raise InvalidArgument(
                f"the reward model has shape {self.shape}, the model (|A|, |S|, |S|, |O|) = "
                f"{(n_actions, n_states, n_states, n_observations)}"
            )

    # -------------------------------------------------------------- planners
    def immediate(self, fm: FloatPOMDP) -> np.ndarray:
        """Expected immediate reward ``[s, a] = Σ_{s', o} P(s', o | s, a) R(a, s, s', o)``."""
        if self.by_observation is not None:
            return np.einsum("aosk,o->sa", fm.steps, self.by_observation)
        return np.einsum("aosk,asko->sa", fm.steps, self.table)

    def continuing(self, fm: FloatPOMDP, gamma: float) -> np.ndarray:
        """``C[a, s, s'] = gamma · P(s', not terminated | s, a)``."""
        carry = gamma * (~self.terminal_observations).astype(np.float64)
        out = np.einsum("aosk,o->ask", fm.steps, carry)
        if self.terminal_states.any():
            out = out * (~self.terminal_states)[None, None, :]
        return out

    # -------------------------------------------------------------- episodes
    def step_reward(self, a: int, s: int, s2: int, o: int) -> float:
        """The reward of one sampled step."""
        if self.by_observation is not None:
            return float(self.by_observation[o])
        return float(self.table[a, s, s2, o])

    def step_rewards(self, a: np.ndarray, s: np.ndarray, s2: np.ndarray, o: np.ndarray) -> np.ndarray:
        """:meth:`step_reward` of many steps at once."""
        if self.by_observation is not None:
            return self.by_observation[o]
        return self.table[a, s, s2, o]

    def ends(self, s2: np.ndarray, o: np.ndarray) -> np.ndarray:
        """Whether each step terminates its episode (terminal observation or state)."""
        return self.terminal_observations[o] | self.terminal_states[s2]


def reward_model(
    fm: POMDP | FloatPOMDP, rewards: np.ndarray | RewardModel, terminal: np.ndarray | None
) -> RewardModel:
    """What every planner takes: a :class:`RewardModel` as it is (``terminal`` must be ``None``),
    or per-observation ``rewards`` and ``terminal`` arrays (Pocman)."""
    if isinstance(rewards, RewardModel):
        if terminal is not None:
            raise InvalidArgument("terminal is part of a RewardModel: pass terminal=None with one")
        rewards.check_sizes(fm.n_actions, fm.n_states, fm.n_observations)
        return rewards
    if terminal is None:
        raise InvalidArgument("per-observation rewards need terminal flags (or pass a RewardModel)")
    return RewardModel.from_observations(fm.n_actions, fm.n_states, fm.n_observations, rewards, terminal)
