"""CMAC Q-learning over PSR prediction vectors (paper sec. 4.2, after James & Singh 2004).

``Q(p, a)`` is the sum of the weights of the ``r`` tiles that ``(p, a)``
activates (:class:`~psrverify.planning.tiles.TileCoder`).  One online
Q-learning step moves each active weight by ``alpha / r * delta`` with

    delta = reward + gamma * max_a' Q(p', a') - Q(p, a)

and no bootstrap term when the observation is terminal (the pellet).
:func:`train_q` follows sec. 5: ``trajectories`` trajectories of
``trajectory_length`` steps under the uniformly random policy in the task
itself, the PSR state carried along each by Eq. (1), ``epochs`` passes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Union

import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.params import QLearningParams  # re-exported: the class lives in psrverify.params
from psrverify.planning.rewardmodel import RewardModel, reward_model
from psrverify.planning.rewardmodel import observation_arrays as task_arrays  # the old name, re-exported
from psrverify.planning.tiles import TileCoder
from psrverify.pomdp import POMDP, Encoded, FloatPOMDP, simulate
from psrverify.psr.model import FloatPSR
from psrverify.validation import check_float, check_int

__all__ = [
    "QLearningParams",
    "CMACQ",
    "TrainingStats",
    "psr_states",
    "task_arrays",
    "train_q",
]


@dataclass(frozen=True)
class TrainingStats:
    """What one :func:`train_q` run did.

    Attributes:
        updates: online Q-learning updates made (epochs x trajectories x length).
        terminal_updates: of those, updates on a terminal observation (no bootstrap).
        mean_abs_delta: mean |delta| of each epoch, in order.
        tiles: tiles stored in the coder at the end.
        collisions: tile lookups folded into a full table (0 unless memory ran out).
    """

    updates: int
    terminal_updates: int
    mean_abs_delta: tuple[float, ...]
    tiles: int
    collisions: int


class CMACQ:
    """A CMAC Q-function over prediction vectors: weights in a sparse tile table.

    Initial weights are drawn once, uniform in ``[-init_scale, init_scale]``,
    from ``rng`` (one per table slot, so the i-th tile ever seen gets the i-th draw).
    """

    def __init__(
        self,
        coder: TileCoder,
        *,
        alpha: float,
        gamma: float,
        init_scale: float,
        rng: np.random.Generator,
    ) -> None:
        check_float("alpha", alpha, min_value=0, exclude_min=True)
        check_float("gamma", gamma, min_value=0, max_value=1)
        check_float("init_scale", init_scale, min_value=0)
        self.coder = coder
        self.alpha = float(alpha)
        self.gamma = float(gamma)
        self.init_scale = float(init_scale)
        self.weights = rng.uniform(-init_scale, init_scale, size=coder.memory)
        #: Set by :func:`train_q`.
        self.training: TrainingStats | None = None

    @classmethod
    def from_params(
        cls, dims: int, n_actions: int, params: QLearningParams, rng: np.random.Generator
    ) -> CMACQ:
        return cls(
            TileCoder(
                dims,
                n_actions,
                tilings=params.tilings,
                levels=params.levels,
                offset=params.offset,
                memory=params.memory,
            ),
            alpha=params.alpha,
            gamma=params.gamma,
            init_scale=params.init_scale,
            rng=rng,
        )

    @property
    def n_actions(self) -> int:
        return self.coder.n_actions

    def q(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(states[i], actions[i]) for each i: shape [N]."""
        return self.weights[self.coder.indices(states, actions)].sum(axis=1)

    def _all_indices(self, states: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        n, a = states.shape[0], self.n_actions
        idx = self.coder.indices(np.repeat(states, a, axis=0), np.tile(np.arange(a), n))
        return idx.reshape(n, a, self.coder.tilings)

    def q_all(self, states: np.ndarray) -> np.ndarray:
        """Q of every action in every state: shape [N, |A|]."""
        return self.weights[self._all_indices(states)].sum(axis=2)

    def greedy(self, state: np.ndarray) -> int:
        """argmax_a Q(state, a); ties go to the lowest action index."""
        return int(np.argmax(self.q_all(state)[0]))

    def update(
        self,
        state: np.ndarray,
        action: int,
        reward: float,
        next_state: np.ndarray,
        terminal: bool,
    ) -> float:
        """One online Q-learning step; returns delta (before the update)."""
        active = self.coder.indices(np.atleast_2d(state), np.array([action]))[0]
        nxt = None if terminal else self._all_indices(next_state)[0]
        return self._step(active, float(reward), nxt)

    def _step(self, active: np.ndarray, reward: float, next_indices: np.ndarray | None) -> float:
        w = self.weights
        target = float(reward)
        if next_indices is not None:
            target += self.gamma * float(w[next_indices].sum(axis=1).max())
        delta = float(target - w[active].sum())
        # Slots within one query are distinct unless the table is full and folded.
        if self.coder.collisions:
            np.add.at(w, active, self.alpha / active.shape[0] * delta)
        else:
            w[active] += self.alpha / active.shape[0] * delta
        return delta


#: One training trajectory: its steps, tile slots ``[t, a, tiling]``, rewards and terminal flags.
_Sample = tuple[Encoded, np.ndarray, Union[np.ndarray, None], Union[np.ndarray, None]]


def psr_states(psr: FloatPSR, steps: Encoded) -> np.ndarray:
    """Prediction vectors ``[len(steps) + 1, |Q|]`` along a history: P(Q|ε), then Eq. (1)."""
    out = np.empty((len(steps) + 1, psr.rank), dtype=np.float64)
    p = np.asarray(psr.initial, dtype=np.float64)
    out[0] = p
    for i, (a, o) in enumerate(steps):
        p = psr.update(p, a, o)
        out[i + 1] = p
    return out


def train_q(
    psr: FloatPSR,
    pomdp: POMDP | FloatPOMDP,
    rewards: np.ndarray | RewardModel,
    terminal: np.ndarray | None,
    params: QLearningParams,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
) -> CMACQ:
    """CMAC Q-learning as in paper sec. 5; the result's ``training`` holds :class:`TrainingStats`.

    ``rewards`` is a :class:`~psrverify.planning.rewardmodel.RewardModel` (``terminal=None``)
    or Pocman's per-observation arrays.  Each sampled step ``(a, s, s', o)`` earns
    ``R[a, s, s', o]``; a model with a discount replaces ``params.gamma`` by it.

    The trajectories are sampled once (each from the start distribution, actions
    uniform; all in lockstep), then replayed ``epochs`` times with online updates.
    Tile slots are looked up once, for all actions at every step of every trajectory.
    ``progress(done, total)`` is called after each trajectory of each epoch.
    """
    fm = pomdp.to_float() if isinstance(pomdp, POMDP) else pomdp
    if (psr.n_actions, psr.n_observations) != (fm.n_actions, fm.n_observations):
        raise InvalidArgument(
            f"PSR {psr.name!r} has {psr.n_actions} actions and {psr.n_observations} observations, "
            f"the POMDP {fm.n_actions} and {fm.n_observations}"
        )
    model = reward_model(fm, rewards, terminal)
    if model.discount is not None:
        params = dataclasses.replace(params, gamma=model.discount)
    for name in ("trajectories", "trajectory_length", "epochs"):
        check_int(f"QLearningParams.{name}", getattr(params, name), min_value=1)
    # Weights are drawn before any simulation so they do not depend on the trajectories.
    q = CMACQ.from_params(psr.rank, fm.n_actions, params, rng)
    samples = _replays(q, psr, fm, params, rng, model)
    replay = _replay_lists if q.coder.collisions == 0 and q.coder.tilings == 8 else _replay_numpy
    updates, terminal_updates, mean_abs = replay(q, samples, None, None, params, progress)
    q.training = TrainingStats(
        updates=updates,
        terminal_updates=terminal_updates,
        mean_abs_delta=tuple(mean_abs),
        tiles=q.coder.size,
        collisions=q.coder.collisions,
    )
    return q


def _replay_numpy(
    q: CMACQ,
    samples: list[_Sample],
    rew: np.ndarray | None,
    term: np.ndarray | None,
    params: QLearningParams,
    progress: Callable[[int, int], None] | None,
) -> tuple[int, int, list[float]]:
    """The ``epochs`` passes of online updates (:meth:`CMACQ._step` per step): updates made,
    terminal updates, mean |delta| per epoch."""
    total = params.epochs * params.trajectories
    done = updates = terminal_updates = 0
    mean_abs: list[float] = []
    for _ in range(params.epochs):
        abs_sum = 0.0
        for sample in samples:
            steps, idx = sample[0], sample[1]
            earned, ends = _step_terms(sample, rew, term)
            for t, (a, _) in enumerate(steps):
                if ends[t]:
                    delta = q._step(idx[t, a], earned[t], None)
                    terminal_updates += 1
                else:
                    delta = q._step(idx[t, a], earned[t], idx[t + 1])
                abs_sum += abs(delta)
                updates += 1
            done += 1
            if progress is not None:
                progress(done, total)
        mean_abs.append(float(abs_sum) / (params.trajectories * params.trajectory_length))
    return updates, terminal_updates, mean_abs


def _replay_lists(
    q: CMACQ,
    samples: list[_Sample],
    rew: np.ndarray | None,
    term: np.ndarray | None,
    params: QLearningParams,
    progress: Callable[[int, int], None] | None,
) -> tuple[int, int, list[float]]:
    """:func:`_replay_numpy` on Python floats for the paper's 8 tilings: the same arithmetic in
    the same order (a sum of 8 weights as numpy adds them: 8 partial sums, combined as a tree),
    so the same weights, without numpy calls per update.  Only the slots the replays use are
    copied out and back (with no collisions they are ``0..size-1``)."""
    size = q.coder.size
    w = q.weights[:size].tolist()
    step = q.alpha / q.coder.tilings
    gamma = q.gamma
    lists: list[tuple[Encoded, list[list[list[int]]], list[float], list[bool]]] = []
    for sample in samples:
        earned, ends = _step_terms(sample, rew, term)
        lists.append((sample[0], sample[1].tolist(), earned.tolist(), ends.tolist()))
    total = params.epochs * params.trajectories
    done = updates = terminal_updates = 0
    mean_abs: list[float] = []
    for _ in range(params.epochs):
        abs_sum = 0.0
        for steps, idx, rewards, terminal in lists:
            for t, (a, _) in enumerate(steps):
                target = rewards[t]
                if terminal[t]:
                    terminal_updates += 1
                else:
                    best = -math.inf
                    for i0, i1, i2, i3, i4, i5, i6, i7 in idx[t + 1]:
                        value = ((w[i0] + w[i1]) + (w[i2] + w[i3])) + ((w[i4] + w[i5]) + (w[i6] + w[i7]))
                        if value > best:
                            best = value
                    target += gamma * best
                active = idx[t][a]
                i0, i1, i2, i3, i4, i5, i6, i7 = active
                delta = target - (((w[i0] + w[i1]) + (w[i2] + w[i3])) + ((w[i4] + w[i5]) + (w[i6] + w[i7])))
                change = step * delta
                for i in active:
                    w[i] += change
                abs_sum += abs(delta)
                updates += 1
            done += 1
            if progress is not None:
                progress(done, total)
        mean_abs.append(float(abs_sum) / (params.trajectories * params.trajectory_length))
    q.weights[:size] = w
    return updates, terminal_updates, mean_abs


def _step_terms(sample: _Sample, rew: np.ndarray | None, term: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """A trajectory's rewards and terminal flags per step: stored with it, or looked up by
    observation in Pocman's per-observation ``rew`` and ``term``."""
    if sample[2] is not None and sample[3] is not None:
        return sample[2], sample[3]
    if rew is None or term is None:
        raise InvalidArgument("a replay without stored rewards needs per-observation rewards and terminal flags")
    obs = np.array([o for _, o in sample[0]], dtype=np.int64)
    return rew[obs], term[obs]


def _replays(
    q: CMACQ,
    psr: FloatPSR,
    fm: FloatPOMDP,
    params: QLearningParams,
    rng: np.random.Generator,
    model: RewardModel | None = None,
) -> list[_Sample]:
    """:func:`train_q`'s trajectories, sampled once: their steps and tile slots (all actions,
    every step).  All trajectories are sampled in lockstep (the simulation core's batched
    draws), their PSR states carried by Eq. (1) together; tile slots are looked up in one
    call, trajectory after trajectory, so they are stored in the order one-by-one lookups
    would store them.  With a ``model``, each step's reward is ``R[a, s, s', o]`` of its
    sampled states, and it is terminal where the model's episodes end (without, the replay
    looks them up by observation)."""
    n, length = params.trajectories, params.trajectory_length
    states = fm.sample_start(rng, n)
    rewards = np.empty((n, length))
    ends = np.empty((n, length), dtype=bool)
    actions = np.empty((n, length), dtype=np.int64)
    observations = np.empty((n, length), dtype=np.int64)
    predictions = np.empty((n, length + 1, psr.rank))
    predictions[:, 0] = psr.initial
    for t in range(length):
        actions[:, t] = rng.integers(fm.n_actions, size=n)
        before = states
        states, observations[:, t] = fm.sample_steps(states, actions[:, t], rng)
        if model is not None:
            rewards[:, t] = model.step_rewards(actions[:, t], before, states, observations[:, t])
            ends[:, t] = model.ends(states, observations[:, t])
        p = predictions[:, t]
        step_p = np.einsum("nr,nr->n", p, psr.m[actions[:, t], observations[:, t]])
        if np.any(step_p <= 0.0):
            bad = int(np.flatnonzero(step_p <= 0.0)[0])
            raise ModelError(
                f"step ({actions[bad, t]}, {observations[bad, t]}) has probability {step_p[bad]:.3g} "
                f"in the float PSR of {psr.name!r}"
            )
        predictions[:, t + 1] = np.einsum("nr,nrs->ns", p, psr.M[actions[:, t], observations[:, t]]) / step_p[:, None]
    idx = q._all_indices(predictions.reshape(n * (length + 1), psr.rank)).reshape(n, length + 1, q.n_actions, -1)
    return [
        (
            tuple(zip(actions[i].tolist(), observations[i].tolist())),
            idx[i],
            None if model is None else rewards[i],
            None if model is None else ends[i],
        )
        for i in range(n)
    ]
