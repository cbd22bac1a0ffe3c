"""The sweep in order (package docstring): enumerate, combine, screen, tally, confirm."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from psrverify.errors import InvalidArgument, SpecError, did_you_mean
from psrverify.executor import Executor, executor_for, run_jobs
from psrverify.experiments.confirm import ConfirmBase, ConfirmedDesign, confirm_jobs, run_confirm_job, sample_indices
from psrverify.experiments.designs.checkpoint import Checkpoint
from psrverify.experiments.designs.claims import (
    CLAIM_PROBE,
    CLAIM_START,
    Decisions,
    DesignClaim,
    claim_grid,
    decisions_for,
    measured,
    proxy_grid,
    side_of,
)
from psrverify.experiments.designs.combine import (
    Combined,
    combine,
    count_designs,
    enumerate_spaces,
    spec_facts,
    task_spaces,
)
from psrverify.experiments.designs.jobs import Progress, map_jobs
from psrverify.experiments.designs.records import Design, DesignSweep, MethodOutcome
from psrverify.experiments.designs.returns import CLAIM_RETURN, return_text
from psrverify.experiments.designs.screening import (
    SourceScreen,
    TargetView,
    screen_source,
    source_job,
    target_view,
    view_job,
)
from psrverify.experiments.designs.tally import Tally, tally_claims, uncovered_grid
from psrverify.experiments.methods import PAPER, TransferMethod
from psrverify.experiments.setup import PAPER_TRIALS, prepare, spec_with_chosen_tests
from psrverify.facts import FactSpec
from psrverify.pocman import PocmanParams
from psrverify.spec import Spec
from psrverify.validation import check_int, check_seed, is_integer

__all__ = ["MAX_BOX_CELLS", "DEFAULT_CONFIRM", "enumerate_designs", "screen_design"]

#: Largest bounding box (cells) enumerated.
MAX_BOX_CELLS = 25
#: The phases of the sweep, timed in ``seconds``.
_PHASES = ("enumerate", "combine", "screen", "claims", "confirm")

_NOT_CONFIRMED = (
    "claims are screened with exhaustive offsets and a perfect (QMDP) source policy on every design; "
    "confirmation with the genetic search and source Q-learning at the paper's settings was not run (--confirm 0)"
)
_RETURNS_NOT_SCREENED = (
    "the return claim (transfer converges to the Q-learning return) is screened by a proxy only: the screen's "
    "transfer on the target's cells (cells visible), judged optimal from the start or not; its agreement with the "
    "confirmed return is in the summary (agree of compared); core-test projection's return claim is measured on the "
    "confirmed sample only"
)
_ONE_START = "one start cell per maze (the maze syntax allows several)"

#: Designs confirmed by default (``designs --confirm``): about 75 CPU seconds each for SET-2 at the
#: paper's settings (10 trials) on one core.
DEFAULT_CONFIRM = 10


def _check_sweep_args(spec: Spec, box: object, workers: object, confirm: object, seed: object) -> int:
    """The arguments of :func:`enumerate_designs` that it checks itself; the seed to use."""
    if (
        not isinstance(box, tuple)
        or len(box) != 2
        or not all(is_integer(x) and x >= 1 for x in box)
    ):
        raise InvalidArgument(f"box must be (rows, cols) of positive integers, got {box!r}")
    if box[0] * box[1] > MAX_BOX_CELLS:
        raise InvalidArgument(f"box {box[0]}x{box[1]} has more than {MAX_BOX_CELLS} cells")
    check_int("workers", workers, min_value=1)
    if not is_integer(confirm) or confirm < 0:
        raise InvalidArgument(f"confirm must be an integer >= 0 (designs to confirm), got {confirm!r}")
    if seed is None:
        seed = getattr(getattr(spec, "experiment", None), "seed", 0)
    seed = check_seed("seed", seed)
    return seed


def enumerate_designs(
    spec: Spec,
    *,
    box: tuple[int, int] = (4, 4),
    facts: Iterable[FactSpec] | None = None,
    workers: int = 1,
    executor: Executor | None = None,
    progress: Progress | None = None,
    screen: bool = True,
    decisions: Decisions | None = None,
    max_listed: int = 100,
    confirm: int = 0,
    seed: int | None = None,
    confirm_progress: Progress | None = None,
    methods: Sequence[TransferMethod] = (PAPER,),
    mapping: str = "spec",
    checkpoint: Checkpoint | None = None,
) -> DesignSweep:
    """Every design of ``spec`` in a ``box`` that satisfies its facts, with screened claims
    (package docstring).  ``facts``: the facts to use (default: the spec's structured ones);
    ``decisions``: the paper's numbers to judge (default: those the spec's ``paper:`` block
    states, :func:`decisions_from_paper`; without them only the generic screens); ``max_listed``: designs
    listed one by one (the summary counts all).  ``confirm``: designs drawn uniformly (from
    ``seed``, default ``experiment.seed``) and confirmed with the real pipeline
    (:mod:`psrverify.experiments.confirm`), as jobs on the same executor, with every transfer
    method of ``methods`` (the paper's first; :mod:`psrverify.experiments.methods`) measured on
    the same training, each design's sources mapped by ``mapping`` first (``map_sources``'s
    mode).  ``checkpoint``: where the confirmed designs are kept as they finish, and read from
    when a run resumes (:mod:`~psrverify.experiments.designs.checkpoint`).  (Over 60 lines only by its argument table: the sweep's options, each a keyword.)"""
    seed = _check_sweep_args(spec, box, workers, confirm, seed)
    if getattr(spec, "validating_auto", None) is not None:  # every design screened with the tests chosen on the spec's own
        spec = spec_with_chosen_tests(spec)
    clock = [time.perf_counter()]
    spaces = task_spaces(spec, spec_facts(spec, facts), box)
    enum = enumerate_spaces(spaces, box, workers, executor, progress)
    clock.append(time.perf_counter())
    combined = combine(spaces, enum)
    total = count_designs(combined)
    clock.append(time.perf_counter())
    decisions = decisions_for(spec, len(combined.sources), decisions)
    views: list[TargetView] = []
    screens: dict[str, list[SourceScreen]] = {}
    if screen and total and combined.target_space is not None and combined.sources and spec.validating_tests:
        views, screens = screen_candidates(spec, combined, workers, executor, progress, enum.jobs)
    clock.append(time.perf_counter())
    sample_seq, jobs_seq = np.random.SeedSequence(seed).spawn(2)
    wanted = sample_indices(total, confirm, np.random.default_rng(sample_seq)) if screens else ()
    tally = tally_claims(combined, views, screens, decisions, max_listed, wanted)
    clock.append(time.perf_counter())
    resumed = sum(1 for n in wanted if checkpoint is not None and n in checkpoint.done)
    confirmed = _confirm_sample(
        spec, tally, wanted, jobs_seq, workers, executor, confirm_progress, methods, mapping, checkpoint
    )
    clock.append(time.perf_counter())
    return DesignSweep(
        spec=str(spec.name),
        box=box,
        enumerated=enum.enumerated,
        consistent={s.name: len(combined.found.get(s.name, [])) for s in spaces},
        eliminated_by={k: dict(sorted(v.items())) for k, v in enum.eliminated.items()},
        total=total,
        designs=_listed(tally, wanted, confirmed),
        summary=tuple((name, tally.holds[name], tally.judged[name]) for name in tally.order),
        candidates={k: tuple(v) for k, v in combined.found.items()},
        screened=bool(screens),
        exhaustive_length=spec.experiment.exhaustive_length if screens else 0,
        fitness=spec.genetic.fitness if screens else "",
        not_done=_not_done(bool(wanted), bool(screens)),
        seconds={name: clock[i + 1] - clock[i] for i, name in enumerate(_PHASES)},
        confirmation=_confirmation(spec, len(wanted), confirm, seed, resumed) if wanted else {},
        spec_design=_spec_design(spec, decisions) if screens else None,
        methods=tuple((m.name, m.validating, m.offsets, m.mapping) for m in methods) if wanted else (),
        uncovered_designs=(tally.uncovered["with"], tally.uncovered["of"]) if screens else None,
    )


def _confirm_sample(
    spec: Spec,
    tally: Tally,
    wanted: Sequence[int],
    seed: np.random.SeedSequence,
    workers: int,
    executor: Executor | None,
    progress: Progress | None,
    methods: Sequence[TransferMethod],
    mapping: str = "spec",
    checkpoint: Checkpoint | None = None,
) -> dict[int, tuple[tuple[DesignClaim, ...], tuple[MethodOutcome, ...]]]:
    """Step 5: the sampled designs ``wanted`` confirmed with the real pipeline (every method of
    ``methods`` on the same training), by number: the claims and each method's outcome.  Designs
    ``checkpoint`` already holds are read from it, each new one is kept in it as it finishes;
    every design keeps its place in the sample, so its seed (:func:`confirm_jobs`)."""
    if not wanted:
        return {}
    done = dict(checkpoint.done) if checkpoint is not None else {}
    if checkpoint is not None:
        checkpoint.check_sample(wanted, [m.name for m in methods])
    sampled = [tally.sampled[n] for n in wanted]
    base = ConfirmBase.from_spec(spec, prepare(spec), methods, mapping)
    jobs = confirm_jobs(
        [(d.tasks, d.probe_state) for d, _ in sampled],
        base.setup.experiment.trials,
        seed,
        optimal=[optimal for _, optimal in sampled],
        screened={"start": CLAIM_START, "probe": CLAIM_PROBE},
        methods=len(base.methods),
    )
    todo = [(n, job) for n, job in zip(wanted, jobs) if n not in done]

    def keep(index: int, result: ConfirmedDesign) -> None:
        n = todo[index][0]
        done[n] = (tuple(DesignClaim(*c) for c in result.claims), _outcomes(result, methods))
        if checkpoint is not None:
            checkpoint.record(n, *done[n])

    runner = executor if executor is not None else executor_for(workers)
    run_jobs(run_confirm_job, base, [job for _, job in todo], executor=runner, progress=progress, on_result=keep)
    return {n: done[n] for n in wanted}


def _outcomes(confirmed: ConfirmedDesign, methods: Sequence[TransferMethod]) -> tuple[MethodOutcome, ...]:
    """Each method's verdict and return on one confirmed design."""
    out = []
    for m in methods:
        summary = confirmed.methods[m.name]
        out.append(MethodOutcome(m.name, confirmed.converged.get(m.name), summary.mean, summary.ci95))
    return tuple(out)


def _listed(
    tally: Tally,
    wanted: Sequence[int],
    confirmed: Mapping[int, tuple[tuple[DesignClaim, ...], tuple[MethodOutcome, ...]]],
) -> tuple[Design, ...]:
    """The designs listed one by one and the sampled ones, in order, with their confirmations."""
    designs = {d.index: d for d in tally.listed}
    for n in wanted:
        designs.setdefault(n, tally.sampled[n][0])
    out = []
    for n in sorted(designs):
        claims, outcomes = confirmed.get(n, (None, None))
        out.append(replace(designs[n], confirmed=claims, methods=outcomes))
    return tuple(out)


def _confirmation(spec: Spec, sample: int, requested: int, seed: int, resumed: int) -> dict[str, object]:
    """How the sample was confirmed (``resumed``: designs read from a checkpoint)."""
    exp, gen = spec.experiment, spec.genetic
    return {
        "sample": sample,
        "requested": requested,
        "seed": seed,
        "sampling": "uniform over all designs, without replacement",
        "trials": exp.trials,
        "episodes": exp.episodes,
        "reference_episodes": exp.reference_episodes,
        "population": gen.population,
        "generations": gen.generations,
        "fitness": gen.fitness,
        "source_policy": "each source's CMAC Q-learning",
        "offsets": "the genetic search",
        "indicative": exp.trials < PAPER_TRIALS,
        "resumed": resumed,
    }


def _not_done(confirmed: bool, screened: bool) -> tuple[str, ...]:
    not_done = [_RETURNS_NOT_SCREENED, _ONE_START]
    if not confirmed:
        not_done.insert(0, _NOT_CONFIRMED if screened else "no claims screened, none confirmed")
    return tuple(not_done)


def screen_candidates(
    spec: Spec, combined: Combined, workers: int, executor: Executor | None, progress: Progress | None, done: int
) -> tuple[list[TargetView], dict[str, list[SourceScreen]]]:
    """Every target candidate's view and every source candidate's screen against all of them."""
    tests = tuple(spec.validating_tests)
    views = map_jobs(
        view_job,
        [(tc.rows, tc.probes, combined.target_space.params, tests, spec.planning.episode_steps) for tc in combined.targets],  # type: ignore[union-attr]
        workers=workers, executor=executor,
    )
    chis = np.array([chi for v in views for chi in v.chi], dtype=np.float64)
    source_jobs = [
        (cand.rows, chis, s.params, tests, spec.genetic, spec.experiment.exhaustive_length)
        for s in combined.sources
        for cand in combined.found[s.name]
    ]
    results = map_jobs(
        source_job, source_jobs, workers=workers, executor=executor, progress=progress,
        done=done, total=done + len(source_jobs),
    )
    screens: dict[str, list[SourceScreen]] = {}
    i = 0
    for s in combined.sources:
        screens[s.name] = results[i : i + len(combined.found[s.name])]
        i += len(combined.found[s.name])
    return views, screens


def _spec_design(spec: Spec, decisions: Decisions | None) -> Design | None:
    """The spec's own design, screened, when every task is a maze (the claims table's reference)."""
    try:
        return screen_design(spec, decisions=decisions)
    except SpecError:
        return None


def screen_design(
    spec: Spec,
    mazes: Mapping[str, Sequence[str]] | None = None,
    *,
    probe_state: str | None = None,
    decisions: Decisions | None = None,
) -> Design:
    """The screened claims of one design: the spec's own mazes, or ``mazes`` (task name -> rows)
    in their place; ``probe_state`` default: the spec's (what the claims table needs to say
    how representative the spec's design is)."""
    sources = [t for t in spec.tasks if t.role == "source"]
    target = spec.target
    if target is None or not sources:
        raise SpecError(f"spec {spec.name!r} needs a target and at least one source to screen a design")
    chosen: dict[str, tuple[str, ...]] = {}
    params: dict[str, PocmanParams] = {}
    for t in (*sources, target):
        if t.pocman is None or t.maze is None:
            raise SpecError(f"designs: task {t.name!r} is not a maze task (maze:)")
        chosen[t.name], params[t.name] = tuple(t.maze.rows), t.pocman
    for name, rows in (mazes or {}).items():
        if name not in chosen:
            raise InvalidArgument(f"no task {name!r} to replace" + did_you_mean(name, chosen))
        chosen[name] = tuple(rows)
    probe = probe_state if probe_state is not None else spec.probe_state
    tests = tuple(spec.validating_tests)
    view = target_view(chosen[target.name], (probe,) if probe else (), params[target.name], tests, spec.planning.episode_steps)
    chis = np.array(view.chi, dtype=np.float64)
    length = spec.experiment.exhaustive_length
    screens = [screen_source(chosen[s.name], chis, params[s.name], tests, spec.genetic, length) for s in sources]
    decisions = decisions_for(spec, len(sources), decisions)
    k = 1 if probe else None
    start = [side_of([sc], 0) for sc in screens]
    at_probe = [side_of([sc], 1) for sc in screens] if k else None
    grid = claim_grid(view, start, at_probe, k, decisions)
    text = measured([s.name for s in sources], view, start, at_probe, k)
    proxy = proxy_grid(view, [[sc] for sc in screens], 0)
    if proxy is not None and view.cells is not None:
        grid[CLAIM_RETURN] = proxy[0]
        text[CLAIM_RETURN] = return_text(view.cells, bool(proxy[0].item()), float(proxy[1].item()), len(view.cells.cells))
    index = (0,) * len(sources)
    claims = tuple(DesignClaim(name, bool(values[index]), text[name]) for name, values in grid.items())
    uncovered = int(uncovered_grid(view, [[sc] for sc in screens])[index])
    return Design(
        tasks=tuple((name, rows) for name, rows in chosen.items()), probe_state=probe, claims=claims, uncovered=uncovered
    )
