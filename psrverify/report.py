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


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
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
    console.print(f"median decision latency of Algorithm 3: {data['decision_ms']:.1f} ms")
