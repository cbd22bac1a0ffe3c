"""``adl_complete`` and ``float_matches_exact``: the rank the paper's ADL and the float
discovery found against the exact rank, with the float PSR's prediction errors and the
condition number of P(Q|H) beside it."""

from __future__ import annotations

import numpy as np

from psrverify.checks.result import CheckResult
from psrverify.checks.table import PredictionTable, advance
from psrverify.linalg import ExactMatrix, RationalMatrix
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.automaton import automaton_of
from psrverify.psr.model import LinearPSR

__all__ = ["check_adl_complete", "check_float_matches_exact"]


def check_adl_complete(true_rank: int, adl_rank: int, adl_rounds: int) -> CheckResult:
    """The paper's ADL (sec. 4.1) stops at the true dimension, or the check says by how much it fell short."""
    passed = adl_rank == true_rank
    detail = (
        f"ADL found rank {adl_rank} in {adl_rounds} rounds, the true dimension"
        if passed
        else f"ADL stopped at rank {adl_rank} after {adl_rounds} rounds; the true dimension is {true_rank} "
        "(its stopping rule — stop when the rank stops growing — stopped early)"
    )
    return CheckResult(
        name="adl_complete",
        passed=passed,
        detail=detail,
        figures={"adl_rank": adl_rank, "rank": true_rank, "adl_rounds": adl_rounds},
    )


def _core_matrix(model: POMDP, psr: LinearPSR) -> np.ndarray:
    """P(Q|H) of the PSR's core tests and histories in float64, computed exactly with
    flint products (beliefs of H times outcome vectors of Q, sharing prefixes and
    suffixes), each entry rounded once."""
    auto = automaton_of(model)
    beliefs: dict[Encoded, RationalMatrix] = {(): auto.initial}

    def belief(history: Encoded) -> RationalMatrix:
        if history not in beliefs:
            beliefs[history] = advance(auto, belief(history[:-1]), history[-1])
        return beliefs[history]

    outcomes: dict[Encoded, RationalMatrix] = {(): auto.final}

    def outcome(test: Encoded) -> RationalMatrix:
        if test not in outcomes:
            numerators, den = auto.integer_steps[auto.letter(*test[0])]
            outcomes[test] = (numerators * outcome(test[1:])) / den
        return outcomes[test]

    b = ExactMatrix.from_fractions([ExactMatrix(belief(h)).to_list()[0] for h in psr.core_histories], model.n_states).rep
    unnormalised = ExactMatrix(b * ExactMatrix.hstack([outcome(q) for q in psr.core_tests]).rep).to_list()
    masses = ExactMatrix(b * auto.final).to_list()
    return np.array([[float(x / mass[0]) for x in row] for row, mass in zip(unnormalised, masses)])


def check_float_matches_exact(
    model: POMDP, psr: LinearPSR, table: PredictionTable, float_rank: int, float_tolerance: float
) -> CheckResult:
    """Float rank equals exact rank; float prediction errors by test length; cond P(Q|H)."""
    exact = np.array([float(x) for x in ExactMatrix(table.exact).flat()]).reshape(len(table.histories), len(table.tests))
    error = np.abs(table.float_psr - exact)
    lengths = np.array([len(t) for t in table.tests])
    by_length = {
        int(k): float(np.nanmax(error[:, lengths == k])) if np.isfinite(error[:, lengths == k]).any() else float("inf")
        for k in sorted(set(lengths.tolist()))
    }
    condition = float(np.linalg.cond(_core_matrix(model, psr))) if psr.rank else 1.0
    passed = float_rank == psr.rank
    worst = max(by_length.values()) if by_length else 0.0
    detail = (
        f"float rank {float_rank} vs exact {psr.rank}; max |float - exact| prediction error "
        f"{worst:.2e}; cond P(Q|H) = {condition:.3g}"
    )
    return CheckResult(
        name="float_matches_exact",
        passed=passed,
        detail=detail,
        figures={
            "float_rank": float_rank,
            "rank": psr.rank,
            "float_tolerance": float_tolerance,
            "max_error_by_test_length": by_length,
            "condition_number": condition,
        },
    )

