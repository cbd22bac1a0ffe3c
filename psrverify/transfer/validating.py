"""Validating-test projection transfer (paper sec. 4.3.2, Algorithm 3).

At every step in the target, with its prediction vector ``b^T(h)``:

1. ``chi^T(V, h) = b^T(h) @ M^T_V``, the target's projection onto the validating tests;
2. for every source S_i, the history offset ``H^i_o`` maximising the fitness of
   Eq. (s1)/(s2) against ``chi^T`` (:func:`~psrverify.transfer.genetic.search_offset`,
   or the exhaustive optimum when ``exhaustive_length`` is given), or with
   ``offsets="belief"`` the source belief maximising it over the simplex of the source's
   states (:mod:`psrverify.transfer.belief_offsets`, paper sec. 6);
3. ``S* = argmax_i`` fitness of ``H^i_o`` (Eq. (s2) is the similarity);
4. the action ``argmax_a Q^{S*}(b^{S*}(H^{S*}_o), a)``;

then the target's PSR is updated with the real observation (Eq. (1)).

:class:`ValidatingTestProjectionController` is the algorithm as a
:class:`~psrverify.planning.evaluation.Controller` (one decision at a time);
:func:`run_validating_episodes` runs many episodes in lockstep so that, at each
step, the searches of all running episodes are one vectorised computation: the
same algorithm and episode rules as :func:`~psrverify.planning.evaluation.run_episodes`,
an order of magnitude faster for the sweeps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.planning.bounds import MDPBound
from psrverify.planning.evaluation import EpisodeRules, Return, check_episodes
from psrverify.planning.qlearning import CMACQ
from psrverify.pomdp import POMDP, Encoded, FloatPOMDP
from psrverify.psr.model import FloatPSR
from psrverify.transfer.belief_offsets import BELIEF_VARIANTS, BeliefOffsetProblem, belief_decision
from psrverify.transfer.exhaustive import exhaustive_offset
from psrverify.transfer.genetic import GeneticParams, search_offsets
from psrverify.transfer.offsets import Offset, OffsetGroup, OffsetProblem
from psrverify.validation import check_int, check_one_of

__all__ = [
    "OFFSET_METHODS",
    "ValidatingSource",
    "QMDPSourcePolicy",
    "ValidatingDecision",
    "ValidatingTestProjectionController",
    "BatchedRun",
    "run_validating_episodes",
    "run_validating_trials",
]


#: Where step 2 looks for an offset: histories (the paper's; the genetic search or the
#: exhaustive optimum), or beliefs over the source's states.
OFFSET_METHODS = ("history", "belief")


@dataclass(frozen=True, eq=False)
class ValidatingSource:
    """A source as Algorithm 3 uses it.

    Attributes:
        name: the source task's name.
        problem: its float PSR, M^S_V and the offset length bound.
        q: its CMAC Q-function over its own prediction vectors.
        action_map: the target's index of each source action (same names), or None when the
            indices agree.
        policy: the QMDP control for step 4, or None (the source's Q).
        belief: the source's states' exact predictions, for ``offsets="belief"``.
    """

    name: str
    problem: OffsetProblem
    q: CMACQ
    action_map: tuple[int, ...] | None = None
    policy: QMDPSourcePolicy | None = None
    belief: BeliefOffsetProblem | None = None

    def target_action(self, action: int) -> int:
        return action if self.action_map is None else self.action_map[action]

    def source_action(self, offset: Offset) -> int:
        """The source's action at b^S(H_o): greedy on its Q, or its :attr:`policy` (a control)."""
        if self.policy is not None:
            return self.policy.action(offset.history)
        return self.q.greedy(offset.prediction)


@dataclass(frozen=True, eq=False)
class QMDPSourcePolicy:
    """A control for step 4 of Algorithm 3: a near-perfect source policy instead of the source's
    CMAC Q-learning, QMDP on the source's exact-model belief after the offset (float filter),
    at the full horizon.  If transfer fails with this policy too, Q-learning is not the cause."""

    model: FloatPOMDP
    bound: MDPBound

    def action(self, history: Encoded) -> int:
        belief = self.model.advance(self.model.start, history)
        total = float(belief.sum())
        if total <= 0.0:
            raise ModelError(f"history offset {history} has probability 0 in the source's float model")
        return int(np.argmax((belief / total) @ self.bound.q[self.bound.horizon]))


@dataclass(frozen=True, eq=False)
class ValidatingDecision:
    """One step of Algorithm 3: the target's projection, every source's offset, the choice."""

    chi_target: np.ndarray
    offsets: tuple[Offset, ...]
    source: int
    action: int

    @property
    def similarities(self) -> tuple[float, ...]:
        return tuple(o.fitness for o in self.offsets)


class ValidatingTestProjectionController:
    """Algorithm 3 as a :class:`~psrverify.planning.evaluation.Controller` in the target.

    Args:
        target_psr: the target's float PSR.
        target_validating: M^T_V, ``[r_T, |V|]``.
        sources: the sources (``TransferSetup.validating_sources`` builds them from a spec).
        params: the genetic search's parameters (its ``fitness`` variant is the similarity).
        exhaustive_length: if given, offsets are the exact optimum over all possible
            histories up to this length instead of the genetic search's result.
        offsets: ``"history"`` (the default: the genetic search, or the exhaustive optimum)
            or ``"belief"``: the optimal source belief over the simplex of its states, for
            the fitness variants with an exact optimum (``product``, ``paper``, ``distance``);
            every source needs its :attr:`ValidatingSource.belief` and acts with its Q on
            the belief's PSR state.

    ``last`` holds the :class:`ValidatingDecision` of the latest :meth:`act`.
    """

    def __init__(
        self,
        target_psr: FloatPSR,
        target_validating: np.ndarray,
        sources: Sequence[ValidatingSource],
        params: GeneticParams,
        *,
        exhaustive_length: int | None = None,
        offsets: str = "history",
    ) -> None:
        if not sources:
            raise InvalidArgument("validating-test projection needs at least one source")
        check_one_of("offsets", offsets, OFFSET_METHODS)
        if offsets == "belief":
            _check_belief_sources(sources, params, exhaustive_length)
        target_validating = np.asarray(target_validating, dtype=np.float64)
        if target_validating.shape[0] != target_psr.rank:
            raise InvalidArgument(
                f"M^T_V has {target_validating.shape[0]} rows, the target PSR rank is {target_psr.rank}"
            )
        for s in sources:
            if s.problem.validating.shape[1] != target_validating.shape[1]:
                raise InvalidArgument(
                    f"source {s.name!r} projects onto {s.problem.validating.shape[1]} validating tests, "
                    f"the target onto {target_validating.shape[1]}"
                )
            if s.q.n_actions != target_psr.n_actions:
                raise InvalidArgument(f"source {s.name!r} has {s.q.n_actions} actions, the target {target_psr.n_actions}")
        self.target = target_psr
        self.validating = target_validating
        self.sources = tuple(sources)
        # The sources' searches are independent but run as one vectorised computation
        # (one stream of random numbers, half the numpy calls of two searches).
        self.group = OffsetGroup.create(tuple(s.problem for s in self.sources))
        self.params = params
        self.exhaustive_length = exhaustive_length
        self.offsets = offsets
        self.prediction = np.asarray(target_psr.initial, dtype=np.float64)
        self.last: ValidatingDecision | None = None

    def reset(self) -> None:
        self.prediction = np.asarray(self.target.initial, dtype=np.float64)
        self.last = None

    def decide_projection(self, chi_target: np.ndarray, rng: np.random.Generator) -> ValidatingDecision:
        """Steps 2-4 for a given target projection chi^T(V, h)."""
        chi_target = np.asarray(chi_target, dtype=np.float64)
        if self.offsets == "belief":
            offsets = [
                belief_decision(cast(BeliefOffsetProblem, s.belief), chi_target, self.params.fitness) for s in self.sources
            ]
        elif self.exhaustive_length is None:
            offsets = list(cast(tuple[Offset, ...], search_offsets(self.group, chi_target, self.params, rng)))
        else:
            offsets = []
            for s in self.sources:
                offsets.append(
                    exhaustive_offset(
                        s.problem,
                        chi_target,
                        length=min(self.exhaustive_length, s.problem.max_length),
                        variant=self.params.fitness,
                        min_probability=self.params.min_probability,
                    ).best
                )
        best = int(np.argmax([o.fitness for o in offsets]))
        action = self.sources[best].target_action(self.sources[best].source_action(offsets[best]))
        return ValidatingDecision(chi_target=chi_target, offsets=tuple(offsets), source=best, action=action)

    def decide(self, prediction: np.ndarray, rng: np.random.Generator) -> ValidatingDecision:
        """Algorithm 3's choice at target prediction vector ``prediction``."""
        return self.decide_projection(np.asarray(prediction, dtype=np.float64) @ self.validating, rng)

    def act(self, rng: np.random.Generator) -> int:
        self.last = self.decide(self.prediction, rng)
        return self.last.action

    def observe(self, action: int, observation: int) -> None:
        self.prediction = self.target.update(self.prediction, action, observation)


def _check_belief_sources(sources: Sequence[ValidatingSource], params: GeneticParams, exhaustive_length: int | None) -> None:
    """``offsets="belief"`` needs every source's belief problem, its own Q (the QMDP control
    acts on a history) and a fitness with an exact optimum over the simplex."""
    if exhaustive_length is not None:
        raise InvalidArgument("offsets='belief' searches no histories: leave exhaustive_length unset")
    if params.fitness not in BELIEF_VARIANTS:
        raise InvalidArgument(
            f"offsets='belief' needs a fitness with an exact optimum over the simplex ({', '.join(BELIEF_VARIANTS)}), "
            f"got {params.fitness!r}"
        )
    for s in sources:
        if s.belief is None:
            raise InvalidArgument(f"offsets='belief': source {s.name!r} has no belief problem (ValidatingSource.belief)")
        if s.policy is not None:
            raise InvalidArgument(f"offsets='belief': source {s.name!r} has a QMDP policy, which acts on a history offset")


@dataclass(frozen=True)
class BatchedRun:
    """What :func:`run_validating_episodes` measured.

    Attributes:
        result: the episodes' returns.
        decisions: Algorithm 3 decisions taken.
        seconds: wall time of the decisions (searches and greedy actions).
        sources_chosen: how often each source was chosen, in source order.
    """

    result: Return
    decisions: int
    seconds: float
    sources_chosen: tuple[int, ...]

    @property
    def decision_ms(self) -> float:
        """Amortised milliseconds per decision."""
        return 1e3 * self.seconds / self.decisions if self.decisions else float("nan")


def run_validating_episodes(
    controller: ValidatingTestProjectionController,
    pomdp: POMDP | FloatPOMDP,
    *,
    rewards: np.ndarray,
    terminal: np.ndarray,
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
    batch: int = 50,
    progress: Callable[[int, int], None] | None = None,
) -> BatchedRun:
    """Algorithm 3 in ``episodes`` target episodes, ``batch`` at a time in lockstep.

    Episode rules as in :func:`~psrverify.planning.evaluation.run_episodes`:
    start from the start distribution, end at a terminal observation or after
    ``max_steps`` steps, return = the sum of the rewards.  At every step each
    running episode gets its own independent genetic search per source (or the
    exhaustive optimum, if the controller has ``exhaustive_length``).
    ``progress(done, total)`` is called after each batch of episodes.
    """
    return run_validating_trials(
        (controller,),
        pomdp,
        rewards=rewards,
        terminal=terminal,
        episodes=episodes,
        max_steps=max_steps,
        rng=rng,
        batch=batch,
        progress=progress,
    )[0]


def run_validating_trials(
    controllers: Sequence[ValidatingTestProjectionController],
    pomdp: POMDP | FloatPOMDP,
    *,
    rewards: np.ndarray,
    terminal: np.ndarray,
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
    batch: int = 50,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[BatchedRun, ...]:
    """:func:`run_validating_episodes` for several trials at once: ``episodes`` episodes of
    each controller (one per trial: the same target, validating tests, source PSRs and
    search, each trial its own source Q-functions), all ``len(controllers) * episodes`` of
    them ``batch`` at a time in lockstep (trial-major order), so that one genetic search
    per step serves every trial's episodes.  One :class:`BatchedRun` per controller."""
    rules = EpisodeRules.create(pomdp, rewards=rewards, terminal=terminal, max_steps=max_steps)
    check_episodes(episodes)
    batch = check_int("batch", batch, min_value=1)
    _check_trials(controllers)
    n = len(controllers)
    trial_of = np.repeat(np.arange(n), episodes)
    totals, lengths, ended = np.zeros(n * episodes), np.zeros(n * episodes, dtype=np.int64), np.zeros(n * episodes, dtype=bool)
    tallies = [_Tally(chosen=np.zeros(len(c.sources), dtype=np.int64)) for c in controllers]
    for lo in range(0, n * episodes, batch):
        hi = min(lo + batch, n * episodes)
        totals[lo:hi], lengths[lo:hi], alive = _run_batch(controllers, trial_of[lo:hi], rules, rng, tallies)
        ended[lo:hi] = ~alive
        if progress is not None:
            progress(hi, n * episodes)
    return tuple(
        BatchedRun(
            result=Return.from_returns(
                totals[trial_of == t].tolist(), steps=lengths[trial_of == t].tolist(), terminated=ended[trial_of == t].tolist()
            ),
            decisions=tally.decisions,
            seconds=tally.seconds,
            sources_chosen=tuple(int(c) for c in tally.chosen),
        )
        for t, tally in enumerate(tallies)
    )


def _check_trials(controllers: Sequence[ValidatingTestProjectionController]) -> None:
    """Trials in lockstep share one search: the same target PSR, M^T_V, source PSRs and search."""
    if not controllers:
        raise InvalidArgument("run_validating_trials needs at least one controller")
    first = controllers[0]
    for c in controllers[1:]:
        same = (
            c.target is first.target
            and c.validating.shape == first.validating.shape
            and np.array_equal(c.validating, first.validating)
            and len(c.sources) == len(first.sources)
            and all(a.problem.psr is b.problem.psr and np.array_equal(a.problem.validating, b.problem.validating)
                    for a, b in zip(c.sources, first.sources))
            and (c.params, c.exhaustive_length, c.offsets) == (first.params, first.exhaustive_length, first.offsets)
        )
        if not same:
            raise InvalidArgument(
                "trials run in lockstep must share the target PSR, M^T_V, the sources' PSRs and M^S_V, and the search"
            )


@dataclass
class _Tally:
    """What :func:`run_validating_episodes` counts across batches: decisions, seconds spent
    deciding, and how often each source was chosen."""

    chosen: np.ndarray
    decisions: int = 0
    seconds: float = 0.0


def _run_batch(
    controllers: Sequence[ValidatingTestProjectionController],
    trials: np.ndarray,
    rules: EpisodeRules,
    rng: np.random.Generator,
    tallies: Sequence[_Tally],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Episodes in lockstep, episode i of trial ``trials[i]``: their returns, lengths and
    which ended at a terminal."""
    fm, rew, term = rules.model, rules.rewards, rules.terminal
    psr = controllers[0].target
    b = int(trials.shape[0])
    states = fm.sample_start(rng, b)
    prediction = np.tile(np.asarray(psr.initial, dtype=np.float64), (b, 1))
    totals = np.zeros(b)
    steps = np.zeros(b, dtype=np.int64)
    alive = np.ones(b, dtype=bool)
    for _ in range(rules.max_steps):
        live = np.flatnonzero(alive)
        if not live.size:
            break
        t0 = time.perf_counter()
        actions = _decide_batch(controllers, trials[live], prediction[live], rng, tallies)
        seconds = (time.perf_counter() - t0) / live.size
        for t, tally in enumerate(tallies):
            mine = int(np.count_nonzero(trials[live] == t))
            tally.seconds += seconds * mine
            tally.decisions += mine
        nxt, obs = fm.sample_steps(states[live], actions, rng)
        states[live] = nxt
        totals[live] += rew[obs]
        steps[live] += 1
        step_p = np.einsum("nr,nr->n", prediction[live], psr.m[actions, obs])
        if np.any(step_p <= 0.0):
            bad = int(np.flatnonzero(step_p <= 0.0)[0])
            raise ModelError(
                f"step ({actions[bad]}, {obs[bad]}) has probability {step_p[bad]:.3g} "
                f"in the float PSR of {psr.name!r}"
            )
        prediction[live] = np.einsum("nr,nrs->ns", prediction[live], psr.M[actions, obs]) / step_p[:, None]
        alive[live[term[obs]]] = False
    return totals, steps, alive


def _decide_batch(
    controllers: Sequence[ValidatingTestProjectionController],
    trials: np.ndarray,
    predictions: np.ndarray,
    rng: np.random.Generator,
    tallies: Sequence[_Tally],
) -> np.ndarray:
    """Algorithm 3's actions for a batch of target prediction vectors (row i in trial
    ``trials[i]``: the search is shared, step 4 uses that trial's source Q); each trial's
    tally counts how many rows each source won."""
    first = controllers[0]
    chis = predictions @ first.validating
    if first.exhaustive_length is None and first.offsets == "history":
        offsets = cast(list[tuple[Offset, ...]], search_offsets(first.group, chis, first.params, rng))
    else:
        offsets = [controllers[t].decide_projection(chi, rng).offsets for t, chi in zip(trials, chis)]
    best = np.array([int(np.argmax([o.fitness for o in per])) for per in offsets], dtype=np.int64)
    actions = np.empty(len(offsets), dtype=np.int64)
    for t, controller in enumerate(controllers):
        for s, source in enumerate(controller.sources):
            rows = np.flatnonzero((best == s) & (trials == t))
            if not rows.size:
                continue
            if source.policy is not None:
                chosen_actions = np.array([source.policy.action(offsets[i][s].history) for i in rows], dtype=np.int64)
            else:
                states = np.stack([offsets[i][s].prediction for i in rows])
                chosen_actions = np.argmax(source.q.q_all(states), axis=1)
            if source.action_map is not None:
                chosen_actions = np.asarray(source.action_map)[chosen_actions]
            actions[rows] = chosen_actions
            tallies[t].chosen[s] += rows.size
    return actions
