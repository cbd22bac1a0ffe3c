"""Any psrverify task as a Gymnasium environment (``pip install "psrverify[gym]"``).

:class:`TaskEnv` simulates a task's exact POMDP through its float mirror:

- the observation is the model's observation index (``spaces.Discrete(|O| + 1)``;
  index ``|O|`` is the "nothing observed yet" symbol :func:`TaskEnv.reset` returns,
  since a POMDP emits no observation before the first action);
- the reward of a step: for a Pocman maze the reward folded into the observation
  (-1 a step, +10 the pellet); for an explicit model or a ``.POMDP`` file the
  model's rewards ``R(a, s, s', o)`` (negated when the file says ``values: cost``);
- ``terminated``: at the pellet (Pocman: the observation carries the pellet
  reward) or on entering an absorbing state (every action leaves it in place
  with probability 1; models without one never terminate);
- ``truncated``: after ``max_steps`` steps;
- randomness: ``reset(seed=...)`` seeds ``self.np_random`` (Gymnasium's rule,
  the same stream as ``numpy.random.default_rng(seed)``), and every draw comes
  from it, one uniform number per start and per step, through the one simulation
  core of :mod:`psrverify.pomdp` (:meth:`~psrverify.pomdp.FloatPOMDP.sample_step`),
  as :func:`psrverify.planning.evaluation.run_episodes` draws (so a random agent drawing
  its actions from ``env.unwrapped.np_random`` reproduces its returns exactly).

Gymnasium's order is enforced: :meth:`TaskEnv.step` (and ``render``) before the first
``reset``, or ``step`` after an episode terminated or was truncated, raises
:class:`ResetNeeded` (both ``gymnasium.error.ResetNeeded`` and
:class:`~psrverify.errors.InvalidArgument`) until ``reset`` is called.

:class:`PredictionObservation` replaces the observation by the PSR prediction
vector P(Q | h) over the core tests (float64 ``Box``, or exact fractions on request).
The float vector is not Eq. (1) iterated in floats (its rounding errors grow until a
step has a negative probability): it is ``b U``, the prediction vector of the float
belief ``b`` (renormalised every step, so always a distribution) through the core
tests' outcome matrix U, the PSR's exact relation between beliefs and predictions.

:func:`make` builds either from a spec or ``.POMDP`` path; ids such as
``psrverify/SET2-target-v0`` are registered for the paper's mazes when this
module is imported (Gymnasium 1.x has no plugin entry points), so
``gymnasium.make("psrverify.gym:psrverify/SET2-target-v0")`` works in a fresh
interpreter; every other shipped model has ``psrverify/<name>-v0`` (``psrverify/tiger.aaai-v0``,
``psrverify/hallway-v0``, ...), read from the installed package (:mod:`psrverify.data`).

``observation="belief"`` observes the float belief over the model's states (a ``Box`` in
[0, 1]^|S|, renormalised every step). ``info`` holds the observation's name; the hidden state
only with ``reveal_state=True`` (a learner that reads it is no longer solving the POMDP).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, SupportsFloat

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise ImportError(
        'psrverify.gym needs gymnasium: pip install "psrverify[gym]"'
    ) from exc
import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.numeric import to_float
from psrverify.pomdp import POMDP, FloatPOMDP
from psrverify.psr.build import build_psr
from psrverify.psr.model import LinearPSR
from psrverify.rewards import Rewards
from psrverify.spec import Task
from psrverify.validation import check_bool, check_int, check_type

__all__ = [
    "TaskEnv",
    "PredictionObservation",
    "ExactVector",
    "ResetNeeded",
    "Dynamics",
    "reward_function",
    "make",
    "next_belief",
    "BeliefObservation",
    "register_envs",
    "REGISTERED",
]

#: Registered environment ids -> (shipped file under psrverify/data, task name or None): the
#: paper's mazes by task, and every other shipped spec and ``.POMDP`` file
#: (``psrverify/<name>-v0``; its target, else its only task), as gym-pomdps does for its collection.
REGISTERED: dict[str, tuple[str, str | None]] = {
    "psrverify/SET1-target-v0": ("specs/set1.yaml", "target"),
    "psrverify/SET1-source-1-v0": ("specs/set1.yaml", "source-1"),
    "psrverify/SET1-source-2-v0": ("specs/set1.yaml", "source-2"),
    "psrverify/SET2-target-v0": ("specs/set2.yaml", "target"),
    "psrverify/SET2-source-1-v0": ("specs/set2.yaml", "source-1"),
    "psrverify/SET2-source-2-v0": ("specs/set2.yaml", "source-2"),
}


def _shipped_ids() -> dict[str, tuple[str, str | None]]:
    """:data:`REGISTERED` plus one id per other shipped model."""
    from psrverify.data import root

    out = dict(REGISTERED)
    base = root()
    for folder in ("specs", "specs/examples", "pomdp-files"):
        for entry in sorted((base / folder).glob("*")):
            if entry.suffix.lower() in (".yaml", ".pomdp") and entry.name not in ("set1.yaml", "set2.yaml"):
                out.setdefault(f"psrverify/{entry.stem}-v0", (f"{folder}/{entry.name}", None))
    return out


def reward_function(model: POMDP) -> Callable[[int, int, int, int], float]:
    """R(a, s, s', o) of the model as a float function (the one place that reads ``POMDP.rewards``;
    ``cassandra.model_rewards`` is different: the exact rules an export writes).

    ``values: cost`` files are negated, so a larger number is always better.
    Lookups are cached: an episode revisits few (a, s, s', o).
    """
    sign = -1.0 if model.values == "cost" else 1.0
    rules = Rewards.coerce(model.rewards)

    @functools.lru_cache(maxsize=1 << 16)
    def reward(action: int, state: int, next_state: int, observation: int) -> float:
        return sign * to_float(rules.reward(action, state, next_state, observation), what="reward")

    return reward


@dataclass(frozen=True, eq=False)
class Dynamics:
    """What a simulation step needs, in floats: the float mirror, whose samplers are the one
    simulation core (:meth:`~psrverify.pomdp.FloatPOMDP.sample_step`), and the reward/terminal rules."""

    mirror: FloatPOMDP
    observation_reward: np.ndarray | None  # Pocman: reward by observation
    observation_terminal: np.ndarray | None  # Pocman: pellet by observation
    step_reward: Callable[[int, int, int, int], float] | None  # explicit models: R(a, s, s', o)
    absorbing: np.ndarray  # by state

    @classmethod
    def of(cls, task: Task) -> Dynamics:
        model = task.pomdp
        fm = model.to_float()
        absorbing = np.array(
            [all(model.transition[a].get(s, s) == 1 for a in range(model.n_actions)) for s in range(model.n_states)]
        )
        pocman = task.rewards is not None
        return cls(
            mirror=fm,
            observation_reward=np.asarray(task.rewards, dtype=np.float64) if pocman else None,
            observation_terminal=(
                np.asarray(task.terminal, dtype=bool) if pocman and task.terminal is not None else None
            ),
            step_reward=None if pocman else reward_function(model),
            absorbing=absorbing if not pocman else np.zeros(model.n_states, dtype=bool),
        )

    def reward(self, action: int, state: int, next_state: int, observation: int) -> float:
        if self.observation_reward is not None:
            return float(self.observation_reward[observation])
        if self.step_reward is None:  # a Pocman model without observation rewards cannot be built
            return 0.0
        return self.step_reward(action, state, next_state, observation)

    def terminated(self, next_state: int, observation: int) -> bool:
        if self.observation_terminal is not None:
            return bool(self.observation_terminal[observation])
        return bool(self.absorbing[next_state])


class ResetNeeded(gymnasium.error.ResetNeeded, InvalidArgument):
    """``step`` or ``render`` before ``reset``, or ``step`` after the episode ended (Gymnasium's
    error, as its ``OrderEnforcing`` wrapper raises it, and an :class:`InvalidArgument`)."""


_BEFORE_RESET = "before calling env.reset()"


class TaskEnv(gymnasium.Env[np.int64, np.int64]):
    """One task as an environment; see the module docstring for observations, rewards and ends."""

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, task: Task, *, max_steps: int = 100, render_mode: str | None = None, reveal_state: bool = False) -> None:
        check_type("task", task, Task, "a psrverify.spec.Task (make() builds one from a path)")
        #: Whether ``info`` carries the hidden state (``"state"``).
        self.reveal_state = check_bool("reveal_state", reveal_state)
        max_steps = check_int("max_steps", max_steps, min_value=1)
        _check_render_mode(render_mode)
        self.task = task
        self.model = task.pomdp
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.dynamics = Dynamics.of(task)
        #: Observation index meaning "nothing observed yet" (returned by reset).
        self.no_observation = self.model.n_observations
        self.action_space = spaces.Discrete(self.model.n_actions)
        self.observation_space = spaces.Discrete(self.model.n_observations + 1)
        self.state = 0
        self.steps = 0
        self._last: tuple[int, int] | None = None
        #: Why ``step`` must wait for ``reset`` (None while an episode runs).
        self._needs_reset: str | None = _BEFORE_RESET

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.int64, dict[str, Any]]:
        super().reset(seed=seed)
        self.state = self.dynamics.mirror.sample_start(self.np_random)
        self.steps = 0
        self._last = None
        self._needs_reset = None
        return np.int64(self.no_observation), ({"state": self.state} if self.reveal_state else {})

    def step(self, action: Any) -> tuple[np.int64, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._needs_reset is not None:
            raise ResetNeeded(f"Cannot call env.step() {self._needs_reset}")
        if not self.action_space.contains(action):
            raise InvalidArgument(f"action must be an integer in [0, {self.model.n_actions}), got {action!r}")
        a = int(action)
        previous = self.state
        self.state, observation = self.dynamics.mirror.sample_step(previous, a, self.np_random)
        reward = self.dynamics.reward(a, previous, self.state, observation)
        terminated = self.dynamics.terminated(self.state, observation)
        self.steps += 1
        truncated = not terminated and self.steps >= self.max_steps
        self._last = (a, observation)
        if terminated or truncated:
            ended = "terminated" if terminated else f"was truncated at max_steps={self.max_steps}"
            self._needs_reset = f"after the episode {ended}: call env.reset() first"
        info: dict[str, Any] = {"observation_name": self.model.observations[observation]}
        if self.reveal_state:
            info["state"] = self.state
        return np.int64(observation), reward, terminated, truncated, info

    def render(self) -> str | None:
        if self.render_mode != "ansi":
            return None
        if self._needs_reset == _BEFORE_RESET:
            raise ResetNeeded("Cannot call env.render() before calling env.reset()")
        seen = "start" if self._last is None else (
            f"{self.model.actions[self._last[0]]} -> {self.model.observations[self._last[1]]}"
        )
        return f"{self.model.name}: step {self.steps}, state {self.model.states[self.state]}, {seen}\n"


class ExactVector(spaces.Space[tuple[Fraction, ...]]):
    """Tuples of ``size`` exact probabilities (``fractions.Fraction`` in [0, 1])."""

    def __init__(self, size: int, seed: int | None = None) -> None:
        super().__init__(shape=(size,), dtype=None, seed=seed)
        self.size = size

    @property
    def is_np_flattenable(self) -> bool:
        return False

    def sample(self, mask: Any = None, probability: Any = None) -> tuple[Fraction, ...]:
        return tuple(Fraction(int(k), 1000) for k in self.np_random.integers(0, 1001, size=self.size))

    def contains(self, x: Any) -> bool:
        return (
            isinstance(x, tuple)
            and len(x) == self.size
            and all(isinstance(v, Fraction) and 0 <= v <= 1 for v in x)
        )


class PredictionObservation(gymnasium.ObservationWrapper[Any, np.int64, np.int64]):
    """Observe the PSR prediction vector P(Q | h) (Eq. 1 keeps it up to date) instead of the index.

    ``exact=False``: a float64 ``Box`` in [0, 1]^rank, ``b U`` for the float belief ``b``
    (module docstring; rounding clipped); ``exact=True``: a tuple of exact fractions
    (:class:`ExactVector`), Eq. (1) in exact arithmetic.
    """

    def __init__(self, env: TaskEnv, *, exact: bool = False, psr: LinearPSR | None = None) -> None:
        check_type("env", env, TaskEnv, "a psrverify.gym.TaskEnv")
        if psr is not None:
            check_type("psr", psr, LinearPSR, "a LinearPSR")
            if psr.source_fingerprint not in (None, env.model.fingerprint()):
                raise InvalidArgument(f"psr {psr.name!r} was built from another model than the task {env.model.name!r}")
        super().__init__(env)
        self.exact = check_bool("exact", exact)
        self.psr = psr if psr is not None else build_psr(env.model)
        self._name = env.model.name
        #: U: ``outcomes[s, q]`` = P(q | s), the outcome vector of each core test (n x rank).
        self.outcomes = np.array(
            [[to_float(p, what="outcome probability") for p in env.model.outcome_vector(q)] for q in self.psr.core_tests]
        ).T.reshape(env.model.n_states, self.psr.rank)
        self._mirror = env.dynamics.mirror
        self._belief: np.ndarray | None = None
        self._prediction: Any = None
        if exact:
            self.observation_space = ExactVector(self.psr.rank)
        else:
            self.observation_space = spaces.Box(0.0, 1.0, shape=(self.psr.rank,), dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if self.exact:
            self._prediction = self.psr.initial
        else:
            self._belief = self._mirror.start / self._mirror.start.sum()
            self._prediction = self._belief @ self.outcomes
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        index, reward, terminated, truncated, info = self.env.step(action)
        if self.exact:
            self._prediction = self.psr.update(self._prediction, int(action), int(index))
        else:
            self._belief = self._next_belief(int(action), int(index))
            self._prediction = self._belief @ self.outcomes
        return self.observation(index), reward, terminated, truncated, info

    def _next_belief(self, action: int, observation: int) -> np.ndarray:
        assert self._belief is not None  # the env's step refused a step before reset
        return next_belief(self._mirror, self._belief, action, observation, self._name)

    def observation(self, observation: Any) -> Any:
        if self.exact:
            return tuple(self._prediction)
        return np.clip(np.asarray(self._prediction, dtype=np.float64), 0.0, 1.0)


def next_belief(mirror: Any, belief: np.ndarray, action: int, observation: int, name: str) -> np.ndarray:
    """``b T_ao`` renormalised (:meth:`psrverify.pomdp.floats.FloatPOMDP.updated_belief`), the
    sampled step's zero probability (only underflow gets there) named with the way out."""
    try:
        return mirror.updated_belief(belief, action, observation)
    except ModelError as err:
        raise ModelError(f"{err.what} of {name!r} (underflow): use observation='psr' with exact=True") from None


class BeliefObservation(gymnasium.ObservationWrapper[Any, np.int64, np.int64]):
    """Observe the float belief over the model's states (``Box`` in [0, 1]^|S|), updated by
    Bayes' rule and renormalised every step (:func:`next_belief`)."""

    def __init__(self, env: TaskEnv) -> None:
        check_type("env", env, TaskEnv, "a psrverify.gym.TaskEnv")
        super().__init__(env)
        self._mirror = env.dynamics.mirror
        self._name = env.model.name
        self._belief = self._mirror.start / self._mirror.start.sum()
        self.observation_space = spaces.Box(0.0, 1.0, shape=(env.model.n_states,), dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._belief = self._mirror.start / self._mirror.start.sum()
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        index, reward, terminated, truncated, info = self.env.step(action)
        self._belief = next_belief(self._mirror, self._belief, int(action), int(index), self._name)
        return self.observation(index), reward, terminated, truncated, info

    def observation(self, observation: Any) -> Any:
        return np.clip(self._belief, 0.0, 1.0)


def _task(model: str | Path, task: str | None, renormalise: bool) -> Task:
    from psrverify.spec import load_model, pick_task

    spec = load_model(model, renormalise=renormalise)
    return pick_task(spec, task)


def make(
    model: str | Path,
    *,
    task: str | None = None,
    observation: str = "index",
    max_steps: int = 100,
    exact: bool = False,
    renormalise: bool = False,
    render_mode: str | None = None,
    reveal_state: bool = False,
) -> gymnasium.Env[Any, np.int64]:
    """An environment for ``task`` of the spec or ``.POMDP`` file ``model`` (a path, or the
    name of a shipped model: :mod:`psrverify.data`).

    ``observation="index"`` gives :class:`TaskEnv`; ``"psr"`` wraps it in
    :class:`PredictionObservation` (``exact=True`` for fractions), ``"belief"`` in
    :class:`BeliefObservation`; ``reveal_state`` puts the hidden state in ``info``.  Every
    argument is checked before the model is read (:class:`~psrverify.errors.InvalidArgument`).
    """
    _check_make(model, task, observation, exact, renormalise)
    check_int("max_steps", max_steps, min_value=1)
    _check_render_mode(render_mode)
    check_bool("reveal_state", reveal_state)
    env = TaskEnv(_task(model, task, renormalise), max_steps=max_steps, render_mode=render_mode, reveal_state=reveal_state)
    if observation == "psr":
        return PredictionObservation(env, exact=exact)
    if observation == "belief":
        return BeliefObservation(env)
    return env


def _check_make(model: object, task: object, observation: object, exact: object, renormalise: object) -> None:
    if not isinstance(model, str | os.PathLike) or isinstance(model, bytes):
        raise InvalidArgument(
            f"model must be the path of a spec (.yaml) or a .POMDP file (a str or a Path), got {model!r} "
            f"({type(model).__name__})"
        )
    if task is not None:
        check_type("task", task, str, "a task name of the spec (or None: its target, else its only task)")
    if not isinstance(observation, str) or observation not in ("index", "psr", "belief"):
        raise InvalidArgument(f"observation must be 'index', 'psr' or 'belief', got {observation!r}")
    check_bool("exact", exact)
    check_bool("renormalise", renormalise)
    if exact and observation != "psr":
        raise InvalidArgument("exact=True needs observation='psr' (the index observation is an integer already)")


def _check_render_mode(render_mode: object) -> None:
    if not (render_mode is None or (isinstance(render_mode, str) and render_mode == "ansi")):
        raise InvalidArgument(f"render_mode must be None or 'ansi', got {render_mode!r}")


def register_envs() -> None:
    """Register every shipped model with Gymnasium (:data:`REGISTERED` and the rest of
    :mod:`psrverify.data`), from the installed package: no source checkout needed."""
    from psrverify.data import root

    for env_id, (relative, task) in _shipped_ids().items():
        path = root() / relative
        if path.is_file() and env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="psrverify.gym:make", kwargs={"model": str(path), "task": task})


register_envs()
