"""The quick transfer run of ``check`` (paper sec. 5): returns in the target.

Target CMAC Q-learning, core-test projection (Algorithm 2), validating-test
projection (Algorithm 3) and random actions, plus two controls that separate the
causes of a failed transfer (DESIGN gap 5): Algorithm 3 with QMDP on the source
(a near-perfect source policy) instead of the source's Q-learning, and with the
exhaustive optimum offsets instead of the genetic search's.  The discriminability
bounds say whether a source can tell its states apart at all.

Episode counts: ``ExperimentParams.check_episodes`` for Algorithm 3 (50; SET-2 takes
about 12 s on 2 cores), ``QLearningParams.episodes`` for the cheap references, and
``control_episodes`` for each control (a fifth of ``check_episodes``, at least 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.experiments.chosen_tests import compare_choice
from psrverify.experiments.coverage import coverage
from psrverify.experiments.setup import Progress, TransferSetup, prepare
from psrverify.experiments.similarity import discriminability
from psrverify.planning.evaluation import RandomController, Return
from psrverify.planning.qlearning import CMACQ, train_q
from psrverify.results import CheckTransfer
from psrverify.transfer.belief_offsets import BELIEF_VARIANTS

if TYPE_CHECKING:
    from psrverify.spec import Spec

__all__ = ["control_episodes", "run_check_transfer"]


def source_distances(setup: TransferSetup) -> tuple[tuple[str, float], ...]:
    """Each source's exact discounted L2 distance to the target (:mod:`psrverify.psr.l2distance`,
    λ = 1/2), on the sources as transfer sees them (relabelled by their mappings); () when a
    source's letters differ from the target's."""
    from psrverify.psr.l2distance import l2_distance

    target = setup.target.exact_psr
    out = []
    for source in setup.sources:
        psr = source.exact_psr
        if sorted(psr.actions) != sorted(target.actions) or sorted(psr.observations) != sorted(target.observations):
            return ()
        out.append((source.name, l2_distance(psr, target, lengths=0).value))
    return tuple(out)


def _closest_source(
    setup: TransferSetup, distances: tuple[tuple[str, float], ...], q: Mapping[str, CMACQ], episodes: int,
    rng: np.random.Generator,
) -> Return:
    """A distance-based source choice: Algorithm 3 with only the source closest to the target
    (the first of the closest on ties)."""
    closest = min(range(len(distances)), key=lambda i: (distances[i][1], i))
    only = replace(setup, sources=(setup.sources[closest],), mappings=setup.mappings[closest : closest + 1])
    return only.run_validating(q, episodes, rng).result


def control_episodes(check_episodes: int) -> int:
    """Episodes of each control in ``check``: a fifth of Algorithm 3's, at least 2."""
    return max(2, check_episodes // 5)


def run_check_transfer(
    spec: Spec | None,
    rng: np.random.Generator,
    *,
    setup: TransferSetup | None = None,
    q: Mapping[str, CMACQ] | None = None,
    progress: Progress | None = None,
    controls: bool = True,
    reduced: bool = False,
) -> CheckTransfer:
    """Target Q-learning, core-test projection and validating-test projection returns, and
    (with ``controls``) the two controls.

    ``q`` may hold already trained Q-functions by task name (missing ones are trained here,
    from ``rng``); ``progress(done, total)`` counts episodes; ``reduced`` marks the result
    indicative (``check --quick``).
    """
    if setup is None:
        if spec is None:
            raise InvalidArgument("run_check_transfer needs a spec or a setup")
        setup = prepare(spec)
    q = dict(q or {})
    missing = [t for t in setup.tasks if t.name not in q]
    for task in missing:
        q[task.name] = train_q(task.psr, task.pomdp, task.rewards, task.terminal, setup.planning, rng)
    cheap = setup.planning.episodes
    slow = setup.experiment.check_episodes
    extra = control_episodes(slow) if controls else 0
    total = 3 * cheap + slow + 2 * extra

    def tick(base: int) -> Progress | None:
        if progress is None:
            return None
        report = progress
        return lambda d, _t: report(base + d, total)

    target_q = setup.run(setup.target_controller(q), cheap, rng, tick(0))
    core = setup.run(setup.core_controller(q), cheap, rng, tick(cheap))
    rand = setup.run(RandomController(setup.target.pomdp.n_actions), cheap, rng, tick(2 * cheap))
    validating = setup.run_validating(q, slow, rng, progress=tick(3 * cheap))
    base = 3 * cheap + slow
    control_runs = _controls(setup, q, extra, rng, tick(base), tick(base + extra)) if controls else {}
    distances = source_distances(setup)
    if controls and len(distances) > 1:  # after the others, which it leaves unchanged
        control_runs["closest_source"] = _closest_source(setup, distances, q, extra, rng)
    return CheckTransfer(
        target_q_learning=target_q,
        core_test_projection=core,
        validating_test_projection=validating.result,
        random=rand,
        decision_ms=validating.decision_ms,
        fitness=setup.genetic.fitness,
        sources_chosen=dict(zip((s.name for s in setup.sources), validating.sources_chosen)),
        controls=control_runs,
        discriminability=discriminability(setup),
        indicative=reduced,
        mappings=tuple(zip((s.name for s in setup.sources), setup.mappings or (None,) * len(setup.sources))),
        coverage=coverage(setup) if all(t.maze is not None and t.pocman is not None for t in setup.tasks) else None,
        validating_choice=compare_choice(setup),
        source_distances=distances,
    )


def _controls(
    setup: TransferSetup,
    q: Mapping[str, CMACQ],
    episodes: int,
    rng: np.random.Generator,
    qmdp_progress: Progress | None,
    exhaustive_progress: Progress | None,
) -> dict[str, Return]:
    """Algorithm 3 with QMDP on the source, then with the exhaustive optimum offsets (module
    docstring), then (fitness variants with an exact optimum over the simplex) with the
    optimal source belief instead of a history offset (paper sec. 6)."""
    out = {
        "qmdp_source": setup.run_validating(q, episodes, rng, progress=qmdp_progress, source_policy="qmdp").result,
        "exhaustive_offsets": setup.run_validating(
            q, episodes, rng, progress=exhaustive_progress, exhaustive_length=setup.experiment.exhaustive_length
        ).result,
    }
    if setup.genetic.fitness in BELIEF_VARIANTS:  # cheap (no search): after the others, which it leaves unchanged
        out["belief_offsets"] = setup.run_validating(q, episodes, rng, offsets="belief").result
    return out
