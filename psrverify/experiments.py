"""The paper's experiments and sweeps (sec. 5, Figs. 3-5)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ExperimentParams"]


@dataclass(frozen=True)
class ExperimentParams:
    """Settings of the transfer experiments.

    Attributes:
        trials: independent repetitions averaged in the sweeps (paper: 10).
        episodes: evaluation episodes per trial and method.
        generations_sweep: generation counts for Fig. 4 (population fixed).
        population_sweep: population sizes for Fig. 5 (generations fixed).
        exhaustive_length: histories up to this length are enumerated to find
            the true optimum of the offset search.
        check_length: PSR == POMDP is checked on all tests and histories up to this length.
        seed: the default seed of every random choice.
    """

    trials: int = 10
    episodes: int = 50
    generations_sweep: tuple[int, ...] = (1, 5, 10, 20, 30, 50)
    population_sweep: tuple[int, ...] = (5, 10, 20, 30, 50, 80)
    exhaustive_length: int = 3
    check_length: int = 3
    seed: int = 0
