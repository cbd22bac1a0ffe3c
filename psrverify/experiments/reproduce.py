"""``reproduce``: the paper's analyses and sweeps for a spec, as one value.

:func:`run_reproduce` trains every task once for the analyses (Fig. 3, the
decisions at the start and at the probe state, in every fitness variant), runs
the sweeps (Figs. 4-5, with references and controls) on the executor asked for,
computes the exact diagnostics and the claims table.  A run with fewer trials
than the paper's (:data:`~psrverify.experiments.setup.PAPER_TRIALS`), or marked
``reduced`` (``--quick``), gives indicative verdicts: ``Reproduction.indicative``
and every claim's ``indicative`` say so.

With ``keep_partial=True`` an interrupt (Ctrl-C, SIGTERM) or a failed sweep job
ends the run with what finished: the exact diagnostics (computed first, they take
milliseconds), the fitness variants whose analyses finished, the sweeps' finished
settings, and the claims those allow; ``Reproduction.stopped`` says what stopped
it and ``finished``/``missing`` name the parts.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.executor import Executor
from psrverify.experiments.claims import paper_claims
from psrverify.experiments.future_work import FutureWork, run_future_work
from psrverify.experiments.setup import PAPER_TRIALS, Progress, TransferSetup, prepare, train_all
from psrverify.experiments.similarity import (
    SimilarityByState,
    StateSimilarity,
    TaskDiscriminability,
    ValidatingProbability,
    corner,
    discriminability,
    similarity_at,
    similarity_by_state,
    validating_probabilities,
)
from psrverify.experiments.stopping import STOPS, Stopped, stop_workers
from psrverify.experiments.sweeps import Sweeps, run_sweeps, unstarted_sweeps
from psrverify.results import Reproduction
from psrverify.transfer.genetic import FITNESS_VARIANTS

if TYPE_CHECKING:
    from psrverify.planning.qlearning import CMACQ
    from psrverify.spec import Spec

__all__ = ["run_reproduce"]


def _variant_order(default: str) -> tuple[str, ...]:
    return (default, *(v for v in FITNESS_VARIANTS if v != default))


@dataclass
class _Finished:
    """What a run of :func:`run_reproduce` has finished so far (an early stop keeps it), and
    what it is doing (``during``)."""

    probabilities: tuple[ValidatingProbability, ...] = ()
    bounds: tuple[TaskDiscriminability, ...] = ()
    similarity: list[SimilarityByState] = field(default_factory=list)
    by_variant: list[tuple[str, StateSimilarity, StateSimilarity | None]] = field(default_factory=list)
    sweeps: Sweeps | None = None
    future_work: FutureWork | None = None
    during: str = "the exact diagnostics"


def run_reproduce(
    spec: Spec | None,
    seed: int | None = None,
    workers: int = 1,
    progress: Progress | None = None,
    *,
    setup: TransferSetup | None = None,
    scheduler: str | None = None,
    executor: Executor | None = None,
    reduced: bool = False,
    keep_partial: bool = False,
    future_work: bool = True,
) -> Reproduction:
    """The paper's analyses and sweeps for a spec (``seed`` default: ``experiment.seed``).

    The analyses (Fig. 3, the start and the probe state, in every fitness variant)
    use one Q-learning run of every task from the seed; the sweeps train their own,
    one per trial, on ``workers`` local processes or the Dask cluster at ``scheduler``
    (or ``executor``): the same result either way.  ``progress(done, total)`` counts
    the sweeps' jobs.  ``keep_partial``: an interrupt or a failed sweep job returns
    what finished (module docstring) instead of propagating, once the spec is prepared.
    ``future_work``: also the section "The paper's future work" (needs ``spec``;
    :mod:`~psrverify.experiments.future_work`)."""
    t0 = time.perf_counter()
    if setup is None:
        if spec is None:
            raise InvalidArgument("run_reproduce needs a spec or a setup")
        setup = prepare(spec)
    seed = setup.experiment.seed if seed is None else seed
    analysis_seq, sweep_seed, future_seq = np.random.SeedSequence(seed).spawn(3)
    train_seq, search_seq = analysis_seq.spawn(2)
    done = _Finished()
    stopped: Stopped | None = None
    try:
        # Exact and deterministic, milliseconds: first, so that an early stop still has them.
        done.probabilities = validating_probabilities(setup)
        done.bounds = discriminability(setup)
        done.during = "the analyses (Fig. 3 and the decisions)"
        _analyses(setup, train_all(setup, np.random.default_rng(train_seq)), search_seq, done)
        done.during = "the sweeps"
        done.sweeps = run_sweeps(
            setup,
            seed=int(sweep_seed.generate_state(1)[0]),
            workers=workers,
            scheduler=scheduler,
            executor=executor,
            progress=progress,
            keep_partial=keep_partial,
        )
        stopped = done.sweeps.stopped
        if future_work and spec is not None and stopped is None:
            done.during = "the future-work section"
            done.future_work = run_future_work(spec, setup, seed=future_seq, executor=executor)
    except STOPS as exc:
        if not keep_partial:
            raise
        stopped = Stopped.of(exc, during=done.during)
        stop_workers()
    return _reproduction(setup, seed, done, stopped, reduced=reduced, t0=t0)


def _analyses(setup: TransferSetup, q: Mapping[str, CMACQ], search_seq: np.random.SeedSequence, done: _Finished) -> None:
    """Fig. 3 and the decisions at the start and at the probe state, in every fitness variant
    (the spec's first), each appended to ``done`` once all three of its parts are done."""
    target = setup.target
    probe_index = target.pomdp.states.index(setup.probe_state) if setup.probe_state else None
    labels = target.pomdp.state_labels or tuple(str(i + 1) for i in range(target.pomdp.n_states))
    for variant, variant_seq in zip(_variant_order(setup.genetic.fitness), search_seq.spawn(len(FITNESS_VARIANTS))):
        params = replace(setup.genetic, fitness=variant)
        rng = np.random.default_rng(variant_seq)
        fig3 = similarity_by_state(setup, q, rng, params=params)
        at_start = similarity_at(setup, q, target.pomdp.start, rng, state="start", label="start", params=params)
        at_probe = None
        if probe_index is not None and setup.probe_state is not None:
            at_probe = similarity_at(
                setup,
                q,
                corner(target.pomdp, probe_index),
                rng,
                state=setup.probe_state,
                label=labels[probe_index],
                params=params,
            )
        done.similarity.append(fig3)
        done.by_variant.append((variant, at_start, at_probe))


def _reproduction(
    setup: TransferSetup, seed: int, done: _Finished, stopped: Stopped | None, *, reduced: bool, t0: float
) -> Reproduction:
    """The :class:`Reproduction` of what finished, with the claims it allows."""
    sweeps = done.sweeps if done.sweeps is not None else unstarted_sweeps(setup, stopped=stopped)
    indicative = reduced or setup.experiment.trials < PAPER_TRIALS
    by_variant = done.by_variant
    start, probe = (by_variant[0][1], by_variant[0][2]) if by_variant else (None, None)
    claims = paper_claims(
        setup,
        start=start,
        probe=probe,
        probabilities=done.probabilities,
        sweeps=sweeps,
        by_variant={v: (s, p) for v, s, p in by_variant} or None,
        discriminability=done.bounds,
        reduced=indicative,
    )
    return Reproduction(
        spec_name=setup.spec_name,
        seed=seed,
        similarity=tuple(done.similarity),
        start=start,
        probe=probe,
        by_variant=tuple(by_variant),
        probabilities=done.probabilities,
        sweeps=sweeps,
        claims=claims,
        seconds=time.perf_counter() - t0,
        discriminability=done.bounds,
        indicative=indicative,
        stopped=stopped,
        future_work=done.future_work,
        mappings=tuple(zip((s.name for s in setup.sources), setup.mappings or (None,) * len(setup.sources))),
    )
