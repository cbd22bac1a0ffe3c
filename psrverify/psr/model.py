"""The linear PSR <O, A, Q, M_ao, m_ao, P(Q|ε)> of paper sec. 3.1, exact and float.

Row-vector convention: the prediction vector ``p = P(Q|h)`` is a row; the
column of ``M_ao`` for core test ``q`` is ``m_aoq``, so ``P(aoQ|h) = p M_ao``
and ``P(ao|h) = p · m_ao``.  The update of Eq. (1) is then
``P(Q|hao) = p M_ao / (p · m_ao)`` and Eq. (2) reads
``m_t = M_{a1o1} M_{a2o2} ... m_{akok}``.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from psrverify import linalg
from psrverify.errors import ModelError
from psrverify.pomdp import POMDP, Encoded

__all__ = ["LinearPSR", "FloatPSR", "build_psr"]

Vector = tuple[Fraction, ...]
Matrix = tuple[Vector, ...]


def _mat_vec(matrix: Matrix, vector: Vector) -> Vector:
    return tuple(sum((x * y for x, y in zip(row, vector) if x and y), Fraction(0)) for row in matrix)


def _vec_mat(vector: Vector, matrix: Matrix) -> Vector:
    n = len(matrix[0]) if matrix else 0
    out = [Fraction(0)] * n
    for x, row in zip(vector, matrix):
        if x:
            for j, y in enumerate(row):
                if y:
                    out[j] += x * y
    return tuple(out)


def _dot(u: Vector, v: Vector) -> Fraction:
    return sum((x * y for x, y in zip(u, v) if x and y), Fraction(0))


@dataclass(frozen=True, eq=False)
class LinearPSR:
    """An exact linear PSR.

    Attributes:
        name: the task's name.
        actions, observations: the names, in the POMDP's order.
        core_tests: the tests Q (as index pairs), shortest first.
        core_histories: the histories H whose P(Q|H) is invertible.
        M: ``M[a][o]`` is the |Q|x|Q| matrix whose column q is ``m_aoq``.
        m: ``m[a][o]`` is the vector ``m_ao``.
        initial: the initial prediction vector P(Q|ε).
        discovery: which discovery built it ("complete" or "adl").
    """

    name: str
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    core_tests: tuple[Encoded, ...]
    core_histories: tuple[Encoded, ...]
    M: tuple[tuple[Matrix, ...], ...]
    m: tuple[tuple[Vector, ...], ...]
    initial: Vector
    discovery: str = "complete"

    @property
    def rank(self) -> int:
        return len(self.core_tests)

    def update(self, prediction: Vector, action: int, observation: int) -> Vector:
        """Eq. (1): P(Q|hao) = p M_ao / (p · m_ao); an impossible step is an error."""
        denominator = _dot(prediction, self.m[action][observation])
        if denominator == 0:
            raise ModelError(
                f"step ({self.actions[action]}, {self.observations[observation]}) "
                f"has probability 0 in task {self.name!r}"
            )
        numerator = _vec_mat(prediction, self.M[action][observation])
        return tuple(x / denominator for x in numerator)

    def prediction_after(self, history: Encoded) -> Vector:
        """P(Q|h) by repeated Eq. (1) updates from P(Q|ε)."""
        prediction = self.initial
        for a, o in history:
            prediction = self.update(prediction, a, o)
        return prediction

    def m_test(self, test: Encoded) -> Vector:
        """Eq. (2): m_t = M_{a1o1} ... M_{a(k-1)o(k-1)} m_{akok}; the empty test has
        the vector that predicts 1 (found from the core tests' sums)."""
        if not test:
            return self._m_empty
        vector = self.m[test[-1][0]][test[-1][1]]
        for a, o in reversed(test[:-1]):
            vector = _mat_vec(self.M[a][o], vector)
        return vector

    @cached_property
    def _m_empty(self) -> Vector:
        # P(ε|h) = 1 = Σ_o P(a o|h) for any fixed action a.
        total = [Fraction(0)] * self.rank
        for vector in self.m[0]:
            total = [x + y for x, y in zip(total, vector)]
        return tuple(total)

    def predict(self, test: Encoded, history: Encoded = ()) -> Fraction:
        """Eq. (2): P(t|h) = P(Q|h) · m_t, exactly."""
        return _dot(self.prediction_after(history), self.m_test(test))

    @cached_property
    def to_float(self) -> FloatPSR:
        """The float64 PSR: each exact parameter rounded once."""
        return FloatPSR(
            name=self.name,
            M=np.array([[[[float(x) for x in row] for row in mat] for mat in per_o] for per_o in self.M]),
            m=np.array([[[float(x) for x in vec] for vec in per_o] for per_o in self.m]),
            initial=np.array([float(x) for x in self.initial]),
        )


@dataclass(frozen=True, eq=False)
class FloatPSR:
    """float64 linear PSR: ``M[a, o]`` is |Q|x|Q| (columns m_aoq), ``m[a, o]`` is m_ao."""

    name: str
    M: np.ndarray
    m: np.ndarray
    initial: np.ndarray

    @property
    def rank(self) -> int:
        return self.initial.shape[0]

    @property
    def n_actions(self) -> int:
        return self.M.shape[0]

    @property
    def n_observations(self) -> int:
        return self.M.shape[1]

    def update(self, prediction: np.ndarray, action: int, observation: int) -> np.ndarray:
        """Eq. (1) in float64; a step whose predicted probability is <= 0 is an error."""
        denominator = float(prediction @ self.m[action, observation])
        if denominator <= 0.0:
            raise ModelError(
                f"step ({action}, {observation}) has probability {denominator:.3g} "
                f"in the float PSR of {self.name!r}"
            )
        return (prediction @ self.M[action, observation]) / denominator

    def prediction_after(self, history: Encoded) -> np.ndarray:
        prediction = self.initial
        for a, o in history:
            prediction = self.update(prediction, a, o)
        return prediction

    def m_test(self, test: Encoded) -> np.ndarray:
        """Eq. (2) in float64 (the empty test gets the all-predicting-1 vector)."""
        if not test:
            return self.m[0].sum(axis=0)
        vector = self.m[test[-1][0], test[-1][1]]
        for a, o in reversed(test[:-1]):
            vector = self.M[a, o] @ vector
        return vector

    def predict(self, test: Encoded, history: Encoded = ()) -> float:
        return float(self.prediction_after(history) @ self.m_test(test))


def build_psr(model: POMDP, *, discovery: str = "complete") -> LinearPSR:
    """The exact linear PSR of ``model`` from its certified complete discovery
    (``discovery="complete"``, the default) or from the paper's ADL (``"adl"``).

    With X = P(Q|H) (core histories x core tests, rows unnormalised),
    m_t = X^{-1} P(t|H) (paper sec. 4.1); so ``M_ao = X^{-1} B_H M_ao U_Q`` and
    ``m_ao = X^{-1} B_H M_ao 1`` where B_H are the core histories' beliefs and
    U_Q the core tests' outcome vectors.
    """
    from psrverify.psr.adl import adl_basis
    from psrverify.psr.closure import exact_basis

    if discovery == "complete":
        basis = exact_basis(model)
    elif discovery == "adl":
        basis = adl_basis(model)
    else:
        raise ValueError(f"discovery must be 'complete' or 'adl', got {discovery!r}")
    found = basis.discovery
    r, n = found.rank, model.n_states
    if r == 0:
        raise ModelError(f"task {model.name!r} has a system-dynamics matrix of rank 0")
    beliefs, outcomes = basis.core_beliefs, basis.core_outcomes
    ones = linalg.fmpq_matrix([[1]] * n)
    extended = linalg.hstack([outcomes, ones])  # n x (r + 1)
    x_inv = (beliefs * outcomes).inv()
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    M: list[list[Matrix]] = [[() for _ in range(model.n_observations)] for _ in range(model.n_actions)]
    m: list[list[Vector]] = [[() for _ in range(model.n_observations)] for _ in range(model.n_actions)]
    for a, o in pairs:
        step = linalg.fmpq_matrix(model.step_matrices[a][o])
        solved = linalg.fractions_of(x_inv * (beliefs * step * extended))
        M[a][o] = tuple(row[:r] for row in solved)
        m[a][o] = tuple(row[r] for row in solved)
    initial = linalg.fractions_of(linalg.fmpq_matrix([model.start]) * outcomes)[0]
    return LinearPSR(
        name=model.name,
        actions=model.actions,
        observations=model.observations,
        core_tests=found.core_tests,
        core_histories=found.core_histories,
        M=tuple(tuple(per_o) for per_o in M),
        m=tuple(tuple(per_o) for per_o in m),
        initial=initial,
        discovery=discovery,
    )
