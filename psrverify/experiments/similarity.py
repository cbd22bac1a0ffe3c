"""Fig. 3 and the exact diagnostics of the validating tests.

* :func:`similarity_at` is Algorithm 3's decision at one exact target belief: each
  source's best offset (genetic search, with the exhaustive optimum beside it), its
  similarity, dot product, cosine and correlation, and the action chosen.
* :func:`similarity_by_state` is Fig. 3: the same at the belief concentrated on each
  target state.
* :func:`validating_probabilities`: every validating test's exact probability from
  each task's start (DESIGN gap 4).
* :func:`discriminability`: the bound max over beliefs of P(v | b) = max over states
  (P(v | b) is linear in b), exact, per task and validating test (DESIGN gap 5).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from psrverify.experiments.setup import TransferSetup
from psrverify.planning.qlearning import CMACQ
from psrverify.pomdp import POMDP, Encoded
from psrverify.transfer.exhaustive import exhaustive_offset
from psrverify.transfer.genetic import GeneticParams
from psrverify.transfer.projection import correlation, encode_tests

__all__ = [
    "discriminability_warnings",
    "SourceMatch",
    "StateSimilarity",
    "SimilarityByState",
    "similarity_at",
    "similarity_by_state",
    "corner",
    "ValidatingProbability",
    "validating_probabilities",
    "DISCRIMINABILITY_FLOOR",
    "ValidatingBound",
    "TaskDiscriminability",
    "discriminability",
]


@dataclass(frozen=True)
class SourceMatch:
    """One source's best offset against one target configuration (Algorithm 3, steps 2-3).

    Attributes:
        source: the source's name.
        offset: H_o in the paper's notation; ``history`` in the source's indices.
        similarity: the fitness of H_o (Eq. (s2) in the variant used): what picks the source.
        probability: P(H_o) from the source's start.
        dot: chi^S · chi^T (the paper's "distance"); cosine: cos(chi^S, chi^T).
        correlation: Pearson correlation of chi^S and chi^T (the paper's "0.902 / 0.001").
        projection: chi^S(V, H_o).
        action: the source's greedy action at b^S(H_o).
        exhaustive_offset, exhaustive_similarity: the true optimum over all possible
            histories up to ``exhaustive_length`` (the genetic search's gap is their difference).
        exhaustive_length: that length.
    """

    source: str
    offset: str
    history: Encoded
    similarity: float
    probability: float
    dot: float
    cosine: float
    correlation: float
    projection: tuple[float, ...]
    action: str
    exhaustive_offset: str
    exhaustive_similarity: float
    exhaustive_length: int

    @property
    def gap(self) -> float:
        """How far the genetic search fell short of the exhaustive optimum (negative: it found a
        better, longer history than any the enumeration reached)."""
        return self.exhaustive_similarity - self.similarity


@dataclass(frozen=True)
class StateSimilarity:
    """The transfer decision for one target configuration.

    Attributes:
        state: what the target belief is (a state name such as ``r3c1``, or ``start``).
        label: its number in the figures (the maze's state label), or ``start``.
        prediction: the target's prediction vector P(Q^T | b) = b U_Q (exact, then rounded).
        chi_target: chi^T(V | b) = b u_v for each validating test (from the POMDP, exact then rounded).
        psr_consistent: whether the PSR's projection P(Q|b) @ M^T_V gives the same
            (it need not when b lies outside the span of reachable beliefs).
        matches: one per source.
        chosen: the source picked (highest similarity); action: its action.
    """

    state: str
    label: str
    prediction: tuple[float, ...]
    chi_target: tuple[float, ...]
    psr_consistent: bool
    matches: tuple[SourceMatch, ...]
    chosen: str
    action: str


@dataclass(frozen=True)
class SimilarityByState:
    """Fig. 3: the similarity of each source to each target state, in one fitness variant."""

    fitness: str
    sources: tuple[str, ...]
    states: tuple[StateSimilarity, ...]


def _exact_belief_terms(pomdp: POMDP, belief: Sequence[Fraction], tests: Sequence[Encoded]) -> tuple[Fraction, ...]:
    out = []
    for t in tests:
        u = pomdp.outcome_vector(t)
        out.append(sum((b * x for b, x in zip(belief, u) if b), Fraction(0)))
    return tuple(out)


def similarity_at(
    setup: TransferSetup,
    q: Mapping[str, CMACQ],
    belief: Sequence[Fraction],
    rng: np.random.Generator,
    *,
    state: str,
    label: str,
    params: GeneticParams | None = None,
) -> StateSimilarity:
    """Algorithm 3's decision for an exact target belief (offsets by the genetic search,
    with the exhaustive optimum up to ``exhaustive_length`` beside them)."""
    params = params or setup.genetic
    target = setup.target
    v_tests = encode_tests(target.pomdp, setup.validating_tests, what="validating test")
    prediction = np.array([float(x) for x in _exact_belief_terms(target.pomdp, belief, target.exact_psr.core_tests)])
    chi = np.array([float(x) for x in _exact_belief_terms(target.pomdp, belief, v_tests)])
    consistent = bool(np.allclose(prediction @ setup.target_validating, chi, rtol=1e-9, atol=1e-12))
    controller = setup.validating_controller(q, params)
    decision = controller.decide_projection(chi, rng)
    matches = []
    for source, vs, offset in zip(setup.sources, controller.sources, decision.offsets):
        length = min(setup.experiment.exhaustive_length, vs.problem.max_length)
        ex = exhaustive_offset(
            vs.problem, chi, length=length, variant=params.fitness, min_probability=params.min_probability
        ).best
        matches.append(
            SourceMatch(
                source=source.name,
                offset=source.describe(offset.history),
                history=offset.history,
                similarity=offset.fitness,
                probability=offset.probability,
                dot=offset.dot,
                cosine=offset.cosine,
                correlation=correlation(offset.projection, chi),
                projection=tuple(float(x) for x in offset.projection),
                action=source.pomdp.actions[vs.q.greedy(offset.prediction)],
                exhaustive_offset=source.describe(ex.history),
                exhaustive_similarity=ex.fitness,
                exhaustive_length=length,
            )
        )
    return StateSimilarity(
        state=state,
        label=label,
        prediction=tuple(prediction.tolist()),
        chi_target=tuple(chi.tolist()),
        psr_consistent=consistent,
        matches=tuple(matches),
        chosen=setup.sources[decision.source].name,
        action=target.pomdp.actions[decision.action],
    )


def corner(pomdp: POMDP, state: int) -> tuple[Fraction, ...]:
    """The belief concentrated on ``state``, exactly."""
    return tuple(Fraction(int(i == state)) for i in range(pomdp.n_states))


def similarity_by_state(
    setup: TransferSetup,
    q: Mapping[str, CMACQ],
    rng: np.random.Generator,
    *,
    params: GeneticParams | None = None,
) -> SimilarityByState:
    """Fig. 3: for every target state, the belief concentrated on it and Algorithm 3's decision."""
    params = params or setup.genetic
    pomdp = setup.target.pomdp
    labels = pomdp.state_labels or tuple(str(i + 1) for i in range(pomdp.n_states))
    rows = tuple(
        similarity_at(setup, q, corner(pomdp, s), rng, state=pomdp.states[s], label=labels[s], params=params)
        for s in range(pomdp.n_states)
    )
    return SimilarityByState(fitness=params.fitness, sources=tuple(s.name for s in setup.sources), states=rows)


@dataclass(frozen=True)
class ValidatingProbability:
    """P(v | start) of one validating test in one task, exactly (DESIGN gap 4)."""

    test: str
    task: str
    probability: Fraction

    @property
    def value(self) -> float:
        return float(self.probability)


def validating_probabilities(setup: TransferSetup) -> tuple[ValidatingProbability, ...]:
    """Every validating test's exact probability from the start state of every task (target first)."""
    out = []
    for task in (setup.target, *setup.sources):
        encoded = encode_tests(task.pomdp, setup.validating_tests, what="validating test")
        for text, test in zip(setup.validating_texts, encoded):
            out.append(ValidatingProbability(text, task.name, task.pomdp.probability(test)))
    return tuple(out)



#: Below this (the chance of one sensor error), a validating test cannot happen in a task
#: without noise or a slipped move from any state.
DISCRIMINABILITY_FLOOR = Fraction(1, 20)


@dataclass(frozen=True)
class ValidatingBound:
    """max over beliefs of P(v | b) for one validating test in one task (exact), and a state
    where it is reached."""

    test: str
    bound: Fraction
    state: str

    @property
    def value(self) -> float:
        return float(self.bound)


@dataclass(frozen=True)
class TaskDiscriminability:
    """The discriminability bounds of one task (DESIGN gap 5).

    ``warning`` is set when every validating test stays below
    :data:`DISCRIMINABILITY_FLOOR` from every state: chi(V | b) is then sensor noise for
    every belief, and Algorithm 3 cannot tell this task's states apart, whatever the
    fitness, the genetic settings or the offsets.
    """

    task: str
    role: str | None
    bounds: tuple[ValidatingBound, ...]
    warning: str | None

    @property
    def best(self) -> Fraction:
        return max((b.bound for b in self.bounds), default=Fraction(0))


def discriminability_warnings(bounds: Sequence[TaskDiscriminability]) -> tuple[str, ...]:
    """The warnings of the tasks that cannot tell their states apart (``check`` and ``reproduce``)."""
    return tuple(d.warning for d in bounds if d.warning)


def discriminability(setup: TransferSetup) -> tuple[TaskDiscriminability, ...]:
    """The exact bound max_s P(v | s) for every task (target first) and validating test."""
    out = []
    for task in (setup.target, *setup.sources):
        pomdp = task.pomdp
        bounds = []
        for text, test in zip(setup.validating_texts, encode_tests(pomdp, setup.validating_tests, what="validating test")):
            u = pomdp.outcome_vector(test)
            s = max(range(pomdp.n_states), key=lambda i: u[i])
            bounds.append(ValidatingBound(text, u[s], pomdp.states[s]))
        best = max((b.bound for b in bounds), default=Fraction(0))
        warning = None
        if best < DISCRIMINABILITY_FLOOR:
            warning = (
                f"{task.role or 'task'} {task.name!r} cannot tell its states apart: every validating test has "
                f"probability at most {float(best):.3g} from any state (below {DISCRIMINABILITY_FLOOR}), so its "
                "projections are sensor noise"
            )
        out.append(TaskDiscriminability(task.name, task.role, tuple(bounds), warning))
    return tuple(out)
