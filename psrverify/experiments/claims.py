"""The paper's claims next to what was measured: one small function per claim.

Each claim function reads the paper's figure from the spec's ``paper:`` block
(:attr:`TransferSetup.paper <psrverify.experiments.setup.TransferSetup.paper>`) and
returns a :class:`~psrverify.results.Claim`, or ``None`` when the spec states no such figure or the run
did not measure it.  So any spec carries its own claims; nothing depends on the
spec's name.  :data:`CLAIMS` lists them in table order.

The ``paper:`` block (every key optional; numbers exact, as elsewhere in a spec)::

    paper:
      core_tests: {sources: 4, target: 8}      # PSR dimension (one value for every source, or a list)
      target_states: 6                         # free cells of the target
      core_test_projection: does not work well (sec. 4.3.1)   # the paper's words
      validating_test_projection: 1.9          # return it converges to (= Q-learning's, Figs. 4-5)
      correlations: {start: [0.902, 0.001], tolerance: 0.1}   # per source, at the start belief
      offsets:                                 # history offsets per source (paper notation)
        start: ["(N0-1)", "(E2-1)"]
        probe: ["(S2-1)^2", "(N2-1)(W2-1)(N0-1)"]
      actions:                                 # Algorithm 3's action (and the source chosen / each source's)
        start: {action: S, source: source-1}
        probe: {action: E, sources: [E, E]}
      similarities: {probe: [0.73, 0.42], tolerance: 0.05}    # in the spec's fitness variant
      return_bounds: {best: 2, worst: -100}    # best noise-free return / worst (every step, no pellet)
      validating_probabilities: not given      # what the paper says about them (text)

``start`` is the start belief; ``probe`` the belief concentrated on the spec's
``probe_state`` (the paper's red dot).  Claims without a figure that are still worth a
row (core tests, return bounds, the validating tests' probabilities, the sources'
discriminability) are informational: ``holds`` is None.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from psrverify.errors import SpecError
from psrverify.experiments.setup import TaskModel, TransferSetup
from psrverify.experiments.similarity import (
    SourceMatch,
    StateSimilarity,
    TaskDiscriminability,
    ValidatingProbability,
)
from psrverify.experiments.sweeps import Sweeps, TrialSummary
from psrverify.planning.evaluation import Return
from psrverify.results import CheckTransfer, Claim
from psrverify.validation import is_number

__all__ = ["ClaimInputs", "CLAIMS", "paper_claims", "shortest_to_pellet"]


@dataclass(frozen=True)
class ClaimInputs:
    """What the claim functions compare: the setup (with its ``paper:`` block) and the
    measurements, any of which may be missing."""

    setup: TransferSetup
    start: StateSimilarity | None = None
    probe: StateSimilarity | None = None
    probabilities: Sequence[ValidatingProbability] = ()
    sweeps: Sweeps | None = None
    check: CheckTransfer | None = None
    by_variant: Mapping[str, tuple[StateSimilarity, StateSimilarity | None]] | None = None
    discriminability: Sequence[TaskDiscriminability] = ()
    #: Returns measured elsewhere (a design's confirmation): ``q_learning``, ``core_test``,
    #: ``random``, ``transfer``; used when neither ``sweeps`` nor ``check`` is given.
    summaries: Mapping[str, TrialSummary] | None = None

    @property
    def paper(self) -> Mapping[str, object]:
        return self.setup.paper

    def figure(self, key: str, *path: str) -> object:
        """``paper[key][path...]``, or None when absent."""
        value: object = self.paper.get(key)
        for part in path:
            if not isinstance(value, Mapping):
                return None
            value = value.get(part)
        return value

    def at(self, belief: str) -> StateSimilarity | None:
        return self.start if belief == "start" else self.probe

    def _given(self, key: str) -> TrialSummary | None:
        return (self.summaries or {}).get(key)

    @property
    def q_learning(self) -> TrialSummary | Return | None:
        if self.sweeps:
            return self.sweeps.target_q_learning
        return self.check.target_q_learning if self.check else self._given("q_learning")

    @property
    def core_test(self) -> TrialSummary | Return | None:
        if self.sweeps:
            return self.sweeps.core_test_projection
        return self.check.core_test_projection if self.check else self._given("core_test")

    @property
    def random(self) -> TrialSummary | Return | None:
        if self.sweeps:
            return self.sweeps.random
        return self.check.random if self.check else self._given("random")

    @property
    def transfer(self) -> TrialSummary | Return | None:
        if self.sweeps:
            return self.sweeps.at(self.sweeps.fixed_population, self.sweeps.fixed_generations)
        return self.check.validating_test_projection if self.check else self._given("transfer")


ClaimFunction = Callable[[ClaimInputs], "Claim | None"]


# ----------------------------------------------------------------- helpers
def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def _ci(r: TrialSummary | Return) -> str:
    return f"{r.mean:.2f} [{r.ci95[0]:.2f}, {r.ci95[1]:.2f}]"


def _number(value: object, key: str) -> float:
    if not is_number(value):
        raise SpecError(f"must be a number, got {value!r}", where=f"paper.{key}")
    return float(value)


def _numbers(value: object, key: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise SpecError(f"must be a list of numbers, got {value!r}", where=f"paper.{key}")
    return tuple(_number(v, f"{key}[{i}]") for i, v in enumerate(value))


def _texts(value: object, key: str) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise SpecError(f"must be a list, got {value!r}", where=f"paper.{key}")
    return tuple(str(v) for v in value)


def _belief_name(setup: TransferSetup, belief: str) -> str:
    return "the start" if belief == "start" else f"the probe state {setup.probe_state}"


def shortest_to_pellet(task: TaskModel) -> int | None:
    """Fewest steps with positive probability from a start state to a terminal observation."""
    pomdp = task.pomdp
    starts = [s for s, p in enumerate(pomdp.start) if p]
    seen = set(starts)
    frontier = deque((s, 0) for s in starts)
    while frontier:
        s, d = frontier.popleft()
        for a, o in pomdp.pairs:
            for s2, _ in pomdp.step_rows(a, o)[s]:
                if task.terminal[o]:
                    return d + 1
                if s2 not in seen:
                    seen.add(s2)
                    frontier.append((s2, d + 1))
    return None


# ------------------------------------------------------------------ claims
def claim_core_tests(c: ClaimInputs) -> Claim:
    """The PSR dimensions (exact complete discovery) against ``paper.core_tests``."""
    ranks = [s.exact_psr.rank for s in c.setup.sources]
    target = c.setup.target.exact_psr.rank
    measured = f"{', '.join(map(str, ranks))} and {target}"
    stated = c.figure("core_tests")
    if stated is None:
        return Claim("core tests (sources, target)", "not stated", measured, None, "exact complete discovery")
    sources = c.figure("core_tests", "sources")
    want_target = c.figure("core_tests", "target")
    if isinstance(sources, (list, tuple)):
        want = [int(_number(v, "core_tests.sources")) for v in sources]
    else:
        want = [int(_number(sources, "core_tests.sources"))] * len(ranks)
    want_t = int(_number(want_target, "core_tests.target"))
    return Claim(
        "core tests (sources, target)",
        f"{', '.join(map(str, dict.fromkeys(want)))} and {want_t}",
        measured,
        ranks == want and target == want_t,
        "exact complete discovery",
        key="paper.core_tests",
    )


def claim_target_states(c: ClaimInputs) -> Claim | None:
    """The target's free cells against ``paper.target_states``."""
    stated = c.figure("target_states")
    if stated is None:
        return None
    want = int(_number(stated, "target_states"))
    n = c.setup.target.pomdp.n_states
    return Claim("free cells of the target", str(want), str(n), n == want, key="paper.target_states")


def claim_core_test_projection(c: ClaimInputs) -> Claim | None:
    """Algorithm 2 'does not work well': its interval lies below target Q-learning's."""
    stated = c.figure("core_test_projection")
    q, core, rand = c.q_learning, c.core_test, c.random
    if stated is None or q is None or core is None or rand is None:
        return None
    return Claim(
        "core-test projection does not work well",
        str(stated),
        f"core-test {_ci(core)}; target Q-learning {_ci(q)}; random {_ci(rand)}",
        core.ci95[1] < q.ci95[0],
        "holds = its interval lies below target Q-learning's",
        key="paper.core_test_projection",
    )


def intervals_overlap(a: TrialSummary | Return, b: TrialSummary | Return) -> bool:
    """The claims' criterion of "converges to": the two 95% intervals overlap."""
    return a.ci95[1] >= b.ci95[0] and b.ci95[1] >= a.ci95[0]


def claim_validating_transfer(c: ClaimInputs) -> Claim | None:
    """Algorithm 3 converges to the Q-learning return (Figs. 4-5): the intervals overlap."""
    stated = c.figure("validating_test_projection")
    q, transfer = c.q_learning, c.transfer
    if stated is None or q is None or transfer is None:
        return None
    g = c.setup.genetic
    overlap = intervals_overlap(transfer, q)
    return Claim(
        "validating-test transfer converges to the Q-learning return",
        f"about {_fmt(_number(stated, 'validating_test_projection'))}, the Q-learning return "
        f"(Figs. 4-5, population {g.population}, {g.generations} generations)",
        f"transfer {_ci(transfer)}; target Q-learning {_ci(q)}",
        overlap,
        f"fitness {g.fitness}; holds = the intervals overlap",
        key="paper.validating_test_projection",
    )


def _stated_per_source(
    c: ClaimInputs, figure: str, belief: str, tolerance: Fraction
) -> tuple[tuple[float, ...], float, tuple[SourceMatch, ...]] | None:
    """``paper.<figure>.<belief>`` (one number per source), its ``tolerance`` (the given
    default unless the spec states one) and the measured matches at ``belief``; None
    when the spec states none or fewer sources were measured."""
    stated = c.figure(figure, belief)
    at = c.at(belief)
    if stated is None or at is None:
        return None
    want = _numbers(stated, f"{figure}.{belief}")
    within = _number(c.figure(figure, "tolerance") or tolerance, f"{figure}.tolerance")
    if len(at.matches) < len(want):
        return None
    return want, within, at.matches


def claim_correlations(c: ClaimInputs) -> Claim | None:
    """The projections' correlations at the start (DESIGN gap 3) within a tolerance."""
    stated = _stated_per_source(c, "correlations", "start", Fraction(1, 10))
    if stated is None:
        return None
    want, tolerance, matches = stated
    got = [m.correlation for m in matches[: len(want)]]
    return Claim(
        f"projection correlation at the start ({' / '.join(m.source for m in matches[: len(want)])})",
        " / ".join(_fmt(w) for w in want),
        f"correlation {' / '.join(f'{x:.3f}' for x in got)}; "
        f"dot {' / '.join(_fmt(m.dot) for m in matches)}; cosine {' / '.join(f'{m.cosine:.3f}' for m in matches)}",
        all(abs(x - w) <= tolerance for x, w in zip(got, want)),
        "DESIGN gap 3: the paper reports a correlation, the algorithm uses the dot product; "
        f"holds = each within {_fmt(tolerance)}",
        key="paper.correlations",
    )


def _offsets(c: ClaimInputs, belief: str) -> Claim | None:
    stated = c.figure("offsets", belief)
    at = c.at(belief)
    if stated is None or at is None:
        return None
    want = _texts(stated, f"offsets.{belief}")
    matches = at.matches
    if len(matches) < len(want):
        return None
    got = [m.offset for m in matches[: len(want)]]
    return Claim(
        f"history offsets at {_belief_name(c.setup, belief)} ({' / '.join(m.source for m in matches[: len(want)])})",
        " / ".join(want),
        f"{' / '.join(got)} (exhaustive up to {matches[0].exhaustive_length}: "
        f"{' / '.join(m.exhaustive_offset for m in matches)})",
        list(want) == got,
        key=f"paper.offsets.{belief}",
    )


def claim_offsets_at_start(c: ClaimInputs) -> Claim | None:
    """The genetic search's offsets at the start belief against ``paper.offsets.start``."""
    return _offsets(c, "start")


def claim_offsets_at_probe(c: ClaimInputs) -> Claim | None:
    """The offsets at the probe state (the red dot) against ``paper.offsets.probe``."""
    return _offsets(c, "probe")


def _action(c: ClaimInputs, belief: str) -> Claim | None:
    stated = c.figure("actions", belief)
    at = c.at(belief)
    if not isinstance(stated, Mapping) or at is None:
        return None
    action = str(stated.get("action"))
    source = stated.get("source")
    per_source = stated.get("sources")
    holds = at.action == action and (source is None or at.chosen == str(source))
    paper = action + (f" (from {source})" if source is not None else "")
    measured = f"{at.action} (from {at.chosen}"
    if per_source is not None:
        want = _texts(per_source, f"actions.{belief}.sources")
        got = [m.action for m in at.matches[: len(want)]]
        holds = holds and got == list(want)
        paper += f" ({' / '.join(want)})"
        measured += f"; {' / '.join(got)}"
    return Claim(
        f"action at {_belief_name(c.setup, belief)}",
        paper,
        measured + ")",
        holds,
        "after each source's offset" if per_source is not None else "",
        key=f"paper.actions.{belief}",
    )


def claim_action_at_start(c: ClaimInputs) -> Claim | None:
    """Algorithm 3's action at the start against ``paper.actions.start``."""
    return _action(c, "start")


def claim_action_at_probe(c: ClaimInputs) -> Claim | None:
    """Algorithm 3's action at the probe state against ``paper.actions.probe``."""
    return _action(c, "probe")


def claim_similarities_at_probe(c: ClaimInputs) -> Claim | None:
    """The similarities (fitness of the offsets) at the probe state within a tolerance."""
    stated = _stated_per_source(c, "similarities", "probe", Fraction(1, 20))
    if stated is None:
        return None
    want, tolerance, matches = stated
    got = [m.similarity for m in matches[: len(want)]]
    others = []
    for variant, (_, vprobe) in (c.by_variant or {}).items():
        if vprobe is not None and len(vprobe.matches) >= len(want):
            others.append(f"{variant}: {' / '.join(_fmt(m.similarity) for m in vprobe.matches[: len(want)])}")
    return Claim(
        f"similarities at {_belief_name(c.setup, 'probe')} ({' / '.join(m.source for m in matches[: len(want)])})",
        " / ".join(_fmt(w) for w in want),
        f"{' / '.join(_fmt(x) for x in got)} ({c.setup.genetic.fitness})" + (f"; {'; '.join(others)}" if others else ""),
        all(abs(x - w) <= tolerance for x, w in zip(got, want)),
        f"holds = each within {_fmt(tolerance)} in the spec's fitness variant",
        key="paper.similarities",
    )


def claim_return_bounds(c: ClaimInputs) -> Claim:
    """Best noise-free return (shortest path to the pellet) and worst return."""
    target = c.setup.target
    shortest = shortest_to_pellet(target)
    live, ends = ~target.terminal, target.terminal
    step_reward = float(np.max(target.rewards[live]))
    pellet_reward = float(np.max(target.rewards[ends])) if ends.any() else 0.0
    worst = c.setup.planning.episode_steps * float(np.min(target.rewards[live]))
    best = None if shortest is None else (shortest - 1) * step_reward + pellet_reward
    mdp = c.sweeps.mdp_expected_return if c.sweeps else None
    measured = (
        (f"{best:+g} ({shortest} moves)" if best is not None else "pellet unreachable")
        + f" / {worst:+g}"
        + (f"; MDP bound's exact expected return {mdp:.3f}" if mdp is not None else "")
    )
    note = "best = shortest noise-free path; the MDP bound sees the state"
    if c.figure("return_bounds") is None:
        return Claim("return bounds (best / worst)", "not stated", measured, None, note)
    want_best = _number(c.figure("return_bounds", "best"), "return_bounds.best")
    want_worst = _number(c.figure("return_bounds", "worst"), "return_bounds.worst")
    return Claim(
        "return bounds (best / worst)",
        f"{want_best:+g} / {want_worst:+g}",
        measured,
        best == want_best and worst == want_worst,
        note,
        key="paper.return_bounds",
    )


def claim_validating_probabilities(c: ClaimInputs) -> Claim | None:
    """The validating tests' exact probabilities from the target's start (informational)."""
    target_probs = [p for p in c.probabilities if p.task == c.setup.target.name]
    if not target_probs:
        return None
    stated = c.figure("validating_probabilities")
    return Claim(
        "validating tests' probabilities from the target's start",
        "not given" if stated is None else str(stated),
        "; ".join(f"{p.test}: {p.probability} ({p.value:.3g})" for p in target_probs),
        None,
        "exact fractions from the POMDP",
        key="paper.validating_probabilities" if stated is not None else "",
    )


def claim_discriminability(c: ClaimInputs) -> Claim | None:
    """max_s P(v | s) per source (DESIGN gap 5, informational): can Algorithm 3 tell the
    source's states apart at all?"""
    sources = [d for d in c.discriminability if d.role == "source"]
    if not sources:
        return None
    warnings = [d.warning for d in sources if d.warning]
    return Claim(
        "sources can tell their states apart (max over states of P(v | s))",
        "not discussed",
        "; ".join(f"{d.task}: {float(d.best):.3g}" for d in sources),
        None,
        " ".join(w for w in warnings if w) or "every source has a validating test it can produce without noise",
    )


#: Every claim function, in table order.
CLAIMS: tuple[ClaimFunction, ...] = (
    claim_core_tests,
    claim_target_states,
    claim_core_test_projection,
    claim_validating_transfer,
    claim_correlations,
    claim_offsets_at_start,
    claim_action_at_start,
    claim_offsets_at_probe,
    claim_action_at_probe,
    claim_similarities_at_probe,
    claim_return_bounds,
    claim_validating_probabilities,
    claim_discriminability,
)


def paper_claims(
    setup: TransferSetup,
    *,
    start: StateSimilarity | None = None,
    probe: StateSimilarity | None = None,
    probabilities: Sequence[ValidatingProbability] = (),
    sweeps: Sweeps | None = None,
    check: CheckTransfer | None = None,
    by_variant: Mapping[str, tuple[StateSimilarity, StateSimilarity | None]] | None = None,
    discriminability: Sequence[TaskDiscriminability] = (),
    reduced: bool = False,
    claims: Sequence[ClaimFunction] = CLAIMS,
    summaries: Mapping[str, TrialSummary] | None = None,
) -> tuple[Claim, ...]:
    """Every claim of ``claims`` that the spec's ``paper:`` block and the measurements allow;
    with ``reduced``, verdicts are marked indicative; ``summaries``: returns measured without
    sweeps or a check run (:attr:`ClaimInputs.summaries`)."""
    inputs = ClaimInputs(setup, start, probe, probabilities, sweeps, check, by_variant, discriminability, summaries)
    out = []
    for function in claims:
        try:
            claim = function(inputs)
        except SpecError as exc:  # a figure of the paper: block has the wrong type: say where it is
            raise SpecError(exc.what, where=setup.where_in_spec(exc.where or "paper")) from None
        if claim is None:
            continue
        if reduced and claim.holds is not None:
            note = "indicative: reduced run" + (f"; {claim.note}" if claim.note else "")
            claim = replace(claim, indicative=True, note=note)
        out.append(claim)
    return tuple(out)
