"""CMAC Q-learning over PSR prediction vectors (paper sec. 4.2, after James & Singh 2004)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["QLearningParams"]


@dataclass(frozen=True)
class QLearningParams:
    """Every hyper-parameter of CMAC Q-learning and its evaluation (paper sec. 5).

    Attributes:
        tilings: number r of overlapping tilings (paper: 8).
        levels: quantisation levels per prediction-vector component; ``None``
            means one level per core test (step 1/|Q|, paper: 0.125 for 8).
        offset: offset between successive tilings; ``None`` means step/tilings
            (paper: 0.015625 for 8 core tests and 8 tilings).
        alpha: learning rate; each tiling's weight moves by ``alpha / tilings``.
        gamma: discount factor of the Q-learning target (not given by the paper).
        init_scale: initial weights are uniform in ``[-init_scale, init_scale]``.
        trajectories: training trajectories under the uniformly random policy (paper: 100).
        trajectory_length: steps per training trajectory (paper: 50).
        epochs: passes over the training trajectories (paper: 1).
        memory: at most this many distinct tiles are stored per task.
        episodes: evaluation episodes per policy (the paper used 10 trials).
        episode_steps: an evaluation episode ends at the pellet or after this many steps (paper: 100).
    """

    tilings: int = 8
    levels: int | None = None
    offset: float | None = None
    alpha: float = 0.1
    gamma: float = 0.95
    init_scale: float = 0.01
    trajectories: int = 100
    trajectory_length: int = 50
    epochs: int = 1
    memory: int = 1 << 20
    episodes: int = 200
    episode_steps: int = 100
