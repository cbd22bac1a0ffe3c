"""The pgfplots ``.dat`` tables the paper's figures read."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from psrverify.experiments.similarity import SimilarityByState, StateSimilarity
    from psrverify.experiments.sweeps import SweepPoint
    from psrverify.results import Reproduction

__all__ = ["similarity_of", "reproduce_dat_files"]


_COLUMN_NAMES = "ABCDEFGHIJ"


def _dat(header: Sequence[str], rows: Sequence[Sequence[float | int | str]]) -> str:
    lines = [" ".join(header)]
    lines += [" ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in row) for row in rows]
    return "\n".join(lines) + "\n"


def similarity_of(state: StateSimilarity, source: str) -> float:
    return float(next(m.similarity for m in state.matches if m.source == source))


def _simi_dat(fig3: SimilarityByState) -> str:
    columns = [f"${_COLUMN_NAMES[i]}$" for i in range(len(fig3.sources))]
    rows: list[list[float | int | str]] = [
        [state.label, *(similarity_of(state, s) for s in fig3.sources)] for state in fig3.states
    ]
    return _dat(["S", *columns], rows)


def _sweep_dat(axis: str, points: Sequence[SweepPoint], attribute: str) -> str:
    rows = [[getattr(p, attribute), float(p.result.mean), float(p.result.ci95[0]), float(p.result.ci95[1])] for p in points]
    return _dat([axis, "$A$", "A_lo", "A_hi"], rows)


def reproduce_dat_files(result: Reproduction) -> dict[str, str]:
    """The pgfplots tables the paper's figures read.

    ``simi.dat`` (``S $A$ $B$``: Fig. 3 in the spec's fitness variant) and one
    ``simi_<variant>.dat`` per fitness variant; ``popcons.dat`` (``I $A$ A_lo A_hi``:
    return against generations with its 95 % CI) and ``itercons.dat`` (``P $A$ A_lo A_hi``:
    return against population).
    """
    files: dict[str, str] = {}
    if result.similarity:
        files["simi.dat"] = _simi_dat(result.similarity[0])
        for fig3 in result.similarity:
            files[f"simi_{fig3.fitness}.dat"] = _simi_dat(fig3)
    sweeps = result.sweeps
    if sweeps is not None and sweeps.generations_complete:  # a sweep's table is whole or absent
        files["popcons.dat"] = _sweep_dat("I", sweeps.generations, "generations")
    if sweeps is not None and sweeps.population_complete:
        files["itercons.dat"] = _sweep_dat("P", sweeps.population, "population")
    return files
