"""The integer identities that prove a PSR equal to its POMDP with no search
(:func:`psrverify.psr.equivalence.psr_matches_pomdp`), from the belief basis B that
complete discovery certified (its row space holds b0 and is closed under every step).

With U the outcome vectors of the PSR's core tests: ``b0 U = P(Q|ε)``,
``P(Q|ε) · m_ε = 1`` and, for every letter, ``B T_ao [U | 1] = (B U) [M_ao | m_ao]``.
Then by induction every reachable belief ``b = b0 T_w`` (a combination of B's rows) has
``b U = P(Q|ε) M_w`` (the PSR's unnormalised state) and ``b T_ao 1 = (b U) m_ao``.
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

from psrverify.linalg import ExactMatrix, IntegerMatrix
from psrverify.pomdp import POMDP
from psrverify.psr.certify.integer_forms import Outcomes, belief_blocks, integer_steps, letter_images, outcomes
from psrverify.psr.model import LinearPSR

__all__ = ["proves_psr"]


def proves_psr(
    model: POMDP, psr: LinearPSR, rows: IntegerMatrix, progress: Callable[[int, int], None] | None = None
) -> bool:
    """Whether the identities hold exactly, for the certified belief basis ``rows`` of
    ``model`` (same names as ``psr``, rank > 0); ``progress(letters checked, letters)``."""
    start, start_den = ExactMatrix.numer_denom_of([model.start], model.n_states)
    # b0 lies in the span: B's first row is a positive multiple of it.
    first = ExactMatrix(rows).submatrix([0])
    pivot = next(j for j, x in enumerate(ExactMatrix(start).flat()) if x != 0)
    if first * start[0, pivot] != start * first[0, pivot]:
        return False
    tests = outcomes(model, psr.core_tests)
    initial, initial_den = ExactMatrix.numer_denom_of([psr.initial], psr.rank)
    if start * tests.scaled * initial_den != initial * (start_den * tests.common):
        return False  # b0 U = P(Q|ε), with U = scaled / common
    if sum((x * y for x, y in zip(psr.initial, psr.m_test(()))), Fraction(0)) != 1:
        return False
    return _letters_agree(model, psr, tests, progress)


def _letters_agree(
    model: POMDP, psr: LinearPSR, tests: Outcomes, progress: Callable[[int, int], None] | None
) -> bool:
    """``B T_ao [U | 1] = (B U) [M_ao | m_ao]`` for every letter, in integers."""
    # B's rows in blocks (the core beliefs, the rest): each block's products are shared with build_psr.
    blocks = belief_blocks(model)
    # B U' beside a zero column: times the step [[M, m], [0, 0]] it is (B U') [M | m].
    projected = [ExactMatrix.hstack([block * tests.scaled, ExactMatrix.from_entries(block.nrows(), 1).rep]).rep for block in blocks]
    images = [letter_images(model, block, psr.core_tests) for block in blocks]  # B S_ao [U' | L 1]
    letters = len(model.pairs)
    for letter, ((numerators, den), (_, step_den)) in enumerate(zip(psr.integer_letters, integer_steps(model))):
        # B T_ao [U' | L 1] = (B U') [M_ao | m_ao], with T_ao = S_ao / s_ao and [M | m] = N / den.
        if ExactMatrix(numerators).is_zero():  # an impossible letter: both sides must vanish (no product)
            if not all(ExactMatrix(block_images[letter]).is_zero() for block_images in images):
                return False
        else:
            for block_images, block_projected in zip(images, projected):
                if block_images[letter] * den != block_projected * numerators * step_den:
                    return False
        if progress is not None:
            progress(letter + 1, letters)
    return True
