"""``psr_equals_pomdp``: a *proof* that the PSR and the POMDP give every sequence of every
length the same probability (:mod:`psrverify.psr.equivalence`)."""

from __future__ import annotations

from collections.abc import Callable

from psrverify.checks.result import CheckResult
from psrverify.numeric import short
from psrverify.pomdp import POMDP
from psrverify.psr.equivalence import equivalent, psr_matches_pomdp
from psrverify.psr.model import LinearPSR

__all__ = ["check_psr_equals_pomdp"]


def check_psr_equals_pomdp(
    model: POMDP, psr: LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> CheckResult:
    """Proof that the PSR predicts exactly what the POMDP predicts, for all lengths.

    First from complete discovery's certified belief basis (no search:
    :func:`~psrverify.psr.equivalence.psr_matches_pomdp`); when its identities do not
    hold, by the search of :func:`~psrverify.psr.equivalence.equivalent`, which
    decides either way and finds the shortest distinguishing pair.  ``progress(done,
    total)`` follows the letters checked, then (if it runs) the search's rounds.
    """
    fast = psr_matches_pomdp(model, psr, progress=progress)
    result = fast if fast is not None else equivalent(model, psr, progress=progress)
    figures: dict[str, object] = dict(result.figures())
    if result.method == "belief_basis":
        detail = (
            f"proven for every test after every history, of every length: the belief span that complete "
            f"discovery certified closed (dimension {result.dimension}, {result.letters} letters) maps "
            f"onto the PSR's states, b0 U = P(Q|ε) and B T_ao [U | 1] = B U [M_ao | m_ao] for every "
            f"letter (T_ao: the POMDP's step, U: the core tests' outcome vectors), exactly"
        )
    elif result.equivalent:
        detail = (
            f"proven for every test after every history, of every length: the forward space of the "
            f"POMDP - PSR difference automaton (dimension {result.dimension}, {result.letters} letters, "
            f"{result.rounds} rounds) is closed and orthogonal to the final vectors, certified exactly"
        )
    else:
        found = result.counterexample
        assert found is not None  # an inequivalence always comes with its pair
        figures.update(
            history=model.describe(found.history),
            test=model.describe(found.test),
            p_pomdp=str(found.p_a),
            p_psr=str(found.p_b),
        )
        detail = (
            f"P({model.describe(found.test)} | {model.describe(found.history)}) is {short(found.p_a)} in the "
            f"POMDP but {short(found.p_b)} in the PSR (a shortest distinguishing sequence, "
            f"{len(found.history) + len(found.test)} steps)"
        )
    return CheckResult(name="psr_equals_pomdp", passed=result.equivalent, detail=detail, figures=figures)
