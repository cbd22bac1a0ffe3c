"""The true optimum of the offset search: every possible history up to a length enumerated
and scored (:func:`exhaustive_offset`), to measure the genetic search against."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.transfer.fitness import fitness_from_projections, history_fitness
from psrverify.transfer.offsets import ExhaustiveTable, Offset, OffsetProblem, offset_of

__all__ = ["Exhaustive", "exhaustive_table", "exhaustive_offset"]


@dataclass(frozen=True, eq=False)
class Exhaustive:
    """The true optimum over every possible history up to ``length`` steps.

    Attributes:
        best: the best history (the first found among equals: shortest, then lowest indices).
        length: the longest history enumerated.
        histories: how many possible histories (the empty one included) were scored.
    """

    best: Offset
    length: int
    histories: int


def exhaustive_table(
    problem: OffsetProblem, *, length: int, min_probability: float = 1e-12, limit: int = 2_000_000
) -> ExhaustiveTable:
    """The :class:`ExhaustiveTable` of ``problem`` (cached on it per length and threshold).

    ``limit`` caps the number of histories scored at one length (an :class:`InvalidArgument` beyond).
    """
    key = (length, float(min_probability), limit)
    cached = problem.tables.get(key)
    if cached is not None:
        return cached
    psr = problem.psr
    r, n_pairs = psr.rank, problem.n_pairs
    flat = psr.M.reshape(n_pairs, r, r)
    m_empty = problem.m_empty
    q = np.asarray(psr.initial, dtype=np.float64)[None, :]
    histories = np.zeros((1, 0), dtype=np.int64)
    rows: list[np.ndarray] = [histories[0]]
    probabilities = [np.array([1.0])]
    predictions = [q.copy()]
    for _ in range(length):
        count = q.shape[0] * n_pairs
        if count > limit:
            raise InvalidArgument(
                f"exhaustive search of {psr.name!r}: {count} histories at one length exceed the limit {limit}; "
                "lower ExperimentParams.exhaustive_length"
            )
        q = np.einsum("kr,prs->kps", q, flat).reshape(count, r)
        histories = np.concatenate(
            [np.repeat(histories, n_pairs, axis=0), np.tile(np.arange(n_pairs), histories.shape[0])[:, None]],
            axis=1,
        )
        probability = q @ m_empty
        alive = probability > min_probability
        q, histories, probability = q[alive], histories[alive], probability[alive]
        if not q.shape[0]:
            break
        rows.extend(histories)
        probabilities.append(probability)
        predictions.append(q / probability[:, None])
    prediction = np.concatenate(predictions)
    table = ExhaustiveTable(
        histories=tuple(rows),
        probability=np.concatenate(probabilities),
        prediction=prediction,
        projection=prediction @ problem.validating,
        length=length,
    )
    problem.tables[key] = table
    return table


def exhaustive_offset(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    *,
    length: int,
    variant: str,
    min_probability: float = 1e-12,
    limit: int = 2_000_000,
) -> Exhaustive:
    """The best possible history of at most ``length`` steps, by enumerating them all
    (:func:`exhaustive_table`; ties go to the shortest, then the first enumerated).

    ``limit`` caps the number of histories scored at one length (an :class:`InvalidArgument` beyond).
    """
    chi_target = np.asarray(chi_target, dtype=np.float64)
    table = exhaustive_table(problem, length=length, min_probability=min_probability, limit=limit)
    fit = fitness_from_projections(table.probability, table.projection, chi_target, variant, min_probability)
    i = int(np.argmax(fit))
    n_o = problem.psr.n_observations
    history = tuple((int(p) // n_o, int(p) % n_o) for p in table.histories[i])
    if i == 0:  # the empty history: exactly the initial prediction vector, as history_fitness has it
        fitness, probability, prediction = history_fitness(
            problem.psr, problem.validating, chi_target, (), variant, min_probability
        )
    else:
        fitness, probability, prediction = float(fit[i]), float(table.probability[i]), table.prediction[i]
    offset = offset_of(problem, chi_target, history, fitness, probability, prediction, len(table.histories))
    return Exhaustive(best=offset, length=length, histories=len(table.histories))
