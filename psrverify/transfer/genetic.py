"""The genetic search for history offsets (paper sec. 4.3.2, Eqs. s1/s2)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GeneticParams", "FITNESS_VARIANTS"]

#: ``paper``: Eq. (s1) literally, P(h^s) / (chi^S . chi^T); ``product``:
#: P(h^s) * (chi^S . chi^T), what the text says the offset should maximise;
#: ``cosine``: P(h^s) * cos(chi^S, chi^T).
FITNESS_VARIANTS = ("paper", "product", "cosine")


@dataclass(frozen=True)
class GeneticParams:
    """Hyper-parameters of the history-offset search (paper sec. 4.3.2 and 5).

    Attributes:
        population: individuals per generation (paper: 50).
        generations: generations per search (paper: 30).
        max_length: longest history offset; also capped by the task's rank (paper: 10).
        crossover: probability that a chosen pair is crossed over (paper: 0.8).
        mutation: probability that a child is mutated (paper: 0.15).
        indel: within a mutation, probability of an insertion/deletion instead of a tweak (paper: 0.5).
        append: probability of appending a random or repeated last pair to a child.
        rejection: probability that the fitter child of a comparison survives (paper: 0.9).
        reinit: fraction of the population replaced by random histories each generation.
        fitness: one of :data:`FITNESS_VARIANTS`; the documented default is ``product``.
    """

    population: int = 50
    generations: int = 30
    max_length: int = 10
    crossover: float = 0.8
    mutation: float = 0.15
    indel: float = 0.5
    append: float = 0.1
    rejection: float = 0.9
    reinit: float = 0.1
    fitness: str = "product"
