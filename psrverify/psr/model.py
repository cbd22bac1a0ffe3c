"""The linear PSR <O, A, Q, M_ao, m_ao, P(Q|ε)> of paper sec. 3.1, exact and float.

Row-vector convention: the prediction vector ``p = P(Q|h)`` is a row; the
column of ``M_ao`` for core test ``q`` is ``m_aoq``, so ``P(aoQ|h) = p M_ao``
and ``P(ao|h) = p · m_ao``.  The update of Eq. (1) is then
``P(Q|hao) = p M_ao / (p · m_ao)`` and Eq. (2) reads
``m_t = M_{a1o1} M_{a2o2} ... m_{akok}``.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from math import lcm
from pathlib import Path

import numpy as np

from psrverify import linalg
from psrverify.errors import InvalidArgument, ModelError, NumericalError, PsrVerifyError
from psrverify.notation import format_pairs, format_paper, is_paper_label
from psrverify.numeric import parse_exact, to_float
from psrverify.pomdp import POMDP, Encoded

__all__ = ["LinearPSR", "FloatPSR", "build_psr", "psr_to_json", "psr_from_json", "PSR_FORMAT"]

#: The ``"format"`` value of a saved PSR (:meth:`LinearPSR.save`).
PSR_FORMAT = "psrverify-psr/1"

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


class _Letters:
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
        return (_Letters._restore, (flat, self.n_o, self.r))

    @staticmethod
    def _restore(flat: Sequence[tuple[int, int, list[int], int]], n_o: int, r: int) -> _Letters:
        return _Letters(tuple((linalg.ExactMatrix.from_flat(k, c, xs).rep, d) for k, c, xs, d in flat), n_o, r)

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


class _LazyTable(Sequence):
    """``M`` (``part="M"``) or ``m`` of a :class:`LinearPSR` indexed ``[a][o]`` like the
    nested tuples it stands for, and equal to them; see :class:`_Letters`."""

    __slots__ = ("source", "part", "n_a")

    def __init__(self, source: _Letters, part: str, n_a: int) -> None:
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

    def __init__(self, source: _Letters, part: str, a: int) -> None:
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
    def _integer_source(self) -> _Letters | None:
        """The integer letters both ``M`` and ``m`` are made from, if they are."""
        M, m = self.M, self.m
        if isinstance(M, _LazyTable) and isinstance(m, _LazyTable) and M.source is m.source:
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
        if isinstance(values, _LazyTable):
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

    # ------------------------------------------------------------ saving
    def save(self, path: str | os.PathLike[str], *, source: POMDP | None = None, arrays: bool = True) -> None:
        """Write the exact PSR as JSON (format ``psrverify-psr/1``, see :func:`psr_to_json`)
        and, with ``arrays``, its float64 arrays beside it (``path.with_suffix('.npz')``).

        ``source`` (the model it was built from) records its fingerprint when the
        PSR does not carry one.  Nothing is written if the float arrays cannot be
        formed (:class:`~psrverify.errors.NumericalError`; pass ``arrays=False``).
        """
        target = Path(path)
        text = psr_to_json(self, source=source)
        blob = _npz_bytes(self.to_float()) if arrays else None
        _write_atomic(target, text)
        if blob is not None:
            _write_atomic(target.with_suffix(".npz"), blob)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> LinearPSR:
        """Read a PSR written by :meth:`save`, validating every key (shapes, names, numbers);
        a bad file raises :class:`~psrverify.errors.ModelError` naming the file and key."""
        target = Path(path)
        try:
            text = target.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ModelError(f"cannot read the saved PSR: {err}", where=str(target)) from None
        return psr_from_json(text, where=str(target))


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


def build_psr(
    model: POMDP, *, discovery: str = "complete", progress: Callable[[int, int], None] | None = None
) -> LinearPSR:
    """The exact linear PSR of ``model`` from its certified complete discovery
    (``discovery="complete"``, the default) or from the paper's ADL (``"adl"``).

    With X = P(Q|H) (core histories x core tests, rows unnormalised),
    m_t = X^{-1} P(t|H) (paper sec. 4.1); so ``M_ao = X^{-1} B_H M_ao U_Q`` and
    ``m_ao = X^{-1} B_H M_ao 1`` where B_H are the core histories' beliefs and
    U_Q the core tests' outcome vectors.

    Everything is integer: with U' = L U_Q over the common denominator L of the outcome
    vectors, a step M_ao = S_ao / s_ao and E the reduced row echelon form of B_H (primitive
    integer rows; any basis of B_H's span gives the same M_ao, and E's entries are far
    smaller), ``[M_ao | m_ao] = (E U')^{-1} E S_ao [U' | L 1] / s_ao``: one integer adjugate
    over a determinant, then per letter one integer product and one reduction.  The PSR
    keeps these integer letters; each letter's Fractions (``M``, ``m``) are made when first
    read.  The products ``E S_ao [U' | L 1]`` are kept for the proof
    (:func:`psrverify.psr.equivalence.psr_matches_pomdp`), which checks them against the
    PSR returned here.  ``progress(letters done, letters)`` follows the solve.
    """
    from psrverify.psr.adl import adl_basis
    from psrverify.psr.certified import belief_blocks, integer_steps, letter_images, outcomes, reduced_blocks
    from psrverify.psr.closure import exact_basis

    if discovery == "complete":
        basis = exact_basis(model)
    elif discovery == "adl":
        basis = adl_basis(model)
    else:
        raise InvalidArgument(f"discovery must be 'complete' or 'adl', got {discovery!r}")
    found = basis.discovery
    r, n = found.rank, model.n_states
    if r == 0:
        raise ModelError(f"task {model.name!r} has a system-dynamics matrix of rank 0")
    # Rows scaled by positive rationals (harmless: X^{-1} B_H is invariant).  Complete
    # discovery's core beliefs are one block of its certified basis: their products are
    # shared with the proof (psr_matches_pomdp), which checks every block.
    shared = discovery == "complete" and basis.belief_basis is not None
    beliefs = belief_blocks(model)[0] if shared else reduced_blocks(basis.belief_rows, range(r), ())[0]
    tests = outcomes(model, found.core_tests)
    images = letter_images(model, beliefs, found.core_tests)
    adjugate, determinant = linalg.ExactMatrix(beliefs * tests.scaled).inv_den()
    # A zero row below the adjugate gives the automaton's step [[M, m], [0, 0]] directly.
    adjugate = linalg.ExactMatrix(adjugate).padded(r + 1)
    # [M_ao | m_ao] = N / d, each entry reduced by flint, kept as numerators over their least
    # common denominator (what the proof and the float PSR read); Fractions are made per
    # letter only when asked for (LinearPSR.M, .m).
    solved = []
    for image, (_, step_den) in zip(images, integer_steps(model)):
        solved.append(linalg.ExactMatrix(linalg.ExactMatrix(adjugate * image).divided(determinant * step_den)).numer_denom())
        if progress is not None:
            progress(len(solved), len(images))
    letters = _Letters(tuple(solved), model.n_observations, r)
    start = linalg.ExactMatrix.from_fractions([model.start]).rep
    initial = linalg.ExactMatrix(start * linalg.ExactMatrix(tests.scaled).divided_columns([tests.common] * r)).to_fractions()[0]
    psr = LinearPSR(
        name=model.name,
        actions=model.actions,
        observations=model.observations,
        core_tests=found.core_tests,
        core_histories=found.core_histories,
        M=_LazyTable(letters, "M", model.n_actions),
        m=_LazyTable(letters, "m", model.n_actions),
        initial=initial,
        discovery=discovery,
        source_fingerprint=model.fingerprint(),
    )
    return psr


# ---------------------------------------------------------------- the saved form
def _write_atomic(path: Path, data: str | bytes) -> None:
    from psrverify.io import write_atomic  # the package's one atomic writer

    write_atomic(path, data)


def _npz_bytes(fpsr: FloatPSR) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, M=fpsr.M, m=fpsr.m, initial=fpsr.initial)
    return buffer.getvalue()


def _q(x: Fraction) -> str:
    return str(x)  # "p/q", or "p" for an integer


def _uses_paper_notation(psr: LinearPSR) -> bool:
    return all(a.isalpha() for a in psr.actions) and all(is_paper_label(o) for o in psr.observations)


def psr_to_json(psr: LinearPSR, *, source: POMDP | None = None) -> str:
    """The saved form of an exact PSR (format ``psrverify-psr/1``), as JSON text.

    Keys: ``format``; ``name``; ``discovery`` ("complete" or "adl"); ``rank``;
    ``source`` {``fingerprint``: sha256 of the model, :meth:`POMDP.fingerprint`, or
    null}; ``actions``, ``observations`` (names, in order: they index M and m);
    ``core_tests``, ``core_histories`` (lists of [action, observation] name pairs)
    with ``core_tests_paper``/``core_histories_paper`` (the paper's notation, or
    ``a:o`` pairs when the names do not fit it); ``initial`` = P(Q|ε) (r exact
    numbers); ``M`` (``M[a][o]`` is r x r, column q is m_aoq, so P(aoQ|h) = P(Q|h) M_ao)
    and ``m`` (``m[a][o]`` is m_ao, r numbers).  Every number is an exact rational
    as a string, ``"p/q"`` or ``"p"``.
    """
    fingerprint = psr.source_fingerprint or (source.fingerprint() if source is not None else None)
    describe = format_paper if _uses_paper_notation(psr) else format_pairs

    def named(steps: Encoded) -> list[list[str]]:
        return [[psr.actions[a], psr.observations[o]] for a, o in steps]

    def text(steps: Encoded) -> str:
        return describe(tuple((psr.actions[a], psr.observations[o]) for a, o in steps)) if steps else "ε"

    document = {
        "format": PSR_FORMAT,
        "name": psr.name,
        "discovery": psr.discovery,
        "rank": psr.rank,
        "source": {"fingerprint": fingerprint},
        "actions": list(psr.actions),
        "observations": list(psr.observations),
        "core_tests": [named(t) for t in psr.core_tests],
        "core_tests_paper": [text(t) for t in psr.core_tests],
        "core_histories": [named(h) for h in psr.core_histories],
        "core_histories_paper": [text(h) for h in psr.core_histories],
        "initial": [_q(x) for x in psr.initial],
        "M": [[[[_q(x) for x in row] for row in mat] for mat in per_o] for per_o in psr.M],
        "m": [[[_q(x) for x in vec] for vec in per_o] for per_o in psr.m],
    }
    return json.dumps(document, ensure_ascii=False, indent=1) + "\n"


class _Reader:
    """Validation of a saved PSR: every error names the file and the key."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, key: str, what: str) -> ModelError:
        return ModelError(f"{key}: {what}", where=self.where)

    def get(self, doc: dict[str, object], key: str, kind: type) -> object:
        if key not in doc:
            raise self.fail(key, "missing")
        value = doc[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise self.fail(key, f"expected {kind.__name__}, got {type(value).__name__}")
        return value

    def names(self, doc: dict[str, object], key: str) -> tuple[str, ...]:
        values = self.get(doc, key, list)
        assert isinstance(values, list)
        if not values or not all(isinstance(v, str) for v in values):
            raise self.fail(key, "expected a non-empty list of names")
        if len(set(values)) != len(values):
            raise self.fail(key, "a name is used twice")
        return tuple(values)

    def number(self, value: object, key: str) -> Fraction:
        if not isinstance(value, str):
            raise self.fail(key, f"expected an exact number as a string (\"p/q\"), got {value!r:.40}")
        try:
            return parse_exact(value, where=None, what="number", error=ModelError)
        except PsrVerifyError as err:
            raise self.fail(key, err.what) from None

    def vector(self, value: object, size: int, key: str) -> Vector:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"expected a list of {size} numbers")
        return tuple(self.number(x, f"{key}[{i}]") for i, x in enumerate(value))

    def steps(self, value: object, key: str, actions: Sequence[str], observations: Sequence[str]) -> Encoded:
        if not isinstance(value, list):
            raise self.fail(key, "expected a list of [action, observation] pairs")
        out = []
        for i, pair in enumerate(value):
            if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
                raise self.fail(f"{key}[{i}]", "expected an [action, observation] pair of names")
            if pair[0] not in actions:
                raise self.fail(f"{key}[{i}]", f"unknown action {pair[0]!r}")
            if pair[1] not in observations:
                raise self.fail(f"{key}[{i}]", f"unknown observation {pair[1]!r}")
            out.append((actions.index(pair[0]), observations.index(pair[1])))
        return tuple(out)

    def per_pair(self, value: object, key: str, n_a: int, n_o: int) -> list[list[object]]:
        if not isinstance(value, list) or len(value) != n_a or not all(isinstance(v, list) and len(v) == n_o for v in value):
            raise self.fail(key, f"expected {n_a} lists (one per action) of {n_o} entries (one per observation)")
        return value


def psr_from_json(text: str, *, where: str = "<string>") -> LinearPSR:
    """A :class:`LinearPSR` from its saved form (:func:`psr_to_json`), fully validated."""
    reader = _Reader(where)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ModelError(f"not JSON: {err}", where=where) from None
    if not isinstance(doc, dict):
        raise ModelError("expected a JSON object", where=where)
    if doc.get("format") != PSR_FORMAT:
        raise reader.fail("format", f"expected {PSR_FORMAT!r}, got {doc.get('format')!r:.60}")
    name = reader.get(doc, "name", str)
    discovery = reader.get(doc, "discovery", str)
    if discovery not in ("complete", "adl"):
        raise reader.fail("discovery", f"expected 'complete' or 'adl', got {discovery!r:.40}")
    rank = reader.get(doc, "rank", int)
    assert isinstance(rank, int)
    if rank < 1:
        raise reader.fail("rank", f"expected a positive rank, got {rank}")
    source = reader.get(doc, "source", dict)
    assert isinstance(source, dict)
    fingerprint = source.get("fingerprint")
    if fingerprint is not None and not (
        isinstance(fingerprint, str) and len(fingerprint) == 64 and all(c in "0123456789abcdef" for c in fingerprint)
    ):
        raise reader.fail("source.fingerprint", "expected a sha256 as 64 hex digits, or null")
    actions, observations = reader.names(doc, "actions"), reader.names(doc, "observations")
    n_a, n_o = len(actions), len(observations)
    found: dict[str, tuple[Encoded, ...]] = {}
    for key in ("core_tests", "core_histories"):
        value = reader.get(doc, key, list)
        assert isinstance(value, list)
        if len(value) != rank:
            raise reader.fail(key, f"expected {rank} entries (the rank), got {len(value)}")
        found[key] = tuple(reader.steps(x, f"{key}[{i}]", actions, observations) for i, x in enumerate(value))
    core_tests, core_histories = found["core_tests"], found["core_histories"]
    if any(not t for t in core_tests):
        raise reader.fail("core_tests", "a core test is empty")
    initial = reader.vector(doc.get("initial"), rank, "initial")
    M_rows = reader.per_pair(doc.get("M"), "M", n_a, n_o)
    m_rows = reader.per_pair(doc.get("m"), "m", n_a, n_o)
    M = []
    for a in range(n_a):
        per_o = []
        for o in range(n_o):
            mat = M_rows[a][o]
            key = f"M[{a}][{o}]"
            if not isinstance(mat, list) or len(mat) != rank:
                raise reader.fail(key, f"expected a {rank} x {rank} matrix")
            per_o.append(tuple(reader.vector(row, rank, f"{key}[{i}]") for i, row in enumerate(mat)))
        M.append(tuple(per_o))
    m = tuple(tuple(reader.vector(m_rows[a][o], rank, f"m[{a}][{o}]") for o in range(n_o)) for a in range(n_a))
    return LinearPSR(
        name=str(name),
        actions=actions,
        observations=observations,
        core_tests=core_tests,
        core_histories=core_histories,
        M=tuple(M),
        m=m,
        initial=initial,
        discovery=str(discovery),
        source_fingerprint=fingerprint,
    )
