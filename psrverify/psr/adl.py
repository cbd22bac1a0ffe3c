"""The paper's Analytical Discovery Learning (sec. 4.1, Algorithm 1), exactly as written.

Start from the one-step tests and the histories ε and one-step histories; keep
the linearly independent columns (core tests Q) and rows (core histories H)
of the system-dynamics matrix D = P(T | H); extend both by one step
(``Q ∪ aoQ``, ``H ∪ Hao``) and repeat while the rank of D grows.  The
stopping rule is the paper's, and it can stop early (DESIGN.md, gap 1): a
model whose states differ only after several steps keeps its rank for a
round while its true dimension is larger.  :mod:`psrverify.psr.closure` gives
the true dimension to compare with.

Only histories of nonzero probability are rows of D (P(t|h) is undefined
otherwise).  Entries are exact; independent rows/columns are chosen earliest
first modulo a prime and the rank of every round is the exact rank of an
integer matrix.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from psrverify.linalg import (
    PRIME,
    IntegerMatrix,
    RationalMatrix,
    float_rank,
    fmpq_matrix,
    integer_kernel,
    is_zero,
    mod_p,
    pivots_mod_p,
    stack_integer_rows,
    submatrix,
    vstack_rational,
)
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.closure import Discovery, ExactBasis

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


def _pairs(model: POMDP) -> list[tuple[int, int]]:
    return [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]


class _Vectors:
    """Exact unnormalised beliefs b0 M_h and outcome vectors M_t 1, memoised."""

    def __init__(self, model: POMDP) -> None:
        n = model.n_states
        self.steps = {pair: fmpq_matrix(model.step_matrices[pair[0]][pair[1]]) for pair in _pairs(model)}
        self.steps_t = {pair: m.transpose() for pair, m in self.steps.items()}
        self._beliefs: dict[Encoded, RationalMatrix] = {(): fmpq_matrix([model.start])}
        ones = fmpq_matrix([[1] * n])
        self._outcomes: dict[Encoded, RationalMatrix] = {(): ones}

    def belief(self, history: Encoded) -> RationalMatrix:
        if history not in self._beliefs:
            self._beliefs[history] = self.belief(history[:-1]) * self.steps[history[-1]]
        return self._beliefs[history]

    def outcome(self, test: Encoded) -> RationalMatrix:
        """u_t as a row: u_{ao t'} = M_ao u_{t'}, so the row is u_{t'}^T M_ao^T."""
        if test not in self._outcomes:
            self._outcomes[test] = self.outcome(test[1:]) * self.steps_t[test[0]]
        return self._outcomes[test]


def _independent(matrix: IntegerMatrix, p: int = PRIME) -> list[int]:
    return pivots_mod_p(mod_p(matrix, p))


def _round_exact(vectors: _Vectors, histories: Sequence[Encoded], tests: Sequence[Encoded], n: int):
    b = stack_integer_rows([vectors.belief(h) for h in histories], n)
    u = stack_integer_rows([vectors.outcome(t) for t in tests], n)  # outcome vectors as rows
    b_rows = _certified_basis(b)
    u_rows = _certified_basis(u)
    b_basis = submatrix(b, b_rows)
    u_basis = submatrix(u, u_rows)
    # rank(D) = rank(B U^T) = rank(B_basis U_basis^T), exactly; pivots chosen mod p.
    core_cols = _independent(b_basis * u.transpose())
    core_rows = _independent((b * u_basis.transpose()).transpose())
    rank = (b_basis * u_basis.transpose()).rank()
    if len(core_cols) != rank or len(core_rows) != rank:  # pragma: no cover - unlucky prime
        raise ArithmeticError("modular pivot selection disagrees with the exact rank")
    return rank, [histories[i] for i in core_rows], [tests[j] for j in core_cols]


def _certified_basis(rows: IntegerMatrix, p: int = PRIME) -> list[int]:
    """Earliest independent rows (mod p) and an exact proof that they span all rows:
    their exact integer kernel annihilates every row."""
    chosen = _independent(rows.transpose(), p)
    n = rows.ncols()
    if len(chosen) < n:
        kernel, nullity = integer_kernel(submatrix(rows, chosen))
        if nullity != n - len(chosen) or not is_zero(rows * kernel):  # pragma: no cover
            raise ArithmeticError("modular basis selection could not be certified")
    return chosen


def _extend(core_h: Sequence[Encoded], core_t: Sequence[Encoded], pairs, possible) -> tuple[list[Encoded], list[Encoded]]:
    histories = list(dict.fromkeys([*core_h, *(h + (pr,) for h in core_h for pr in pairs)]))
    tests = list(dict.fromkeys([*core_t, *((pr,) + t for t in core_t for pr in pairs)]))
    return [h for h in histories if possible(h)], tests


def _run_adl(model: POMDP, rank_round, possible, *, max_rounds: int | None = None):
    pairs = _pairs(model)
    histories = [h for h in [(), *((pr,) for pr in pairs)] if possible(h)]
    tests: list[Encoded] = [(pr,) for pr in pairs]
    rounds: list[ADLRound] = []
    rank, core_h, core_t = rank_round(histories, tests)
    rounds.append(ADLRound(len(histories), len(tests), rank))
    limit = max_rounds if max_rounds is not None else model.n_states + 1
    while len(rounds) < limit:
        histories, tests = _extend(core_h, core_t, pairs, possible)
        new_rank, new_h, new_t = rank_round(histories, tests)
        rounds.append(ADLRound(len(histories), len(tests), new_rank))
        if new_rank <= rank:  # the paper's stopping rule
            break
        rank, core_h, core_t = new_rank, new_h, new_t
    return rank, core_h, core_t, tuple(rounds)


def _result(rank, core_h, core_t, rounds, *, method: str, tolerance: float | None = None) -> ADLResult:
    # ADL does not compute the spans' dimensions (-1): only complete discovery does.
    discovery = Discovery(
        rank=rank,
        core_tests=tuple(core_t),
        core_histories=tuple(core_h),
        belief_dimension=-1,
        test_dimension=-1,
        belief_histories=tuple(core_h),
        test_basis=tuple(core_t),
        rounds=len(rounds),
        method=method,
        tolerance=tolerance,
    )
    return ADLResult(discovery=discovery, rounds=rounds)


def adl(model: POMDP) -> ADLResult:
    """Run Algorithm 1 exactly; its ``discovery.rank`` may be below the true rank."""
    vectors = _Vectors(model)
    n = model.n_states

    def possible(h: Encoded) -> bool:
        return not is_zero(vectors.belief(h))

    rank, core_h, core_t, rounds = _run_adl(
        model, lambda hs, ts: _round_exact(vectors, hs, ts, n), possible
    )
    return _result(rank, core_h, core_t, rounds, method="adl")


def adl_basis(model: POMDP) -> ExactBasis:
    """The ADL result with the exact core vectors, for :func:`psrverify.psr.model.build_psr`."""
    result = adl(model)
    vectors = _Vectors(model)
    n = model.n_states
    found = result.discovery
    return ExactBasis(
        discovery=found,
        core_beliefs=vstack_rational([vectors.belief(h) for h in found.core_histories], n),
        core_outcomes=vstack_rational([vectors.outcome(t) for t in found.core_tests], n).transpose(),
    )


def adl_float(model: POMDP, *, tol: float | None = None) -> ADLResult:
    """Algorithm 1 in float64; ranks by SVD with ``tol`` (default: numpy's tolerance)."""
    fm = model.to_float
    ones = np.ones(model.n_states)

    def belief(h: Encoded) -> np.ndarray:
        return fm.advance(fm.start, h)

    def outcome(t: Encoded) -> np.ndarray:
        vector = ones
        for a, o in reversed(t):
            vector = fm.steps[a, o] @ vector
        return vector

    def possible(h: Encoded) -> bool:
        return belief(h).sum() > 0.0

    def rank_round(histories, tests):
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
