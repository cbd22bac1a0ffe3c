"""Offsets in belief space (paper sec. 6, "searching in belief space instead of histories"):
the source *belief* that best matches the target's projection, in closed form.

Algorithm 3 searches, for each source, a history offset ``H_o`` whose projection
``chi^S(V, H_o)`` matches the target's ``chi^T(V, h)``.  Here the search is over the
**simplex of the source's states** instead: every probability vector ``b`` over the
source's states (not only the beliefs some history reaches, nor their convex hull).
With ``U_V`` the source POMDP's outcome vectors of the validating tests (``[|S|, |V|]``,
row s is ``P(V | s)``), a belief predicts

    chi^S(V, b) = b U_V,

linear in b.  A belief has no probability of occurrence, so its fitness is the
variant's with ``P = 1``; a history's belief lies in the simplex and its fitness carries
a factor ``P(h) <= 1``, so the belief optimum is at least as good as every history offset.

``product``: ``f(b) = (b U_V) · chi^T = b · w`` with ``w = U_V chi^T``.
    **Claim**: the maximum over the simplex is ``max_s w_s``, at the vertex ``e_s`` (a state).
    *Proof*: for ``b >= 0`` with ``sum b = 1``, ``b · w = sum_s b_s w_s <= (sum_s b_s) max_s w_s
    = max_s w_s``, and ``e_s`` attains it.  An LP over the simplex is solved by its best
    vertex; no simplex method is needed.  (``paper``, ``1 / max(b · w, floor)``, is the same
    linear function minimised: the worst vertex.)
``distance``: ``f(b) = 1 / (1 + ||b U_V - chi^T||)`` is maximal iff the squared distance
    ``||b U_V - chi^T||²`` (a convex quadratic in b) is minimal: the nearest point to chi^T
    of the polytope ``conv{P(V | s)}``.  Solved exactly in rationals by Wolfe's
    minimum-norm-point algorithm (a finite active-set method: each corral is affinely
    independent, at most ``|V| + 1`` points, one exact linear solve per step), and
    :func:`optimality_holds` checks the KKT conditions exactly: ``x*`` is optimal iff
    ``(x* - chi^T) · (P(V|s) - x*) >= 0`` for every state s.
``cosine`` is a ratio of a linear function and a norm (not an LP or a convex QP): refused.

The source's policy then acts on the PSR state of the belief, ``P(Q | b) = b U`` with U the
core tests' outcome vectors (exact).  It is the PSR state of b in the PSR's sense (every
test predicted by ``P(Q|b) m_t``) when b lies in the span of the reachable beliefs — always
when they span all of R^|S|; a vertex outside that span has exact core-test predictions, from
which the PSR extrapolates linearly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.linalg import ExactMatrix
from psrverify.pomdp import POMDP, Encoded
from psrverify.transfer.fitness import DOT_FLOOR, fitness_from_projections
from psrverify.transfer.offsets import Offset
from psrverify.validation import check_one_of, is_exact

__all__ = [
    "BELIEF_VARIANTS",
    "BeliefOffsetProblem",
    "BeliefOffset",
    "belief_offset",
    "product_belief_offset",
    "distance_belief_offset",
    "optimality_holds",
    "product_belief_states",
    "belief_decision",
]

#: The fitness variants with a closed-form (or exact finite) optimum over the simplex.
BELIEF_VARIANTS = ("product", "paper", "distance")

Vector = tuple[Fraction, ...]


def _dot(u: Sequence[Fraction], v: Sequence[Fraction]) -> Fraction:
    return sum((x * y for x, y in zip(u, v) if x and y), Fraction(0))


def _combine(weights: Sequence[Fraction], rows: Sequence[Sequence[Fraction]], width: int) -> Vector:
    """``sum_i weights_i rows_i``: a belief times a matrix (``width`` columns), exactly."""
    if not width:
        return ()
    product = ExactMatrix.from_fractions([list(weights)]).rep * ExactMatrix.from_fractions(rows).rep
    return ExactMatrix(product).to_fractions()[0]


@dataclass(frozen=True, eq=False)
class BeliefOffsetProblem:
    """One source's side of the belief-space offset: its states' predictions, exactly.

    Attributes:
        name: the source task's name.
        state_projection: U_V, ``[|S|, |V|]``: row s is ``P(V | s)`` (the validating tests'
            outcome vectors as columns).
        core_outcomes: U, ``[|S|, r]``: row s is ``P(Q | s)`` for the PSR's core tests Q.
    """

    name: str
    state_projection: tuple[Vector, ...]
    core_outcomes: tuple[Vector, ...]

    @classmethod
    def create(cls, model: POMDP, core_tests: Sequence[Encoded], validating: Sequence[Encoded]) -> BeliefOffsetProblem:
        """From the source POMDP, its PSR's core tests and the validating tests (both in the
        source's indices, as :func:`~psrverify.transfer.projection.encode_tests` gives them)."""
        if not validating:
            raise InvalidArgument(f"a belief offset of {model.name!r} needs at least one validating test")
        columns = [model.outcome_vector(tuple(v)) for v in validating]
        core = [model.outcome_vector(tuple(q)) for q in core_tests]
        return cls(
            name=model.name,
            state_projection=tuple(tuple(col[s] for col in columns) for s in range(model.n_states)),
            core_outcomes=tuple(tuple(col[s] for col in core) for s in range(model.n_states)),
        )

    @property
    def n_states(self) -> int:
        return len(self.state_projection)

    @property
    def n_validating(self) -> int:
        return len(self.state_projection[0])

    @cached_property
    def float_projection(self) -> np.ndarray:
        """U_V in float64 (for the batched decision, :func:`product_belief_states`)."""
        return np.array([[float(x) for x in row] for row in self.state_projection], dtype=np.float64)

    @cached_property
    def float_core_outcomes(self) -> np.ndarray:
        """U in float64: row s is the PSR state of the vertex ``e_s``."""
        return np.array([[float(x) for x in row] for row in self.core_outcomes], dtype=np.float64)

    def projection(self, belief: Sequence[Fraction]) -> Vector:
        """chi^S(V, b) = b U_V."""
        return _combine(belief, self.state_projection, self.n_validating)

    def prediction(self, belief: Sequence[Fraction]) -> Vector:
        """The PSR state P(Q | b) = b U."""
        return _combine(belief, self.core_outcomes, len(self.core_outcomes[0]) if self.core_outcomes else 0)


@dataclass(frozen=True, eq=False)
class BeliefOffset:
    """A belief-space offset: the optimal source belief and what it does.

    Attributes:
        variant: the fitness variant it optimises.
        belief: b*, a probability vector over the source's states (exact).
        prediction: P(Q | b*) = b* U, the PSR state the source's policy acts on.
        projection: chi^S(V, b*) = b* U_V.
        value: the exact objective: ``b* U_V · chi^T`` (``product``, ``paper``) or the squared
            distance ``||b* U_V - chi^T||²`` (``distance``).
        fitness: the variant's fitness with ``P = 1`` (float; ``distance`` takes a square root).
        steps: major and minor cycles of Wolfe's algorithm (``distance``; 0 for the vertex argument).
    """

    variant: str
    belief: Vector
    prediction: Vector
    projection: Vector
    value: Fraction
    fitness: float
    steps: int = 0


def _check_target(problem: BeliefOffsetProblem, chi_target: Sequence[object]) -> Vector:
    if len(chi_target) != problem.n_validating:
        raise InvalidArgument(
            f"chi_target has {len(chi_target)} entries, source {problem.name!r} has {problem.n_validating} validating tests"
        )
    out = []
    for x in chi_target:
        if not is_exact(x):
            raise InvalidArgument(f"chi_target must be exact (ints or Fractions), got {type(x).__name__} {x!r}")
        out.append(Fraction(x))
    return tuple(out)


def _vertex(problem: BeliefOffsetProblem, s: int) -> Vector:
    return tuple(Fraction(int(i == s)) for i in range(problem.n_states))


def product_belief_offset(problem: BeliefOffsetProblem, chi_target: Sequence[Fraction], *, variant: str = "product") -> BeliefOffset:
    """The exact optimum of the linear fitness over the simplex (the module's vertex argument):
    the state maximising ``w_s = P(V | s) · chi^T`` (``product``; ``paper``: minimising it),
    the first such state among equals."""
    check_one_of("variant", variant, ("product", "paper"))
    chi = _check_target(problem, chi_target)
    w = [_dot(row, chi) for row in problem.state_projection]
    best = (max if variant == "product" else min)(range(problem.n_states), key=lambda s: w[s])
    value = w[best]
    if variant == "product":
        fitness = float(value)
    else:
        fitness = 1.0 / max(float(value), DOT_FLOOR)
    return BeliefOffset(
        variant=variant,
        belief=_vertex(problem, best),
        prediction=problem.core_outcomes[best],
        projection=problem.state_projection[best],
        value=value,
        fitness=fitness,
    )


def distance_belief_offset(problem: BeliefOffsetProblem, chi_target: Sequence[Fraction]) -> BeliefOffset:
    """The exact minimiser of ``||b U_V - chi^T||²`` over the simplex, by Wolfe's
    minimum-norm-point algorithm on the points ``P(V | s) - chi^T`` (states with equal rows
    are one point; the first state carries its weight)."""
    chi = _check_target(problem, chi_target)
    points: list[Vector] = []
    owner: list[int] = []
    seen: dict[Vector, int] = {}
    for s, row in enumerate(problem.state_projection):
        if row not in seen:
            seen[row] = len(points)
            points.append(tuple(x - c for x, c in zip(row, chi)))
            owner.append(s)
    corral, weights, steps = _wolfe(points)
    belief = [Fraction(0)] * problem.n_states
    for i, lam in zip(corral, weights):
        belief[owner[i]] += lam
    projection = problem.projection(belief)
    value = sum(((x - c) ** 2 for x, c in zip(projection, chi)), Fraction(0))
    return BeliefOffset(
        variant="distance",
        belief=tuple(belief),
        prediction=problem.prediction(belief),
        projection=projection,
        value=value,
        fitness=1.0 / (1.0 + float(value) ** 0.5),
        steps=steps,
    )


def _wolfe(points: Sequence[Vector]) -> tuple[list[int], list[Fraction], int]:
    """Wolfe (1976): the point of least norm in ``conv(points)`` as a convex combination of an
    affinely independent corral: ``(indices, weights, cycles)``.  Exact, so every test is exact
    and the algorithm is finite (no corral repeats)."""
    norms = [_dot(p, p) for p in points]
    start = min(range(len(points)), key=lambda i: norms[i])
    corral, weights = [start], [Fraction(1)]
    x = points[start]
    steps = 0
    while True:
        steps += 1
        xx = _dot(x, x)
        j = min(range(len(points)), key=lambda i: _dot(x, points[i]))
        if _dot(x, points[j]) >= xx:  # x·(p - x) >= 0 for every point: optimal
            return corral, weights, steps
        corral.append(j)
        weights.append(Fraction(0))
        while True:  # minor cycle: the affine minimiser of the corral, kept inside the hull
            steps += 1
            alpha = _affine_minimiser([points[i] for i in corral])
            if all(a > 0 for a in alpha):
                weights = alpha
                break
            theta = min(lam / (lam - a) for lam, a in zip(weights, alpha) if a <= 0 and lam > a)
            weights = [theta * a + (1 - theta) * lam for lam, a in zip(weights, alpha)]
            kept = [k for k, lam in enumerate(weights) if lam > 0]
            corral, weights = [corral[k] for k in kept], [weights[k] for k in kept]
        x = _combine(weights, [points[i] for i in corral], len(x))


def _affine_minimiser(corral: Sequence[Vector]) -> list[Fraction]:
    """The weights ``alpha`` (summing to 1) of the least-norm point of the corral's affine hull:
    ``[[P Pᵀ, 1], [1ᵀ, 0]] [alpha; mu] = [0; 1]`` (nonsingular: the corral is affinely independent)."""
    k = len(corral)
    rows = [[_dot(p, q) for q in corral] + [Fraction(1)] for p in corral] + [[Fraction(1)] * k + [Fraction(0)]]
    rhs = [[Fraction(0)] for _ in range(k)] + [[Fraction(1)]]
    solved = ExactMatrix.from_fractions(rows).solve(ExactMatrix.from_fractions(rhs)).to_fractions()
    return [row[0] for row in solved[:k]]


def belief_offset(problem: BeliefOffsetProblem, chi_target: Sequence[Fraction], variant: str) -> BeliefOffset:
    """The belief-space offset of ``problem`` against an exact ``chi_target`` in ``variant``
    (one of :data:`BELIEF_VARIANTS`)."""
    check_one_of("variant", variant, BELIEF_VARIANTS)
    if variant == "distance":
        return distance_belief_offset(problem, chi_target)
    return product_belief_offset(problem, chi_target, variant=variant)


def optimality_holds(problem: BeliefOffsetProblem, chi_target: Sequence[Fraction], offset: BeliefOffset) -> bool:
    """Whether ``offset`` is optimal over the simplex, checked exactly: b is a probability
    vector, its projection is ``b U_V``, and the first-order (KKT) condition of the convex
    objective holds at every vertex (``product``: ``P(V|s) · chi^T <= value``; ``paper``: ``>=``;
    ``distance``: ``(x* - chi^T) · (P(V|s) - x*) >= 0``), which for a convex objective over
    the simplex is sufficient as well as necessary."""
    chi = _check_target(problem, chi_target)
    b = offset.belief
    if len(b) != problem.n_states or any(x < 0 for x in b) or sum(b, Fraction(0)) != 1:
        return False
    x = problem.projection(b)
    if x != offset.projection or offset.prediction != problem.prediction(b):
        return False
    if offset.variant == "product":
        return _dot(x, chi) == offset.value and all(_dot(row, chi) <= offset.value for row in problem.state_projection)
    if offset.variant == "paper":
        return _dot(x, chi) == offset.value and all(_dot(row, chi) >= offset.value for row in problem.state_projection)
    g = tuple(xi - c for xi, c in zip(x, chi))
    gx = _dot(g, x)
    return _dot(g, g) == offset.value and all(_dot(g, row) >= gx for row in problem.state_projection)


def product_belief_states(problem: BeliefOffsetProblem, chi_targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``product`` optimum for a batch of float target projections ``[N, |V|]`` (the decision
    path, in float64): ``(state [N], fitness [N])``; the PSR state of decision n is
    ``problem.float_core_outcomes[state[n]]``.  Ties within float rounding may pick another
    vertex than the exact :func:`product_belief_offset`."""
    chi_targets = np.atleast_2d(np.asarray(chi_targets, dtype=np.float64))
    if chi_targets.shape[1] != problem.n_validating:
        raise InvalidArgument(f"chi_targets must be [N, {problem.n_validating}], got {chi_targets.shape}")
    w = chi_targets @ problem.float_projection.T  # [N, |S|]
    state = np.argmax(w, axis=1)
    return state, w[np.arange(w.shape[0]), state]


def belief_decision(problem: BeliefOffsetProblem, chi_target: np.ndarray, variant: str) -> Offset:
    """Step 2 of Algorithm 3 with a belief-space offset, for a float target projection (the
    decision path): the optimum as an :class:`~psrverify.transfer.offsets.Offset` with no
    history, ``P = 1`` and the PSR state ``P(Q | b*)`` as its prediction vector (float64).

    ``product``/``paper``: the vertex argument in float64 (:func:`product_belief_states`).
    ``distance``: Wolfe's algorithm in rationals on ``chi^T`` converted exactly from its float
    value (``Fraction(x)`` is exact), so the optimum is exact for the given float projection.
    ``evaluations`` counts the states scored (``product``) or Wolfe's cycles (``distance``).
    """
    check_one_of("variant", variant, BELIEF_VARIANTS)
    chi = np.asarray(chi_target, dtype=np.float64)
    if variant == "distance":
        exact = distance_belief_offset(problem, [Fraction(float(x)) for x in chi])
        prediction = np.array([float(x) for x in exact.prediction], dtype=np.float64)
        projection = np.array([float(x) for x in exact.projection], dtype=np.float64)
        evaluations = exact.steps
    else:
        if variant == "product":
            state = int(product_belief_states(problem, chi[None, :])[0][0])
        else:
            state = int(np.argmin(problem.float_projection @ chi))
        prediction = problem.float_core_outcomes[state].copy()
        projection = problem.float_projection[state].copy()
        evaluations = problem.n_states
    fitness = float(fitness_from_projections(np.ones(1), projection[None, :], chi, variant, 0.0)[0])
    dot = float(projection @ chi)
    norms = float(np.linalg.norm(projection) * np.linalg.norm(chi))
    return Offset(
        history=(),
        fitness=fitness,
        probability=1.0,
        prediction=prediction,
        projection=projection,
        dot=dot,
        cosine=dot / norms if norms > 0 else 0.0,
        evaluations=evaluations,
    )
