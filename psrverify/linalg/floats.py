"""The float64 backend: ranks by SVD with numpy's default tolerance,
``σ_max · max(m, n) · ε`` (approximate: it proves nothing)."""

from __future__ import annotations

import numpy as np

__all__ = ["float_rank", "float_tolerance"]


def float_tolerance(singular_values: np.ndarray, shape: tuple[int, int]) -> float:
    """numpy's default rank tolerance: σ_max · max(m, n) · ε(float64)."""
    if singular_values.size == 0:
        return 0.0
    return float(singular_values.max() * max(shape) * np.finfo(np.float64).eps)


def float_rank(matrix: np.ndarray, *, tol: float | None = None) -> int:
    """Rank by SVD: singular values above ``tol`` (default :func:`float_tolerance`)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.size == 0:
        return 0
    sv = np.linalg.svd(matrix, compute_uv=False)
    threshold = float_tolerance(sv, matrix.shape) if tol is None else tol
    return int((sv > threshold).sum())
