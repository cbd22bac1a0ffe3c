"""The console: rich tables of every command's results, and the progress bars."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table

from psrverify.report.future_work import render_future_work
from psrverify.report.text import (
    CHOICE_HEADER,
    CONTROL_TITLES,
    MAPPING_HEADER,
    POLICIES,
    POLICY_TITLES,
    TRANSFER_TITLES,
    choice_rows,
    choice_summary,
    count_or_dash,
    coverage_lines,
    format_return_short,
    mapping_rows,
    mazes_side_by_side,
    planning_horizon_text,
    rate_text,
    representativeness,
)

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from psrverify.experiments.chosen_tests import ChoiceComparison
    from psrverify.experiments.designs import DesignSweep
    from psrverify.facts import FactResult
    from psrverify.planning.evaluation import Return
    from psrverify.pomdp import POMDP
    from psrverify.results import CheckRun, CheckTransfer, DistanceRun, EquivalenceRun, LearnRun, Prediction, Reproduction, TaskVerification

__all__ = [
    "ProgressCallback",
    "progress_bar",
    "render_models",
    "render_tasks",
    "render_checks",
    "render_prediction",
    "render_planning",
    "render_check_run",
    "render_transfer",
    "render_mappings",
    "render_reproduce",
    "render_equivalence",
    "render_distance",
    "render_learn",
    "render_standalone",
    "render_psr_prediction",
    "render_facts",
    "render_designs",
    "render_design_section",
]


#: ``progress(description, done, total)``: what the commands pass to the pipeline.
ProgressCallback = Callable[[str, int, int], None]


@contextmanager
def progress_bar(console: Console, *, enabled: bool = True) -> Iterator[ProgressCallback | None]:
    """A ``progress(description, done, total)`` callback drawing rich bars (on stderr)."""
    if not enabled:
        yield None
        return
    bars = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )
    tasks: dict[str, TaskID] = {}

    def update(description: str, done: int, total: int) -> None:
        if description not in tasks:
            tasks[description] = bars.add_task(description, total=total)
        bars.update(tasks[description], completed=done, total=total)

    with bars:
        yield update


def render_models(console: Console, models: Sequence[POMDP], roles: Sequence[str | None]) -> None:
    """Table of the tasks' POMDPs: sizes and start belief."""
    table = Table(title="Tasks")
    table.add_column("task", no_wrap=True)
    table.add_column("role", no_wrap=True)
    for column in ("states", "actions", "observations", "start belief"):
        table.add_column(column, overflow="fold")
    for model, role in zip(models, roles):
        support = [(model.states[i], p) for i, p in enumerate(model.start) if p]
        if len(support) == 1:
            start = f"{support[0][0]} (certain)"
        elif len(set(p for _, p in support)) == 1:
            start = f"uniform over {len(support)} of {model.n_states} states"
        else:
            start = ", ".join(f"{s}: {p}" for s, p in support[:4]) + (" ..." if len(support) > 4 else "")
        table.add_row(model.name, role or "-", str(model.n_states), str(model.n_actions), str(model.n_observations), start)
    console.print(table)


def render_tasks(console: Console, results: Sequence[TaskVerification]) -> None:
    """Table of discovered PSRs: exact, ADL and float ranks and the core tests."""
    table = Table(title="Linear PSRs")
    table.add_column("task", no_wrap=True)
    for column in ("role", "|S|", "|A|", "|O|", "rank", "ADL rank", "float rank", "core tests"):
        table.add_column(column, overflow="fold")
    for r in results:
        tests = ", ".join(r.core_tests)
        table.add_row(
            r.name,
            r.role or "-",
            str(r.pomdp.n_states),
            str(r.pomdp.n_actions),
            str(r.pomdp.n_observations),
            str(r.discovery.rank),
            _mark(str(r.adl_rank), r.adl_rank == r.discovery.rank),
            _mark(str(r.float_rank), r.float_rank == r.discovery.rank),
            tests if len(tests) <= 300 else tests[:300] + " ...",
        )
    console.print(table)


def _mark(text: str, ok: bool) -> str:
    return text if ok else f"[bold red]{text}[/]"


def render_checks(console: Console, results: Sequence[TaskVerification]) -> None:
    """Every check of every task with PASS/FAIL and its figures."""
    table = Table(title="Checks")
    table.add_column("task", no_wrap=True)
    table.add_column("check", overflow="fold")
    table.add_column("result", no_wrap=True)
    table.add_column("detail", overflow="fold")
    for r in results:
        for check in r.checks:
            verdict = "[green]PASS[/]" if check.passed else "[bold red]FAIL[/]"
            table.add_row(r.name, check.name, verdict, check.detail)
    console.print(table)


def _approx(value: Fraction) -> str:
    from psrverify.numeric import to_float

    return f"{to_float(value, what='a probability'):.6g}"


def render_prediction(console: Console, prediction: Prediction) -> None:
    """``predict``: one row per source of the answer (POMDP, PSR), exact."""
    table = Table(title=f"Prediction: P({prediction.test} | {prediction.history})")
    table.add_column("model", no_wrap=True)
    table.add_column("P(test | history)", overflow="fold")
    table.add_column("≈", no_wrap=True)
    table.add_row(f"POMDP {prediction.task}", str(prediction.pomdp), _approx(prediction.pomdp))
    table.add_row(f"PSR (rank {prediction.rank})", str(prediction.psr), _approx(prediction.psr))
    console.print(table)


def render_planning(console: Console, run: CheckRun) -> None:
    """Per task: return of random / CMAC Q-learning / QMDP / PBVI / MDP bound with 95% CIs."""
    for name, why in run.planning_skipped.items():
        console.print(f"planning skipped for {name}: {why}")
    if not run.planning:
        return
    table = Table(
        title="Planning: mean return ± 95% CI (random = floor, MDP with the state visible = ceiling)"
    )
    # Names never wrap; numbers wrap at their spaces ("-12.93 ±" / "5.38") on narrow terminals.
    table.add_column("task", no_wrap=True)
    for name in POLICIES:
        table.add_column(POLICY_TITLES[name], min_width=6)
    table.add_column("MDP exact", min_width=5)
    for name, plan in run.planning.items():
        table.add_row(name, *(format_return_short(plan.returns[p]) for p in POLICIES), f"{plan.mdp_expected:.2f}")
    table.caption = "episodes and Q-learning training seconds: " + "; ".join(
        f"{name} {plan.episodes}, {plan.training_seconds:.2f} s" for name, plan in run.planning.items()
    )
    discounted = [planning_horizon_text(name, plan) for name, plan in run.planning.items() if plan.discount is not None]
    if discounted:
        table.caption += "\n" + "; ".join(discounted)
    console.print(table)


def render_check_run(console: Console, run: CheckRun) -> None:
    """Everything ``check`` prints after the task table."""
    render_tasks(console, run.tasks)
    render_checks(console, run.tasks)
    if run.facts:
        render_facts(console, run.facts)
    render_planning(console, run)
    if run.transfer is not None:
        render_transfer(console, run.transfer)
    verdict = "[green]all checks passed[/]" if run.passed else "[bold red]a check failed[/]"
    console.print(f"{run.source}: {verdict}")


def render_transfer(console: Console, transfer: CheckTransfer) -> None:
    """Transfer returns in the target beside the target's own Q-learning."""
    table = Table(title=f"Transfer in the target (fitness: {transfer.fitness})")
    table.add_column("method", no_wrap=True)
    table.add_column("mean return ± 95% CI", overflow="fold")
    table.add_column("episodes", overflow="fold")
    for key, title in TRANSFER_TITLES.items():
        value: Return = getattr(transfer, key)
        table.add_row(title, format_return_short(value), str(value.episodes))
    for key, value in transfer.controls.items():
        table.add_row(f"  control: {CONTROL_TITLES.get(key, key)}", format_return_short(value), str(value.episodes))
    console.print(table)
    console.print(
        f"Algorithm 3: {transfer.decision_ms:.1f} ms per decision, amortised over the episodes run in "
        "lockstep (one decision alone: benchmarks/bench_transfer.py)"
        + ("; indicative: reduced run (--quick)" if transfer.indicative else "")
    )
    for warning in transfer.warnings:
        console.print(f"[yellow]warning[/]: {warning}")
    render_mappings(console, transfer)
    if transfer.validating_choice is not None:
        render_validating_choice(console, transfer.validating_choice)


def render_mappings(console: Console, transfer: CheckTransfer) -> None:
    """Each source's mapping into the target's letters, and the exact coverage."""
    if transfer.mappings:
        table = Table(title="Sources' mappings into the target's letters")
        for column in MAPPING_HEADER:
            table.add_column(column, overflow="fold")
        for row in mapping_rows(transfer.mappings):
            table.add_row(*row)
        console.print(table)
    if transfer.coverage is not None:
        for line in coverage_lines(transfer.coverage):
            console.print(f"coverage: {line}", markup=False)
    if transfer.source_distances:
        ranked = ", ".join(f"{name} {d:.4g}" for name, d in sorted(transfer.source_distances, key=lambda x: x[1]))
        console.print(f"sources by their exact L2 distance to the target (λ = 1/2, as mapped): {ranked}", markup=False)


def render_validating_choice(console: Console, comparison: ChoiceComparison) -> None:
    """The chosen validating tests beside the hand-coded ones and the oracle's (labelled)."""
    table = Table(title="Validating tests: chosen, hand-coded, oracle (exact)")
    for column in CHOICE_HEADER:
        table.add_column(column, overflow="fold")
    for row in choice_rows(comparison):
        table.add_row(*row)
    console.print(table)
    console.print(choice_summary(comparison))


def render_reproduce(console: Console, result: Reproduction, folder: Path) -> None:
    """The claims table and where the report went."""
    table = Table(title=f"{result.spec_name}: claims of the paper against this run")
    for column in ("claim", "paper", "measured", "holds", *(["over designs"] if result.designs else [])):
        table.add_column(column, overflow="fold")
    for c in result.claims:
        verdict = {True: "[green]yes[/]", False: "[bold red]no[/]", None: "-"}[c.holds]
        extra = [representativeness(result.designs, c.name, c.key, c.holds)] if result.designs else []
        table.add_row(c.name, c.paper_value, c.measured, verdict, *extra)
    console.print(table)
    if result.designs:
        render_design_section(console, result.designs)
    render_future_work(console, result.future_work)
    console.print(f"wrote {folder}/ (report.md, results.json, .dat tables, PNG, PDF and SVG figures)")


def _render_sides(console: Console, run: EquivalenceRun | DistanceRun) -> None:
    """The two models of ``equivalent`` or ``distance`` as a table."""
    table = Table(title="Models")
    for column in ("", "argument", "task", "kind", "states / core tests", "actions", "observations"):
        table.add_column(column, overflow="fold")
    for label, side in (("A", run.a), ("B", run.b)):
        model = side.model
        table.add_row(label, side.argument, side.task, side.kind, str(side.size), str(len(model.actions)), str(len(model.observations)))
    console.print(table)


def render_equivalence(console: Console, run: EquivalenceRun) -> None:
    """``equivalent A B``: the two models, then the verdict of the proof or the distinguishing pair."""
    from psrverify.numeric import short

    _render_sides(console, run)
    result = run.result
    if run.mapping is not None:
        _render_mapping(console, run)
        return
    assert result is not None, "without --map auto there is always a verdict"
    if result.equivalent:
        console.print(
            f"[green]equivalent[/]: A and B give every sequence of every length the same probability "
            f"(proof: forward space of dimension {result.dimension} over {result.letters} letters, "
            f"{result.rounds} rounds, certified exactly)"
        )
    else:
        found = result.counterexample
        assert found is not None, "a verdict of not equivalent always carries its counterexample"
        console.print(
            f"[bold red]not equivalent[/]: P({run.describe(found.test)} | {run.describe(found.history)}) "
            f"= {short(found.p_a)} in A but {short(found.p_b)} in B "
            f"(a shortest distinguishing sequence: {len(found.history) + len(found.test)} steps)"
        )


def render_distance(console: Console, run: DistanceRun) -> None:
    """``distance A B``: the two models, D and D^2, how it was computed, and each length's share."""
    from psrverify.numeric import short

    _render_sides(console, run)
    d = run.result
    if d.squared is not None:
        how = f"exact: D^2 = {short(d.squared)}" + (" (zero: the models give every sequence the same probability)" if d.zero else "")
    elif d.error_bound is not None:
        how = f"float64, |D^2 error| <= {d.error_bound:.2g} (proven: the series' tail and its rounding)"
    else:
        how = "float64 (no error bound is proven for a PSR side)"
    console.print(
        f"D(A, B) = [bold]{d.value:.6g}[/] at discount λ = {d.discount} (each step λ/|A|; {d.unknowns} unknowns); {how}"
    )
    shares = Table(title="Share of D^2 by sequence length")
    shares.add_column("length", justify="right")
    shares.add_column("share", justify="right")
    for k, share in enumerate(d.by_length):
        shares.add_row(str(k), f"{float(share):.4f}")
    shares.add_row(f">= {len(d.by_length)}", f"{float(d.tail):.4f}")
    console.print(shares)


def render_learn(console: Console, run: LearnRun) -> None:
    """``learn MODEL``: how the PSR was learned, then its verification against the model."""
    from psrverify.report.text import learned_word

    lr, check = run.learned, run.check
    table = Table(title=f"PSR learned from {lr.episodes:,} trajectories of {lr.length} steps ({run.side.task})")
    table.add_column("")
    table.add_column("", overflow="fold")
    sv = ", ".join(f"{x:.3g}" for x in lr.singular_values[: min(8, len(lr.singular_values))])
    for label, value in (
        ("method", f"{lr.method} (uniform policy, seed {run.seed})"),
        ("basis", f"{lr.basis}: {lr.histories} histories x {lr.tests} tests"),
        ("rank", f"{lr.rank} learned ({lr.rank_rule}), {check.true_rank} true"),
        ("singular values", f"{sv}{' ...' if len(lr.singular_values) > 8 else ''} (noise estimate {lr.noise:.3g})"),
    ):
        table.add_row(label, value)
    console.print(table)
    d = check.distance
    if d is None:
        console.print(f"distance to the model: [bold red]infinite[/] ({check.divergent})")
    else:
        how = "exact" if d.exact else ("float64, bound " + (f"{d.error_bound:.2g}" if d.error_bound is not None else "none"))
        console.print(f"distance to the model: D = [bold]{d.value:.4g}[/] at λ = {d.discount} ({how})")
    verdict = "[green]valid[/]" if check.valid else "[bold red]not a valid PSR[/]"
    first = "" if check.first_invalid is None else f": P({learned_word(lr, check.first_invalid)}) = out of [0, 1]"
    console.print(f"on every test up to {len(check.lengths)} steps: {verdict}{first}")
    rows = Table(title="Predictions of the tests from the start, learned against the model")
    for column in ("length", "tests", "max |error|", "at", "min P", "max P", "max |Σ_o P(tao) - P(t)|"):
        rows.add_column(column, justify="right" if column != "at" else "left", overflow="fold")
    for row in check.lengths:
        rows.add_row(str(row.length), f"{row.tests:,}", f"{row.max_error:.3g}", learned_word(lr, row.worst),
                     f"{row.min_prediction:.3g}", f"{row.max_prediction:.3g}", f"{row.normalisation_gap:.3g}")
    console.print(rows)


def render_standalone(console: Console, path: str, psr: Any, actions: Sequence[str], observations: Sequence[str], result: Any) -> None:
    """``check PSR.json``: the PSR alone on every test up to a length."""
    from psrverify.psr.equivalence import describe_steps

    kind = "exact" if result.exact else "float64"
    table = Table(title=f"{path}: {'an' if kind == 'exact' else 'a'} {kind} PSR of rank {psr.rank} checked on its own ({len(actions)} actions, {len(observations)} observations)")
    table.add_column("check")
    table.add_column("verdict")
    table.add_column("detail", overflow="fold")
    pairs = lambda letters: tuple(divmod(x, len(observations)) for x in letters)  # noqa: E731
    valid = "passed" if result.first_invalid is None else "[bold red]FAILED[/]"
    detail = f"{result.tests:,} tests up to {result.length} steps; predictions in [{result.min_prediction:.6g}, {result.max_prediction:.6g}]"
    if result.first_invalid is not None:
        detail += f"; the shortest out of [0, 1]: {describe_steps(pairs(result.first_invalid), actions, observations)}"
    table.add_row("every prediction in [0, 1]", valid, detail)
    balanced = "passed" if result.first_unbalanced is None else "[bold red]FAILED[/]"
    gap = "0 exactly" if result.exact and result.max_gap == 0 else f"largest gap {result.max_gap:.3g}"
    detail = f"sum_o P(t a o) = P(t) for every test t shorter than {result.length} and action a: {gap}"
    if result.first_unbalanced is not None:
        t, a = result.first_unbalanced
        detail += f"; first at t = {describe_steps(pairs(t), actions, observations)}, a = {actions[a]}"
    table.add_row("observations add up", balanced, detail)
    console.print(table)


def render_psr_prediction(console: Console, path: str, actions: Sequence[str], observations: Sequence[str],
                          history: Any, test: Any, value: Any) -> None:
    """``predict PSR.json``: the PSR's own prediction."""
    from psrverify.numeric import short
    from psrverify.psr.equivalence import describe_steps

    shown = short(value) if isinstance(value, Fraction) else f"{value:.12g}"
    console.print(f"P({describe_steps(test, actions, observations)} | {describe_steps(history, actions, observations)}) = "
                  f"[bold]{shown}[/] from the PSR {path} alone (no model to compare with)")


def _render_mapping(console: Console, run: EquivalenceRun) -> None:
    """``equivalent --map auto``: the mapping as a table and its proof, or why there is none."""
    from psrverify.numeric import short

    search, result = run.mapping, run.result
    assert search is not None
    searched = (
        f"searched: {search.action_candidates} of {search.action_bijections} action bijections keep the exact "
        f"invariants; {search.observation_candidates} observation bijections within the invariant classes "
        f"(of {search.observation_bijections} per action bijection); {search.consistent} candidate mappings "
        f"keep every length-2 probability, {search.decided} decided exactly; {search.symmetries} symmetries "
        f"of the square induce a candidate (tried first)"
    )
    if search.mapping is not None and result is not None:
        table = Table(title=f"Mapping A -> B ({search.mapping.label})")
        for column in ("kind", "A", "B"):
            table.add_column(column)
        for kind, pairs in (("action", search.mapping.actions), ("observation", search.mapping.observations)):
            for x, y in pairs:
                table.add_row(kind, x, y)
        console.print(table)
        console.print(
            f"[green]equivalent under the mapping[/]: A relabelled gives every sequence of every length the "
            f"probability B gives it (proof: forward space of dimension {result.dimension} over "
            f"{result.letters} letters, {result.rounds} rounds, certified exactly)"
        )
        console.print(searched)
        return
    console.print("[bold red]no mapping[/]: no bijection of actions and observations makes A equivalent to B")
    console.print(searched)
    found = None if result is None else result.counterexample
    if found is not None and search.tried is not None:
        console.print(
            f"first candidate decided ({search.tried.label}): P({run.describe(found.test)} | "
            f"{run.describe(found.history)}) = {short(found.p_a)} in A but {short(found.p_b)} in B under it"
        )


def render_facts(console: Console, results: Sequence[FactResult]) -> None:
    """The checked facts of a spec (:func:`psrverify.facts.check_facts`), one row each."""
    table = Table(title="Facts")
    for column in ("task", "fact", "holds", "detail"):
        table.add_column(column, overflow="fold")
    for r in results:
        table.add_row(r.task or "", r.fact, "[green]yes[/]" if r.holds else "[bold red]no[/]", r.detail)
    console.print(table)


def render_designs(console: Console, sweep: DesignSweep, *, mazes: int = 3) -> None:
    """The design space of ``designs``: per task the mazes placed and consistent and what
    eliminated them, per claim in how many designs it holds, and the first designs drawn as mazes."""
    box = f"{sweep.box[0]}x{sweep.box[1]}"
    tasks = Table(title=f"{sweep.spec}: every maze in a {box} box against each task's facts")
    for column in ("task", "enumerated", "consistent", "eliminated by (first failing fact: candidates)"):
        tasks.add_column(column, overflow="fold")
    for name, n in sweep.enumerated.items():
        eliminated = "; ".join(f"{fact}: {k}" for fact, k in sorted(sweep.eliminated_by.get(name, {}).items(), key=lambda x: -x[1]))
        tasks.add_row(name, str(n), str(sweep.consistent.get(name, 0)), eliminated)
    console.print(tasks)
    console.print(_design_claims_table(sweep))
    methods = _design_methods_table(sweep)
    if methods is not None:
        console.print(methods)
    if sweep.uncovered_designs is not None:
        with_any, of = sweep.uncovered_designs
        own = sweep.spec_design.uncovered if sweep.spec_design is not None else None
        console.print(
            f"coverage: {with_any} of {of} screened designs have a target state whose optimal actions no source "
            "offers (exact MDPs, letters by name)" + ("" if own is None else f"; the spec's design: {own} such states"),
            markup=False,
        )
    conf = sweep.confirmation
    if conf:
        console.print(
            f"confirmed: {conf['sample']} design(s) drawn at random ({conf['sampling']}) (seed {conf['seed']}); "
            f"{conf['offsets']} at population {conf['population']}, {conf['generations']} generations; "
            f"{conf['source_policy']}; {conf['trials']} trials x {conf['episodes']} episodes"
            + (" (indicative: fewer trials than the paper's)" if conf.get("indicative") else ""),
            markup=False,
        )
    confirmed = [d for d in sweep.designs if d.confirmed]
    for d in (confirmed or list(sweep.designs))[:mazes]:
        claims = d.confirmed or d.claims
        held = sum(1 for c in claims if c.holds)
        console.print(
            f"design {d.index}, probe {d.probe_state}: {held} of {len(claims)} "
            f"{'confirmed' if d.confirmed else 'screened'} claims hold"
            + ("" if d.uncovered is None else f"; {d.uncovered} uncovered target state(s)")
        )
        console.print("\n".join(mazes_side_by_side(dict(d.tasks))), markup=False, highlight=False)
    for line in sweep.not_done:
        console.print(f"not done: {line}", markup=False)


def _design_methods_table(sweep: DesignSweep) -> Table | None:
    """Per transfer method: how often it converges over the confirmed designs (None: none measured)."""
    rows = sweep.method_rows()
    if not rows:
        return None
    table = Table(title="Algorithm 3 and the paper's remedies over the confirmed designs (converges to target Q-learning)")
    for column in ("method", "tests / offsets / mapping", "converges in"):
        table.add_column(column, overflow="fold")
    for r in rows:
        table.add_row(str(r["method"]), f"{r['validating']} / {r['offsets']} / {r['mapping']}", count_or_dash(r["converged_in"], r["of"]))
    return table


def _design_claims_table(sweep: DesignSweep) -> Table:
    """Per claim of the design sweep: the spec's design, the screen's and the confirmation's counts."""
    screened = f" (screen: exhaustive optimum up to {sweep.exhaustive_length} steps, fitness {sweep.fitness or None})"
    claims = Table(title=f"claims over {sweep.total} designs" + (screened if sweep.screened else ""))
    for column in ("claim", "spec's design", "screen: holds in", "of", "share", "confirmed: holds in", "screen agrees"):
        claims.add_column(column, overflow="fold")
    for row in sweep.summary_rows():
        screened_row = row.get("screened", True)
        k, n = row["holds_in"], row["of"]
        share = rate_text(k, n) if screened_row and isinstance(k, int) and isinstance(n, int) and n else "-"
        claims.add_row(
            str(row["claim"]),
            {True: "holds", False: "fails", None: "-"}[row.get("spec_design")],  # type: ignore[index]
            str(k) if screened_row else "not screened (needs episodes)",
            str(n) if screened_row else "-",
            share,
            count_or_dash(row.get("confirmed_holds_in"), row.get("confirmed_of")),
            f"{row['agree']} of {row['compared']}" if row.get("compared") else "-",
        )
    return claims


def render_design_section(console: Console, section: Mapping[str, Any]) -> None:
    """The design-sensitivity section on the console: per claim, the screen and confirmation counts."""
    table = Table(title=f"each claim over {section['total_designs']} designs in a {section['box']} box ({section['source']})")
    for column in ("claim", "spec's design", "screen: holds in", "confirmed: holds in"):
        table.add_column(column, overflow="fold")
    for r in section["claims"]:
        table.add_row(
            r["claim"],
            {True: "holds", False: "fails", None: "-"}[r.get("spec_design")],
            count_or_dash(r["holds_in"], r["of"]) if r["screened"] else "not screened",
            count_or_dash(r["confirmed_holds_in"], r["confirmed_of"]),
        )
    console.print(table)
