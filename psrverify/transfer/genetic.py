"""The genetic search for history offsets (paper sec. 4.3.2, Eqs. s1/s2).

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

The search (sec. 4.3.2 and 5) reads top to bottom in :func:`search_offsets`:

1. ``population`` random histories of random length ``0..L`` with
   ``L = min(rank of the source, max_length)``; "random" means sampled from the
   source itself under uniformly random actions, so every one is possible.
2. Each of ``generations`` generations:

   a. rank-based selection: the individuals are ranked by fitness (worst = 1)
      and ``population`` pairs are drawn with probability proportional to rank
      (impossible individuals get weight 0);
   b. each pair is crossed over with probability ``crossover`` at a cut point
      ``c`` in ``1..max(len)``; cut points up to ``min(len)`` weigh
      ``short_cut_weight`` times more (shorter children); children are
      ``x[:c] + y[c:]`` and ``y[:c] + x[c:]``; an uncrossed pair is copied;
   c. each child is mutated with probability ``mutation``: with probability
      ``indel`` one step is inserted or deleted (even odds, as length allows),
      else one step's action or observation is changed to another uniformly;
   d. with probability ``append`` a step is appended (as length allows): a
      uniformly random one or a copy of the last (even odds);
   e. the ``2 * population`` children are evaluated in one batch, together with
      the generation's ``round(reinit * population)`` fresh random histories;
   f. rejection: the children are paired at random and the fitter of each pair
      survives with probability ``rejection``, the other otherwise;
   g. ``round(reinit * population)`` survivors chosen at random are replaced
      by the fresh random histories.

3. The best individual *ever evaluated* is returned (elitism outside the
   population: the population itself is not elitist, as in the paper).

The fitness of a whole population is one batched computation
(:meth:`OffsetGroup.evaluate`, :func:`population_fitness`): histories are padded
to ``L`` with an identity step; the unnormalised prediction vectors after the
first few steps are looked up in a table computed once per group of sources
(every possible prefix, :attr:`OffsetGroup.prefixes`), and the rest advance all
together with ``M[a, o]`` gathered per individual.  :func:`history_fitness` is
the plain one-at-a-time reference.  Several sources, and several target
configurations (episodes run in lockstep), are searched at once as independent
*lanes* of one vectorised computation (:func:`search_offsets`).
:func:`exhaustive_offset` enumerates every possible history up to a length: the
true optimum to measure the search against.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, cast
from functools import cached_property

import numpy as np

from psrverify.errors import InvalidArgument, did_you_mean
from psrverify.params import FITNESS_VARIANTS, GeneticParams  # re-exported: they live in psrverify.params
from psrverify.pomdp import Encoded
from psrverify.psr.model import FloatPSR

__all__ = [
    "GeneticParams",
    "FITNESS_VARIANTS",
    "DOT_FLOOR",
    "PREFIX_TABLE_LIMIT",
    "OffsetProblem",
    "OffsetGroup",
    "Offset",
    "Exhaustive",
    "ExhaustiveTable",
    "exhaustive_table",
    "fitness_from_projections",
    "history_fitness",
    "population_fitness",
    "random_histories",
    "search_offset",
    "search_offsets",
    "exhaustive_offset",
]

#: The ``paper`` variant divides by the dot product; below this it divides by this.
DOT_FLOOR = 1e-12

#: Largest precomputed table of prefix prediction vectors (floats) per group of sources.
PREFIX_TABLE_LIMIT = 1 << 20


# ------------------------------------------------------------------ fitness
def fitness_from_projections(
    probability: np.ndarray,
    chi_source: np.ndarray,
    chi_target: np.ndarray,
    variant: str,
    min_probability: float = 1e-12,
) -> np.ndarray:
    """The fitness of Eq. (s1)/(s2) in ``variant`` for ``[N]`` probabilities and ``[N, |V|]``
    source projections against a target projection ``[|V|]`` (or one per row, ``[N, |V|]``);
    ``-inf`` where the history is impossible."""
    if chi_target.ndim == 1:
        dot = chi_source @ chi_target
    else:
        dot = np.einsum("nv,nv->n", chi_source, chi_target)
    if variant == "product":
        fit = probability * dot
    elif variant == "paper":
        fit = probability / np.maximum(dot, DOT_FLOOR)
    elif variant == "cosine":
        norms = np.sqrt(np.einsum("...v,...v->...", chi_source, chi_source)) * np.sqrt(
            np.einsum("...v,...v->...", chi_target, chi_target)
        )
        positive = norms > 0.0
        cos = np.where(positive, dot / np.where(positive, norms, 1.0), 0.0)
        fit = probability * cos
    elif variant == "distance":
        diff = chi_source - chi_target
        fit = probability / (1.0 + np.sqrt(np.einsum("...v,...v->...", diff, diff)))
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


@dataclass(frozen=True, eq=False)
class OffsetProblem:
    """One source's side of the offset search: its float PSR and validating-test matrix.

    Attributes:
        psr: the source's float PSR.
        validating: M^S_V, ``[r_S, |V|]`` (column j is ``m_{v_j}`` in the source).
        max_length: the longest offset (``min(rank, GeneticParams.max_length)``).
    """

    psr: FloatPSR
    validating: np.ndarray
    max_length: int
    #: :func:`exhaustive_table` results by (length, min_probability, limit).
    tables: dict[tuple[int, float, int], ExhaustiveTable] = field(default_factory=dict, repr=False)

    @classmethod
    def create(cls, psr: FloatPSR, validating: np.ndarray, params: GeneticParams) -> OffsetProblem:
        validating = np.asarray(validating, dtype=np.float64)
        if validating.ndim != 2 or validating.shape[0] != psr.rank:
            raise InvalidArgument(
                f"validating matrix of {psr.name!r} must be [{psr.rank}, |V|], got {validating.shape}"
            )
        return cls(psr=psr, validating=validating, max_length=min(psr.rank, params.max_length))

    @property
    def n_pairs(self) -> int:
        return self.psr.n_actions * self.psr.n_observations

    @property
    def pad(self) -> int:
        """The step index that pads short histories (an identity step)."""
        return self.n_pairs

    @cached_property
    def m_empty(self) -> np.ndarray:
        """m_ε: ``P(hQ) · m_ε = P(h)``."""
        return self.psr.m_test(())

    @cached_property
    def group(self) -> OffsetGroup:
        return OffsetGroup.create((self,))

    def encode(self, history: Encoded) -> np.ndarray:
        """A history as step indices ``a * |O| + o``, padded to ``max_length`` with :attr:`pad`."""
        if len(history) > self.max_length:
            raise InvalidArgument(f"history of length {len(history)} exceeds max_length {self.max_length}")
        out = np.full(self.max_length, self.pad, dtype=np.int64)
        n_o = self.psr.n_observations
        for i, (a, o) in enumerate(history):
            out[i] = a * n_o + o
        return out

    def decode(self, row: np.ndarray, length: int) -> Encoded:
        n_o = self.psr.n_observations
        return tuple((int(p) // n_o, int(p) % n_o) for p in row[:length])


@dataclass(frozen=True, eq=False)
class OffsetGroup:
    """Several sources' problems stacked so that their searches run as one vectorised computation.

    The sources must share |A| and |O| (transfer assumes it); PSRs of lower rank
    are padded with zeros to the largest rank R, which changes no probability.

    Attributes:
        problems: the sources' problems, in order.
        table: ``[S (|A||O| + 1), R, R]``: source g's ``M[a, o]`` at ``g (|A||O| + 1) + a |O| + o``,
            each source's block closed by the identity (the padding step, local index ``|A||O|``).
        initial, m_empty: ``[S, R]``.
        validating: ``[S, R, |V|]``.
        m: ``[S, |A|, |O|, R]`` (the m_ao); M: ``[S, |A|, |O|, R, R]``.
        max_lengths: ``[S]``; ``length`` is their maximum (the padded width).
    """

    problems: tuple[OffsetProblem, ...]
    table: np.ndarray
    initial: np.ndarray
    m_empty: np.ndarray
    validating: np.ndarray
    m: np.ndarray
    M: np.ndarray
    max_lengths: np.ndarray

    @classmethod
    def create(cls, problems: tuple[OffsetProblem, ...]) -> OffsetGroup:
        problems = tuple(problems)
        if not problems:
            raise InvalidArgument("an offset search needs at least one source")
        n_a, n_o = problems[0].psr.n_actions, problems[0].psr.n_observations
        n_v = problems[0].validating.shape[1]
        for p in problems:
            if (p.psr.n_actions, p.psr.n_observations) != (n_a, n_o):
                raise InvalidArgument(
                    f"source {p.psr.name!r} has {p.psr.n_actions} actions and {p.psr.n_observations} "
                    f"observations, {problems[0].psr.name!r} has {n_a} and {n_o}"
                )
            if p.validating.shape[1] != n_v:
                raise InvalidArgument(f"source {p.psr.name!r} has {p.validating.shape[1]} validating tests, not {n_v}")
        S, R = len(problems), max(p.psr.rank for p in problems)
        M = np.zeros((S, n_a, n_o, R, R))
        m = np.zeros((S, n_a, n_o, R))
        initial = np.zeros((S, R))
        m_empty = np.zeros((S, R))
        validating = np.zeros((S, R, n_v))
        for g, p in enumerate(problems):
            r = p.psr.rank
            M[g, :, :, :r, :r] = p.psr.M
            m[g, :, :, :r] = p.psr.m
            initial[g, :r] = p.psr.initial
            m_empty[g, :r] = p.m_empty
            validating[g, :r] = p.validating
        blocks = np.concatenate(
            [M.reshape(S, n_a * n_o, R, R), np.broadcast_to(np.eye(R), (S, 1, R, R))], axis=1
        )
        table = np.ascontiguousarray(blocks.reshape(S * (n_a * n_o + 1), R, R))
        return cls(
            problems=problems,
            table=table,
            initial=initial,
            m_empty=m_empty,
            validating=validating,
            m=m,
            M=M,
            max_lengths=np.array([p.max_length for p in problems], dtype=np.int64),
        )

    @property
    def size(self) -> int:
        return len(self.problems)

    @property
    def n_actions(self) -> int:
        return self.m.shape[1]

    @property
    def n_observations(self) -> int:
        return self.m.shape[2]

    @cached_property
    def n_pairs(self) -> int:
        return self.n_actions * self.n_observations

    @cached_property
    def pad(self) -> int:
        return self.n_pairs

    @cached_property
    def length(self) -> int:
        return int(self.max_lengths.max())

    @cached_property
    def prefix_depth(self) -> int:
        """How many leading steps :attr:`prefixes` covers: the most (up to :attr:`length`)
        whose table stays within :data:`PREFIX_TABLE_LIMIT` floats."""
        depth = 0
        size = self.size * self.initial.shape[1]
        while depth < self.length and size * (self.n_pairs + 1) ** (depth + 1) <= PREFIX_TABLE_LIMIT:
            depth += 1
        return depth

    @cached_property
    def prefixes(self) -> np.ndarray:
        """``[S (|A||O| + 1)^d, R]``: the unnormalised prediction vector P(hQ) after every
        possible first ``d`` steps (pads included), for every source; row
        ``g K^d + ((s_1 K + s_2) K + ...)`` with ``K = |A||O| + 1``.  Computed once, in the
        same order of products as step-by-step advancing."""
        K, R = self.n_pairs + 1, self.initial.shape[1]
        blocks = self.table.reshape(self.size, K, R, R)
        q = self.initial[:, None, :]  # [S, 1, R]
        for _ in range(self.prefix_depth):
            q = np.einsum("spr,skrq->spkq", q, blocks).reshape(self.size, -1, R)
        return np.ascontiguousarray(q.reshape(-1, R))

    @cached_property
    def readout(self) -> np.ndarray:
        """``[R, S (|V| + 1)]``: for source g, columns ``[M^g_V | m^g_ε]``: the unnormalised
        projection and the probability of a history from its P(hQ)."""
        blocks = np.concatenate([self.validating, self.m_empty[:, :, None]], axis=2)  # [S, R, V + 1]
        return np.ascontiguousarray(blocks.transpose(1, 0, 2).reshape(self.initial.shape[1], -1))

    def evaluate(
        self,
        groups: np.ndarray,
        steps: np.ndarray,
        chi_target: np.ndarray,
        variant: str,
        min_probability: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched fitness of histories ``steps [N, L]`` (pair indices, padded with :attr:`pad`)
        of sources ``groups [N]`` against ``chi_target`` (``[|V|]``, or one row per history):
        ``(fitness [N], P(h) [N], b(h) [N, R])``.

        The first :attr:`prefix_depth` steps are looked up in :attr:`prefixes`; every
        further position is one batched product with the ``M[a, o]`` gathered per history.
        """
        n, width = steps.shape
        K = self.n_pairs + 1
        depth = min(self.prefix_depth, width)
        code = groups * K**self.prefix_depth if self.size > 1 else np.zeros(n, dtype=np.int64)
        for t in range(self.prefix_depth):
            code = code + (steps[:, t] if t < depth else self.pad) * K ** (self.prefix_depth - 1 - t)
        q = self.prefixes[code]
        used = width
        while used > depth and (steps[:, used - 1] == self.pad).all():
            used -= 1
        if used > depth:
            index = steps[:, depth:used] if self.size == 1 else steps[:, depth:used] + (groups * K)[:, None]
            table = self.table
            for t in range(used - depth):
                q = np.einsum("nr,nrs->ns", q, table[index[:, t]])
        n_v = self.validating.shape[2]
        out = q @ self.readout  # [N, S (V + 1)]
        if self.size > 1:
            out = out.reshape(n, self.size, n_v + 1)[np.arange(n), groups]
        probability = out[:, n_v]
        possible = probability > min_probability
        scale = 1.0 / np.where(possible, probability, 1.0)
        chi = out[:, :n_v] * scale[:, None]
        fit = fitness_from_projections(probability, chi, chi_target, variant, min_probability)
        return fit, probability, q * scale[:, None]


def population_fitness(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    steps: np.ndarray,
    variant: str,
    min_probability: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched fitness of a population of one source: ``steps`` is ``[N, L]`` step indices
    ``a * |O| + o`` padded with ``problem.pad``.  Returns ``(fitness [N], P(h) [N], b^S(h) [N, r])``.

    All N unnormalised prediction vectors ``P(hQ) = P(Q|ε) M_{a1o1} ... M_{akok}``
    advance together, one batched matrix product per position.
    """
    steps = np.asarray(steps, dtype=np.int64)
    groups = np.zeros(steps.shape[0], dtype=np.int64)
    return problem.group.evaluate(groups, steps, np.asarray(chi_target, dtype=np.float64), variant, min_probability)


# ---------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class Offset:
    """A history offset and what it does (paper sec. 4.3.2).

    Attributes:
        history: H_o in the source's indices.
        fitness: its fitness (Eq. (s2) in the search's variant): the source's similarity.
        probability: P(H_o) from the source's start.
        prediction: b^S(H_o), the source's prediction vector after it.
        projection: chi^S(V, H_o).
        dot: chi^S(V, H_o) · chi^T(V, h).
        cosine: cos(chi^S, chi^T) (0 if either is zero).
        evaluations: fitness evaluations the search made.
        best_by_generation: best fitness seen after the initial population and after each generation.
        mean_by_generation: the population's mean fitness (possible individuals only) at the
            same moments: how selection and rejection move the population.
    """

    history: Encoded
    fitness: float
    probability: float
    prediction: np.ndarray
    projection: np.ndarray
    dot: float
    cosine: float
    evaluations: int
    best_by_generation: tuple[float, ...] = ()
    mean_by_generation: tuple[float, ...] = ()


@dataclass(frozen=True, eq=False)
class Exhaustive:
    """The true optimum over every possible history up to ``length`` steps.

    Attributes:
        best: the best history (the first found among equals: shortest, then lowest indices).
        length: the longest history enumerated.
        histories: how many possible histories (the empty one included) were scored.
    """

    best: Offset
    length: int
    histories: int


def _offset(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    history: Encoded,
    fitness: float,
    probability: float,
    prediction: np.ndarray,
    evaluations: int,
    best_by_generation: tuple[float, ...] = (),
    mean_by_generation: tuple[float, ...] = (),
) -> Offset:
    prediction = np.array(prediction[: problem.psr.rank], dtype=np.float64)
    chi = prediction @ problem.validating
    dot = float(chi @ chi_target)
    norms = float(np.linalg.norm(chi) * np.linalg.norm(chi_target))
    return Offset(
        history=history,
        fitness=float(fitness),
        probability=float(probability),
        prediction=prediction,
        projection=chi,
        dot=dot,
        cosine=dot / norms if norms > 0 else 0.0,
        evaluations=evaluations,
        best_by_generation=best_by_generation,
        mean_by_generation=mean_by_generation,
    )


# --------------------------------------------------------------- the search
def _sample_histories(
    group: OffsetGroup, groups: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One random history per entry of ``groups``: length uniform in ``0..L_g``, actions
    uniform, observations drawn from P(o | h, a) of the source's float PSR."""
    count = groups.shape[0]
    L, n_a, n_o = group.length, group.n_actions, group.n_observations
    lengths = np.floor(rng.random(count) * (group.max_lengths[groups] + 1)).astype(np.int64)
    steps = np.full((count, L), group.pad, dtype=np.int64)
    prediction = group.initial[groups]
    rows = np.arange(count)
    for t in range(int(lengths.max(initial=0))):
        actions = rng.integers(n_a, size=count)
        probs = np.maximum(np.einsum("nr,nor->no", prediction, group.m[groups, actions]), 0.0)
        cdf = np.cumsum(probs, axis=1)
        draw = rng.random(count) * cdf[:, -1]
        obs = np.minimum((cdf <= draw[:, None]).sum(axis=1), n_o - 1)
        step_p = probs[rows, obs]
        live = (lengths > t) & (step_p > 0)
        lengths = np.where((lengths > t) & ~live, t, lengths)  # a dead end (float noise) stops there
        steps[:, t] = np.where(live, actions * n_o + obs, group.pad)
        nxt = np.matmul(prediction[:, None, :], group.M[groups, actions, obs])[:, 0, :]
        prediction = np.where(live[:, None], nxt / np.where(live, step_p, 1.0)[:, None], prediction)
    return steps, lengths


def random_histories(
    problem: OffsetProblem, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` histories sampled from the source: length uniform in ``0..L``, actions
    uniform, each observation drawn from P(o | h, a) of the float PSR (so all are possible).
    Returns ``(steps [count, L], lengths [count])``."""
    return _sample_histories(problem.group, np.zeros(count, dtype=np.int64), rng)


def _splice(
    x: np.ndarray,
    lx: np.ndarray,
    y: np.ndarray,
    ly: np.ndarray,
    cut: np.ndarray,
    pad: int,
    rows: np.ndarray,
    k: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise ``x[:c] + y[c:]`` of padded histories: ``(steps, lengths)``."""
    head = np.minimum(cut, lx)
    length = head + np.maximum(ly - cut, 0)
    source = np.minimum(np.maximum(k - head[:, None] + cut[:, None], 0), x.shape[1] - 1)
    out = np.where(k < head[:, None], x, y[rows, source])
    out[k >= length[:, None]] = pad
    return out, length


def _crossover(
    group: OffsetGroup,
    x: np.ndarray,
    lx: np.ndarray,
    y: np.ndarray,
    ly: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Crossover of pairs ``(x, y)`` with uniforms ``u [2, n]``: children ``(c1, l1, c2, l2)``."""
    n, L = x.shape
    lo, hi = np.minimum(lx, ly), np.maximum(lx, ly)
    cross = (u[0] < params.crossover) & (hi > 0)
    w = params.short_cut_weight
    v = u[1] * (w * lo + (hi - lo))
    cut = np.where(v < w * lo, np.floor(v / w) + 1, lo + np.floor(v - w * lo) + 1).astype(np.int64)
    cut = np.minimum(np.maximum(cut, 1), np.maximum(hi, 1))
    rows, k = np.arange(n)[:, None], np.arange(L)[None, :]
    c1, l1 = _splice(x, lx, y, ly, cut, group.pad, rows, k)
    c2, l2 = _splice(y, ly, x, lx, cut, group.pad, rows, k)
    keep = ~cross
    c1[keep], l1[keep] = x[keep], lx[keep]
    c2[keep], l2[keep] = y[keep], ly[keep]
    return c1, l1, c2, l2


def _mutate(
    group: OffsetGroup,
    steps: np.ndarray,
    lengths: np.ndarray,
    limits: np.ndarray,
    params: GeneticParams,
    u: np.ndarray,
) -> None:
    """Mutation and appending (in place) with uniforms ``u [10, n]``; ``limits`` are the max lengths."""
    n, L = steps.shape
    if L == 0:
        return
    n_a, n_o = group.n_actions, group.n_observations
    mutate = u[0] < params.mutation
    indel = mutate & ((u[1] < params.indel) | (lengths == 0))
    tweak = np.flatnonzero(mutate & ~indel)
    if tweak.size:
        r = tweak
        pos = np.minimum((u[3, r] * lengths[r]).astype(np.int64), lengths[r] - 1)
        pair = steps[r, pos]
        a, o = pair // n_o, pair % n_o
        if n_a > 1 and n_o > 1:
            change_action = u[4, r] < 0.5
        else:
            change_action = np.full(r.shape[0], n_a > 1)
        # Another value, uniformly: add 1..n-1 modulo n.
        new_a = (a + 1 + (u[5, r] * max(n_a - 1, 1)).astype(np.int64)) % n_a
        new_o = (o + 1 + (u[5, r] * max(n_o - 1, 1)).astype(np.int64)) % n_o
        steps[r, pos] = np.where(change_action, new_a * n_o + o, a * n_o + new_o)
    r = np.flatnonzero(indel)
    if r.size:
        # Insert (even odds, or when empty) or delete (when full) one step.
        length = lengths[r]
        insert = ((u[2, r] < 0.5) & (length < limits[r])) | (length == 0)
        pos = np.minimum((u[3, r] * (length + insert)).astype(np.int64), np.maximum(length - 1 + insert, 0))
        k = np.arange(L)[None, :]
        at = pos[:, None]
        src = np.where(insert[:, None], k - (k > at), k + (k >= at))
        new = steps[r[:, None], np.minimum(np.maximum(src, 0), L - 1)]
        new_len = length + np.where(insert, 1, -1)
        new[insert[:, None] & (k == at)] = (u[6, r[insert]] * group.n_pairs).astype(np.int64)
        new[k >= new_len[:, None]] = group.pad
        steps[r] = new
        lengths[r] = new_len
    grow = np.flatnonzero((u[7] < params.append) & (lengths < limits))
    if grow.size:
        r = grow
        length = lengths[r]
        last = steps[r, np.maximum(length - 1, 0)]
        repeat = (u[8, r] < 0.5) & (length > 0)
        steps[r, length] = np.where(repeat, last, (u[9, r] * group.n_pairs).astype(np.int64))
        lengths[r] = length + 1


def _finite_mean(fitness: np.ndarray) -> np.ndarray:
    """Mean of each row's finite entries (nan for a row with none)."""
    finite = np.isfinite(fitness)
    count = finite.sum(axis=1)
    total = np.where(finite, fitness, 0.0).sum(axis=1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _rank_cdf(fitness: np.ndarray) -> np.ndarray:
    """Per row of ``fitness [S, P]``: cumulative selection probabilities proportional to rank
    (worst = 1), impossible individuals weighing 0 (uniform if all are impossible)."""
    ranks = np.argsort(np.argsort(fitness, axis=1, kind="stable"), axis=1) + 1.0
    ranks[fitness == -np.inf] = 0.0
    cdf = np.cumsum(ranks, axis=1)
    total = cdf[:, -1:]
    if np.any(total == 0):
        cdf = np.where(total > 0, cdf, np.cumsum(np.ones_like(ranks), axis=1))
        total = cdf[:, -1:]
    return cdf / total


@dataclass(frozen=True)
class _Lanes:
    """The independent searches of one call: lane ``b * S + s`` is source s against target
    configuration b."""

    batched: bool  # chi_target was [B, |V|]
    B: int
    S: int
    source: np.ndarray  # [lanes]: each lane's source
    chi: np.ndarray  # [lanes, |V|]: each lane's target projection

    @property
    def count(self) -> int:
        return self.B * self.S


def _lanes(group: OffsetGroup, chi_target: np.ndarray) -> _Lanes:
    """Check ``chi_target`` ([|V|] or [B, |V|]) and lay out the lanes."""
    chi = np.asarray(chi_target, dtype=np.float64)
    n_v = group.validating.shape[2]
    if chi.shape[-1:] != (n_v,) or chi.ndim not in (1, 2):
        raise InvalidArgument(
            f"chi_target must have one entry per validating test ({n_v}), got shape {chi.shape}"
        )
    batched = chi.ndim == 2
    chis = chi if batched else chi[None, :]
    B, S = chis.shape[0], group.size
    return _Lanes(batched, B, S, np.tile(np.arange(S), B), np.repeat(chis, S, axis=0))


class _Uniforms(NamedTuple):
    """One generation's uniforms, drawn in one batch and cut in this order."""

    sel: np.ndarray
    cross: np.ndarray
    mut: np.ndarray
    order: np.ndarray
    keep: np.ndarray
    slots: np.ndarray


def _draw_uniforms(rng: np.random.Generator, n: int) -> _Uniforms:
    """The uniforms of one generation for ``n`` = lanes * P individuals."""
    cuts = np.cumsum([0, 2 * n, 2 * n, 20 * n, 2 * n, n, n])
    u = rng.random(int(cuts[-1]))
    return _Uniforms(*(u[cuts[j] : cuts[j + 1]] for j in range(6)))


def _evaluate_lanes(
    group: OffsetGroup, lanes: _Lanes, batch: np.ndarray, params: GeneticParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fitness, probability and prediction of ``batch [lanes, m, L]``, one batched evaluation."""
    n_lanes, m, L = batch.shape
    chi = lanes.chi[0] if lanes.B == 1 else np.repeat(lanes.chi, m, axis=0)
    fit, prob, pred = group.evaluate(
        np.repeat(lanes.source, m), batch.reshape(n_lanes * m, L), chi, params.fitness, params.min_probability
    )
    return fit.reshape(n_lanes, m), prob.reshape(n_lanes, m), pred.reshape(n_lanes, m, -1)


@dataclass(frozen=True)
class _Best:
    """The best individual so far, per lane (arrays updated in place)."""

    fit: np.ndarray
    row: np.ndarray
    length: np.ndarray
    prob: np.ndarray
    pred: np.ndarray

    @staticmethod
    def of(fit: np.ndarray, pop: np.ndarray, lens: np.ndarray, prob: np.ndarray, pred: np.ndarray) -> _Best:
        sel = np.arange(fit.shape[0])
        i = np.argmax(fit, axis=1)
        return _Best(fit[sel, i].copy(), pop[sel, i].copy(), lens[sel, i].copy(), prob[sel, i].copy(), pred[sel, i].copy())

    def improve(self, fit: np.ndarray, batch: np.ndarray, lens: np.ndarray, prob: np.ndarray, pred: np.ndarray) -> None:
        sel = np.arange(fit.shape[0])
        i = np.argmax(fit, axis=1)
        better = fit[sel, i] > self.fit
        if better.any():
            w, j = sel[better], i[better]
            self.fit[w], self.row[w], self.length[w] = fit[w, j], batch[w, j], lens[w, j]
            self.prob[w], self.pred[w] = prob[w, j], pred[w, j]


def _breed(
    group: OffsetGroup,
    params: GeneticParams,
    pop: np.ndarray,
    lens: np.ndarray,
    fit: np.ndarray,
    limits: np.ndarray,
    u: _Uniforms,
) -> tuple[np.ndarray, np.ndarray]:
    """Steps (a)-(d): 2P children per lane ``[lanes, 2P, L]`` and their lengths."""
    lanes, P, L = pop.shape
    n = lanes * P
    sel = np.arange(lanes)
    base = (sel * P)[:, None]
    # (a) rank-based selection of P pairs per lane.
    # Inverse-CDF sampling, all lanes in one searchsorted: lane l's CDF is shifted to [l, l + 1].
    cdf = (_rank_cdf(fit) + sel[:, None]).ravel()
    draws = (u.sel.reshape(lanes, 2 * P) + sel[:, None]).ravel()
    parents = np.minimum(np.searchsorted(cdf, draws, side="right").reshape(lanes, 2 * P), base + P - 1)
    x, y = parents[:, 0::2].reshape(n), parents[:, 1::2].reshape(n)
    flat_pop, flat_len = pop.reshape(n, L), lens.reshape(n)
    # (b) crossover.
    c1, l1, c2, l2 = _crossover(group, flat_pop[x], flat_len[x], flat_pop[y], flat_len[y], params, u.cross.reshape(2, n))
    children = np.concatenate([c1.reshape(lanes, P, L), c2.reshape(lanes, P, L)], axis=1).reshape(2 * n, L)
    child_len = np.concatenate([l1.reshape(lanes, P), l2.reshape(lanes, P)], axis=1).reshape(2 * n)
    # (c, d) mutation and appending.
    _mutate(group, children, child_len, limits, params, u.mut.reshape(10, 2 * n))
    return children.reshape(lanes, 2 * P, L), child_len.reshape(lanes, 2 * P)


def _survivors(b_fit: np.ndarray, P: int, k: int, rejection: float, u: _Uniforms) -> np.ndarray:
    """Steps (f)-(g): per lane, the P batch indices that make the next population."""
    lanes = b_fit.shape[0]
    rows = np.arange(lanes)[:, None]
    # (f) rejection: random pairs of children, the fitter survives w.p. `rejection`.
    order = np.argsort(u.order.reshape(lanes, 2 * P), axis=1)
    first, second = order[:, :P], order[:, P:]
    first_wins = b_fit[rows, first] >= b_fit[rows, second]
    fitter = np.where(first_wins, first, second)
    other = np.where(first_wins, second, first)
    keep = np.where(u.keep.reshape(lanes, P) < rejection, fitter, other)
    # (g) re-initialisation: k random survivors give way to the fresh histories.
    if k:
        slots = np.argsort(u.slots.reshape(lanes, P), axis=1)[:, :k]
        keep[rows, slots] = 2 * P + np.arange(k)
    return keep


def _lane_offsets(
    group: OffsetGroup,
    lanes: _Lanes,
    best: _Best,
    traces: list[np.ndarray],
    means: list[np.ndarray],
    evaluations: int,
    params: GeneticParams,
) -> tuple[Offset, ...] | list[tuple[Offset, ...]]:
    """One :class:`Offset` per lane, grouped per target configuration."""
    trace = np.array(traces)  # [G + 1, lanes]
    mean_trace = np.array(means)
    out = []
    for lane in range(lanes.count):
        problem = group.problems[lane % lanes.S]
        target = lanes.chi[lane]
        fitness, row, length = best.fit[lane], best.row[lane], int(best.length[lane])
        probability, prediction = best.prob[lane], best.pred[lane]
        if not np.isfinite(fitness):
            # Only if every individual fell below min_probability; the empty history is the fallback.
            fitness, probability, prediction = history_fitness(
                problem.psr, problem.validating, target, (), params.fitness, params.min_probability
            )
            length = 0
        out.append(
            _offset(
                problem,
                target,
                problem.decode(row, length),
                fitness,
                probability,
                prediction,
                evaluations,
                tuple(float(v) for v in trace[:, lane]),
                tuple(float(v) for v in mean_trace[:, lane]),
            )
        )
    S = lanes.S
    per_target = [tuple(out[b * S : (b + 1) * S]) for b in range(lanes.B)]
    return per_target if lanes.batched else per_target[0]


def search_offsets(
    group: OffsetGroup,
    chi_target: np.ndarray,
    params: GeneticParams,
    rng: np.random.Generator,
) -> tuple[Offset, ...] | list[tuple[Offset, ...]]:
    """The genetic search (module docstring) for every source of ``group``.

    ``chi_target`` is chi^T(V, h) ``[|V|]``: the result is one :class:`Offset` per
    source.  Or it is ``[B, |V|]``, B target configurations at once (B episodes
    run in lockstep): the result is a list of B such tuples.  Every (target,
    source) *lane* is an independent search; all lanes run as one vectorised
    computation.
    """
    lanes = _lanes(group, chi_target)
    P, G = params.population, params.generations
    k = min(int(round(params.reinit * P)), P)
    C = 2 * P + k  # evaluated per lane and generation: the children, then the fresh histories
    # Every random history the search will need, sampled in one batch: [lanes, P + G k].
    per = P + G * k
    pool, pool_len = _sample_histories(group, np.repeat(lanes.source, per), rng)
    L = pool.shape[1]
    pool, pool_len = pool.reshape(lanes.count, per, L), pool_len.reshape(lanes.count, per)
    pop, lens = pool[:, :P].copy(), pool_len[:, :P].copy()
    fit, prob, pred = _evaluate_lanes(group, lanes, pop, params)
    best = _Best.of(fit, pop, lens, prob, pred)
    traces = [best.fit.copy()]
    means = [_finite_mean(fit)]
    limits = np.repeat(group.max_lengths[lanes.source], 2 * P)
    rows = np.arange(lanes.count)[:, None]
    for g in range(G):
        u = _draw_uniforms(rng, lanes.count * P)
        children, child_len = _breed(group, params, pop, lens, fit, limits, u)
        # (e) one batched evaluation: the children and this generation's fresh histories.
        start = P + g * k
        batch = np.concatenate([children, pool[:, start : start + k]], axis=1)
        batch_len = np.concatenate([child_len, pool_len[:, start : start + k]], axis=1)
        b_fit, b_prob, b_pred = _evaluate_lanes(group, lanes, batch, params)
        best.improve(b_fit, batch, batch_len, b_prob, b_pred)
        traces.append(best.fit.copy())
        keep = _survivors(b_fit, P, k, params.rejection, u)
        pop, lens, fit = batch[rows, keep], batch_len[rows, keep], b_fit[rows, keep]
        means.append(_finite_mean(fit))
    return _lane_offsets(group, lanes, best, traces, means, P + G * C, params)


def search_offset(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    params: GeneticParams,
    rng: np.random.Generator,
) -> Offset:
    """The genetic search for the history offset H_o of one source (module docstring);
    ``chi_target`` is chi^T(V, h), the target's projection onto the validating tests now."""
    chi_target = np.asarray(chi_target, dtype=np.float64)
    if chi_target.ndim != 1:
        raise InvalidArgument(f"chi_target must be one projection [|V|], got shape {chi_target.shape}")
    return cast(tuple[Offset, ...], search_offsets(problem.group, chi_target, params, rng))[0]


@dataclass(frozen=True, eq=False)
class ExhaustiveTable:
    """Every possible history of one source up to ``length`` steps, with what the fitness
    needs (independent of the target: computed once, scored against any chi^T).

    Rows in enumeration order: the empty history, then length 1, 2, ... (impossible
    prefixes pruned: their extensions are impossible too).
    """

    histories: tuple[np.ndarray, ...]
    probability: np.ndarray
    prediction: np.ndarray
    projection: np.ndarray
    length: int


def exhaustive_table(
    problem: OffsetProblem, *, length: int, min_probability: float = 1e-12, limit: int = 2_000_000
) -> ExhaustiveTable:
    """The :class:`ExhaustiveTable` of ``problem`` (cached on it per length and threshold).

    ``limit`` caps the number of histories scored at one length (an :class:`InvalidArgument` beyond).
    """
    key = (length, float(min_probability), limit)
    cached = problem.tables.get(key)
    if cached is not None:
        return cached
    psr = problem.psr
    r, n_pairs = psr.rank, problem.n_pairs
    flat = psr.M.reshape(n_pairs, r, r)
    m_empty = problem.m_empty
    q = np.asarray(psr.initial, dtype=np.float64)[None, :]
    histories = np.zeros((1, 0), dtype=np.int64)
    rows: list[np.ndarray] = [histories[0]]
    probabilities = [np.array([1.0])]
    predictions = [q.copy()]
    for _ in range(length):
        count = q.shape[0] * n_pairs
        if count > limit:
            raise InvalidArgument(
                f"exhaustive search of {psr.name!r}: {count} histories at one length exceed the limit {limit}; "
                "lower ExperimentParams.exhaustive_length"
            )
        q = np.einsum("kr,prs->kps", q, flat).reshape(count, r)
        histories = np.concatenate(
            [np.repeat(histories, n_pairs, axis=0), np.tile(np.arange(n_pairs), histories.shape[0])[:, None]],
            axis=1,
        )
        probability = q @ m_empty
        alive = probability > min_probability
        q, histories, probability = q[alive], histories[alive], probability[alive]
        if not q.shape[0]:
            break
        rows.extend(histories)
        probabilities.append(probability)
        predictions.append(q / probability[:, None])
    prediction = np.concatenate(predictions)
    table = ExhaustiveTable(
        histories=tuple(rows),
        probability=np.concatenate(probabilities),
        prediction=prediction,
        projection=prediction @ problem.validating,
        length=length,
    )
    problem.tables[key] = table
    return table


def exhaustive_offset(
    problem: OffsetProblem,
    chi_target: np.ndarray,
    *,
    length: int,
    variant: str,
    min_probability: float = 1e-12,
    limit: int = 2_000_000,
) -> Exhaustive:
    """The best possible history of at most ``length`` steps, by enumerating them all
    (:func:`exhaustive_table`; ties go to the shortest, then the first enumerated).

    ``limit`` caps the number of histories scored at one length (an :class:`InvalidArgument` beyond).
    """
    chi_target = np.asarray(chi_target, dtype=np.float64)
    table = exhaustive_table(problem, length=length, min_probability=min_probability, limit=limit)
    fit = fitness_from_projections(table.probability, table.projection, chi_target, variant, min_probability)
    i = int(np.argmax(fit))
    n_o = problem.psr.n_observations
    history = tuple((int(p) // n_o, int(p) % n_o) for p in table.histories[i])
    if i == 0:  # the empty history: exactly the initial prediction vector, as history_fitness has it
        fitness, probability, prediction = history_fitness(
            problem.psr, problem.validating, chi_target, (), variant, min_probability
        )
    else:
        fitness, probability, prediction = float(fit[i]), float(table.probability[i]), table.prediction[i]
    offset = _offset(problem, chi_target, history, fitness, probability, prediction, len(table.histories))
    return Exhaustive(best=offset, length=length, histories=len(table.histories))
