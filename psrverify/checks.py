"""Named checks of a PSR against its POMDP; each returns a :class:`CheckResult`.

- ``psr_equals_pomdp``: P(t|h) from the PSR (Eq. 1 updates, Eq. 2 m_t) equals
  the POMDP's exactly for every test and every nonzero-probability history up
  to the checked lengths, and on sampled longer pairs;
- ``adl_complete``: the paper's ADL found the true dimension;
- ``float_matches_exact``: the float discovery's rank equals the exact rank;
  the float PSR's prediction error by test length and the condition number
  of P(Q|H) are reported beside it;
- ``rank_at_most_states``: rank(D) <= |S|.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from psrverify.linalg import Rational, RationalMatrix, column_stack, fmpq_matrix, rational, rows_of
from psrverify.pomdp import POMDP, Encoded, simulate
from psrverify.psr.model import LinearPSR

__all__ = [
    "CheckResult",
    "PredictionTable",
    "prediction_table",
    "check_psr_equals_pomdp",
    "check_adl_complete",
    "check_float_matches_exact",
    "check_rank_at_most_states",
    "DEFAULT_BUDGET",
]

#: Upper bound on (histories x tests) in the exhaustive table when no length is given.
DEFAULT_BUDGET = 400_000


@dataclass(frozen=True)
class CheckResult:
    """A named verdict with the figures it rests on."""

    name: str
    passed: bool
    detail: str
    figures: dict[str, object] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "passed": self.passed, "detail": self.detail, "figures": dict(self.figures)}


def _count(pairs: int, length: int) -> int:
    return sum(pairs**k for k in range(1, length + 1))


def choose_lengths(model: POMDP, *, budget: int = DEFAULT_BUDGET, cap: int = 8) -> tuple[int, int]:
    """Longest (history, test) lengths whose exhaustive table fits in ``budget`` entries.

    Both start at 1; the shorter grows first (histories on a tie), up to ``cap``.
    """
    pairs = model.n_actions * model.n_observations

    def size(h: int, t: int) -> int:
        return (1 + _count(pairs, h)) * _count(pairs, t)

    h, t = 1, 1
    while True:
        options = [(h + 1, t), (h, t + 1)] if h <= t else [(h, t + 1), (h + 1, t)]
        fitting = [(nh, nt) for nh, nt in options if max(nh, nt) <= cap and size(nh, nt) <= budget]
        if not fitting:
            return h, t
        h, t = fitting[0]


@dataclass(frozen=True, eq=False)
class PredictionTable:
    """Every test up to ``test_length`` after every possible history up to ``history_length``.

    ``exact`` and ``psr`` are (histories x tests) exact matrices; ``float_psr``
    the float PSR's.  The PSR rows come from Eq. (1) updates along each
    history and its columns from Eq. (2), never from the POMDP.
    """

    histories: tuple[Encoded, ...]
    tests: tuple[Encoded, ...]
    history_length: int
    test_length: int
    exact: RationalMatrix
    psr: RationalMatrix
    float_psr: np.ndarray


def prediction_table(
    model: POMDP,
    psr: LinearPSR,
    *,
    history_length: int | None = None,
    test_length: int | None = None,
) -> PredictionTable:
    """Build the exhaustive table (lengths default to :func:`choose_lengths`)."""
    auto_h, auto_t = choose_lengths(model)
    k_h = auto_h if history_length is None else history_length
    k_t = auto_t if test_length is None else test_length
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    r, n = psr.rank, model.n_states
    steps = {pr: fmpq_matrix(model.step_matrices[pr[0]][pr[1]]) for pr in pairs}
    psr_step = {
        pr: fmpq_matrix([list(row) + [mv] for row, mv in zip(psr.M[pr[0]][pr[1]], psr.m[pr[0]][pr[1]])])
        for pr in pairs
    }
    fpsr = psr.to_float()

    # Histories, breadth first: exact unnormalised beliefs and PSR prediction vectors.
    histories: list[Encoded] = [()]
    beliefs: list[list[Rational]] = [[rational(x) for x in model.start]]
    predictions: list[list[Rational]] = [[rational(x) for x in psr.initial]]
    float_pred: list[np.ndarray] = [fpsr.initial]
    frontier = [0]
    for _ in range(k_h):
        new_frontier = []
        if not frontier:
            break
        parents_b = fmpq_matrix([beliefs[i] for i in frontier], n)
        parents_p = fmpq_matrix([predictions[i] for i in frontier], r)
        for pr in pairs:
            child_b = rows_of(parents_b * steps[pr])
            child_p = rows_of(parents_p * psr_step[pr])
            for j, parent in enumerate(frontier):
                if not any(x != 0 for x in child_b[j]):
                    continue  # zero probability: P(t|h) is undefined
                denominator = child_p[j][r]
                histories.append(histories[parent] + (pr,))
                beliefs.append(child_b[j])
                predictions.append([x / denominator for x in child_p[j][:r]] if denominator != 0 else [rational(0)] * r)
                fp = float_pred[parent]
                fden = float(fp @ fpsr.m[pr])
                float_pred.append((fp @ fpsr.M[pr]) / fden if fden > 0 else np.full(r, np.nan))
                new_frontier.append(len(histories) - 1)
        frontier = new_frontier

    # Tests, breadth first by prepending: exact outcome vectors u_t and PSR m_t (Eq. 2).
    tests: list[Encoded] = [(pr,) for pr in pairs]
    ones = fmpq_matrix([[1]] * n)
    outcome_cols = {(pr,): steps[pr] * ones for pr in pairs}
    m_cols = {(pr,): fmpq_matrix([[x] for x in psr.m[pr[0]][pr[1]]]) for pr in pairs}
    layer = list(tests)
    psr_M = {pr: fmpq_matrix(psr.M[pr[0]][pr[1]]) for pr in pairs}
    for _ in range(k_t - 1):
        u_block = column_stack([outcome_cols[t] for t in layer], n)
        m_block = column_stack([m_cols[t] for t in layer], r)
        new_layer = []
        for pr in pairs:
            u_new = rows_of(steps[pr] * u_block)
            m_new = rows_of(psr_M[pr] * m_block)
            for j, t in enumerate(layer):
                test = (pr,) + t
                outcome_cols[test] = fmpq_matrix([[row[j]] for row in u_new], 1)
                m_cols[test] = fmpq_matrix([[row[j]] for row in m_new], 1)
                new_layer.append(test)
        tests.extend(new_layer)
        layer = new_layer
    totals = [sum(row, rational(0)) for row in beliefs]
    normalised = fmpq_matrix([[x / t for x in row] for row, t in zip(beliefs, totals)], n)
    u_all = column_stack([outcome_cols[t] for t in tests], n)
    m_all = column_stack([m_cols[t] for t in tests], r)
    pred_mat = fmpq_matrix(predictions, r)
    float_m = np.array([fpsr.m_test(t) for t in tests]).T
    return PredictionTable(
        histories=tuple(histories),
        tests=tuple(tests),
        history_length=k_h,
        test_length=k_t,
        exact=normalised * u_all,
        psr=pred_mat * m_all,
        float_psr=np.array(float_pred) @ float_m,
    )


def _sampled_pairs(model: POMDP, rng: np.random.Generator, samples: int, max_history: int, max_test: int):
    out = []
    for _ in range(samples):
        h_len = int(rng.integers(0, max_history + 1))
        t_len = int(rng.integers(1, max_test + 1))
        run = simulate(model, h_len + t_len, rng)
        out.append((run.steps[:h_len], run.steps[h_len:]))
    return out


def check_psr_equals_pomdp(
    model: POMDP,
    psr: LinearPSR,
    table: PredictionTable,
    *,
    rng: np.random.Generator,
    samples: int = 30,
    sample_history: int = 10,
    sample_test: int = 4,
) -> CheckResult:
    """PSR predictions equal the POMDP's exactly on the table and on sampled longer pairs."""
    mismatches = 0
    first = ""
    if table.exact != table.psr:
        exact, ours = rows_of(table.exact), rows_of(table.psr)
        for i, (row_e, row_p) in enumerate(zip(exact, ours)):
            for j, (x, y) in enumerate(zip(row_e, row_p)):
                if x != y:
                    mismatches += 1
                    if not first:
                        first = (
                            f"P({model.describe(table.tests[j])} | {model.describe(table.histories[i])}) "
                            f"is {x} in the POMDP but {y} in the PSR"
                        )
    sampled_bad = 0
    pairs = _sampled_pairs(model, rng, samples, sample_history, sample_test)
    for history, test in pairs:
        if psr.predict(test, history) != model.probability(test, history):
            sampled_bad += 1
            if not first:
                first = f"sampled P({model.describe(test)} | {model.describe(history)}) differs"
    n_entries = len(table.histories) * len(table.tests)
    passed = mismatches == 0 and sampled_bad == 0
    detail = (
        f"{n_entries} predictions exact ({len(table.tests)} tests up to length {table.test_length} after "
        f"{len(table.histories)} histories up to length {table.history_length}) and {len(pairs)} sampled "
        f"pairs (histories <= {sample_history}, tests <= {sample_test})"
        if passed
        else f"{mismatches + sampled_bad} predictions differ; first: {first}"
    )
    return CheckResult(
        name="psr_equals_pomdp",
        passed=passed,
        detail=detail,
        figures={
            "predictions": n_entries,
            "tests": len(table.tests),
            "histories": len(table.histories),
            "test_length": table.test_length,
            "history_length": table.history_length,
            "sampled_pairs": len(pairs),
            "mismatches": mismatches + sampled_bad,
        },
    )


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


def check_float_matches_exact(
    model: POMDP, psr: LinearPSR, table: PredictionTable, float_rank: int, float_tolerance: float
) -> CheckResult:
    """Float rank equals exact rank; float prediction errors by test length; cond P(Q|H)."""
    exact = np.array([[float(x) for x in row] for row in rows_of(table.exact)])
    error = np.abs(table.float_psr - exact)
    lengths = np.array([len(t) for t in table.tests])
    by_length = {
        int(k): float(np.nanmax(error[:, lengths == k])) if np.isfinite(error[:, lengths == k]).any() else float("inf")
        for k in sorted(set(lengths.tolist()))
    }
    core = np.array(
        [[float(model.probability(q, h)) for q in psr.core_tests] for h in psr.core_histories]
    )
    condition = float(np.linalg.cond(core))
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


def check_rank_at_most_states(rank: int, states: int) -> CheckResult:
    passed = rank <= states
    return CheckResult(
        name="rank_at_most_states",
        passed=passed,
        detail=f"rank {rank} {'<=' if passed else '>'} |S| = {states}",
        figures={"rank": rank, "states": states},
    )
