"""Reference policies computed on the exact model, so every return has a floor and a ceiling.

All of them plan for the evaluation criterion of :func:`run_episodes`: the
return (discounted by the model's discount; Pocman: undiscounted) of an episode
that ends at a terminal observation or state or after ``horizon`` steps.  The
rewards are a :class:`~psrverify.planning.rewardmodel.RewardModel` (or Pocman's
per-observation arrays).  The one backup, for a value ``V`` of the next state
with one step fewer to go, is

    Q(s, a) = Σ_{s', o} steps[a, o, s, s'] · (R[a, s, s', o] + gamma · [not terminal(o, s')] · V(s'))

* :func:`mdp_bound` — value iteration with the state visible: its policy
  (:class:`MDPController`, which opts in to the true state) is an upper bound
  on every controller that sees only observations, and its expected return from
  the start distribution is computed exactly by the same dynamic programme
  (``start · V_horizon``), not only sampled.
* :class:`QMDPController` — the belief-weighted MDP Q-values, steps-to-go aware.
* :func:`pbvi` — point-based value iteration (Pineau et al. 2003) with
  ``horizon`` finite-horizon backups at a fixed set of beliefs gathered by
  exploration (:func:`belief_points`: random actions mixed with QMDP ones); :class:`PBVIController` acts on
  the best alpha-vector.  Its ``lower_bound`` (``max_α start · α``) is the
  value of a policy it represents.
* :class:`~psrverify.planning.evaluation.RandomController` is the floor.

Ties between actions go to the lowest index everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psrverify.errors import ModelError, InvalidArgument
from psrverify.validation import check_float, check_int
from psrverify.planning.rewardmodel import RewardModel, reward_model
from psrverify.pomdp import POMDP, FloatPOMDP

__all__ = [
    "MDPBound",
    "mdp_bound",
    "MDPController",
    "QMDPController",
    "PBVIPolicy",
    "pbvi",
    "belief_points",
    "PBVIController",
]


def _float(pomdp: POMDP | FloatPOMDP) -> FloatPOMDP:
    return pomdp.to_float() if isinstance(pomdp, POMDP) else pomdp


def _check_horizon(horizon: int) -> int:
    return check_int("horizon", horizon, min_value=1)


def _check_gamma(gamma: float) -> float:
    return check_float("gamma", gamma, min_value=0, max_value=1)


def _model_terms(fm: FloatPOMDP, model: RewardModel, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Expected immediate reward ``R[s, a]`` and continuing dynamics ``C[a, s, s']``."""
    return model.immediate(fm), model.continuing(fm, gamma)


@dataclass(frozen=True, eq=False)
class MDPBound:
    """Finite-horizon values with the state visible.

    Attributes:
        q: ``q[h, s, a]``, the value of ``a`` in ``s`` with ``h`` steps to go (``q[0] = 0``).
        expected_return: ``start · V_horizon``, the MDP policy's exact expected return.
        horizon, gamma: what it was computed for.
    """

    q: np.ndarray
    expected_return: float
    horizon: int
    gamma: float

    def values(self, steps_to_go: int) -> np.ndarray:
        return self.q[steps_to_go].max(axis=1)


def mdp_bound(
    pomdp: POMDP | FloatPOMDP,
    *,
    rewards: np.ndarray | RewardModel,
    terminal: np.ndarray | None = None,
    horizon: int,
    gamma: float | None = None,
) -> MDPBound:
    """Finite-horizon value iteration with the true state visible (the upper bound).

    ``rewards``: a :class:`~psrverify.planning.rewardmodel.RewardModel` (``terminal=None``)
    or Pocman's per-observation arrays; ``gamma`` defaults to the model's discount (1 without).
    """
    fm = _float(pomdp)
    horizon = _check_horizon(horizon)
    model = reward_model(fm, rewards, terminal)
    gamma = _check_gamma(model.gamma if gamma is None else gamma)
    immediate, continuing = _model_terms(fm, model, gamma)
    q = np.zeros((horizon + 1, fm.n_states, fm.n_actions))
    value = np.zeros(fm.n_states)
    for h in range(1, horizon + 1):
        q[h] = immediate + np.einsum("ask,k->sa", continuing, value)
        value = q[h].max(axis=1)
    return MDPBound(q=q, expected_return=float(fm.start @ value), horizon=horizon, gamma=gamma)


def _steps_to_go(horizon: int, elapsed: int) -> int:
    # Past the planned horizon, keep acting on the one-step values.
    return max(horizon - elapsed, 1)


class MDPController:
    """Acts on the true state (it is a :class:`~psrverify.planning.evaluation.StateObserver`)."""

    def __init__(self, bound: MDPBound) -> None:
        self.bound = bound
        self.state = -1
        self.elapsed = 0

    def reset(self) -> None:
        self.state = -1
        self.elapsed = 0

    def observe_state(self, state: int) -> None:
        self.state = state

    def act(self, rng: np.random.Generator) -> int:
        if self.state < 0:
            raise ModelError("MDPController needs the true state: run it with run_episodes")
        h = _steps_to_go(self.bound.horizon, self.elapsed)
        return int(np.argmax(self.bound.q[h, self.state]))

    def observe(self, action: int, observation: int) -> None:
        self.elapsed += 1


class _BeliefFilter:
    """What the belief controllers share: the exact-model belief (float filter) and the
    steps taken, from the start belief; a subclass adds ``act``."""

    def __init__(self, pomdp: POMDP | FloatPOMDP) -> None:
        self.model = _float(pomdp)
        self.belief = self.model.start
        self.elapsed = 0

    def reset(self) -> None:
        self.belief = self.model.start
        self.elapsed = 0

    def observe(self, action: int, observation: int) -> None:
        self.belief = self.model.updated_belief(self.belief, action, observation)
        self.elapsed += 1


class QMDPController(_BeliefFilter):
    """QMDP: argmax_a b · Q_h(·, a) on the exact-model belief (float filter)."""

    def __init__(self, pomdp: POMDP | FloatPOMDP, bound: MDPBound) -> None:
        super().__init__(pomdp)
        self.bound = bound

    def act(self, rng: np.random.Generator) -> int:
        h = _steps_to_go(self.bound.horizon, self.elapsed)
        return int(np.argmax(self.belief @ self.bound.q[h]))


def belief_points(
    pomdp: POMDP | FloatPOMDP,
    rng: np.random.Generator,
    *,
    count: int,
    max_steps: int,
    terminal: np.ndarray | None = None,
    guide: MDPBound | None = None,
    explore: float = 0.5,
    decimals: int = 9,
) -> np.ndarray:
    """Up to ``count`` distinct beliefs ``[K, S]`` met by exploring the model.

    The start belief and every one-state (corner) belief come first.  Then
    episodes from the start distribution, of at most ``max_steps`` steps and
    ending at a ``terminal`` observation, add the beliefs they pass through
    (rounded to ``decimals`` to merge duplicates) until there are ``count``
    points or ``20 * count`` steps were taken.  Actions are uniformly random;
    with a ``guide``, each step is the guide's QMDP action with probability
    ``1 - explore`` instead, so points also cover the beliefs a good policy meets.
    """
    fm = _float(pomdp)
    count = check_int("count", count, min_value=1)
    explore = check_float("explore", explore, min_value=0, max_value=1)
    max_steps = _check_horizon(max_steps)
    ends = np.zeros(fm.n_observations, dtype=bool) if terminal is None else np.asarray(terminal, dtype=bool)
    points: dict[bytes, np.ndarray] = {}

    def add(belief: np.ndarray) -> None:
        rounded = np.round(belief, decimals) + 0.0  # +0.0 merges -0.0 into 0.0
        points.setdefault(rounded.tobytes(), belief)

    add(fm.start)
    for s in range(fm.n_states):
        if len(points) >= count:
            break
        add(np.eye(fm.n_states)[s])
    budget = 20 * count
    while len(points) < count and budget > 0:
        state = fm.sample_start(rng)
        belief = fm.start
        for t in range(max_steps):
            if guide is None or rng.random() < explore:
                action = int(rng.integers(fm.n_actions))
            else:
                h = _steps_to_go(guide.horizon, t)
                action = int(np.argmax(belief @ guide.q[h]))
            state, obs = fm.sample_step(state, action, rng)
            belief = fm.updated_belief(belief, action, obs)
            add(belief)
            budget -= 1
            if ends[obs] or len(points) >= count or budget <= 0:
                break
    return np.array(list(points.values()))


@dataclass(frozen=True, eq=False)
class PBVIPolicy:
    """Alpha-vectors per steps-to-go: ``alphas[h]`` is ``[K_h, S]``, ``actions[h]`` is ``[K_h]``.

    ``lower_bound`` is ``max_α start · α`` at the full horizon.
    """

    alphas: tuple[np.ndarray, ...]
    actions: tuple[np.ndarray, ...]
    points: np.ndarray
    lower_bound: float
    horizon: int
    gamma: float


def pbvi(
    pomdp: POMDP | FloatPOMDP,
    *,
    rewards: np.ndarray | RewardModel,
    terminal: np.ndarray | None = None,
    horizon: int,
    rng: np.random.Generator | None,
    points: int = 100,
    explore: float = 0.5,
    gamma: float | None = None,
    beliefs: np.ndarray | None = None,
) -> PBVIPolicy:
    """Finite-horizon point-based value iteration at ``points`` beliefs (or the given ``beliefs``).

    Without ``beliefs``, the points come from :func:`belief_points` guided by
    the MDP bound's QMDP actions (random with probability ``explore``).  One
    backup per step to go; at each belief the best (action, alpha) is kept,
    duplicates merged.  Vectorised over beliefs, actions and observations.
    """
    fm = _float(pomdp)
    horizon = _check_horizon(horizon)
    model = reward_model(fm, rewards, terminal)
    gamma = _check_gamma(model.gamma if gamma is None else gamma)
    immediate = model.immediate(fm)
    if beliefs is None:
        beliefs = _pbvi_points(fm, model, horizon, gamma, rng, points, explore)
    bel = np.asarray(beliefs, dtype=np.float64)
    live = np.flatnonzero(~model.terminal_observations)  # terminal observations contribute no future value
    steps_live = gamma * fm.steps[:, live]  # [A, O', S, S']
    if model.terminal_states.any():  # nor do terminal states
        steps_live = steps_live * (~model.terminal_states)[None, None, None, :]
    n = bel.shape[0]
    alphas: list[np.ndarray] = [np.zeros((1, fm.n_states))]
    actions: list[np.ndarray] = [np.zeros(1, dtype=np.int64)]
    for _ in range(horizon):
        prev = alphas[-1]
        # g[a, o, j, s] = Σ_s' steps[a, o, s, s'] α_j(s')
        g = np.swapaxes(steps_live @ prev.T, 2, 3)
        scores = np.tensordot(bel, g, axes=([1], [3])).reshape(n, *g.shape[:3])
        best = scores.argmax(axis=3)  # [N, A, O']
        a_idx = np.arange(fm.n_actions)[None, :, None]
        o_idx = np.arange(live.shape[0])[None, None, :]
        chosen = g[a_idx, o_idx, best].sum(axis=2)  # [N, A, S]
        candidate = immediate.T[None, :, :] + chosen
        values = np.einsum("ns,nas->na", bel, candidate)
        best_action = values.argmax(axis=1)
        new = candidate[np.arange(n), best_action]
        _, first = np.unique(np.round(new, 12), axis=0, return_index=True)
        first = np.sort(first)
        alphas.append(new[first])
        actions.append(best_action[first])
    lower = float((alphas[-1] @ fm.start).max())
    return PBVIPolicy(
        alphas=tuple(alphas),
        actions=tuple(actions),
        points=bel,
        lower_bound=lower,
        horizon=horizon,
        gamma=gamma,
    )


def _pbvi_points(
    fm: FloatPOMDP,
    model: RewardModel,
    horizon: int,
    gamma: float,
    rng: np.random.Generator | None,
    points: int,
    explore: float,
) -> np.ndarray:
    """:func:`pbvi`'s belief points: :func:`belief_points` guided by the MDP bound's QMDP actions."""
    if rng is None:
        raise InvalidArgument("pbvi needs an rng to gather belief points (or pass beliefs=)")
    guide = mdp_bound(fm, rewards=model, horizon=horizon, gamma=gamma)
    return belief_points(
        fm, rng, count=points, max_steps=horizon, terminal=model.terminal_observations, guide=guide, explore=explore
    )


class PBVIController(_BeliefFilter):
    """Filters the belief and takes the action of its best alpha-vector for the steps to go."""

    def __init__(self, pomdp: POMDP | FloatPOMDP, policy: PBVIPolicy) -> None:
        super().__init__(pomdp)
        self.policy = policy

    def act(self, rng: np.random.Generator) -> int:
        h = _steps_to_go(self.policy.horizon, self.elapsed)
        j = int(np.argmax(self.policy.alphas[h] @ self.belief))
        return int(self.policy.actions[h][j])
