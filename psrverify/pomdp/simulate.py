"""Sampling from a POMDP: :func:`simulate` draws a :class:`Trajectory` through the one
simulation core of :class:`~psrverify.pomdp.floats.FloatPOMDP`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from psrverify.pomdp.base import Encoded
from psrverify.pomdp.floats import FloatPOMDP
from psrverify.pomdp.model import POMDP

__all__ = ["Trajectory", "simulate"]


@dataclass(frozen=True)
class Trajectory:
    """A sampled run: states ``s_0..s_k`` and the steps ``(a_i, o_i)`` between them."""

    states: tuple[int, ...]
    steps: Encoded


def simulate(
    model: POMDP | FloatPOMDP,
    length: int,
    rng: np.random.Generator,
    *,
    policy: Callable[[Encoded, np.random.Generator], int] | None = None,
    initial_state: int | None = None,
) -> Trajectory:
    """Sample a trajectory of ``length`` steps; actions uniform unless ``policy`` is given.

    ``policy(history, rng)`` returns an action index.  All randomness comes
    from ``rng``.
    """
    fm = model.to_float() if isinstance(model, POMDP) else model
    state = fm.sample_start(rng) if initial_state is None else initial_state
    states = [state]
    steps: list[tuple[int, int]] = []
    for _ in range(length):
        history = tuple(steps)
        action = int(rng.integers(fm.n_actions)) if policy is None else int(policy(history, rng))
        state, obs = fm.sample_step(state, action, rng)
        states.append(state)
        steps.append((action, obs))
    return Trajectory(states=tuple(states), steps=tuple(steps))
