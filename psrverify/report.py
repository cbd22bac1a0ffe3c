"""The only module that formats output: rich tables, JSON, Markdown, pgfplots ``.dat``, PNG.

Every file is written atomically (a temporary file in the same folder, then
``os.replace``), so an interrupted run leaves either the old file or the new
one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

__all__ = [
    "write_text_atomic",
    "write_bytes_atomic",
    "write_json_atomic",
    "progress_bar",
    "render_models",
    "render_tasks",
    "render_checks",
    "render_prediction",
    "task_json",
    "format_return",
]


# --------------------------------------------------------------------- files
def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        # mkstemp creates 0600; give the file the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _jsonable(value.item())
    return value


def write_json_atomic(path: str | os.PathLike[str], data: Mapping[str, Any]) -> None:
    write_text_atomic(path, json.dumps(_jsonable(data), indent=2) + "\n")


# ------------------------------------------------------------------ progress
@contextmanager
def progress_bar(console: Console, *, enabled: bool = True) -> Iterator[Any]:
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
    tasks: dict[str, int] = {}

    def update(description: str, done: int, total: int) -> None:
        if description not in tasks:
            tasks[description] = bars.add_task(description, total=total)
        bars.update(tasks[description], completed=done, total=total)

    with bars:
        yield update


# ------------------------------------------------------------------- tables
def render_models(console: Console, models: Sequence[Any], roles: Sequence[str | None]) -> None:
    """Table of the tasks' POMDPs: sizes and start belief."""
    table = Table(title="Tasks")
    for column in ("task", "role", "states", "actions", "observations", "start belief"):
        table.add_column(column)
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


def render_tasks(console: Console, results: Sequence[Any]) -> None:
    """Table of discovered PSRs: exact, ADL and float ranks and the core tests."""
    table = Table(title="Linear PSRs")
    for column in ("task", "role", "|S|", "|A|", "|O|", "rank", "ADL rank", "float rank", "core tests"):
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


def render_checks(console: Console, results: Sequence[Any]) -> None:
    """Every check of every task with PASS/FAIL and its figures."""
    table = Table(title="Checks")
    for column in ("task", "check", "result", "detail"):
        table.add_column(column, overflow="fold")
    for r in results:
        for check in r.checks:
            verdict = "[green]PASS[/]" if check.passed else "[bold red]FAIL[/]"
            table.add_row(r.name, check.name, verdict, check.detail)
    console.print(table)


def render_prediction(console: Console, rows: Sequence[tuple[str, str, str]]) -> None:
    """``predict``: one row per source of the answer (POMDP, PSR), exact."""
    table = Table(title="Prediction")
    for column in ("model", "P(test | history)", "≈"):
        table.add_column(column)
    for row in rows:
        table.add_row(*row)
    console.print(table)


# ---------------------------------------------------------------------- JSON
def format_return(value: Mapping[str, Any]) -> str:
    """``mean [lo, hi] (n=episodes)``, for Markdown and wide output."""
    lo, hi = value["ci95"]
    return f"{value['mean']:.2f} [{lo:.2f}, {hi:.2f}] (n={value['episodes']})"


def format_return_short(value: Mapping[str, Any]) -> str:
    """``mean ± half-width`` of the 95% CI, for console tables."""
    lo, hi = value["ci95"]
    return f"{value['mean']:.2f} ± {(hi - lo) / 2:.2f}"


def task_json(r: Any) -> dict[str, Any]:
    """One task's entry in the ``check --json`` contract (DESIGN.md)."""
    return {
        "name": r.name,
        "role": r.role,
        "states": r.pomdp.n_states,
        "actions": r.pomdp.n_actions,
        "observations": r.pomdp.n_observations,
        "rank": r.discovery.rank,
        "adl_rank": r.adl_rank,
        "float_rank": r.float_rank,
        "core_tests": list(r.core_tests),
        "core_histories": [r.pomdp.describe(h) for h in r.psr.core_histories],
        "longest_core_test": r.discovery.longest_core_test,
        "belief_dimension": r.discovery.belief_dimension,
        "test_dimension": r.discovery.test_dimension,
        "checks": [c.to_dict() for c in r.checks],
        "seconds": dict(r.seconds),
    }


POLICIES = ("random", "cmac_q", "qmdp", "pbvi", "mdp")
POLICY_TITLES = {
    "random": "random",
    "cmac_q": "CMAC-Q",
    "qmdp": "QMDP",
    "pbvi": "PBVI",
    "mdp": "MDP",
}


def render_planning(console: Console, run: Any) -> None:
    """Per task: return of random / CMAC Q-learning / QMDP / PBVI / MDP bound with 95% CIs."""
    if not run.planning:
        return
    table = Table(
        title="Planning: mean return ± 95% CI (random = floor, MDP with the state visible = ceiling)"
    )
    table.add_column("task")
    for name in POLICIES:
        table.add_column(POLICY_TITLES[name])
    table.add_column("MDP exact")
    table.add_column("episodes")
    table.add_column("train s")
    for name, plan in run.planning.items():
        table.add_row(
            name,
            *(format_return_short(plan.returns[p].to_dict()) for p in POLICIES),
            f"{plan.mdp_expected:.2f}",
            str(plan.episodes),
            f"{plan.training_seconds:.2f}",
        )
    console.print(table)


def planning_json(plan: Any) -> dict[str, Any]:
    out: dict[str, Any] = {name: plan.returns[name].to_dict() for name in POLICIES}
    out.update(
        mdp_expected=plan.mdp_expected,
        pbvi_bound=plan.pbvi_bound,
        training_seconds=plan.training_seconds,
        updates=plan.updates,
        max_steps=plan.max_steps,
    )
    return out


def render_check_run(console: Console, run: Any) -> None:
    """Everything ``check`` prints after the task table."""
    render_tasks(console, run.tasks)
    render_checks(console, run.tasks)
    render_planning(console, run)
    if run.transfer is not None:
        render_transfer(console, run.transfer)
    verdict = "[green]all checks passed[/]" if run.passed else "[bold red]a check failed[/]"
    console.print(f"{run.source}: {verdict}")


def check_json(run: Any) -> dict[str, Any]:
    """The ``check --json`` document (DESIGN.md's contract, plus figures)."""
    tasks = []
    for result in run.tasks:
        entry = task_json(result)
        if result.name in run.planning:
            entry["planning"] = planning_json(run.planning[result.name])
        tasks.append(entry)
    data: dict[str, Any] = {
        "source": run.source,
        "passed": run.passed,
        "seed": run.seed,
        "tasks": tasks,
    }
    if run.transfer is not None:
        data["transfer"] = transfer_json(run.transfer)
    return data


def write_check_folder(folder: Path, run: Any, data: Mapping[str, Any]) -> None:
    """``check --out DIR``: results.json and a Markdown summary, each written atomically."""
    write_json_atomic(folder / "results.json", data)
    write_text_atomic(folder / "report.md", check_markdown(run))


def _md_cell(value: object) -> str:
    return str(value).replace("|", "\\|")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(map(_md_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in rows]
    return "\n".join(lines)


def check_markdown(run: Any) -> str:
    parts = [f"# psrverify check: {run.source}", "", f"Seed {run.seed}. Verdict: {'PASS' if run.passed else 'FAIL'}.", ""]
    parts.append(
        _md_table(
            ["task", "role", "|S|", "|A|", "|O|", "rank", "ADL rank", "float rank", "core tests"],
            [
                [r.name, r.role or "-", r.pomdp.n_states, r.pomdp.n_actions, r.pomdp.n_observations,
                 r.discovery.rank, r.adl_rank, r.float_rank, ", ".join(r.core_tests)]
                for r in run.tasks
            ],
        )
    )
    parts += ["", "## Checks", ""]
    parts.append(
        _md_table(
            ["task", "check", "result", "detail"],
            [[r.name, c.name, "PASS" if c.passed else "FAIL", c.detail] for r in run.tasks for c in r.checks],
        )
    )
    if run.planning:
        parts += ["", "## Planning (mean return [95% CI])", ""]
        parts.append(
            _md_table(
                ["task", *(POLICY_TITLES[p] for p in POLICIES), "MDP exact"],
                [
                    [name, *(format_return(plan.returns[p].to_dict()) for p in POLICIES), f"{plan.mdp_expected:.2f}"]
                    for name, plan in run.planning.items()
                ],
            )
        )
    if run.transfer is not None:
        parts += ["", "## Transfer (mean return [95% CI])", ""]
        parts.append(_md_table(["method", "return"], [[k, format_return(v)] for k, v in transfer_json(run.transfer).items() if isinstance(v, Mapping) and "mean" in v]))
    return "\n".join(parts) + "\n"


TRANSFER_TITLES = {
    "target_q_learning": "target CMAC Q-learning",
    "core_test_projection": "core-test projection (Alg. 2)",
    "validating_test_projection": "validating-test projection (Alg. 3)",
    "random": "random",
}


def transfer_json(transfer: Any) -> dict[str, Any]:
    return transfer.to_dict()


def render_transfer(console: Console, transfer: Any) -> None:
    """Transfer returns in the target beside the target's own Q-learning."""
    data = transfer.to_dict()
    table = Table(title=f"Transfer in the target (fitness: {data['fitness']})")
    table.add_column("method")
    table.add_column("mean return ± 95% CI")
    table.add_column("episodes")
    for key, title in TRANSFER_TITLES.items():
        table.add_row(title, format_return_short(data[key]), str(data[key]["episodes"]))
    console.print(table)
    console.print(
        f"Algorithm 3: {data['decision_ms']:.1f} ms per decision, amortised over the episodes run in "
        "lockstep (one decision alone: benchmarks/bench_transfer.py)"
    )


# ------------------------------------------------------------------ reproduce
_COLUMN_NAMES = "ABCDEFGHIJ"


def _dat(header: Sequence[str], rows: Sequence[Sequence[float | int]]) -> str:
    lines = [" ".join(header)]
    lines += [" ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in row) for row in rows]
    return "\n".join(lines) + "\n"


def reproduce_dat_files(result: Any) -> dict[str, str]:
    """The pgfplots tables the paper's figures read: ``simi.dat`` (``S $A$ $B$``),
    ``popcons.dat`` (``I $A$``: return against generations) and ``itercons.dat``
    (``P $A$``: return against population)."""
    fig3 = result.similarity[0]
    columns = [f"${_COLUMN_NAMES[i]}$" for i in range(len(fig3.sources))]
    simi_rows = []
    for state in fig3.states:
        by_source = {m.source: m.similarity for m in state.matches}
        simi_rows.append([state.label, *(float(by_source[s]) for s in fig3.sources)])
    sweeps = result.sweeps
    return {
        "simi.dat": _dat(["S", *columns], simi_rows),
        "popcons.dat": _dat(["I", "$A$"], [[p.generations, float(p.result.mean)] for p in sweeps.generations]),
        "itercons.dat": _dat(["P", "$A$"], [[p.population, float(p.result.mean)] for p in sweeps.population]),
    }


def _png(figure: Any) -> bytes:
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    return buffer.getvalue()


def reproduce_figures(result: Any) -> dict[str, bytes]:
    """PNG versions of the paper's Figs. 3-5 (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures: dict[str, bytes] = {}
    fig3 = result.similarity[0]
    fig, ax = plt.subplots(figsize=(6, 4))
    labels = [s.label for s in fig3.states]
    for source in fig3.sources:
        values = [next(m.similarity for m in s.matches if m.source == source) for s in fig3.states]
        ax.plot(labels, values, marker="o", label=source)
    ax.set_xlabel("State")
    ax.set_ylabel(f"similarity Υ_i(b^T) ({fig3.fitness} fitness)")
    ax.set_title(f"{result.spec_name}: similarity of each source to each target state (Fig. 3)")
    ax.legend()
    figures["fig3_similarity.png"] = _png(fig)
    plt.close(fig)

    sweeps = result.sweeps
    for name, points, axis, title in (
        ("fig4_generations.png", sweeps.generations, "generations", f"population {sweeps.fixed_population} (Fig. 4)"),
        ("fig5_population.png", sweeps.population, "population", f"{sweeps.fixed_generations} generations (Fig. 5)"),
    ):
        fig, ax = plt.subplots(figsize=(6, 4))
        xs = [getattr(p, axis) for p in points]
        means = [p.result.mean for p in points]
        lo = [p.result.ci95[0] for p in points]
        hi = [p.result.ci95[1] for p in points]
        ax.plot(xs, means, marker="^", color="darkgreen", label="validating-test transfer")
        ax.fill_between(xs, lo, hi, color="darkgreen", alpha=0.2)
        for ref, style, label in (
            (sweeps.target_q_learning, "k-", "target CMAC Q-learning"),
            (sweeps.core_test_projection, "r--", "core-test projection"),
            (sweeps.pbvi, "b:", "PBVI"),
            (sweeps.random, "m-.", "random"),
        ):
            ax.axhline(ref.mean, linestyle=style[1:], color=style[0], label=f"{label} ({ref.mean:.2f})")
        ax.axhline(1.9, color="grey", linewidth=0.8, label="paper's Q-learning return (1.9)")
        ax.set_xlabel(f"No. of {axis}")
        ax.set_ylabel("cumulative reward")
        ax.set_title(f"{result.spec_name}: return of transfer, {title}")
        ax.legend(fontsize=7, loc="best")
        figures[name] = _png(fig)
        plt.close(fig)
    return figures


def _summary(value: Any) -> str:
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}]"


def _decision_rows(decision: Any) -> list[list[str]]:
    return [
        [
            decision.label,
            m.source,
            m.offset,
            f"{m.similarity:.4g}",
            f"{m.probability:.4g}",
            f"{m.dot:.4g}",
            f"{m.correlation:.3f}",
            f"{m.cosine:.3f}",
            m.action,
            f"{m.exhaustive_offset} ({m.exhaustive_similarity:.4g})",
            "*" if m.source == decision.chosen else "",
        ]
        for m in decision.matches
    ]


DECISION_HEADER = [
    "state", "source", "history offset", "similarity", "P(offset)", "dot", "correlation", "cosine",
    "action", "exhaustive optimum (similarity)", "chosen",
]


def reproduce_markdown(result: Any) -> str:
    """``report.md`` of ``reproduce``: the claims table first, then every figure's numbers."""
    sweeps = result.sweeps
    parts = [
        f"# psrverify reproduce: {result.spec_name}",
        "",
        f"Seed {result.seed}; {sweeps.trials} trials x {sweeps.episodes} episodes per setting; "
        f"{sweeps.workers} worker(s); {result.seconds:.0f} s. Fitness variant of the sweeps: "
        f"`{sweeps.fitness}`. Regenerate with `python -m psrverify reproduce specs/{result.spec_name}.yaml`.",
        "",
        "## Claims of the paper against this run",
        "",
        _md_table(
            ["claim", "paper", "measured", "holds", "note"],
            [
                [c.name, c.paper_value, c.measured, {True: "yes", False: "**no**", None: "-"}[c.holds], c.note]
                for c in result.claims
            ],
        ),
        "",
        "## Returns in the target (mean of trial means [95% CI across trials])",
        "",
        _md_table(
            ["method", "return"],
            [
                ["target CMAC Q-learning", _summary(sweeps.target_q_learning)],
                ["core-test projection (Alg. 2)", _summary(sweeps.core_test_projection)],
                *[
                    [f"validating-test projection (Alg. 3), {v} fitness, P={sweeps.fixed_population}, "
                     f"G={sweeps.fixed_generations}", _summary(s)]
                    for v, s in sweeps.variants
                ],
                ["PBVI", _summary(sweeps.pbvi)],
                ["random", _summary(sweeps.random)],
                ["MDP bound (exact expected return)", f"{sweeps.mdp_expected_return:.2f}"],
            ],
        ),
        "",
        f"Algorithm 3 decision time: {sweeps.decision_ms:.2f} ms per decision (amortised over episodes run in lockstep).",
        "",
        f"## Fig. 4: return against generations (population {sweeps.fixed_population})",
        "",
        _md_table(["generations", "return"], [[p.generations, _summary(p.result)] for p in sweeps.generations]),
        "",
        f"## Fig. 5: return against population ({sweeps.fixed_generations} generations)",
        "",
        _md_table(["population", "return"], [[p.population, _summary(p.result)] for p in sweeps.population]),
        "",
        "## Decisions at the start and at the probe state (the paper's red dot)",
    ]
    for variant, start, probe in result.by_variant:
        parts += ["", f"Fitness `{variant}`:", ""]
        rows = _decision_rows(start) + (_decision_rows(probe) if probe is not None else [])
        parts.append(_md_table(DECISION_HEADER, rows))
    for fig3 in result.similarity:
        parts += ["", f"## Fig. 3: similarity by target state (`{fig3.fitness}` fitness)", ""]
        parts.append(
            _md_table(
                ["state", "cell", *fig3.sources, "chosen", "action"],
                [
                    [s.label, s.state, *(f"{m.similarity:.4g}" for m in s.matches), s.chosen, s.action]
                    for s in fig3.states
                ],
            )
        )
    parts += ["", "## Validating tests: exact probability from each task's start", ""]
    parts.append(
        _md_table(
            ["test", "task", "probability", "≈"],
            [[p.test, p.task, str(p.probability), f"{p.value:.4g}"] for p in result.probabilities],
        )
    )
    return "\n".join(parts) + "\n"


def write_reproduce_folder(folder: Path, result: Any) -> list[Path]:
    """Write ``report.md``, ``results.json``, the ``.dat`` tables and the PNG figures.

    Everything is rendered in memory first, then each file is written atomically,
    so a failure leaves no half-written file.
    """
    texts = {"report.md": reproduce_markdown(result), **reproduce_dat_files(result)}
    results = json.dumps(_jsonable(result.to_dict()), indent=2) + "\n"
    pictures = reproduce_figures(result)
    written = []
    for name, text in {**texts, "results.json": results}.items():
        write_text_atomic(folder / name, text)
        written.append(folder / name)
    for name, data in pictures.items():
        write_bytes_atomic(folder / name, data)
        written.append(folder / name)
    return written


def render_reproduce(console: Console, result: Any, folder: Path) -> None:
    """The claims table and where the report went."""
    table = Table(title=f"{result.spec_name}: claims of the paper against this run")
    for column in ("claim", "paper", "measured", "holds"):
        table.add_column(column, overflow="fold")
    for c in result.claims:
        verdict = {True: "[green]yes[/]", False: "[bold red]no[/]", None: "-"}[c.holds]
        table.add_row(c.name, c.paper_value, c.measured, verdict)
    console.print(table)
    console.print(f"wrote {folder}/ (report.md, results.json, simi.dat, popcons.dat, itercons.dat, PNG figures)")


def render_facts(console: Console, results: Sequence[Any]) -> None:
    """The checked facts of a spec (:func:`psrverify.facts.check_facts`), one row each."""
    table = Table(title="Facts")
    for column in ("task", "fact", "holds", "detail"):
        table.add_column(column, overflow="fold")
    for r in results:
        table.add_row(r.task or "", r.fact, "[green]yes[/]" if r.holds else "[bold red]no[/]", r.detail)
    console.print(table)


def render_designs(console: Console, data: Mapping[str, Any], *, mazes: int = 3) -> None:
    """The design space of ``designs --json`` data (:meth:`DesignSweep.to_json`): per task the
    mazes placed and consistent and what eliminated them, per claim in how many designs it
    holds, and the first designs drawn as mazes."""
    tasks = Table(title=f"{data['spec']}: every maze in a {data['box']} box against each task's facts")
    for column in ("task", "enumerated", "consistent", "eliminated by (first failing fact: candidates)"):
        tasks.add_column(column, overflow="fold")
    for name, n in data["enumerated"].items():
        eliminated = "; ".join(f"{fact}: {k}" for fact, k in sorted(data["eliminated_by"].get(name, {}).items(), key=lambda x: -x[1]))
        tasks.add_row(name, str(n), str(data["consistent"].get(name, 0)), eliminated)
    console.print(tasks)
    screen = data.get("screen", {})
    claims = Table(
        title=f"claims over {data['total_designs']} designs"
        + (f" (screen: {screen.get('offsets')}, fitness {screen.get('fitness')})" if screen.get("screened") else "")
    )
    for column in ("claim", "holds in", "of", "share"):
        claims.add_column(column, overflow="fold")
    for row in data["summary"]:
        share = f"{100 * row['holds_in'] / row['of']:.1f} %" if row["of"] else "-"
        claims.add_row(row["claim"], str(row["holds_in"]), str(row["of"]), share)
    console.print(claims)
    for d in data["designs"][:mazes]:
        names = list(d["tasks"])
        height = max(len(rows) for rows in d["tasks"].values())
        width = {n: max(len(n), len(d["tasks"][n][0])) for n in names}
        lines = ["   ".join(n.ljust(width[n]) for n in names)]
        for i in range(height):
            lines.append("   ".join((d["tasks"][n][i] if i < len(d["tasks"][n]) else "").ljust(width[n]) for n in names))
        held = sum(1 for c in d["claims"] if c["holds"])
        console.print(f"probe {d['probe_state']}: {held} of {len(d['claims'])} claims hold")
        console.print("\n".join(lines), markup=False, highlight=False)
    for line in data.get("not_done", ()):
        console.print(f"not done: {line}", markup=False)
