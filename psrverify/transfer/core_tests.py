"""Core-test projection transfer (paper sec. 4.3.1, Algorithm 2).

Each source S_i's core tests are projected onto the target once:
``M^T_{Q^{S_i}}`` has column ``m_{q_j}`` (Eq. (2) in the target) for each source
core test ``q_j``.  At every step, with the target's prediction vector ``b^T``
a row (:mod:`psrverify.psr.model`'s convention),

    b_p^{S_i|T} = b^T @ M^T_{Q^{S_i}}          (= P^T(Q^{S_i} | h), the paper's M b^T)
    Upsilon_i  = sum(b_p^{S_i|T})
    a          = argmax_a Q^{S*}(b_p^{S*|T}, a),  S* = argmax_i Upsilon_i

and the target's PSR is updated with the real observation (Eq. (1)).  No
clipping is done here: ``b_p`` are probabilities of tests in the target, in
[0, 1] up to rounding, and the CMAC tile coder clips its input to [0, 1]
anyway (:mod:`psrverify.planning.tiles`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.planning.qlearning import CMACQ
from psrverify.psr.model import FloatPSR

__all__ = [
    "ProjectedSource",
    "CoreTestDecision",
    "CoreTestProjectionController",
]


@dataclass(frozen=True, eq=False)
class ProjectedSource:
    """A source as Algorithm 2 uses it.

    Attributes:
        name: the source task's name.
        matrix: M^T_{Q^S}, ``[r_T, r_S]`` (column j: ``m_{q_j}`` of source core test j in the target).
        q: the source's CMAC Q-function over its own prediction vectors.
        action_map: the target's index of each source action (same names), or None when the
            indices agree.
    """

    name: str
    matrix: np.ndarray
    q: CMACQ
    action_map: tuple[int, ...] | None = None

    def target_action(self, action: int) -> int:
        return action if self.action_map is None else self.action_map[action]


@dataclass(frozen=True, eq=False)
class CoreTestDecision:
    """One step of Algorithm 2: every source's ``b_p`` and similarity, the choice."""

    projections: tuple[np.ndarray, ...]
    similarities: tuple[float, ...]
    source: int
    action: int


class CoreTestProjectionController:
    """Algorithm 2 as a :class:`~psrverify.planning.evaluation.Controller` in the target.

    ``last`` holds the :class:`CoreTestDecision` of the latest :meth:`act`.
    """

    def __init__(self, target_psr: FloatPSR, sources: Sequence[ProjectedSource]) -> None:
        if not sources:
            raise InvalidArgument("core-test projection needs at least one source")
        for s in sources:
            if s.matrix.shape[0] != target_psr.rank:
                raise InvalidArgument(
                    f"M^T_Q of source {s.name!r} has {s.matrix.shape[0]} rows, the target PSR rank is {target_psr.rank}"
                )
            if s.q.n_actions != target_psr.n_actions:
                raise InvalidArgument(
                    f"source {s.name!r} has {s.q.n_actions} actions, the target {target_psr.n_actions}"
                )
        self.target = target_psr
        self.sources = tuple(sources)
        self.prediction = np.asarray(target_psr.initial, dtype=np.float64)
        self.last: CoreTestDecision | None = None

    def reset(self) -> None:
        self.prediction = np.asarray(self.target.initial, dtype=np.float64)
        self.last = None

    def decide(self, prediction: np.ndarray) -> CoreTestDecision:
        """Algorithm 2's choice at target prediction vector ``prediction``."""
        projections = tuple(prediction @ s.matrix for s in self.sources)
        similarities = tuple(float(p.sum()) for p in projections)
        best = int(np.argmax(similarities))
        action = self.sources[best].target_action(self.sources[best].q.greedy(projections[best]))
        return CoreTestDecision(projections=projections, similarities=similarities, source=best, action=action)

    def act(self, rng: np.random.Generator) -> int:
        self.last = self.decide(self.prediction)
        return self.last.action

    def observe(self, action: int, observation: int) -> None:
        self.prediction = self.target.update(self.prediction, action, observation)

    def act_batch(self, predictions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:meth:`decide`'s action at every row of ``predictions [N, r_T]`` (same ties: the
        first most similar source, the lowest best action)."""
        projections = [predictions @ s.matrix for s in self.sources]
        best = np.argmax(np.stack([p.sum(axis=1) for p in projections], axis=1), axis=1)
        actions = np.empty(predictions.shape[0], dtype=np.int64)
        for i, source in enumerate(self.sources):
            rows = np.flatnonzero(best == i)
            if rows.size:
                chosen = np.argmax(source.q.q_all(projections[i][rows]), axis=1)
                actions[rows] = chosen if source.action_map is None else np.asarray(source.action_map)[chosen]
        return actions
