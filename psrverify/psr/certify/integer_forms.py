"""What complete discovery certified, reused: exact step matrices, outcome vectors of
tests, and the images ``R S_ao [U' | L 1]`` of chosen belief rows under every step.

Building the PSR (:func:`psrverify.psr.build.build_psr`) and proving it equal to its
POMDP (:func:`psrverify.psr.equivalence.psr_matches_pomdp`) both need, for every letter
(a, o), the product of belief rows, the step ``S_ao`` (integer numerators over
``s_ao``) and the core tests' outcome vectors ``U' = L U_Q`` beside ``L 1``.  They are
exact integer products of the model's own numbers, computed once per model and
tests (kept while the model lives) and never a rational until one is needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import lcm
from weakref import WeakKeyDictionary

from psrverify import limits
from psrverify.errors import InvalidArgument
from psrverify.linalg import (
    ExactMatrix,
    IntegerMatrix,
)
from psrverify.pomdp import POMDP, Encoded

__all__ = ["Outcomes", "integer_steps", "outcomes", "letter_images", "belief_blocks", "reduced_blocks", "clear_cache"]


_STEPS: WeakKeyDictionary[POMDP, tuple[tuple[IntegerMatrix, int], ...]] = WeakKeyDictionary()
_OUTCOMES: WeakKeyDictionary[POMDP, dict[tuple[Encoded, ...], Outcomes]] = WeakKeyDictionary()
_IMAGES: WeakKeyDictionary[POMDP, list[tuple[tuple[Encoded, ...], IntegerMatrix, list[IntegerMatrix]]]] = WeakKeyDictionary()


def clear_cache() -> None:
    """Forget every cached product (benchmarks time from scratch)."""
    _STEPS.clear()
    _OUTCOMES.clear()
    _IMAGES.clear()
    _BLOCKS.clear()
    _STEPPED.clear()


def integer_steps(model: POMDP) -> tuple[tuple[IntegerMatrix, int], ...]:
    """``(S_ao, s_ao)`` for every letter in ``model.pairs`` order: ``T_ao = S_ao / s_ao``."""
    found = _STEPS.get(model)
    if found is None:
        n = model.n_states
        # The exact phases after discovery (building the PSR, the proof, the exhaustive
        # table, the forward-space search) multiply dense per-letter steps: a model that
        # loads sparsely under --max-entries is still refused here, before they are formed.
        size = len(model.pairs) * n * n
        limits.require(
            "max_entries", size, f"the dense exact step matrices of task {model.name!r} ({size} entries, one |S| x |S| per letter)"
        )
        found = _STEPS[model] = tuple(
            (ExactMatrix.from_entries(n, n, entries).rep, den)
            for entries, den in (model.integer_step_entries(a, o) for a, o in model.pairs)
        )
    return found


@dataclass(frozen=True, eq=False)
class Outcomes:
    """The outcome vectors of ``tests`` over one denominator: ``u_t = scaled[:, j] / common``,
    and ``extended = [scaled | common 1]`` (n x (r + 1))."""

    tests: tuple[Encoded, ...]
    scaled: IntegerMatrix
    common: int
    extended: IntegerMatrix


def outcomes(model: POMDP, tests: Sequence[Encoded]) -> Outcomes:
    """``u_t = T_{t1} ... T_{tk} 1`` of every test exactly, sharing common suffixes."""
    key = tuple(tests)
    per_model = _OUTCOMES.setdefault(model, {})
    found = per_model.get(key)
    if found is not None:
        return found
    n = model.n_states
    steps = integer_steps(model)
    index = {pair: i for i, pair in enumerate(model.pairs)}
    known: dict[Encoded, tuple[IntegerMatrix, int]] = {(): (ExactMatrix.from_rows([[1]] * n).rep, 1)}

    def column(test: Encoded) -> tuple[IntegerMatrix, int]:
        if test not in known:
            rest, den = column(test[1:])
            step, step_den = steps[index[test[0]]]
            known[test] = (step * rest, den * step_den)
        return known[test]

    columns = [column(t) for t in key]
    common = lcm(*(den for _, den in columns)) if columns else 1
    rows = [[int(x) * (common // den) for x in ExactMatrix(vector).flat()] for vector, den in columns]
    scaled = ExactMatrix.from_rows(rows, n).rep.transpose() if rows else ExactMatrix.from_rows([[]] * n, 0).rep
    extended = ExactMatrix.hstack([scaled, ExactMatrix.from_rows([[common]] * n).rep]).rep if rows else ExactMatrix.from_rows([[common]] * n).rep
    found = per_model[key] = Outcomes(tests=key, scaled=scaled, common=common, extended=extended)
    return found


_STEPPED: WeakKeyDictionary[POMDP, dict[tuple[Encoded, ...], list[IntegerMatrix]]] = WeakKeyDictionary()


def _stepped(model: POMDP, tests: tuple[Encoded, ...]) -> list[IntegerMatrix]:
    """``S_ao [U' | L 1]`` for every letter (n x (r + 1)), shared by every block of rows."""
    per_model = _STEPPED.setdefault(model, {})
    found = per_model.get(tests)
    if found is None:
        extended = outcomes(model, tests).extended
        found = per_model[tests] = [step * extended for step, _ in integer_steps(model)]
    return found


def letter_images(model: POMDP, rows: IntegerMatrix, tests: Sequence[Encoded]) -> list[IntegerMatrix]:
    """``rows · S_ao · [U' | L 1]`` for every letter (``model.pairs`` order), each
    ``rows.nrows()`` x (r + 1): the integer right-hand sides of Eq. (1)'s parameters."""
    key = tuple(tests)
    per_model = _IMAGES.setdefault(model, [])
    for known_tests, known_rows, images in per_model:
        if known_tests == key and (known_rows is rows or known_rows == rows):
            return images
    stepped = _stepped(model, key)
    # A full-dimensional belief span has the identity as its echelon basis: no product.
    images = stepped if rows.is_square() and rows.is_one() else [rows * step for step in stepped]
    per_model.append((key, rows, images))
    return images


_BLOCKS: WeakKeyDictionary[POMDP, tuple[IntegerMatrix, ...]] = WeakKeyDictionary()


def belief_blocks(model: POMDP) -> tuple[IntegerMatrix, ...]:
    """Complete discovery's certified belief basis as two blocks of rows with the same span:
    the reduced row echelon form of the core histories' beliefs (what :func:`build_psr`
    solves with) and the other basis rows reduced against it (possibly none), so that
    both share :func:`letter_images`.

    Any basis of the core beliefs' span gives the same ``M_ao = (G U')^{-1} G S_ao U'``
    (a change of basis G -> C G cancels), and the echelon form's entries are far smaller
    than the beliefs' (hallway: 6-bit against 75-bit rows), so X = G U', its adjugate and
    every product shrink with it.
    """
    from psrverify.psr.discovery.closure import exact_basis

    found = _BLOCKS.get(model)
    if found is None:
        basis = exact_basis(model)
        rows = basis.belief_basis
        if rows is None:
            raise InvalidArgument(f"the complete discovery of task {model.name!r} carries no belief basis")
        where = {h: i for i, h in enumerate(basis.discovery.belief_histories)}
        core = [where[h] for h in basis.discovery.core_histories]
        others = sorted(set(range(rows.nrows())) - set(core))
        found = reduced_blocks(rows, core, others)
        _BLOCKS[model] = found
    return found


def reduced_blocks(rows: IntegerMatrix, core: Sequence[int], others: Sequence[int]) -> tuple[IntegerMatrix, ...]:
    """``(E,)`` or ``(E, F)``: E the reduced row echelon form of the ``core`` rows (independent),
    F the ``others`` minus their combination of E's rows on E's pivot columns; every row
    divided by its content.  Together they span exactly what all the rows span."""
    echelon, rank = ExactMatrix(ExactMatrix(rows).submatrix(list(core))).rref()
    if rank != len(core):
        raise InvalidArgument(f"the core belief rows are not independent (rank {rank} of {len(core)})")
    blocks = [echelon]
    if others:
        rest = ExactMatrix(ExactMatrix(rows).submatrix(list(others))).to_rational()
        pivots = [next(j for j, x in enumerate(row) if x != 0) for row in ExactMatrix(echelon).to_list()]
        blocks.append(rest - ExactMatrix(rest).submatrix(None, pivots) * echelon)
    return tuple(ExactMatrix(block).primitive_rows() for block in blocks)
