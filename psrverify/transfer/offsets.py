"""One source's side of the offset search and its batched fitness: :class:`OffsetProblem`,
the sources stacked as one :class:`OffsetGroup`, the :class:`Offset` a search returns, and
the :class:`ExhaustiveTable` of every possible history that the exhaustive optimum
(:mod:`psrverify.transfer.exhaustive`) caches on a problem.

The fitness of a whole population is one batched computation
(:meth:`OffsetGroup.evaluate`, :func:`population_fitness`): histories are padded
to ``L`` with an identity step; the unnormalised prediction vectors after the
first few steps are looked up in a table computed once per group of sources
(every possible prefix, :attr:`OffsetGroup.prefixes`), and the rest advance all
together with ``M[a, o]`` gathered per individual.
:func:`~psrverify.transfer.fitness.history_fitness` is the plain one-at-a-time reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.params import GeneticParams
from psrverify.pomdp import Encoded
from psrverify.psr.model import FloatPSR
from psrverify.transfer.fitness import fitness_from_projections

__all__ = [
    "PREFIX_TABLE_LIMIT",
    "PAIR_TABLE_LIMIT",
    "OffsetProblem",
    "OffsetGroup",
    "ExhaustiveTable",
    "Offset",
    "population_fitness",
    "offset_of",
]

#: Largest precomputed table of prefix prediction vectors (floats) per group of sources.
PREFIX_TABLE_LIMIT = 1 << 20
#: Largest table of the prefixes' step probabilities (:attr:`OffsetGroup.prefix_pairs`, floats).
PAIR_TABLE_LIMIT = 1 << 22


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
    #: :func:`~psrverify.transfer.exhaustive.exhaustive_table` results by (length, min_probability, limit).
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
    def prefix_pairs(self) -> np.ndarray | None:
        """``[S (|A||O| + 1)^d, |A||O|]``: ``P(h, a, o) = P(hQ) · m_ao`` for every prefix row h of
        :attr:`prefixes` and every step; None when it would exceed :data:`PAIR_TABLE_LIMIT`
        floats (the genetic search's random histories read it, :mod:`psrverify.transfer.operators`)."""
        rows = self.prefixes.shape[0]
        if rows * self.n_pairs > PAIR_TABLE_LIMIT:
            return None
        R = self.initial.shape[1]
        m = self.m.reshape(self.size, self.n_pairs, R)
        q = self.prefixes.reshape(self.size, -1, R)
        return np.ascontiguousarray(np.matmul(q, m.transpose(0, 2, 1)).reshape(rows, self.n_pairs))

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
        q = np.take(self.prefixes, code, axis=0)
        used = width
        while used > depth and (steps[:, used - 1] == self.pad).all():
            used -= 1
        if used > depth:
            index = steps[:, depth:used] if self.size == 1 else steps[:, depth:used] + (groups * K)[:, None]
            table = self.table
            for t in range(used - depth):
                q = _advance(q, np.take(table, index[:, t], axis=0))
        return self._read_out(q, groups, chi_target, variant, min_probability)

    def evaluate_codes(
        self,
        groups: np.ndarray,
        codes: np.ndarray,
        lengths: np.ndarray,
        chi_target: np.ndarray,
        variant: str,
        min_probability: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`evaluate` of histories given by their codes (:mod:`psrverify.transfer.codes`)
        and lengths: the same products in the same order, so the same numbers."""
        K, L, depth = self.n_pairs + 1, self.length, self.prefix_depth
        head = codes // K ** (L - depth)
        # np.take, not fancy indexing: the same rows, several times faster.
        q = np.take(self.prefixes, head + groups * K**depth if self.size > 1 else head, axis=0)
        used = max(depth, int(lengths.max(initial=0)))
        table = self.table
        for t in range(depth, used):
            index = (codes // K ** (L - 1 - t)) % K
            q = _advance(q, np.take(table, index + groups * K if self.size > 1 else index, axis=0))
        return self._read_out(q, groups, chi_target, variant, min_probability)

    def _read_out(
        self, q: np.ndarray, groups: np.ndarray, chi_target: np.ndarray, variant: str, min_probability: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fitness, probability and prediction vector from the unnormalised P(hQ) ``q [N, R]``."""
        n = q.shape[0]
        n_v = self.validating.shape[2]
        out = _advance(q, self.readout)  # [N, S (V + 1)]
        if self.size > 1:
            out = np.take(out.reshape(n * self.size, n_v + 1), np.arange(n) * self.size + groups, axis=0)
        probability = out[:, n_v]
        possible = probability > min_probability
        scale = 1.0 / np.where(possible, probability, 1.0)
        chi = out[:, :n_v] * scale[:, None]
        fit = fitness_from_projections(probability, chi, chi_target, variant, min_probability, ordered=True)
        return fit, probability, q * scale[:, None]


def _advance(q: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """``q [N, R]`` times ``mats`` (one ``[R, C]`` matrix, or one per row ``[N, R, C]``), each
    entry added left to right over r with every product rounded on its own (no BLAS, no
    einsum, no fused multiply-add): the order :mod:`psrverify.transfer.kernels` repeats."""
    out = q[:, 0, None] * mats[..., 0, :]
    for r in range(1, q.shape[1]):
        out = out + q[:, r, None] * mats[..., r, :]
    return out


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


def offset_of(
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
    """The :class:`Offset` of ``history`` of ``problem`` against ``chi_target``, from its
    fitness, probability and prediction vector (padding beyond the source's rank dropped)."""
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
