"""The fitness of a history offset (paper sec. 4.3.2, Eqs. s1/s2).

A *history offset* ``H_o`` of a source is a history that, applied to the
source's initial prediction vector, puts the source in a configuration like
the target's now.  It maximises a fitness built from

* ``P(h)``, the probability of the history from the source's start (the
  numerator ``m_h · b^s(ε)`` of Eq. (s1)), and
* the similarity ``chi^S(V, h) · chi^T(V, h^T)`` of the two tasks'
  projections onto the validating tests V.

Which combination (DESIGN gap 2) is :attr:`GeneticParams.fitness`:

``paper``
    Eq. (s1)/(s2) literally, ``P(h) / (chi^S · chi^T)``.  It rewards histories
    *dissimilar* to the target and is not confined to [0, 1].  Division by
    zero: a dot product below :data:`DOT_FLOOR` is taken as ``DOT_FLOOR``, so
    the fitness stays finite (very large) and still prefers probable histories.
``product`` (the default)
    ``P(h) · (chi^S · chi^T)``: what the text says the offset should do
    ("maximises the similarity ... while at the same time has a high
    probability of occurrence").
``cosine``
    ``P(h) · cos(chi^S, chi^T)`` (0 when either projection is the zero vector);
    in [0, 1], and 1 only for a certain history with parallel projections.
``distance``
    ``P(h) / (1 + ||chi^S - chi^T||)`` (Euclidean norm): the "distance" and
    "equal probability" reading of Eq. (s1), where the offset should make the
    two projections *equal*, not merely aligned; in [0, 1], and 1 only for a
    certain history with identical projections.

A history counts as *possible* iff its float-PSR probability exceeds
:attr:`GeneticParams.min_probability` (default 1e-12); every other history has
fitness ``-inf`` and is never returned.  Histories of probability at or below
the threshold are not told apart from impossible ones, which costs nothing for
``product`` and ``cosine`` (their fitness would be at most ``|V|`` · 1e-12).
"""

from __future__ import annotations

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.params import FITNESS_VARIANTS
from psrverify.pomdp import Encoded
from psrverify.psr.model import FloatPSR

__all__ = ["DOT_FLOOR", "fitness_from_projections", "ordered_dot", "history_fitness"]

#: The ``paper`` variant divides by the dot product; below this it divides by this.
DOT_FLOOR = 1e-12


def ordered_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_v a[..., v] b[..., v]`` added left to right, each product rounded on its own (no
    BLAS, no einsum, no fused multiply-add): the order the compiled genetic search
    (:mod:`psrverify.transfer.kernels`) repeats, so both give the same bits."""
    if a.shape[-1] == 0:
        return np.zeros(np.broadcast_shapes(a.shape, b.shape)[:-1])
    out = a[..., 0] * b[..., 0]
    for v in range(1, a.shape[-1]):
        out = out + a[..., v] * b[..., v]
    return np.asarray(out)


def fitness_from_projections(
    probability: np.ndarray,
    chi_source: np.ndarray,
    chi_target: np.ndarray,
    variant: str,
    min_probability: float = 1e-12,
    *,
    ordered: bool = False,
) -> np.ndarray:
    """The fitness of Eq. (s1)/(s2) in ``variant`` for ``[N]`` probabilities and ``[N, |V|]``
    source projections against a target projection ``[|V|]`` (or one per row, ``[N, |V|]``);
    ``-inf`` where the history is impossible.  ``ordered``: every dot product by
    :func:`ordered_dot` (the genetic search's evaluation), else by BLAS/einsum."""
    if ordered:
        dot = ordered_dot(chi_source, chi_target)
    elif chi_target.ndim == 1:
        dot = chi_source @ chi_target
    else:
        dot = np.einsum("nv,nv->n", chi_source, chi_target)
    if variant == "product":
        fit = probability * dot
    elif variant == "paper":
        fit = probability / np.maximum(dot, DOT_FLOOR)
    elif variant == "cosine":
        if ordered:
            norms = np.sqrt(ordered_dot(chi_source, chi_source)) * np.sqrt(ordered_dot(chi_target, chi_target))
        else:
            norms = np.sqrt(np.einsum("...v,...v->...", chi_source, chi_source)) * np.sqrt(
                np.einsum("...v,...v->...", chi_target, chi_target)
            )
        positive = norms > 0.0
        cos = np.where(positive, dot / np.where(positive, norms, 1.0), 0.0)
        fit = probability * cos
    elif variant == "distance":
        diff = chi_source - chi_target
        square = ordered_dot(diff, diff) if ordered else np.einsum("...v,...v->...", diff, diff)
        fit = probability / (1.0 + np.sqrt(square))
    else:
        raise InvalidArgument(f"fitness must be one of {', '.join(FITNESS_VARIANTS)}, got {variant!r}")
    return np.where(probability > min_probability, fit, -np.inf)


def history_fitness(
    psr: FloatPSR,
    validating: np.ndarray,
    chi_target: np.ndarray,
    history: Encoded,
    variant: str,
    min_probability: float = 1e-12,
) -> tuple[float, float, np.ndarray]:
    """One history's ``(fitness, P(h), b^S(h))`` by plain Eq. (1) updates: the reference
    for :func:`population_fitness`.  An impossible history gives ``(-inf, P, initial)``."""
    prediction = np.asarray(psr.initial, dtype=np.float64)
    probability = 1.0
    for a, o in history:
        step = float(prediction @ psr.m[a, o])
        probability *= max(step, 0.0)
        if probability <= min_probability:
            return -np.inf, probability, np.asarray(psr.initial, dtype=np.float64)
        prediction = (prediction @ psr.M[a, o]) / step
    chi = prediction @ validating
    fit = fitness_from_projections(
        np.array([probability]), chi[None, :], np.asarray(chi_target, dtype=np.float64), variant, min_probability
    )[0]
    return float(fit), probability, prediction
