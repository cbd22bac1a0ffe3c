"""The modular search and the exact certificate of :func:`psrverify.psr.equivalence.equivalent`.

1. ``V`` is spanned breadth first modulo a small prime (:func:`search_mod_p`): only
   words whose vectors extend the basis are extended, every candidate's difference
   ``f_A(w) - f_B(w)`` is read modulo p on the way.
2. If no candidate differs modulo p, the basis vectors are recomputed exactly (flint)
   and certified with integer arithmetic only (:func:`certify`): full row rank ``k``;
   an exact kernel ``K`` of rank ``N - k`` with ``R K = 0``; ``R S_l K = 0`` for every
   letter (closure); and ``R [η_A; -η_B] = 0`` (orthogonality).  ``K`` is solved from
   the k x k minor on the modular pivots (p-adic lifting), with an identity block
   elsewhere.  The seed ``x_ε`` is a basis row, so every ``x_w`` lies in ``V`` and
   every difference is 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from math import gcd, lcm

import numpy as np

from psrverify.linalg import (
    PRIME,
    EchelonMod,
    ExactMatrix,
    IntegerMatrix,
    Rational,
    RationalMatrix,
)
from psrverify.pomdp import Encoded
from psrverify.psr.automaton import LinearAutomaton

__all__ = ["Search", "search_mod_p", "exact_rows", "certify", "hstack_integer"]


def _residues(matrix: RationalMatrix | tuple[IntegerMatrix, int], p: int) -> np.ndarray | None:
    """Residues of an exact rational matrix (or numerators and denominator) modulo p,
    or None if p divides its denominator."""
    numerators, denominator = matrix if isinstance(matrix, tuple) else ExactMatrix(matrix).numer_denom()
    if denominator % p == 0:
        return None
    return ExactMatrix(numerators).residues(p) * pow(denominator, -1, p) % p


def _matmul_mod(rows: np.ndarray, matrix: np.ndarray, p: int) -> np.ndarray:
    """``rows @ matrix`` modulo p < 2**26 in int64, summing at most 2048 products at a time."""
    out = np.zeros((rows.shape[0], matrix.shape[1]), dtype=np.int64)
    for start in range(0, matrix.shape[0], 2048):
        out = (out + rows[:, start : start + 2048] @ matrix[start : start + 2048]) % p
    return out


@dataclass
class Search:
    words: list[Encoded]
    rounds: int
    differing: Encoded | None
    #: Columns where the basis is in echelon form modulo p (its k x k minor there is nonzero).
    pivots: list[int] = field(default_factory=list)


def search_mod_p(
    a: LinearAutomaton,
    b: LinearAutomaton,
    pairs: Sequence[tuple[int, int]],
    letter_b: Sequence[int],
    p: int,
    progress: Callable[[int, int], None] | None = None,
) -> Search | None:
    """Breadth-first span of the difference automaton modulo p (None: p divides a denominator);
    ``progress(dimension so far, n_A + n_B)`` after each round."""
    parts = []
    for side, letters in ((a, range(len(pairs))), (b, letter_b)):
        initial = _residues(side.initial, p)
        final = _residues(side.final, p)
        steps = [_residues(side.integer_steps[i], p) for i in letters]
        present = [step for step in steps if step is not None]
        if initial is None or final is None or len(present) != len(steps):
            return None
        parts.append((initial, final, present))
    (x_a, eta_a, steps_a), (x_b, eta_b, steps_b) = parts
    n_a = a.dimension
    eta = np.concatenate([eta_a[:, 0], (-eta_b[:, 0]) % p])
    basis = EchelonMod(n_a + b.dimension, p)
    search = Search(words=[], rounds=0, differing=None)
    block = np.hstack([x_a, x_b])
    labels: list[Encoded] = [()]
    while block.shape[0]:
        search.rounds += 1
        values = _matmul_mod(block, eta[:, None], p)[:, 0]
        nonzero = np.flatnonzero(values)
        if nonzero.size:
            search.differing = labels[int(nonzero[0])]
            return search
        new = basis.absorb(block)
        search.words.extend(labels[j] for j in new)
        search.pivots = list(basis.pivots)
        if progress is not None:
            progress(basis.size, basis.rows.shape[1])
        if not new or basis.size == basis.rows.shape[1]:
            break  # closed, or full (then orthogonality of the basis covers every extension)
        rows = block[new]
        left, right = rows[:, :n_a], rows[:, n_a:]
        block = np.stack(
            [
                np.hstack([_matmul_mod(left, sa, p), _matmul_mod(right, sb, p)])
                for sa, sb in zip(steps_a, steps_b)
            ],
            axis=1,
        ).reshape(-1, n_a + b.dimension)
        labels = [labels[j] + (pair,) for j in new for pair in pairs]
    return search


# ---------------------------------------------------------- exact certificate
def exact_rows(side: LinearAutomaton, words: Sequence[Encoded], letters: Sequence[int]) -> list[RationalMatrix]:
    """Each word's forward vector ``x S_w`` exactly (``letters`` maps A's letter index to
    this side's), sharing the products along common prefixes."""
    width = len(side.observations)
    known: dict[Encoded, RationalMatrix] = {(): side.initial}
    out = []
    for word in words:
        k = len(word)
        while word[:k] not in known:
            k -= 1
        vector = known[word[:k]]
        for j in range(k, len(word)):
            a, o = word[j]
            vector = vector * side.steps[letters[a * width + o]]
            known[word[: j + 1]] = vector
        out.append(vector)
    return out


def _kernel(basis: IntegerMatrix, pivots: Sequence[int]) -> IntegerMatrix | None:
    """Integer columns spanning the right kernel of ``basis`` (k x n, full row rank), from
    its k x k minor on ``pivots``: column c (not a pivot) is ``e_c - R_J^{-1} R_c``,
    solved by p-adic lifting, cleared to a primitive integer column.

    Much faster than a fraction-free nullspace on these wide matrices (11.8 s -> well
    under a second on an open 10x10 maze) and with small entries.  None if the
    minor is singular (the caller then tries another prime).
    """
    k, n = basis.nrows(), basis.ncols()
    if len(pivots) != k:
        return None
    others = [c for c in range(n) if c not in set(pivots)]
    square = ExactMatrix(ExactMatrix(basis).submatrix(range(k), pivots)).to_rational()
    rest = ExactMatrix(ExactMatrix(basis).submatrix(range(k), others)).to_rational()
    try:
        solved = ExactMatrix(square).solve(ExactMatrix(rest)).to_list()  # k x (n - k)
    except ZeroDivisionError:
        return None
    columns = [_kernel_column(solved, j, c, pivots, n) for j, c in enumerate(others)]
    return ExactMatrix.from_rows(columns, n).rep.transpose()


def _kernel_column(solved: Sequence[Sequence[Rational]], j: int, c: int, pivots: Sequence[int], n: int) -> list[int]:
    """The kernel column ``e_c - R_J^{-1} R_c`` (``solved[., j]`` is ``R_J^{-1} R_c``) over
    ``n`` rows, cleared to a primitive integer column."""
    values = [-row[j] for row in solved]
    den = lcm(*(int(v.q) for v in values))
    column = [0] * n
    for i, v in zip(pivots, values):
        column[i] = int(v.p) * (den // int(v.q))
    column[c] = den
    g = gcd(*column)
    return [x // g for x in column]


def certify(
    a: LinearAutomaton,
    b: LinearAutomaton,
    words: Sequence[Encoded],
    pivots: Sequence[int],
    letter_b: Sequence[int],
) -> bool:
    """Exact proof that ``span`` of the words' vectors is closed and orthogonal to the finals."""
    n_a, n_b = a.dimension, b.dimension
    n = n_a + n_b
    identity = list(range(len(a.integer_steps)))
    if not words:
        return ExactMatrix(a.initial).is_zero() and ExactMatrix(b.initial).is_zero()
    rows_a = exact_rows(a, words, identity)
    rows_b = exact_rows(b, words, letter_b)
    # One common positive scale per row keeps [x_A, x_B] a vector of the difference automaton.
    basis = ExactMatrix.vstack([ExactMatrix.hstack([ra, rb]).numer_denom()[0] for ra, rb in zip(rows_a, rows_b)], n).rep
    k = basis.nrows()
    if ExactMatrix(basis).rank(modulo=PRIME) != k:
        return False
    left = ExactMatrix(basis).submatrix(range(k), range(n_a))
    right = ExactMatrix(basis).submatrix(range(k), range(n_a, n))
    eta_a, den_a = ExactMatrix(a.final).numer_denom()
    eta_b, den_b = ExactMatrix(b.final).numer_denom()
    if not ExactMatrix(left * eta_a * den_b - right * eta_b * den_a).is_zero():
        return False
    if k == n:
        return True
    if all(j < n_a for j in pivots):
        return _certify_graph(a, b, left, right, pivots, letter_b)
    return _certify_kernel(a, b, basis, left, right, pivots, letter_b)


def _certify_kernel(
    a: LinearAutomaton,
    b: LinearAutomaton,
    basis: IntegerMatrix,
    left: IntegerMatrix,
    right: IntegerMatrix,
    pivots: Sequence[int],
    letter_b: Sequence[int],
) -> bool:
    """The closure certificate with a general kernel: ``R S_l K = 0`` for every letter."""
    n_a, n = left.ncols(), basis.ncols()
    kernel = _kernel(basis, pivots)
    # Its identity block on the non-pivot columns gives it rank n - k; with R K = 0
    # and rank R = k it spans exactly the annihilator of the span.
    if kernel is None or not ExactMatrix(basis * kernel).is_zero():
        return False
    kernel_a = ExactMatrix(kernel).submatrix(range(n_a))
    kernel_b = ExactMatrix(kernel).submatrix(range(n_a, n))
    for i, j in enumerate(letter_b):
        step_a, d_a = a.integer_steps[i]
        step_b, d_b = b.integer_steps[j]
        if not ExactMatrix((left * step_a * kernel_a) * d_b + (right * step_b * kernel_b) * d_a).is_zero():
            return False
    return True


def _certify_graph(
    a: LinearAutomaton,
    b: LinearAutomaton,
    left: IntegerMatrix,
    right: IntegerMatrix,
    pivots: Sequence[int],
    letter_b: Sequence[int],
) -> bool:
    """The closure certificate when the pivots all lie in A's columns (the span is the graph
    of a linear map from A's forward space to B's, as for a POMDP and its PSR).

    The kernel is then ``[[K_1, K_2], [0, L I]]`` (rows A, B; columns: A's non-pivots,
    all of B), so ``R S_l K = 0`` needs no product with B's identity block:
    ``R_A S^A_l K_1 = 0`` and ``d^B R_A S^A_l K_2 + d^A L R_B S^B_l = 0``.  Its rank is
    ``n - k`` by its diagonal blocks; ``R K = 0`` is checked exactly.
    """
    k, n_a, n_b = left.nrows(), left.ncols(), right.ncols()
    others = [c for c in range(n_a) if c not in set(pivots)]
    square = ExactMatrix(ExactMatrix(left).submatrix(range(k), pivots)).to_rational()
    rest = ExactMatrix(ExactMatrix.hstack([ExactMatrix(left).submatrix(range(k), others), right]).rep).to_rational()
    try:
        solved = ExactMatrix(square).solve(ExactMatrix(rest)).to_list()  # X = R_J^{-1} [R_others | R_B]
    except ZeroDivisionError:
        return False
    k1_columns = [_kernel_column(solved, j, c, pivots, n_a) for j, c in enumerate(others)]
    common = lcm(*(int(solved[i][j].q) for i in range(k) for j in range(len(others), len(others) + n_b)))
    k2 = [[0] * n_b for _ in range(n_a)]
    for i, row in zip(pivots, solved):
        k2[i] = [-int(v.p) * (common // int(v.q)) for v in row[len(others) :]]
    k1 = ExactMatrix.from_rows(k1_columns, n_a).rep.transpose() if others else None
    k2_matrix = ExactMatrix.from_rows(k2, n_b).rep
    if k1 is not None and not ExactMatrix(left * k1).is_zero():
        return False
    if not ExactMatrix(left * k2_matrix + right * common).is_zero():
        return False
    if not others and ExactMatrix(left).rank(modulo=PRIME) == k:
        # R_A is square and invertible (the span is the graph of Phi = -K_2 / L on all of
        # A's space): R_A (d^B S^A K_2 - d^A K_2 S^B) = 0 iff d^B S^A K_2 = d^A K_2 S^B,
        # which multiplies B's steps by K_2's small entries instead of R_B's.
        for i, j in enumerate(letter_b):
            step_a, d_a = a.integer_steps[i]
            step_b, d_b = b.integer_steps[j]
            if (step_a * k2_matrix) * d_b != (k2_matrix * step_b) * d_a:
                return False
        return True
    for i, j in enumerate(letter_b):
        step_a, d_a = a.integer_steps[i]
        step_b, d_b = b.integer_steps[j]
        moved = left * step_a
        if k1 is not None and not ExactMatrix(moved * k1).is_zero():
            return False
        if not ExactMatrix((moved * k2_matrix) * d_b + (right * step_b) * (d_a * common)).is_zero():
            return False
    return True

