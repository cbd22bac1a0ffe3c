"""Exact equivalence of two models as linear (weighted) automata over the letters (a, o).

A POMDP is the automaton ``f(w) = b0 M_{w1} ... M_{wk} 1`` with its exact step
matrices ``M_ao[s][s'] = P(s', o | s, a)`` (``OO:`` overrides included); ``f(w)``
is P(w), the probability of seeing the observations of ``w`` when taking its
actions.  A linear PSR computes ``P(w) = P(Q|ε) M_{w1} ... M_{w(k-1)} m_{wk}``
(Eq. 2 from the empty history; Eq. 1 updates telescope to the same value), which
is the automaton of dimension |Q| + 1 with initial row ``[P(Q|ε), P(Q|ε)·m_ε]``,
steps ``[[M_ao, m_ao], [0, 0]]`` and final vector ``e_{|Q|+1}``: the extra
coordinate carries ``p · m_ao`` of the last step, so every parameter the PSR
predicts with is part of the proof (and ``f(ε) = P(Q|ε)·m_ε``, the PSR's
P(ε | ε)).

Two automata A, B agree on every word of every length iff the forward space of
their difference automaton, ``V = span{[x_A S^A_w, x_B S^B_w]}`` (dimension at most
``n_A + n_B``), is orthogonal to ``[η_A, -η_B]`` (Schützenberger 1961; Tzeng 1992,
SIAM J. Comput. 21(2), polynomial-time equivalence of probabilistic automata).

How it is computed, and why it is exact (the technique of complete discovery,
:mod:`psrverify.psr.closure`):

1. ``V`` is spanned breadth first modulo a small prime: only words whose vectors
   extend the basis are extended, every candidate's difference ``f_A(w) - f_B(w)``
   is read modulo p on the way.
2. If some candidate differs modulo p, it differs exactly (a nonzero residue is a
   nonzero number); the first such word of the round is recomputed exactly and
   returned with both exact probabilities.  Its length is the shortest modulo p:
   a shorter word could be missed only if p divided its exact difference.
3. Otherwise the basis vectors are recomputed exactly (flint) and certified with
   integer arithmetic only: full row rank ``k``; an exact kernel ``K`` of rank
   ``N - k`` with ``R K = 0``; ``R S_l K = 0`` for every letter (closure); and
   ``R [η_A; -η_B] = 0`` (orthogonality).  ``K`` is solved from the k x k minor on the
   modular pivots (p-adic lifting), with an identity block elsewhere.  The seed ``x_ε`` is a basis row, so every
   ``x_w`` lies in ``V`` and every difference is 0.  A failed certificate (an unlucky
   prime) repeats the search with the next prime.

For a POMDP and a PSR of it there is a shortcut with no search
(:func:`psr_matches_pomdp`): complete discovery has already certified a basis B of
the reachable beliefs' span, closed under every step; with U the outcome vectors of
the PSR's core tests, ``b0 U = P(Q|ε)``, ``P(Q|ε)·m_ε = 1`` and
``B M_ao [U | 1] = (B U) [M_ao | m_ao]`` for every letter (exact integer
identities) prove the two equal on every word, by induction on its length.  The
identities are sufficient, not necessary; when they fail, :func:`equivalent` decides.

>>> from fractions import Fraction as F
>>> from psrverify.pomdp import from_arrays
>>> coin = from_arrays("coin", [[[1]]], [[[F(1, 2), F(1, 2)]]], [1])
>>> split = from_arrays("split", [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]],
...                     [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]], [F(1, 3), F(2, 3)])
>>> result = equivalent(coin, split)
>>> result.equivalent, result.proof, result.dimension, result.letters
(True, True, 2, 2)
>>> biased = from_arrays("biased", [[[1]]], [[[F(1, 3), F(2, 3)]]], [1])
>>> equivalent(coin, biased).counterexample
Counterexample(history=(), test=((0, 0),), p_a=Fraction(1, 2), p_b=Fraction(1, 3))
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial
from fractions import Fraction
from math import gcd, lcm
from typing import NamedTuple

import numpy as np

from psrverify.errors import DiscoveryError, InvalidArgument, LimitExceeded, PsrVerifyError
from psrverify.linalg import (
    PRIME,
    SMALL_PRIMES,
    EchelonMod,
    ExactMatrix,
    IntegerMatrix,
    Rational,
    RationalMatrix,
    fraction_of,
)
from psrverify.notation import format_pairs, format_paper, is_paper_label
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.model import LinearPSR

__all__ = [
    "MAX_DIMENSION",
    "LinearAutomaton",
    "Counterexample",
    "Equivalence",
    "automaton_of",
    "equivalent",
    "psr_matches_pomdp",
    "describe_steps",
]

#: Largest n_A + n_B: :class:`~psrverify.linalg.EchelonMod` sums at most 2048 int64 products.
MAX_DIMENSION = 2048


@dataclass(frozen=True, eq=False)
class LinearAutomaton:
    """``f(w) = initial · steps[w1] ... steps[wk] · final``; letter ``a·|O| + o`` is (a, o).

    ``initial`` is 1 x n, ``final`` n x 1, exact; each step is kept as
    ``integer_steps[l] = (numerators, denominator)`` (``steps[l]`` is their exact
    quotient, formed when first used).
    """

    name: str
    kind: str
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    initial: RationalMatrix
    integer_steps: tuple[tuple[IntegerMatrix, int], ...]
    final: RationalMatrix

    @property
    def dimension(self) -> int:
        return self.initial.ncols()

    @cached_property
    def steps(self) -> tuple[RationalMatrix, ...]:
        """Each step as an exact rational matrix."""
        return tuple(ExactMatrix(numerators).divided(den) for numerators, den in self.integer_steps)

    def letter(self, action: int, observation: int) -> int:
        return action * len(self.observations) + observation

    def value(self, word: Encoded) -> Fraction:
        """f(word), exactly."""
        vector = self.initial
        for a, o in word:
            vector = vector * self.steps[self.letter(a, o)]
        return fraction_of(ExactMatrix(vector * self.final).to_list()[0][0])


_AUTOMATA: weakref.WeakKeyDictionary[object, LinearAutomaton] = weakref.WeakKeyDictionary()


def automaton_of(model: POMDP | LinearPSR) -> LinearAutomaton:
    """The model as a linear automaton (module docstring); built once per model object."""
    from psrverify.psr.certified import integer_steps

    if not isinstance(model, (POMDP, LinearPSR)):
        raise InvalidArgument(f"cannot compare a {type(model).__name__}: expected a POMDP or a LinearPSR")
    cached = _AUTOMATA.get(model)
    if cached is not None:
        return cached
    if isinstance(model, POMDP):
        n = model.n_states
        built = LinearAutomaton(
            name=model.name,
            kind="POMDP",
            actions=model.actions,
            observations=model.observations,
            initial=ExactMatrix.from_fractions([model.start]).rep,
            integer_steps=integer_steps(model),
            final=ExactMatrix.from_fractions([[1]] * n).rep,
        )
    else:
        r = model.rank
        m_empty = model.m_test(())
        start = sum((x * y for x, y in zip(model.initial, m_empty)), Fraction(0))
        built = LinearAutomaton(
            name=model.name,
            kind="PSR",
            actions=model.actions,
            observations=model.observations,
            initial=ExactMatrix.from_fractions([list(model.initial) + [start]]).rep,
            # [[M_ao, m_ao], [0, 0]] from the PSR's integer form (equal to its Fractions).
            integer_steps=model.integer_letters,
            final=ExactMatrix.from_fractions([[0]] * r + [[1]]).rep,
        )
    _AUTOMATA[model] = built
    return built


class Counterexample(NamedTuple):
    """A distinguishing pair: P(test | history) is ``p_a`` in A and ``p_b`` in B (exact).

    ``history`` is the longest proper prefix of the shortest distinguishing word
    whose probability is the same nonzero number in both models (the empty
    history if there is none), ``test`` the rest of the word; steps are indices
    of model A.
    """

    history: Encoded
    test: Encoded
    p_a: Fraction
    p_b: Fraction


@dataclass(frozen=True)
class Equivalence:
    """The verdict of :func:`equivalent`, with what it rests on.

    ``dimension`` is the dimension of the forward space of the difference
    automaton (at most ``n_A + n_B``), ``letters`` the number of (a, o) letters,
    ``rounds`` the breadth-first rounds, ``prime`` the prime that chose the basis.
    ``proof`` is always True: both verdicts are exact (module docstring).
    """

    equivalent: bool
    proof: bool
    dimension: int
    letters: int
    counterexample: Counterexample | None
    rounds: int
    prime: int
    names: tuple[str, str] = ("A", "B")
    #: ``"forward_space"`` (the search of :func:`equivalent`) or ``"belief_basis"``
    #: (:func:`psr_matches_pomdp`: no search, complete discovery's certified basis;
    #: ``prime`` is then 0 and ``rounds`` the discovery's).
    method: str = "forward_space"

    def figures(self) -> dict[str, object]:
        out: dict[str, object] = {
            "proof": self.proof,
            "equivalent": self.equivalent,
            "dimension": self.dimension,
            "letters": self.letters,
            "rounds": self.rounds,
            "method": self.method,
        }
        if self.counterexample is not None:
            out["counterexample_length"] = len(self.counterexample.history) + len(self.counterexample.test)
        return out


def describe_steps(steps: Encoded, actions: Sequence[str], observations: Sequence[str]) -> str:
    """Steps in the paper's notation where the names allow, else ``a:o`` pairs."""
    named = tuple((actions[a], observations[o]) for a, o in steps)
    paper = all(a.isalpha() for a in actions) and all(is_paper_label(o) for o in observations)
    return format_paper(named) if paper else format_pairs(named)


# ----------------------------------------------------------------- alphabets
def _differences(what: str, a: Sequence[str], b: Sequence[str]) -> str:
    only_a = [x for x in a if x not in b]
    only_b = [x for x in b if x not in a]
    parts = []
    if only_a:
        parts.append(f"only in A: {', '.join(only_a[:8])}{' ...' if len(only_a) > 8 else ''}")
    if only_b:
        parts.append(f"only in B: {', '.join(only_b[:8])}{' ...' if len(only_b) > 8 else ''}")
    if not parts and len(a) != len(b):
        parts.append(f"A has {len(a)}, B has {len(b)} (a name is repeated)")
    return f"the {what} differ ({'; '.join(parts)})"


def _letter_map(a: LinearAutomaton, b: LinearAutomaton) -> list[int]:
    """For each letter of A, the same (action, observation) names' letter of B."""
    problems = []
    if sorted(a.actions) != sorted(b.actions):
        problems.append(_differences("actions", a.actions, b.actions))
    if sorted(a.observations) != sorted(b.observations):
        problems.append(_differences("observations", a.observations, b.observations))
    if problems:
        raise PsrVerifyError(
            f"cannot compare {a.kind} {a.name!r} with {b.kind} {b.name!r}: " + "; ".join(problems)
            + " — two models are compared on the same (action, observation) names"
        )
    actions = {name: i for i, name in enumerate(b.actions)}
    observations = {name: i for i, name in enumerate(b.observations)}
    return [
        b.letter(actions[x], observations[y]) for x in a.actions for y in a.observations
    ]


# ------------------------------------------------------------ modular search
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
class _Search:
    words: list[Encoded]
    rounds: int
    differing: Encoded | None
    #: Columns where the basis is in echelon form modulo p (its k x k minor there is nonzero).
    pivots: list[int] = field(default_factory=list)


def _search_mod_p(
    a: LinearAutomaton,
    b: LinearAutomaton,
    pairs: Sequence[tuple[int, int]],
    letter_b: Sequence[int],
    p: int,
    progress: Callable[[int, int], None] | None = None,
) -> _Search | None:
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
    search = _Search(words=[], rounds=0, differing=None)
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
def _exact_rows(side: LinearAutomaton, words: Sequence[Encoded], letters: Sequence[int]) -> list[RationalMatrix]:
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


def _certify(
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
    rows_a = _exact_rows(a, words, identity)
    rows_b = _exact_rows(b, words, letter_b)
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


def _counterexample(
    a: LinearAutomaton, b: LinearAutomaton, word: Encoded, letter_b: Sequence[int]
) -> Counterexample | None:
    """The exact pair for a word that differs modulo p (None if it does not differ exactly)."""
    identity = list(range(len(a.integer_steps)))
    prefixes = [word[:k] for k in range(len(word) + 1)]
    rows_a = _exact_rows(a, prefixes, identity)
    rows_b = _exact_rows(b, prefixes, letter_b)
    values_a = [fraction_of(ExactMatrix(r * a.final).to_list()[0][0]) for r in rows_a]
    values_b = [fraction_of(ExactMatrix(r * b.final).to_list()[0][0]) for r in rows_b]
    if values_a[-1] == values_b[-1]:
        return None
    for k in range(len(word) - 1, -1, -1):
        if values_a[k] == values_b[k] != 0:
            return Counterexample(word[:k], word[k:], values_a[-1] / values_a[k], values_b[-1] / values_b[k])
    return Counterexample((), word, values_a[-1], values_b[-1])


def equivalent(
    a: POMDP | LinearPSR, b: POMDP | LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> Equivalence:
    """Whether ``a`` and ``b`` give every (action, observation) sequence the same probability.

    Either side may be a POMDP or a linear PSR; both must have the same action and
    observation names (matched by name).  Exact in both outcomes (module docstring).
    ``progress(dimension spanned, n_A + n_B)`` is called after each breadth-first round.
    """
    auto_a, auto_b = automaton_of(a), automaton_of(b)
    letter_b = _letter_map(auto_a, auto_b)
    if auto_a.dimension + auto_b.dimension > MAX_DIMENSION:
        raise LimitExceeded(
            f"comparing {auto_a.name!r} ({auto_a.dimension}) with {auto_b.name!r} ({auto_b.dimension}) needs a "
            f"difference automaton of dimension {auto_a.dimension + auto_b.dimension}; the modular search "
            f"handles at most {MAX_DIMENSION}"
        )
    pairs = [(x, y) for x in range(len(auto_a.actions)) for y in range(len(auto_a.observations))]
    for p in SMALL_PRIMES:
        search = _search_mod_p(auto_a, auto_b, pairs, letter_b, p, progress)
        if search is None:
            continue
        verdict = partial(
            Equivalence,
            proof=True,
            dimension=len(search.words),
            letters=len(pairs),
            rounds=search.rounds,
            prime=p,
            names=(auto_a.name, auto_b.name),
        )
        if search.differing is not None:
            found = _counterexample(auto_a, auto_b, search.differing, letter_b)
            if found is None:
                continue  # p divides the exact difference: try another prime
            return verdict(equivalent=False, counterexample=found)
        if _certify(auto_a, auto_b, search.words, search.pivots, letter_b):
            return verdict(equivalent=True, counterexample=None)
    raise DiscoveryError(
        f"could not decide the equivalence of {auto_a.name!r} and {auto_b.name!r} with any of the primes "
        f"{', '.join(map(str, SMALL_PRIMES))} (each divides a denominator or failed its certificate)"
    )



# ------------------------------------------------- the proof from the belief basis
def psr_matches_pomdp(
    model: POMDP, psr: LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> Equivalence | None:
    """A proof, with no search, that ``psr`` gives every sequence the probability ``model``
    gives it, from the belief basis B that complete discovery certified
    (:mod:`psrverify.psr.closure`: its row space holds b0 and is closed under every step).

    With U the outcome vectors of the PSR's core tests, it checks exactly, in integers:
    ``b0 U = P(Q|ε)``, ``P(Q|ε) · m_ε = 1`` and, for every letter,
    ``B M_ao [U | 1] = (B U) [M_ao | m_ao]``.  Then by induction every reachable
    belief ``b = b0 M_w`` (a combination of B's rows) has ``b U = P(Q|ε) M_w`` (the PSR's
    unnormalised state) and ``b M_ao 1 = (b U) m_ao``: P(w) agrees for every word.

    The identities are sufficient, not necessary (a PSR with other internal
    coordinates can be equivalent too): None means "not proven this way", and the
    caller decides with :func:`equivalent`, which also finds a counterexample.
    ``progress(letters checked, letters)`` is called as the letters are checked.
    """
    from psrverify.psr.certified import belief_blocks, integer_steps, letter_images, outcomes
    from psrverify.psr.closure import exact_basis

    if psr.actions != model.actions or psr.observations != model.observations or psr.rank == 0:
        return None
    basis = exact_basis(model)
    rows = basis.belief_basis
    if rows is None or rows.nrows() == 0:
        return None
    r = psr.rank
    start, start_den = ExactMatrix.numer_denom_of([model.start], model.n_states)
    # b0 lies in the span: B's first row is a positive multiple of it.
    first = ExactMatrix(rows).submatrix([0])
    pivot = next(j for j, x in enumerate(ExactMatrix(start).flat()) if x != 0)
    if first * start[0, pivot] != start * first[0, pivot]:
        return None
    tests = outcomes(model, psr.core_tests)
    initial, initial_den = ExactMatrix.numer_denom_of([psr.initial], r)
    if start * tests.scaled * initial_den != initial * (start_den * tests.common):
        return None  # b0 U = P(Q|ε), with U = scaled / common
    if sum((x * y for x, y in zip(psr.initial, psr.m_test(()))), Fraction(0)) != 1:
        return None
    # B's rows in blocks (the core beliefs, the rest): each block's products are shared with build_psr.
    blocks = belief_blocks(model)
    # B U' beside a zero column: times the step [[M, m], [0, 0]] it is (B U') [M | m].
    projected = [ExactMatrix.hstack([block * tests.scaled, ExactMatrix.from_entries(block.nrows(), 1).rep]).rep for block in blocks]
    images = [letter_images(model, block, psr.core_tests) for block in blocks]  # B S_ao [U' | L 1]
    letters = len(model.pairs)
    for letter, ((numerators, den), (_, step_den)) in enumerate(zip(psr.integer_letters, integer_steps(model))):
        # B M_ao [U' | L 1] = (B U') [M_ao | m_ao], with M_ao = S_ao / s_ao and [M | m] = N / den.
        if ExactMatrix(numerators).is_zero():  # an impossible letter: both sides must vanish (no product)
            if not all(ExactMatrix(block_images[letter]).is_zero() for block_images in images):
                return None
        else:
            for block_images, block_projected in zip(images, projected):
                if block_images[letter] * den != block_projected * numerators * step_den:
                    return None
        if progress is not None:
            progress(letter + 1, letters)
    return Equivalence(
        equivalent=True,
        proof=True,
        dimension=rows.nrows(),
        letters=len(model.pairs),
        counterexample=None,
        rounds=basis.discovery.rounds,
        prime=0,
        names=(model.name, psr.name),
        method="belief_basis",
    )
