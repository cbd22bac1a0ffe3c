"""The linear PSR <O, A, Q, M_ao, m_ao, P(Q|ε)> of paper sec. 3.1, exact and float.

Row-vector convention: the prediction vector ``p = P(Q|h)`` is a row; the
column of ``M_ao`` for core test ``q`` is ``m_aoq``, so ``P(aoQ|h) = p M_ao``
and ``P(ao|h) = p · m_ao``.  The update of Eq. (1) is then
``P(Q|hao) = p M_ao / (p · m_ao)`` and Eq. (2) reads
``m_t = M_{a1o1} M_{a2o2} ... m_{akok}``.  (``M_ao`` and ``m_ao`` are the PSR's; the
POMDP's step matrices are ``T_ao``.)  Built by :func:`psrverify.psr.build.build_psr`,
saved and read by :mod:`psrverify.psr.io` (:func:`~psrverify.psr.io.save_psr`,
:func:`~psrverify.psr.io.load_psr`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from psrverify import linalg
from psrverify.errors import ModelError, NumericalError
from psrverify.numeric import to_float
from psrverify.pomdp import Encoded

__all__ = ["LinearPSR", "FloatPSR", "IntegerLetters", "LazyTable", "vec_mat", "dot"]


Vector = tuple[Fraction, ...]
Matrix = tuple[Vector, ...]


def _mat_vec(matrix: Matrix, vector: Vector) -> Vector:
    return tuple(sum((x * y for x, y in zip(row, vector) if x and y), Fraction(0)) for row in matrix)


def vec_mat(vector: Vector, matrix: Matrix) -> Vector:
    """The row vector times the matrix, exactly (zeros skipped)."""
    n = len(matrix[0]) if matrix else 0
    out = [Fraction(0)] * n
    for x, row in zip(vector, matrix):
        if x:
            for j, y in enumerate(row):
                if y:
                    out[j] += x * y
    return tuple(out)


def dot(u: Vector, v: Vector) -> Fraction:
    """The exact dot product (zeros skipped)."""
    return sum((x * y for x, y in zip(u, v) if x and y), Fraction(0))


class IntegerLetters:
    """The Fractions of every letter's ``[M_ao | m_ao]`` from the PSR's integer form,
    each letter reduced on first use (a large PSR's millions of exact entries are never
    all made when only products of its integer form are needed)."""

    __slots__ = ("letters", "n_o", "r", "_M", "_m")

    def __init__(self, letters: Sequence[tuple[linalg.IntegerMatrix, int]], n_o: int, r: int) -> None:
        self.letters, self.n_o, self.r = letters, n_o, r
        self._M: dict[int, Matrix] = {}
        self._m: dict[int, Vector] = {}

    def __reduce__(self) -> tuple[object, ...]:
        # flint matrices do not pickle: send their integer entries
        flat = tuple((N.nrows(), N.ncols(), [int(x) for x in linalg.ExactMatrix(N).flat()], d) for N, d in self.letters)
        return (IntegerLetters._restore, (flat, self.n_o, self.r))

    @staticmethod
    def _restore(flat: Sequence[tuple[int, int, list[int], int]], n_o: int, r: int) -> IntegerLetters:
        return IntegerLetters(tuple((linalg.ExactMatrix.from_flat(k, c, xs).rep, d) for k, c, xs, d in flat), n_o, r)

    def matrix(self, letter: int) -> Matrix:
        found = self._M.get(letter)
        if found is None:
            numerators, d = self.letters[letter]
            r = self.r
            found = self._M[letter] = linalg.ExactMatrix(numerators).to_fractions(d, rows=range(r), cols=range(r))
        return found

    def vector(self, letter: int) -> Vector:
        found = self._m.get(letter)
        if found is None:
            numerators, d = self.letters[letter]
            r = self.r
            found = self._m[letter] = tuple(row[0] for row in linalg.ExactMatrix(numerators).to_fractions(d, rows=range(r), cols=[r]))
        return found


class LazyTable(Sequence):
    """``M`` (``part="M"``) or ``m`` of a :class:`LinearPSR` indexed ``[a][o]`` like the
    nested tuples it stands for, and equal to them; see :class:`IntegerLetters`."""

    __slots__ = ("source", "part", "n_a")

    def __init__(self, source: IntegerLetters, part: str, n_a: int) -> None:
        self.source, self.part, self.n_a = source, part, n_a

    def __len__(self) -> int:
        return self.n_a

    def __getitem__(self, a):  # type: ignore[no-untyped-def]
        if isinstance(a, slice):
            return tuple(self[i] for i in range(self.n_a)[a])
        if not -self.n_a <= a < self.n_a:
            raise IndexError(a)
        return _LazyRow(self.source, self.part, a % self.n_a)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or len(other) != self.n_a:
            return False
        return all(tuple(mine) == tuple(theirs) for mine, theirs in zip(self, other))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"<{self.part} of {self.n_a} x {self.source.n_o} letters, made on use>"


class _LazyRow(Sequence):
    __slots__ = ("source", "part", "a")

    def __init__(self, source: IntegerLetters, part: str, a: int) -> None:
        self.source, self.part, self.a = source, part, a

    def __len__(self) -> int:
        return self.source.n_o

    def __getitem__(self, o):  # type: ignore[no-untyped-def]
        n_o = self.source.n_o
        if isinstance(o, slice):
            return tuple(self[i] for i in range(n_o)[o])
        if not -n_o <= o < n_o:
            raise IndexError(o)
        letter = self.a * n_o + o % n_o
        return self.source.matrix(letter) if self.part == "M" else self.source.vector(letter)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and len(other) == len(self) and all(x == y for x, y in zip(self, other))

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class LinearPSR:
    """An exact linear PSR.

    Attributes:
        name: the task's name.
        actions, observations: the names, in the POMDP's order.
        core_tests: the tests Q (as index pairs), shortest first.
        core_histories: the histories H whose P(Q|H) is invertible.
        M: ``M[a][o]`` is the |Q|x|Q| matrix whose column q is ``m_aoq`` (nested tuples of
            Fractions; from :func:`build_psr`, a view that makes each letter's Fractions on
            first use from the integer form, equal to the tuples it stands for).
        m: ``m[a][o]`` is the vector ``m_ao`` (likewise).
        initial: the initial prediction vector P(Q|ε).
        discovery: which discovery built it ("complete" or "adl").
        source_fingerprint: :meth:`POMDP.fingerprint` of the model it was built
            from, or None when unknown.
    """

    name: str
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    core_tests: tuple[Encoded, ...]
    core_histories: tuple[Encoded, ...]
    M: Sequence[Sequence[Matrix]]
    m: Sequence[Sequence[Vector]]
    initial: Vector
    discovery: str = "complete"
    source_fingerprint: str | None = None

    @property
    def rank(self) -> int:
        return len(self.core_tests)

    def update(self, prediction: Vector, action: int, observation: int) -> Vector:
        """Eq. (1): P(Q|hao) = p M_ao / (p · m_ao); an impossible step is an error."""
        denominator = dot(prediction, self.m[action][observation])
        if denominator == 0:
            raise ModelError(
                f"step ({self.actions[action]}, {self.observations[observation]}) "
                f"has probability 0 in task {self.name!r}"
            )
        numerator = vec_mat(prediction, self.M[action][observation])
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
        return dot(self.prediction_after(history), self.m_test(test))

    def __getstate__(self) -> dict[str, object]:
        # Cached flint values do not pickle; they are derived again on use.
        return {k: v for k, v in self.__dict__.items() if k not in ("integer_letters", "_float")}

    @cached_property
    def integer_letters(self) -> tuple[tuple[linalg.IntegerMatrix, int], ...]:
        """``[[M_ao, m_ao], [0, 0]]`` of every letter (action-major, as ``POMDP.pairs``; the
        step of the PSR as a linear automaton, :mod:`psrverify.psr.equivalence`) as
        (r + 1) x (r + 1) integer numerators over one positive denominator ``(N, d)``,
        equal to the Fractions exactly.

        A PSR from :func:`build_psr` holds this form and makes its Fractions from it (equal
        by construction); any other PSR (read from JSON, or ``dataclasses.replace``-d with
        new M or m) derives it from its Fractions.
        """
        source = self._integer_source
        if source is not None:
            return tuple(source.letters)
        r = self.rank
        zero = (Fraction(0),) * (r + 1)
        return tuple(
            linalg.ExactMatrix.numer_denom_of([row + (mv,) for row, mv in zip(self.M[a][o], self.m[a][o])] + [zero], r + 1)
            for a in range(len(self.actions))
            for o in range(len(self.observations))
        )

    def to_float(self) -> FloatPSR:
        """The float64 PSR: each exact parameter rounded once (cached).

        Raises :class:`~psrverify.errors.NumericalError` when a parameter is beyond
        float64 (a valid but extreme model, e.g. sensors of accuracy 1e-300):
        the float PSR cannot represent it.
        """
        return self._float

    @property
    def _integer_source(self) -> IntegerLetters | None:
        """The integer letters both ``M`` and ``m`` are made from, if they are."""
        M, m = self.M, self.m
        if isinstance(M, LazyTable) and isinstance(m, LazyTable) and M.source is m.source:
            return M.source
        return None

    @cached_property
    def _float(self) -> FloatPSR:
        r, n_a, n_o = self.rank, len(self.actions), len(self.observations)
        try:
            # int / int is correctly rounded, as float(Fraction) is: the same float64 values,
            # without a Python call per entry.
            if "integer_letters" in self.__dict__ or self._integer_source is not None:
                # (most entries are zero: they need no conversion)
                flat = [
                    int(x) / d if x else 0.0
                    for numerators, d in self.integer_letters
                    for x in linalg.ExactMatrix(numerators).flat()[: r * (r + 1)]
                ]
            else:
                flat = [
                    x.numerator / x.denominator
                    for per_o in zip(self.M, self.m)
                    for mat, vec in zip(*per_o)
                    for row, mv in zip(mat, vec)
                    for x in (*row, mv)
                ]
            initial = np.array([x.numerator / x.denominator for x in self.initial], dtype=np.float64)
        except OverflowError:
            return FloatPSR(
                name=self.name,
                M=self._float_array(self.M, "M"),
                m=self._float_array(self.m, "m"),
                initial=self._float_array(self.initial, "P(Q|ε)"),
            )
        letters = np.array(flat, dtype=np.float64).reshape(n_a, n_o, r, r + 1)
        return FloatPSR(name=self.name, M=letters[..., :r].copy(), m=letters[..., r].copy(), initial=initial)

    def _float_array(self, values: object, what: str) -> np.ndarray:
        if isinstance(values, LazyTable):
            values = tuple(tuple(per_o) for per_o in values)
        try:
            return np.array(values, dtype=np.float64)
        except OverflowError:
            pass
        for index, x in _entries(values):  # name the first entry float64 cannot hold
            try:
                to_float(x, what=f"PSR parameter {what}{index}")
            except NumericalError as err:
                raise NumericalError(
                    f"the float64 PSR of task {self.name!r} cannot represent the model: {err.what}"
                ) from None
        raise AssertionError("unreachable: some entry overflowed")  # pragma: no cover


def _entries(values: object, index: str = "") -> Iterator[tuple[str, Fraction | int]]:
    """The exact leaves of nested tuples, each with its ``[i][j]...`` index."""
    if isinstance(values, Sequence):
        for i, v in enumerate(values):
            yield from _entries(v, f"{index}[{i}]")
    else:
        assert isinstance(values, (Fraction, int)), f"PSR parameter{index} is not exact: {values!r}"
        yield index, values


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

