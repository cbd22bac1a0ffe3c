"""The fast paths of complete discovery choose exactly what the plain search chooses.

A reference breadth-first closure (every candidate of a round, zeros and repeats
included, absorbed one row at a time by :class:`EchelonMod`) is compared with
``closure_mod_p`` (stacked sparse products, dense or sparse candidates, only the
distinct nonzero ones reaching :class:`BlockEchelonMod`, rounds in chunks), and the
rref-pivot core choice with the greedy echelon one.
"""

from __future__ import annotations

from fractions import Fraction as F

import flint
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse

from psrverify import cassandra
from psrverify.linalg import (
    SMALL_PRIMES,
    EchelonMod,
    ExactMatrix,
    SparseBlockEchelonMod,
    SparseInteger,
    pivots_mod_p,
)
from psrverify.psr.certify import closure as modular
from psrverify.psr.certify.closure import (
    _candidates,
    closure_mod_p,
    _distinct_nonzero,
    _inverse_mod_p,
    _stacked_steps,
)
from psrverify.psr.discovery import closure

P = SMALL_PRIMES[0]


def random_steps(rng: np.random.Generator, n: int, width: int, density: float, values: int) -> list[sparse.csr_matrix]:
    """Sparse residue matrices with small entries (so repeats and dependencies are common),
    some of them zero (an impossible observation)."""
    steps = []
    for _ in range(width):
        dense = rng.integers(1, values + 1, (n, n)) * (rng.random((n, n)) < density)
        if rng.random() < 0.2:
            dense[:] = 0
        steps.append(sparse.csr_matrix(dense.astype(np.int64)))
    return steps


def reference_closure(seeds: list[np.ndarray], steps: list[sparse.csr_matrix], n: int, p: int) -> tuple[list, list, int]:
    """The plain search: each round's candidates (frontier position, step) in order, one at a time."""
    basis = EchelonMod(n, p)
    parents: list = []
    vectors: list[np.ndarray] = []
    candidates = [(None, row % p) for row in seeds]
    rounds = 0
    while True:
        rounds += 1
        chosen = []
        for parent, row in candidates:
            if basis.size == n:
                break
            if basis.absorb(row.reshape(1, n).astype(np.int64)):
                chosen.append(len(vectors))
                vectors.append(row)
                parents.append(parent)
        if not chosen or basis.size == n:
            return parents, vectors, rounds
        candidates = [
            ((index, k), np.asarray(vectors[index] @ step.toarray()).ravel() % p)
            for index in chosen
            for k, step in enumerate(steps)
        ]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 14),
    width=st.integers(1, 6),
    density=st.sampled_from([0.05, 0.2, 0.5]),
    values=st.sampled_from([1, 3, P - 1]),
    chunk=st.sampled_from([1, 5, 8192]),
    switch=st.sampled_from([0.0, 1 / 16, 2.0]),
)
def test_closure_chooses_what_the_plain_search_chooses(seed, n, width, density, values, chunk, switch):
    # chunk: rounds in chunks of one frontier row, a few, or all at once; switch: never,
    # sometimes, always the sparse candidate product after the first chunk.
    rng = np.random.default_rng(seed)
    steps = random_steps(rng, n, width, density, values)
    seeds = [rng.integers(0, 3, n) * (rng.random(n) < 0.5) for _ in range(int(rng.integers(1, 4)))]
    pairs = [(k, 0) for k in range(width)]
    expected_parents, _, expected_rounds = reference_closure(seeds, steps, n, P)
    old = modular._CANDIDATES, modular._SPARSE_CANDIDATES
    modular._CANDIDATES, modular._SPARSE_CANDIDATES = chunk, switch
    try:
        found = closure_mod_p([((i,), row.astype(np.int64)) for i, row in enumerate(seeds)], steps, pairs, n, P, prepend=False)
    finally:
        modular._CANDIDATES, modular._SPARSE_CANDIDATES = old
    assert found.parents == expected_parents
    assert found.rounds == expected_rounds
    # labels follow the parent links: seed label, then one pair per step
    for label, parent in zip(found.labels, found.parents):
        if parent is not None:
            assert label == found.labels[parent[0]] + (pairs[parent[1]],)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), width=st.integers(1, 5), count=st.integers(1, 7))
def test_dense_and_sparse_candidates_are_the_nonzero_products_in_order(seed, n, width, count):
    rng = np.random.default_rng(seed)
    steps = random_steps(rng, n, width, 0.2, P - 1)
    rows = rng.integers(0, P, (count, n)) * (rng.random((count, n)) < 0.4)
    full = np.array([rows[i] @ steps[k].toarray() % P for i in range(count) for k in range(width)]).reshape(-1, n)
    # Python integers: the reference cannot overflow
    exact = np.array([[sum(int(rows[i, a]) * int(steps[k][a, c]) for a in range(n)) % P for c in range(n)]
                      for i in range(count) for k in range(width)], dtype=np.int64).reshape(-1, n)
    assert np.array_equal(full, exact)
    index = np.flatnonzero(exact.any(axis=1))
    stacked = _stacked_steps(steps)
    for sparse_product in (False, True):
        got_index, got_rows = _candidates(rows.astype(np.int64), stacked, P, sparse_product=sparse_product)
        assert np.array_equal(got_index, index)
        assert np.array_equal(got_rows, exact[index])


def test_distinct_nonzero_drops_zeros_and_multiples_of_earlier_rows():
    block = np.array([[0, 0, 0], [0, 2, 4], [1, 0, 0], [0, 1, 2], [0, 3, 6], [0, 1, 3], [0, 0, 0], [5, 0, 0]], dtype=np.int64)
    assert _distinct_nonzero(block, P).tolist() == [1, 2, 5]
    assert _distinct_nonzero(np.zeros((3, 2), dtype=np.int64), P).tolist() == []
    assert _distinct_nonzero(np.zeros((0, 2), dtype=np.int64), P).tolist() == []
    # proportional modulo p, not over the integers: (1, 2) and (p+1)/2 * (2, 4) ... = (1, 2) mod p
    assert _distinct_nonzero(np.array([[2, 4], [1, 2], [P - 1, P - 2]], dtype=np.int64), P).tolist() == [0]


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 40), cols=st.integers(1, 6))
def test_leaving_out_what_distinct_nonzero_drops_changes_no_choice(seed, rows, cols):
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 3, (max(1, rows // 3), cols))
    block = (rng.integers(0, 3, (rows, 1)) * base[rng.integers(0, base.shape[0], rows)]) % P
    block = block.astype(np.int64)
    keep = _distinct_nonzero(block, P)
    assert EchelonMod(cols, P).absorb(block) == [int(keep[i]) for i in EchelonMod(cols, P).absorb(block[keep])]


def test_inverse_mod_p_inverts_every_nonzero_residue():
    values = np.array([1, 2, 3, P - 1, P - 2, 12345, 2**25 + 7], dtype=np.int64)
    inverse = _inverse_mod_p(values, P)
    assert (values * inverse % P == 1).all()
    assert inverse.tolist() == [pow(int(v), -1, P) for v in values]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 12), cols=st.integers(1, 12), p=st.sampled_from([5, P]))
def test_rref_pivots_are_the_greedy_earliest_columns(seed, rows, cols, p):
    rng = np.random.default_rng(seed)
    inner = int(rng.integers(1, min(rows, cols) + 1))
    matrix = (rng.integers(0, 3, (rows, inner)) @ rng.integers(0, 3, (inner, cols))) % p
    nmod = flint.nmod_mat(rows, cols, [int(x) for x in matrix.ravel()], p)
    expected = EchelonMod(rows, p).absorb(matrix.T.copy().astype(np.int64))  # columns, greedy earliest-first
    assert pivots_mod_p(nmod) == expected
    assert pivots_mod_p(nmod.transpose()) == EchelonMod(cols, p).absorb(matrix.astype(np.int64))


def test_submatrix_of_every_row_is_a_copy():
    matrix = ExactMatrix.from_rows([[1, 2], [3, 4], [5, 6]]).rep
    whole = ExactMatrix(matrix).submatrix([0, 1, 2])
    assert whole == matrix
    whole[0, 0] = 9  # a copy: the source is untouched
    assert matrix[0, 0] == 1
    assert ExactMatrix(matrix).submatrix([2, 0]) == ExactMatrix.from_rows([[5, 6], [1, 2]]).rep
    assert ExactMatrix(matrix).submatrix([]).nrows() == 0


@pytest.mark.parametrize("name", ["hallway.POMDP", "4x3.95.POMDP", "shuttle.95.POMDP", "cheese.95.POMDP"])
def test_core_histories_are_the_earliest_independent_rows_over_q(pomdp_files, name):
    # D's rows depend on each other as D[:, core tests] = B U_coreᵀ's rows do (the core
    # columns span D's columns), so the core histories are the earliest independent rows
    # of that exact product: checked with exact rational pivots, no prime involved.
    model = cassandra.load(pomdp_files / name)
    basis = closure._search_exact(model)
    found = basis.discovery
    assert basis.belief_basis is not None
    product = basis.belief_basis * basis.outcome_rows.transpose()
    columns = [[F(int(x)) for x in column] for column in product.transpose().tolist()]
    earliest_rows = ExactMatrix.from_fractions(columns, backend="fraction").pivots()
    index = {label: i for i, label in enumerate(found.belief_histories)}
    assert [index[h] for h in found.core_histories] == earliest_rows
    assert len(earliest_rows) == found.rank


@pytest.mark.parametrize("name", ["network.POMDP", "cheese.95.POMDP", "floatreset.pomdp", "bridge-repair.POMDP"])
def test_full_spans_need_no_product_and_choose_as_the_residues_do(pomdp_files, name):
    # Both spans full: every row and column is a core one, as the residue computation
    # says, and over Q D = B Uᵀ is nonsingular.
    model = cassandra.load(pomdp_files / name)
    basis = closure._search_exact(model)
    b, u = basis.belief_basis, basis.outcome_rows
    found, n = basis.discovery, model.n_states
    assert b is not None
    assert found.belief_dimension == found.test_dimension == found.rank == n
    everything = (n, list(range(n)), list(range(n)))
    assert modular.dynamics_rank(b, u, P) == modular._dynamics_rank_mod_p(b, u, P) == everything
    assert (b * u.transpose()).rank() == n


@pytest.mark.parametrize("name", ["hallway.POMDP", "shuttle.95.POMDP", "4x3.95.POMDP"])
def test_spans_short_of_full_use_the_residues(pomdp_files, name, monkeypatch):
    model = cassandra.load(pomdp_files / name)
    calls = []
    original = modular._dynamics_rank_mod_p
    monkeypatch.setattr(modular, "_dynamics_rank_mod_p", lambda *a: calls.append(a) or original(*a))
    closure._search_exact(model)
    assert len(calls) == 1


def test_exact_vectors_follow_the_parent_links_as_dense_products_do():
    rng = np.random.default_rng(7)
    n, width = 9, 4
    steps = []
    for _ in range(width):
        entries = [(int(i), int(j), int(rng.integers(-5, 6))) for i in range(n) for j in range(n) if rng.random() < 0.3]
        steps.append(SparseInteger(n, n, entries))
    parents = [None, (0, 1), (1, 0), (0, 3), (2, 2), None, (5, 1), (4, 3), (6, 0)]
    fake = modular.Closure(labels=[()] * len(parents), parents=list(parents), rounds=1)
    seeds = [{0: 3, 4: -2}, {8: 7}]
    rows, dens = modular.exact_vectors(fake, seeds, steps, [2, 3, 5, 7])
    seed_rows = iter([ExactMatrix.from_rows([[s.get(j, 0) for j in range(n)]]).rep for s in seeds])
    expected, expected_dens = [], []
    for parent in parents:
        if parent is None:
            expected.append(next(seed_rows))
            expected_dens.append(1)
        else:
            expected.append(expected[parent[0]] * steps[parent[1]].dense())
            expected_dens.append(expected_dens[parent[0]] * [2, 3, 5, 7][parent[1]])
    assert dens == expected_dens
    assert [ExactMatrix.from_sparse_rows([row], n).rep for row in rows] == expected
    assert all(x != 0 for row in rows for x in row.values())  # zeros are not stored


@pytest.mark.parametrize("density", [0.05, 0.9])
def test_sparse_rows_stack_into_the_dense_matrix(density):
    # both branches: entry by entry (sparse) and one flat list (dense)
    rng = np.random.default_rng(3)
    k, n = 6, 40
    dense = [[int(rng.integers(-(2**62), 2**62)) * 2**40 if rng.random() < density else 0 for _ in range(n)] for _ in range(k)]
    rows = [{j: int(x) for j, x in enumerate(row) if x} for row in dense]
    assert ExactMatrix.from_sparse_rows(rows, n).rep == ExactMatrix.from_rows(dense, n).rep
    assert ExactMatrix.from_sparse_rows([], n).rep.nrows() == 0


def reference_distinct(block: np.ndarray, p: int) -> list[int]:
    kept: list[np.ndarray] = []
    out = []
    for i, row in enumerate(block % p):
        if not row.any():
            continue
        lead = int(row[np.flatnonzero(row)[0]])
        normal = row * pow(lead, -1, p) % p
        if not any(np.array_equal(normal, k) for k in kept):
            kept.append(normal)
            out.append(i)
    return out


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(0, 30), cols=st.integers(1, 5), p=st.sampled_from([5, 7, P]))
def test_distinct_nonzero_is_the_brute_force_answer(seed, rows, cols, p):
    # p = 5, 7: fingerprints collide often, so the entry-by-entry comparison decides
    rng = np.random.default_rng(seed)
    base = rng.integers(0, p, (max(1, rows // 2), cols))
    block = (rng.integers(0, p, (rows, 1)) * base[rng.integers(0, base.shape[0], rows)]) % p
    assert _distinct_nonzero(block.astype(np.int64), p).tolist() == reference_distinct(block, p)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    blocks=st.lists(st.integers(0, 25), min_size=1, max_size=5),
    density=st.sampled_from([0.03, 0.1, 0.6]),
    cap=st.sampled_from([1, 2, 1 << 11]),
)
def test_sparse_block_echelon_chooses_what_row_by_row_elimination_chooses(seed, n, blocks, density, cap):
    # cap: the most nonzeros a row may have for the sparse product (1, 2: often dense)
    rng = np.random.default_rng(seed)
    reference, fast = EchelonMod(n, P), SparseBlockEchelonMod(n, P)
    fast.MAX_ROW_NONZEROS = cap
    low_rank = rng.integers(0, 3, (max(1, n // 2), n)) * (rng.random((max(1, n // 2), n)) < density)
    for rows in blocks:
        mixed = rng.integers(0, 2, (rows, low_rank.shape[0])) @ low_rank  # sparse, dependent rows
        fresh = rng.integers(0, P, (rows, n)) * (rng.random((rows, n)) < density)
        block = np.where(rng.random((rows, 1)) < 0.5, mixed, fresh).astype(np.int64) % P
        assert fast.absorb(block) == reference.absorb(block)
        assert fast.pivots == reference.pivots
        assert np.array_equal(fast.rows, reference.rows)  # the same reduced echelon form


def test_sparse_block_echelon_uses_the_sparse_product_on_sparse_blocks(monkeypatch):
    calls = []
    original = sparse.csr_matrix
    monkeypatch.setattr(sparse, "csr_matrix", lambda *a, **k: calls.append(1) or original(*a, **k))
    basis = SparseBlockEchelonMod(64, P)
    basis.absorb(np.eye(32, 64, dtype=np.int64))  # 32 pivots
    block = np.zeros((4, 64), dtype=np.int64)
    block[0, 3] = block[1, 40] = block[2, 5] = block[3, 2] = 7
    assert basis.absorb(block) == [1]
    assert calls  # sparse path taken (and chose as the row-by-row elimination does)
