"""The discounted L2 distance between two models, in closed form (Cortes, Mohri and Rastogi,
"Lp distance and equivalence of probabilistic automata", 2007).

Two models over the same actions and observations (matched by name) define sequence functions
``f(x) = P(o_1 .. o_k | a_1 .. a_k)`` on the words ``x = a_1 o_1 .. a_k o_k``.  With actions
weighted uniformly and each step discounted by ``λ`` (0 < λ < 1), every word weighs
``w(x) = (λ / |A|)^|x|`` and the distance is

    D(A, B)^2 = sum over all words x of w(x) (f_A(x) - f_B(x))^2
              = G(A, A) - 2 G(A, B) + G(B, B),    G(X, Y) = sum_x w(x) f_X(x) f_Y(x).

Both models are linear automata (:mod:`psrverify.psr.automaton`: ``f(x) = i X_x1 .. X_xk e``,
a POMDP's exact step matrices or a PSR's ``[[M_ao, m_ao], [0, 0]]``), so with ``c = λ / |A|``
``G(X, Y) = e_X^T Z e_Y`` where ``Z`` solves the Stein equation

    Z = i_X^T i_Y + c sum_σ X_σ^T Z Y_σ,

one linear system in ``n_X n_Y`` unknowns, ``(I - c K) vec Z = vec(i_X^T i_Y)`` with
``K = sum_σ X_σ^T ⊗ Y_σ^T``.  It is solved exactly over the rationals (python-flint, Dixon's
p-adic lifting) when the system is small enough (:data:`MAX_EXACT_UNKNOWNS`, :data:`MAX_EXACT_TERMS`),
else in float64 by the Neumann series of the Stein map, with a bound where one is proven: for
two POMDPs the words of length k carry at most ``λ^k`` of each ``G``, so the series cut after
K terms is off by at most ``λ^K / (1 - λ)``, plus the rounding of non-negative products
(:func:`_float_gram`).  The
series converges for every pair of valid models (each length's terms sum to at most 2, so
length ``k`` carries at most ``2 λ^k``); the linear system is the series' value whenever it is
non-singular (for POMDPs and the PSRs built from them: module proof in :func:`_exact_gram`).

``by_length[k]`` is the share of ``D^2`` carried by words of length ``k`` (from the same
recursion, ``Z_{k+1} = c sum_σ X_σ^T Z_k Y_σ``), so a user sees *where* two models differ.
``D = 0`` exactly iff the two models give every word the same probability, i.e. iff
``equivalent`` proves them equal (every weight is positive).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import flint
import numpy as np

from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.linalg import fraction_of
from psrverify.pomdp import POMDP
from psrverify.psr.automaton import LinearAutomaton, automaton_of
from psrverify.psr.model import LinearPSR
from psrverify.validation import check_int

__all__ = [
    "DEFAULT_DISCOUNT",
    "MAX_EXACT_UNKNOWNS",
    "MAX_EXACT_TERMS",
    "DEFAULT_LENGTHS",
    "L2Distance",
    "l2_distance",
    "parse_discount",
    "DivergentSeries",
]

#: The default discount λ of :func:`l2_distance`.
DEFAULT_DISCOUNT = Fraction(1, 2)
#: Exact when every Stein system has at most this many unknowns (n_X n_Y) ...
MAX_EXACT_UNKNOWNS = 1600
#: ... and at most this many nonzero products of step entries (the cost of forming K).
MAX_EXACT_TERMS = 4_000_000
#: Word lengths whose share of D^2 is reported one by one (the rest is the tail).
DEFAULT_LENGTHS = 8

Model = POMDP | LinearPSR | LinearAutomaton


@dataclass(frozen=True)
class L2Distance:
    """``squared`` = D(A, B)^2 exactly (None when computed in float64), ``value`` = D as a
    float; ``error_bound``: a proven bound on ``|value^2 - D^2|`` for the float path (0 when
    exact; None when no bound is proven: a PSR side in float64); ``by_length[k]``: the share of
    D^2 carried by words of length k (exact Fractions when exact), ``tail`` the rest."""

    discount: Fraction
    squared: Fraction | None
    value: float
    exact: bool
    error_bound: float | None
    by_length: tuple[Fraction | float, ...]
    tail: Fraction | float
    unknowns: int
    seconds: float

    @property
    def zero(self) -> bool:
        """D = 0, proven (exact path only)."""
        return self.squared == 0


def parse_discount(text: object, where: str = "--discount") -> Fraction:
    """A discount λ with 0 < λ < 1, exactly from its decimal or p/q text."""
    try:
        value = Fraction(str(text).strip())
    except (ValueError, ZeroDivisionError):
        raise PsrVerifyError(f"expected a number 0 < λ < 1 (a decimal or p/q), got {str(text)[:40]!r}", where=where) from None
    if not 0 < value < 1:
        raise PsrVerifyError(f"expected 0 < λ < 1, got {value}", where=where)
    return value


class DivergentSeries(PsrVerifyError):
    """The distance's series diverges: a model predicts with growing numbers (a learned PSR
    that is not a valid one), so D is infinite at this discount."""


def _stein(z: np.ndarray, xs: Sequence[Any], ys: Sequence[Any]) -> np.ndarray:
    """One step of the Stein map without its factor: ``sum_σ X_σ^T Z Y_σ`` (dense or sparse steps)."""
    out = np.zeros_like(z)
    for xm, ym in zip(xs, ys):
        out += np.asarray(xm.T @ (z @ ym))
    return out


def _growth(a: LinearAutomaton, c: float, rounds: int = 200) -> float:
    """An estimate of how fast ``c^k sum_{|x|=k} (i X_x)^T (i X_x)`` grows with k (its norm's
    geometric ratio over the last half of ``rounds`` steps of the Stein map): the series of
    ``G(X, X)`` converges when it is below 1."""
    steps = _float_steps(a)
    ini = np.array([float(fraction_of(v)) for v in a.initial.entries()])
    z = np.outer(ini, ini)
    logs = []
    for _ in range(rounds):
        nxt = _stein(z, steps, steps)
        norm = float(np.abs(nxt).max()) * c
        if norm == 0.0 or not math.isfinite(norm):
            return 0.0 if norm == 0.0 else math.inf
        logs.append(math.log(norm))
        z = nxt * c / norm
    half = len(logs) // 2
    return math.exp(sum(logs[half:]) / (len(logs) - half))


def _automaton(model: Model) -> LinearAutomaton:
    return model if isinstance(model, LinearAutomaton) else automaton_of(model)


def _aligned(a: LinearAutomaton, b: LinearAutomaton) -> list[int]:
    """For each letter of ``a`` (a·|O| + o), the letter of ``b`` with the same names."""
    if set(a.actions) != set(b.actions) or set(a.observations) != set(b.observations) or len(a.actions) != len(
        b.actions
    ) or len(a.observations) != len(b.observations):
        raise PsrVerifyError(
            f"the distance compares models over the same actions and observations: A has {list(a.actions)} / "
            f"{list(a.observations)}, B has {list(b.actions)} / {list(b.observations)}"
        )
    act = {name: i for i, name in enumerate(b.actions)}
    obs = {name: i for i, name in enumerate(b.observations)}
    return [b.letter(act[x], obs[y]) for x in a.actions for y in a.observations]


def _entries(matrix: flint.fmpz_mat) -> list[tuple[int, int, int]]:
    """The nonzero (row, col, value) of an integer matrix."""
    n, m = matrix.nrows(), matrix.ncols()
    flat = [int(x) for x in matrix.entries()]
    return [(k // m, k % m, v) for k, v in enumerate(flat) if v] if n and m else []


@dataclass(frozen=True)
class _Pair:
    """Two automata with letters aligned: ``x_steps[l]`` and ``y_steps[l]`` read the same letter."""

    x: LinearAutomaton
    y: LinearAutomaton
    y_letter: tuple[int, ...]

    @property
    def unknowns(self) -> int:
        return self.x.dimension * self.y.dimension

    def terms(self) -> int:
        """Nonzero products forming K: sum over letters of nnz(X_σ) nnz(Y_σ)."""
        nx = [len(_entries(m)) for m, _ in self.x.integer_steps]
        ny = [len(_entries(m)) for m, _ in self.y.integer_steps]
        return sum(nx[l] * ny[self.y_letter[l]] for l in range(len(nx)))


def _exact_gram(pair: _Pair, c: Fraction) -> Fraction:
    """``G(X, Y)`` exactly.

    ``(q L I - p S) z = q L vec(C)`` with ``c = p/q``, ``S = L K`` integer (``L`` the lcm of the
    letters' denominator products).  Why the solution is the series' value: ``vec(C)^T``-side
    reachable vectors ``u_x = (i_X X_x) ⊗ (i_Y Y_x)`` span a subspace ``R`` invariant under
    ``K^T``; the series ``sum c^k K^k vec(C)`` converges on it because, for a POMDP (and a PSR
    built from one, whose reachable vectors are a linear image of the POMDP's that commutes with
    the steps), ``c K`` restricted there has spectral radius at most λ < 1.  The Neumann series
    on R is then a solution of the system, the only one when the matrix is non-singular.
    """
    x, y = pair.x, pair.y
    nx, ny = x.dimension, y.dimension
    n = nx * ny
    dens = [dx * y.integer_steps[pair.y_letter[l]][1] for l, (_, dx) in enumerate(x.integer_steps)]
    lcm = 1
    for d in dens:
        lcm = lcm * d // math.gcd(lcm, d)
    acc: dict[tuple[int, int], int] = {}
    for l, (xm, _) in enumerate(x.integer_steps):
        scale = lcm // dens[l]
        ys = _entries(y.integer_steps[pair.y_letter[l]][0])
        for i, j, a in _entries(xm):  # X_σ[i, j]: entry (j, i) of X_σ^T
            for k, m, b in ys:  # (X^T ⊗ Y^T)[(j, m), (i, k)] = X[i, j] Y[k, m]
                key = (j * ny + m, i * ny + k)
                acc[key] = acc.get(key, 0) + a * b * scale
    p, q = c.numerator, c.denominator
    entries = {key: -p * v for key, v in acc.items()}
    for d in range(n):
        entries[(d, d)] = entries.get((d, d), 0) + q * lcm
    system = flint.fmpz_mat(n, n)
    for (r, col), v in entries.items():
        system[r, col] = v
    ix = [fraction_of(v) for v in x.initial.entries()]
    iy = [fraction_of(v) for v in y.initial.entries()]
    rhs = flint.fmpq_mat(n, 1, [flint.fmpq(q * lcm) * flint.fmpq(a.numerator, a.denominator) * flint.fmpq(b.numerator, b.denominator) for a in ix for b in iy])
    try:
        z = flint.fmpq_mat(system).solve(rhs)
    except ZeroDivisionError:
        raise PsrVerifyError(
            f"the Stein system of {x.name!r} and {y.name!r} is singular at this discount: the series has no "
            "closed form here (try another --discount)"
        ) from None
    fx: list[Fraction] = [fraction_of(v) for v in x.final.entries()]
    fy: list[Fraction] = [fraction_of(v) for v in y.final.entries()]
    total = Fraction(0)
    zs: list[Fraction] = [fraction_of(v) for v in z.entries()]
    for i, ex in enumerate(fx):
        if ex:
            for j, ey in enumerate(fy):
                if ey:
                    total += ex * ey * zs[i * ny + j]
    return total


def _float_steps(a: LinearAutomaton) -> list[np.ndarray]:
    return [np.array([[int(v) for v in row] for row in m.tolist()], dtype=np.float64) / den for m, den in a.integer_steps]


def _float_gram(pair: _Pair, c: float, lengths: int, proven: bool) -> tuple[float, float | None, list[float]]:
    """``G(X, Y)`` in float64 by the Neumann series of the Stein map (``Z_{k+1} = c sum_σ
    X_σ^T Z_k Y_σ``, ``G = sum_k e_X^T Z_k e_Y``) to ``K`` terms, the first ``lengths`` of them
    (each length's term), and, when ``proven`` (both POMDPs), a bound on the error: for POMDPs
    the term of length k is at most ``λ^k`` (``sum_{|x| = k} |A|^-k f_X f_Y <= 1``), so the tail
    is at most ``λ^K / (1 - λ)``; rounding in products and sums of non-negative floats adds at
    most ``(n + 1) ε`` per factor, ``(n + 1) ε sum_k (k + 1) term_k`` in all (first order)."""
    lam = c * len(pair.x.actions)
    K = min(4000, max(lengths, int(math.ceil(math.log(1e-17 * (1.0 - lam)) / math.log(lam))) + 1))
    xs, ys = _stepper(pair.x), _stepper(pair.y)
    ys = [ys[l] for l in pair.y_letter]
    ix = np.array([float(fraction_of(v)) for v in pair.x.initial.entries()])
    iy = np.array([float(fraction_of(v)) for v in pair.y.initial.entries()])
    ex = np.array([float(fraction_of(v)) for v in pair.x.final.entries()])
    ey = np.array([float(fraction_of(v)) for v in pair.y.final.entries()])
    z = np.outer(ix, iy)
    terms: list[float] = []
    for _ in range(K):
        terms.append(float(ex @ z @ ey))
        z = c * _stein(z, xs, ys)
        if not np.isfinite(z).all():
            raise DivergentSeries(f"the series of D overflows for {pair.x.name!r} and {pair.y.name!r}")
    value = math.fsum(terms)
    if not proven:
        return value, None, terms[:lengths]
    eps = float(np.finfo(np.float64).eps)
    n = max(pair.x.dimension, pair.y.dimension) + 1
    rounding = n * eps * math.fsum((k + 1) * abs(t) for k, t in enumerate(terms))
    return value, lam**K / (1.0 - lam) + rounding, terms[:lengths]


def _stepper(a: LinearAutomaton) -> list[Any]:
    """The float steps, dense up to 400 states, else scipy.sparse CSR."""
    steps = _float_steps(a)
    if a.dimension <= 400:
        return steps
    from scipy import sparse

    return [sparse.csr_matrix(m) for m in steps]


def _length_terms(pair: _Pair, c: Fraction, lengths: int) -> list[Fraction]:
    """``sum_{|x| = k} w(x) f_X(x) f_Y(x)`` for k = 0..lengths-1, exactly:
    ``e_X^T Z_k e_Y`` with ``Z_0 = i_X^T i_Y``, ``Z_{k+1} = c sum_σ X_σ^T Z_k Y_σ``."""
    xs = [flint.fmpq_mat(m) / den for m, den in pair.x.integer_steps]
    ys = [flint.fmpq_mat(m) / den for m, den in pair.y.integer_steps]
    z = pair.x.initial.transpose() * pair.y.initial
    out = []
    cq = flint.fmpq(c.numerator, c.denominator)
    for _ in range(lengths):
        out.append(fraction_of((pair.x.final.transpose() * z * pair.y.final)[0, 0]))
        nxt = flint.fmpq_mat(z.nrows(), z.ncols())
        for l, xm in enumerate(xs):
            nxt += xm.transpose() * z * ys[pair.y_letter[l]]
        z = nxt * cq
    return out


def l2_distance(
    a: Model,
    b: Model,
    *,
    discount: Fraction | int | str = DEFAULT_DISCOUNT,
    exact: bool | None = None,
    lengths: int = DEFAULT_LENGTHS,
) -> L2Distance:
    """D(A, B) (module docstring) at ``discount`` λ; ``exact``: force the exact (True) or the
    float64 (False) path, None chooses by size; ``lengths``: word lengths reported one by one."""
    start = time.perf_counter()
    lam = parse_discount(discount, "discount") if not isinstance(discount, Fraction) else discount
    if not 0 < lam < 1:
        raise InvalidArgument(f"discount must be 0 < λ < 1, got {lam}")
    check_int("lengths", lengths, min_value=0)
    xa, xb = _automaton(a), _automaton(b)
    to_b = _aligned(xa, xb)
    identity = list(range(len(xa.integer_steps)))
    to_a = [0] * len(to_b)
    for l, m in enumerate(to_b):
        to_a[m] = l
    pairs = (_Pair(xa, xa, tuple(identity)), _Pair(xa, xb, tuple(to_b)), _Pair(xb, xb, tuple(range(len(xb.integer_steps)))))
    c = lam / len(xa.actions)
    for side in (xa, xb):
        if side.kind not in ("POMDP", "PSR"):  # POMDPs and their PSRs converge for every λ < 1
            growth = _growth(side, float(c))
            if not growth < 0.999:
                raise DivergentSeries(
                    f"the series of D diverges for {side.name!r} at λ = {lam}: its predictions grow by ~{growth:.3g} a "
                    "step (weighted), so it is no valid PSR; the distance is infinite"
                )
    unknowns = max(p.unknowns for p in pairs)
    if exact is None:
        exact = unknowns <= MAX_EXACT_UNKNOWNS and max(p.terms() for p in pairs) <= MAX_EXACT_TERMS
    weights = (1, -2, 1)
    if exact:
        grams = [_exact_gram(p, c) for p in pairs]
        squared = sum((w * g for w, g in zip(weights, grams)), Fraction(0))
        terms = [_length_terms(p, c, lengths) for p in pairs]
        per = [sum((w * t[k] for w, t in zip(weights, terms)), Fraction(0)) for k in range(lengths)]
        shares: tuple[Fraction | float, ...] = tuple(x / squared if squared else Fraction(0) for x in per)
        tail: Fraction | float = (1 - sum(shares, Fraction(0))) if squared else Fraction(0)
        value = math.sqrt(squared) if squared >= 0 else math.nan
        return L2Distance(lam, squared, value, True, 0.0, shares, tail, unknowns, time.perf_counter() - start)
    proven = isinstance(a, POMDP) and isinstance(b, POMDP)
    floats = [_float_gram(p, float(c), lengths, proven) for p in pairs]
    sq = sum(w * g for w, (g, _, _) in zip(weights, floats))
    bound = sum(abs(w) * (e or 0.0) for w, (_, e, _) in zip(weights, floats)) if proven else None
    fper = [sum(w * t[k] for w, (_, _, t) in zip(weights, floats)) for k in range(lengths)]
    fshares = tuple(x / sq if sq > 0 else 0.0 for x in fper)
    return L2Distance(
        lam, None, math.sqrt(max(sq, 0.0)), False, bound, fshares, (1.0 - sum(fshares)) if sq > 0 else 0.0, unknowns,
        time.perf_counter() - start,
    )


def brute_force_squared(a: Model, b: Model, discount: Fraction, length: int) -> Fraction:
    """``sum over words of length <= length of w(x) (f_A(x) - f_B(x))^2``, word by word (for tests:
    the closed form minus this is the tail, at most ``2 λ^(length+1) / (1 - λ)``)."""
    xa, xb = _automaton(a), _automaton(b)
    to_b = _aligned(xa, xb)
    c = discount / len(xa.actions)
    letters = len(xa.integer_steps)
    total = Fraction(0)
    frontier: list[tuple[Sequence[int], Fraction]] = [((), Fraction(1))]
    for k in range(length + 1):
        nxt: list[tuple[Sequence[int], Fraction]] = []
        for word, weight in frontier:
            fa = _value(xa, word)
            fb = _value(xb, [to_b[l] for l in word])
            total += weight * (fa - fb) ** 2
            if k < length and (fa or fb):
                nxt.extend(((*word, l), weight * c) for l in range(letters))
        frontier = nxt
    return total


def _value(a: LinearAutomaton, word: Sequence[int]) -> Fraction:
    vector = a.initial
    for l in word:
        vector = vector * a.steps[l]
    return fraction_of((vector * a.final)[0, 0])
