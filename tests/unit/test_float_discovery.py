"""The float discovery's shortcuts compute the very floats of the plain numpy/scipy calls."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

from psrverify.psr.discovery import closure


@pytest.mark.parametrize("stride", [1, 3])
def test_norm_is_numpys_norm_bit_for_bit(stride: int) -> None:
    rng = np.random.default_rng(7)
    for n in (1, 5, 60, 284, 1001):
        data = rng.standard_normal(n * stride) * 10.0 ** rng.integers(-12, 12, n * stride)
        vector = data[::stride]  # strided views take numpy's copy-then-dot path
        assert closure._norm(vector) == np.linalg.norm(vector)
    assert closure._norm(np.zeros(4)) == 0.0


def _closure_by_rmatmul(seeds, steps, pairs, tol):
    """The closure as it was: every candidate by ``v @ S`` (scipy's __rmatmul__)."""
    labels, vectors = [], []
    basis = closure._OrthonormalBasis(steps[0].shape[0], tol)
    candidates = list(seeds)
    while candidates:
        frontier = []
        for label, vector in candidates:
            if basis.extend(vector):
                vectors.append(vector)
                labels.append(label)
                frontier.append(len(vectors) - 1)
        if not frontier:
            break
        candidates = [
            (labels[i] + (pair,), np.asarray(vectors[i] @ steps[k]).ravel())
            for i in frontier
            for k, pair in enumerate(pairs)
        ]
    return labels, np.array(vectors)


@pytest.mark.parametrize("transpose", [False, True])
def test_sparse_closure_gives_the_floats_of_rmatmul(transpose: bool) -> None:
    rng = np.random.default_rng(3)
    n, letters = 40, 6
    steps = []
    for _ in range(letters):
        dense = rng.random((n, n)) * (rng.random((n, n)) < 0.08)
        matrix = sparse.csr_matrix(dense / max(dense.sum(), 1.0) * n / letters)
        steps.append(matrix.T if transpose else matrix)  # the test closure gets transposes
    pairs = [(k, 0) for k in range(letters)]
    start = rng.random(n)
    seeds = [((), start / start.sum())]
    labels, vectors, _ = closure._float_closure(seeds, steps, pairs, 1e-9, prepend=False)
    expected_labels, expected_vectors = _closure_by_rmatmul(seeds, steps, pairs, 1e-9)
    assert labels == expected_labels and len(labels) > 1
    assert np.array_equal(vectors, expected_vectors)  # bit for bit, not approximately
