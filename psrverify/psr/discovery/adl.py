"""The paper's Analytical Discovery Learning (sec. 4.1, Algorithm 1), exactly as written.

Start from the one-step tests and the histories ε and one-step histories; keep
the linearly independent columns (core tests Q) and rows (core histories H)
of the system-dynamics matrix D = P(T | H); extend both by one step
(``Q ∪ aoQ``, ``H ∪ Hao``) and repeat while the rank of D grows.  The
stopping rule is the paper's, and it can stop early (DESIGN.md, gap 1): a
model whose states differ only after several steps keeps its rank for a
round while its true dimension is larger.  :mod:`psrverify.psr.discovery.closure`
gives the true dimension to compare with.

Only histories of nonzero probability are rows of D (P(t|h) is undefined
otherwise); a history is impossible iff its belief's support is empty, which
is decided exactly on supports.

The loop (:func:`_run_adl`) takes the rank of each round from an oracle: exact and
certified (:class:`~psrverify.psr.certify.adl_rounds.ExactADL`, for :func:`adl`), or
by float64 SVD (:func:`adl_float`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np

from psrverify.linalg import ExactMatrix, float_rank
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.certify.adl_rounds import ExactADL
from psrverify.psr.certify.adl_vectors import ExactSteps
from psrverify.psr.discovery.closure import Discovery, ExactBasis

__all__ = ["ADLRound", "ADLResult", "adl", "adl_basis", "adl_float"]


@dataclass(frozen=True)
class ADLRound:
    """One round of Algorithm 1: the size of D and its rank."""

    histories: int
    tests: int
    rank: int


@dataclass(frozen=True)
class ADLResult:
    """What the paper's ADL found, round by round."""

    discovery: Discovery
    rounds: tuple[ADLRound, ...]


#: (rank, core histories, core tests) of one round.
_Round = tuple[int, list[Encoded], list[Encoded]]
#: rank_round(histories, tests, previous core histories, previous core tests); None = round 1.
_RankRound = Callable[[list[Encoded], list[Encoded], "list[Encoded] | None", "list[Encoded] | None"], _Round]


def _run_adl(
    model: POMDP,
    rank_round: _RankRound,
    possible: Callable[[list[Encoded]], list[Encoded]],
    *,
    max_rounds: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[int, list[Encoded], list[Encoded], tuple[ADLRound, ...]]:
    """Algorithm 1 (paper sec. 4.1): extend the cores by one step while the rank of D
    grows.  ``rank_round(histories, tests, previous core histories, previous core
    tests)`` gives a round's rank with its core histories and tests (previous cores
    None in round 1), ``possible`` keeps the histories of nonzero probability;
    ``progress(rank, |S|)`` after each round (the rank of D is at most |S|)."""
    pairs = model.pairs
    histories = possible([(), *((pr,) for pr in pairs)])
    tests: list[Encoded] = [(pr,) for pr in pairs]
    rounds: list[ADLRound] = []
    rank, core_h, core_t = rank_round(histories, tests, None, None)
    rounds.append(ADLRound(len(histories), len(tests), rank))
    if progress is not None:
        progress(rank, model.n_states)
    limit = max_rounds if max_rounds is not None else model.n_states + 1
    while len(rounds) < limit:
        histories, tests = _extend(core_h, core_t, pairs)
        histories = possible(histories)
        new_rank, new_h, new_t = rank_round(histories, tests, core_h, core_t)
        rounds.append(ADLRound(len(histories), len(tests), new_rank))
        if progress is not None:
            progress(new_rank, model.n_states)
        if new_rank <= rank:  # the paper's stopping rule
            break
        rank, core_h, core_t = new_rank, new_h, new_t
    return rank, core_h, core_t, tuple(rounds)


def _extend(
    core_h: Sequence[Encoded], core_t: Sequence[Encoded], pairs: Sequence[tuple[int, int]]
) -> tuple[list[Encoded], list[Encoded]]:
    """The next round's rows and columns: the cores and their one-step extensions
    (``H ∪ Hao``, ``Q ∪ aoQ``), each once, in order."""
    histories = list(dict.fromkeys([*core_h, *(h + (pr,) for h in core_h for pr in pairs)]))
    tests = list(dict.fromkeys([*core_t, *((pr,) + t for t in core_t for pr in pairs)]))
    return histories, tests


def _result(
    rank: int,
    core_h: Sequence[Encoded],
    core_t: Sequence[Encoded],
    rounds: tuple[ADLRound, ...],
    *,
    method: str,
    tolerance: float | None = None,
) -> ADLResult:
    # ADL does not compute the spans' dimensions (None): only complete discovery does.
    discovery = Discovery(
        rank=rank,
        core_tests=tuple(core_t),
        core_histories=tuple(core_h),
        belief_dimension=None,
        test_dimension=None,
        belief_histories=tuple(core_h),
        test_basis=tuple(core_t),
        rounds=len(rounds),
        method=method,
        tolerance=tolerance,
    )
    return ADLResult(discovery=discovery, rounds=rounds)


#: ADL runs by model (with their exact vectors), dropped with the model.
_CACHE: WeakKeyDictionary[POMDP, tuple[ADLResult, ExactSteps]] = WeakKeyDictionary()


def _adl_exact(model: POMDP, progress: Callable[[int, int], None] | None = None) -> tuple[ADLResult, ExactSteps]:
    cached = _CACHE.get(model)
    if cached is None:
        run = ExactADL(model)
        rank, core_h, core_t, rounds = _run_adl(model, run.rank_round, run.possible, progress=progress)
        cached = _CACHE[model] = (_result(rank, core_h, core_t, rounds, method="adl"), run.exact)
    return cached


def adl(model: POMDP, *, progress: Callable[[int, int], None] | None = None) -> ADLResult:
    """Run Algorithm 1 exactly; its ``discovery.rank`` may be below the true rank.
    ``progress(rank, |S|)`` is called after each round (cached runs report nothing)."""
    return _adl_exact(model, progress)[0]


def adl_basis(model: POMDP) -> ExactBasis:
    """The ADL result with the exact core vectors, for :func:`psrverify.psr.build.build_psr`."""
    result, exact = _adl_exact(model)
    n = model.n_states
    found = result.discovery
    outcomes = [exact.outcome(t) for t in found.core_tests]
    return ExactBasis(
        discovery=found,
        belief_rows=ExactMatrix.vstack([exact.belief(h) for h in found.core_histories], n).rep,
        outcome_rows=ExactMatrix.vstack([row for row, _ in outcomes], n).rep,
        outcome_denominators=tuple(den for _, den in outcomes),
    )


def adl_float(model: POMDP, *, tol: float | None = None) -> ADLResult:
    """Algorithm 1 in float64; ranks by SVD with ``tol`` (default: numpy's tolerance)."""
    fm = model.to_float()
    ones = np.ones(model.n_states)

    def belief(h: Encoded) -> np.ndarray:
        return fm.advance(fm.start, h)

    def outcome(t: Encoded) -> np.ndarray:
        vector = ones
        for a, o in reversed(t):
            vector = fm.step(a, o) @ vector
        return vector

    def possible(histories: list[Encoded]) -> list[Encoded]:
        return [h for h in histories if belief(h).sum() > 0.0]

    def rank_round(
        histories: list[Encoded], tests: list[Encoded], _core_h: list[Encoded] | None, _core_t: list[Encoded] | None
    ) -> _Round:
        b = np.array([belief(h) / belief(h).sum() for h in histories])
        u = np.array([outcome(t) for t in tests]).T
        d = b @ u
        r = float_rank(d, tol=tol)
        cols = _greedy(d.T, r)
        rows = _greedy(d, r)
        return r, [histories[i] for i in rows], [tests[j] for j in cols]

    rank, core_h, core_t, rounds = _run_adl(model, rank_round, possible)
    return _result(rank, core_h, core_t, rounds, method="adl-float", tolerance=tol)


def _greedy(rows: np.ndarray, count: int) -> list[int]:
    """Earliest rows that raise the numerical rank, up to ``count`` of them."""
    chosen: list[int] = []
    for i in range(rows.shape[0]):
        if len(chosen) == count:
            break
        if float_rank(rows[chosen + [i]]) > len(chosen):
            chosen.append(i)
    return chosen
