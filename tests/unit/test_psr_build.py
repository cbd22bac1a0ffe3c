"""The exact PSR keeps its integer form and makes Fractions per letter on use; its solve
uses the echelon form of the core beliefs.

- the lazy ``M``/``m`` index, iterate, slice and compare like the nested tuples they
  stand for, and a letter's Fractions are made only when it is read;
- :func:`reduced_blocks` keeps the span of the rows it reduces (both ways), gives an
  echelon block of primitive rows and refuses dependent core rows;
(That the echelon solve gives the old PSR on every shipped file: ``test_psr_proof``.)
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import flint
import numpy as np
import pytest

from psrverify import cassandra, linalg
from psrverify.errors import InvalidArgument
from psrverify.psr.build import build_psr
from psrverify.psr.certify.integer_forms import reduced_blocks
from psrverify.psr.io import psr_from_json, psr_to_json


@pytest.fixture()
def model(pomdp_files):
    return cassandra.load(pomdp_files / "4x3.95.POMDP")


def test_lazy_tables_act_as_tuples(model):
    psr = build_psr(model)
    letters = psr.M
    assert not letters.source._M, "no letter is made before it is read"
    first = psr.M[0][0]
    assert list(letters.source._M) == [0], "reading one letter makes that letter only"
    assert isinstance(first, tuple) and all(isinstance(x, Fraction) for row in first for x in row)
    assert len(psr.M) == len(model.actions) and len(psr.M[0]) == len(model.observations)
    assert psr.M[-1][-1] == psr.M[len(model.actions) - 1][len(model.observations) - 1]
    assert psr.M[0][:] == tuple(psr.M[0])
    with pytest.raises(IndexError):
        psr.M[len(model.actions)]
    with pytest.raises(IndexError):
        psr.m[0][len(model.observations)]
    nested_M = tuple(tuple(per_o) for per_o in psr.M)
    nested_m = tuple(tuple(per_o) for per_o in psr.m)
    assert psr.M == nested_M and nested_M == psr.M and psr.m == nested_m
    changed = [list(per_o) for per_o in nested_m]
    changed[0][0] = tuple(x + 1 for x in changed[0][0])
    assert psr.m != tuple(tuple(per_o) for per_o in changed)
    # The saved form and a plain-tuple copy are the same PSR.
    again = psr_from_json(psr_to_json(psr))
    assert again.M == psr.M and again.m == psr.m
    copy = dataclasses.replace(psr, M=nested_M, m=nested_m)
    assert copy.integer_letters == psr.integer_letters
    assert np.array_equal(copy.to_float().M, psr.to_float().M)


def _span_rank(rows: list[list[int]]) -> int:
    return flint.fmpq_mat(rows).rank() if rows else 0


@pytest.mark.parametrize("seed", range(6))
def test_reduced_blocks_keep_the_span(seed):
    rng = np.random.default_rng(seed)
    n, k = 7, int(rng.integers(2, 6))
    core = [[int(x) for x in rng.integers(-30, 30, n)] for _ in range(k)]
    # others: combinations of the core rows plus, for odd seeds, one row outside their span
    others = [[sum(int(c) * row[j] for c, row in zip(rng.integers(-3, 4, k), core)) for j in range(n)] for _ in range(2)]
    if seed % 2:
        others.append([int(x) for x in rng.integers(-30, 30, n)])
    rows = linalg.ExactMatrix.from_rows(core + others).rep
    blocks = reduced_blocks(rows, list(range(k)), list(range(k, k + len(others))))
    echelon = blocks[0].tolist()
    assert len(echelon) == k
    pivots = [next(j for j, x in enumerate(row) if x) for row in echelon]
    assert pivots == sorted(pivots) and len(set(pivots)) == k
    for i, row in enumerate(echelon):
        assert all(echelon[other][pivots[i]] == 0 for other in range(k) if other != i)
        assert np.gcd.reduce([abs(int(x)) for x in row]) == 1
    assert _span_rank(echelon) == _span_rank(core)
    assert _span_rank(echelon + core) == k  # same span as the core rows
    every = echelon + (blocks[1].tolist() if len(blocks) > 1 else [])
    original = core + others
    assert _span_rank(every) == _span_rank(original) == _span_rank(every + original)


def test_reduced_blocks_refuse_dependent_core_rows():
    rows = linalg.ExactMatrix.from_rows([[1, 2, 3], [2, 4, 6], [0, 1, 1]]).rep
    with pytest.raises(InvalidArgument, match="not independent"):
        reduced_blocks(rows, [0, 1], [2])


def test_a_built_psr_pickles_and_keeps_its_values(model):
    """Process pools and Dask send PSRs between processes: the integer form (flint) and the
    caches travel as plain integers or are derived again."""
    import pickle

    psr = build_psr(model)
    psr.to_float()
    _ = psr.integer_letters
    again = pickle.loads(pickle.dumps(psr))
    assert again.M == psr.M and again.m == psr.m and again.initial == psr.initial
    assert again.integer_letters == psr.integer_letters
    assert np.array_equal(again.to_float().M, psr.to_float().M)
    listen = model.pairs[:2]
    assert again.predict(listen[:1], listen[1:]) == psr.predict(listen[:1], listen[1:])
