"""The exact linear PSR of a POMDP, from its discovered core tests (paper sec. 4.1)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from psrverify import linalg
from psrverify.errors import InvalidArgument, ModelError
from psrverify.pomdp import POMDP
from psrverify.psr.certify.integer_forms import belief_blocks, integer_steps, letter_images, outcomes, reduced_blocks
from psrverify.psr.discovery.adl import adl_basis
from psrverify.psr.discovery.closure import exact_basis
from psrverify.psr.model import IntegerLetters, LazyTable, LinearPSR

__all__ = ["build_psr"]


def build_psr(
    model: POMDP, *, discovery: str = "complete", progress: Callable[[int, int], None] | None = None
) -> LinearPSR:
    """The exact linear PSR of ``model`` from its certified complete discovery
    (``discovery="complete"``, the default) or from the paper's ADL (``"adl"``).

    With X = P(Q|H) (core histories x core tests, rows unnormalised),
    m_t = X^{-1} P(t|H) (paper sec. 4.1); so ``M_ao = X^{-1} B_H T_ao U_Q`` and
    ``m_ao = X^{-1} B_H T_ao 1`` where B_H are the core histories' beliefs and
    U_Q the core tests' outcome vectors.

    Everything is integer: with U' = L U_Q over the common denominator L of the outcome
    vectors, a POMDP step T_ao = S_ao / s_ao and E the reduced row echelon form of B_H (primitive
    integer rows; any basis of B_H's span gives the same M_ao, and E's entries are far
    smaller), ``[M_ao | m_ao] = (E U')^{-1} E S_ao [U' | L 1] / s_ao``: one integer adjugate
    over a determinant, then per letter one integer product and one reduction.  The PSR
    keeps these integer letters; each letter's Fractions (``M``, ``m``) are made when first
    read.  The products ``E S_ao [U' | L 1]`` are kept for the proof
    (:func:`psrverify.psr.equivalence.psr_matches_pomdp`), which checks them against the
    PSR returned here.  ``progress(letters done, letters)`` follows the solve.
    """
    if discovery == "complete":
        basis = exact_basis(model)
    elif discovery == "adl":
        basis = adl_basis(model)
    else:
        raise InvalidArgument(f"discovery must be 'complete' or 'adl', got {discovery!r}")
    found = basis.discovery
    r, n = found.rank, model.n_states
    if r == 0:
        raise ModelError(f"task {model.name!r} has a system-dynamics matrix of rank 0")
    # Rows scaled by positive rationals (harmless: X^{-1} B_H is invariant).  Complete
    # discovery's core beliefs are one block of its certified basis: their products are
    # shared with the proof (psr_matches_pomdp), which checks every block.
    shared = discovery == "complete" and basis.belief_basis is not None
    beliefs = belief_blocks(model)[0] if shared else reduced_blocks(basis.belief_rows, range(r), ())[0]
    tests = outcomes(model, found.core_tests)
    images = letter_images(model, beliefs, found.core_tests)
    adjugate, determinant = linalg.ExactMatrix(beliefs * tests.scaled).inv_den()
    # A zero row below the adjugate gives the automaton's step [[M, m], [0, 0]] directly.
    adjugate = linalg.ExactMatrix(adjugate).padded(r + 1)
    solved = _solve_letters(model, adjugate, determinant, images, progress)
    letters = IntegerLetters(solved, model.n_observations, r)
    start = linalg.ExactMatrix.from_fractions([model.start]).rep
    initial = linalg.ExactMatrix(start * linalg.ExactMatrix(tests.scaled).divided_columns([tests.common] * r)).to_fractions()[0]
    psr = LinearPSR(
        name=model.name,
        actions=model.actions,
        observations=model.observations,
        core_tests=found.core_tests,
        core_histories=found.core_histories,
        M=LazyTable(letters, "M", model.n_actions),
        m=LazyTable(letters, "m", model.n_actions),
        initial=initial,
        discovery=discovery,
        source_fingerprint=model.fingerprint(),
    )
    return psr


def _solve_letters(
    model: POMDP,
    adjugate: linalg.IntegerMatrix,
    determinant: int,
    images: Sequence[linalg.IntegerMatrix],
    progress: Callable[[int, int], None] | None,
) -> tuple[tuple[linalg.IntegerMatrix, int], ...]:
    """``[M_ao | m_ao] = adjugate E S_ao [U' | L 1] / (determinant s_ao)`` of every letter."""
    # [M_ao | m_ao] = N / d, each entry reduced by flint, kept as numerators over their least
    # common denominator (what the proof and the float PSR read); Fractions are made per
    # letter only when asked for (LinearPSR.M, .m).
    solved = []
    for image, (_, step_den) in zip(images, integer_steps(model)):
        solved.append(linalg.ExactMatrix(linalg.ExactMatrix(adjugate * image).divided(determinant * step_den)).numer_denom())
        if progress is not None:
            progress(len(solved), len(images))
    return tuple(solved)
