"""The only module that formats output: rich tables, JSON, Markdown, pgfplots ``.dat``, PNG.

Every file is written atomically (a temporary file in the same folder, then
``os.replace``), so an interrupted run leaves either the old file or the new
one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
from dataclasses import dataclass
from fractions import Fraction
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from rich.console import Console
from rich.progress import BarColumn, TaskID, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from psrverify.io import make_folder, write_atomic
from psrverify.numeric import short

if TYPE_CHECKING:  # types only: report sits beside cli and must not import the layers at run time
    from matplotlib.figure import Figure

    from psrverify.experiments import (
        CheckTransfer,
        Reproduction,
        SimilarityByState,
        StateSimilarity,
        SweepPoint,
        TrialSummary,
    )
    from psrverify.facts import FactResult
    from psrverify.pipeline import CheckRun, EquivalenceRun, PlanningResult, TaskVerification
    from psrverify.planning.evaluation import Return
    from psrverify.pomdp import POMDP

#: ``progress(description, done, total)``: what the commands pass to the pipeline.
ProgressCallback = Callable[[str, int, int], None]

__all__ = [
    "render_equivalence",
    "equivalence_json",
    "write_text_atomic",
    "write_bytes_atomic",
    "write_json_atomic",
    "json_text",
    "progress_bar",
    "ProgressCallback",
    "render_models",
    "render_tasks",
    "render_checks",
    "render_planning",
    "render_transfer",
    "render_check_run",
    "Prediction",
    "render_prediction",
    "prediction_json",
    "Summary",
    "format_return",
    "format_return_short",
    "task_json",
    "planning_json",
    "transfer_json",
    "check_json",
    "check_markdown",
    "write_check_folder",
    "provenance",
    "psrverify_version",
    "reproduce_dat_files",
    "reproduce_figures",
    "reproduce_markdown",
    "write_reproduce_folder",
    "REPRODUCE_FILES",
    "render_reproduce",
    "render_designs",
    "representativeness",
    "design_markdown",
    "render_design_section",
]


# --------------------------------------------------------------------- files
# Kept for the other modules until the merge; every write goes through psrverify.io.
def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, *, flag: str | None = None) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`psrverify.io.write_atomic`)."""
    write_atomic(path, data, flag=flag)


def write_text_atomic(path: str | os.PathLike[str], text: str, *, flag: str | None = None) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`psrverify.io.write_atomic`)."""
    write_atomic(path, text, flag=flag)


def _jsonable(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _jsonable(value.item())
    return value


def json_text(data: Mapping[str, object]) -> str:
    """The JSON text psrverify writes: indented, non-finite floats as strings, numpy scalars as numbers."""
    return json.dumps(_jsonable(data), indent=2) + "\n"


def write_json_atomic(path: str | os.PathLike[str], data: Mapping[str, object], *, flag: str | None = None) -> None:
    """Write ``data`` as JSON to ``path`` atomically (``-`` is standard output)."""
    write_atomic(path, json_text(data), flag=flag)


# ------------------------------------------------------------------ progress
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


# ------------------------------------------------------------------- tables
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


@dataclass(frozen=True)
class Prediction:
    """The answer of ``predict``: P(test | history) from the POMDP and from its PSR, exactly."""

    model: str
    task: str
    history: str
    test: str
    pomdp: Fraction
    psr: Fraction
    rank: int

    @property
    def equal(self) -> bool:
        return self.pomdp == self.psr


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


def prediction_json(prediction: Prediction) -> dict[str, object]:
    """``predict --json``: exact values as ``"p/q"`` strings beside their floats."""
    from psrverify.numeric import to_float

    return {
        "model": prediction.model,
        "task": prediction.task,
        "history": prediction.history,
        "test": prediction.test,
        "pomdp": {"exact": str(prediction.pomdp), "float": to_float(prediction.pomdp, what="a probability")},
        "psr": {"exact": str(prediction.psr), "float": to_float(prediction.psr, what="a probability"), "rank": prediction.rank},
        "equal": prediction.equal,
    }


# ---------------------------------------------------------------------- JSON
class Summary(Protocol):
    """A mean return with its 95 % interval (``Return``, ``TrialSummary``)."""

    @property
    def mean(self) -> float: ...

    @property
    def ci95(self) -> tuple[float, float]: ...

    @property
    def episodes(self) -> int: ...


def format_return(value: Summary) -> str:
    """``mean [lo, hi] (n=episodes)``, for Markdown and wide output."""
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}] (n={value.episodes})"


def format_return_short(value: Summary) -> str:
    """``mean ± half-width`` of the 95% CI, for console tables."""
    lo, hi = value.ci95
    return f"{value.mean:.2f} ± {(hi - lo) / 2:.2f}"


def task_json(r: TaskVerification) -> dict[str, object]:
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


def render_planning(console: Console, run: CheckRun) -> None:
    """Per task: return of random / CMAC Q-learning / QMDP / PBVI / MDP bound with 95% CIs."""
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
    console.print(table)


def planning_json(plan: PlanningResult) -> dict[str, object]:
    out: dict[str, object] = {name: plan.returns[name].to_dict() for name in POLICIES}
    out.update(
        mdp_expected=plan.mdp_expected,
        pbvi_bound=plan.pbvi_bound,
        training_seconds=plan.training_seconds,
        updates=plan.updates,
        max_steps=plan.max_steps,
    )
    return out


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


#: The distributions whose versions a report records.
DEPENDENCIES = ("numpy", "scipy", "python-flint", "rich", "PyYAML", "matplotlib", "sympy", "dask", "distributed")


def _distribution_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def psrverify_version() -> str:
    """The installed distribution's version, else the source tree's ``psrverify.__version__``."""
    from psrverify import __version__

    return _distribution_version("psrverify") or __version__


def provenance(
    *, command: str | None = None, reduced: bool = False, partial: bool = False, stopped: str | None = None
) -> dict[str, object]:
    """What a report needs to be regenerated and trusted: versions, command line, run size,
    and for a partial run (``partial``) what stopped it (``stopped``, one line)."""
    info: dict[str, object] = {
        "psrverify": psrverify_version(),
        "python": platform.python_version(),
        "dependencies": {name: _distribution_version(name) for name in DEPENDENCIES if _distribution_version(name)},
        "command": command if command is not None else _fallback_command(),
        "reduced": reduced,
        "partial": partial,
    }
    if partial:
        info["stopped"] = stopped
    return info


def _fallback_command() -> str:
    import shlex

    return shlex.join(["python", "-m", "psrverify", *sys.argv[1:]])


def _provenance_markdown(info: Mapping[str, object]) -> list[str]:
    deps = info["dependencies"]
    assert isinstance(deps, Mapping)
    lines = [
        f"psrverify {info['psrverify']}, Python {info['python']}; "
        + ", ".join(f"{k} {v}" for k, v in deps.items())
        + ".",
        "",
        f"Regenerate with `{info['command']}` (from the folder it was run in).",
    ]
    if info["reduced"]:
        lines += ["", "**Reduced run** (`--quick`): fewer trials and episodes; verdicts are indicative only."]
    if info["partial"]:
        stopped = info.get("stopped")
        why = f" ({stopped})" if stopped else ""
        lines += ["", f"**Partial results**: the run was interrupted or a sweep failed{why}; only finished parts are here."]
    return lines


def _partial_markdown(result: Reproduction) -> list[str]:
    """What a stopped run finished and what it did not (nothing for a complete run)."""
    stopped = result.stopped
    if stopped is None:
        return []
    lines = [
        "",
        "## Partial run",
        "",
        f"Stopped during {stopped.during}: {stopped.message}."
        + (" The worker's traceback is in `results.json` (`stopped.traceback`)." if stopped.traceback else ""),
        "Each table and figure below covers only what finished; a sweep setting counts once every trial of it "
        "finished, and a figure or `.dat` table is written only when its whole sweep (and, for a figure, "
        "the references) finished.",
        "",
        "Finished:",
        "",
        *([f"- {name}" for name in result.finished] or ["- nothing"]),
        "",
        "Not finished:",
        "",
        *[f"- {name}" for name in result.missing],
    ]
    return lines


def check_json(run: CheckRun, *, command: str | None = None, reduced: bool = False) -> dict[str, object]:
    """The ``check --json`` document (DESIGN.md's contract, plus figures and ``provenance``)."""
    tasks = []
    for result in run.tasks:
        entry = task_json(result)
        entry["facts"] = [f.to_dict() for f in run.facts if f.task == result.name]
        if result.name in run.planning:
            entry["planning"] = planning_json(run.planning[result.name])
        tasks.append(entry)
    data: dict[str, object] = {
        "source": run.source,
        "passed": run.passed,
        "seed": run.seed,
        "tasks": tasks,
        "facts": [f.to_dict() for f in run.facts],
    }
    if run.transfer is not None:
        data["transfer"] = transfer_json(run.transfer)
    data["provenance"] = provenance(command=command, reduced=reduced)
    return data


def write_check_folder(
    folder: Path, run: CheckRun, data: Mapping[str, object], *, command: str | None = None, reduced: bool = False
) -> None:
    """``check --out DIR``: results.json and a Markdown summary, each written atomically.

    ``DIR`` is created if missing; its parent must exist.
    """
    make_folder(folder, flag="--out")
    write_json_atomic(folder / "results.json", data)
    write_text_atomic(folder / "report.md", check_markdown(run, provenance(command=command, reduced=reduced)))


def _md_cell(value: object) -> str:
    return str(value).replace("|", "\\|")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(map(_md_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in rows]
    return "\n".join(lines)


def check_markdown(run: CheckRun, info: Mapping[str, object] | None = None) -> str:
    """``report.md`` of ``check --out``."""
    parts = [f"# psrverify check: {run.source}", "", f"Seed {run.seed}. Verdict: {'PASS' if run.passed else 'FAIL'}.", ""]
    parts += [*_provenance_markdown(info or provenance()), ""]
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
                    [name, *(format_return(plan.returns[p]) for p in POLICIES), f"{plan.mdp_expected:.2f}"]
                    for name, plan in run.planning.items()
                ],
            )
        )
    if run.transfer is not None:
        parts += ["", "## Transfer (mean return [95% CI])", ""]
        parts.append(
            _md_table(["method", "return"], [[key, format_return(getattr(run.transfer, key))] for key in TRANSFER_TITLES])
        )
    return "\n".join(parts) + "\n"


TRANSFER_TITLES = {
    "target_q_learning": "target CMAC Q-learning",
    "core_test_projection": "core-test projection (Alg. 2)",
    "validating_test_projection": "validating-test projection (Alg. 3)",
    "random": "random",
}


def transfer_json(transfer: CheckTransfer) -> dict[str, object]:
    return transfer.to_dict()


#: The controls of ``check``'s transfer run: Algorithm 3 with one part replaced.
CONTROL_TITLES = {
    "qmdp_source": "Alg. 3, QMDP on the source instead of its Q-learning",
    "exhaustive_offsets": "Alg. 3, exhaustive optimum offsets instead of the GA",
}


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


# ------------------------------------------------------------------ reproduce
_COLUMN_NAMES = "ABCDEFGHIJ"


def _dat(header: Sequence[str], rows: Sequence[Sequence[float | int | str]]) -> str:
    lines = [" ".join(header)]
    lines += [" ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in row) for row in rows]
    return "\n".join(lines) + "\n"


def _similarity_of(state: StateSimilarity, source: str) -> float:
    return float(next(m.similarity for m in state.matches if m.source == source))


def _simi_dat(fig3: SimilarityByState) -> str:
    columns = [f"${_COLUMN_NAMES[i]}$" for i in range(len(fig3.sources))]
    rows: list[list[float | int | str]] = [
        [state.label, *(_similarity_of(state, s) for s in fig3.sources)] for state in fig3.states
    ]
    return _dat(["S", *columns], rows)


def _sweep_dat(axis: str, points: Sequence[SweepPoint], attribute: str) -> str:
    rows = [[getattr(p, attribute), float(p.result.mean), float(p.result.ci95[0]), float(p.result.ci95[1])] for p in points]
    return _dat([axis, "$A$", "A_lo", "A_hi"], rows)


def reproduce_dat_files(result: Reproduction) -> dict[str, str]:
    """The pgfplots tables the paper's figures read.

    ``simi.dat`` (``S $A$ $B$``: Fig. 3 in the spec's fitness variant) and one
    ``simi_<variant>.dat`` per fitness variant; ``popcons.dat`` (``I $A$ A_lo A_hi``:
    return against generations with its 95 % CI) and ``itercons.dat`` (``P $A$ A_lo A_hi``:
    return against population).
    """
    files: dict[str, str] = {}
    if result.similarity:
        files["simi.dat"] = _simi_dat(result.similarity[0])
        for fig3 in result.similarity:
            files[f"simi_{fig3.fitness}.dat"] = _simi_dat(fig3)
    sweeps = result.sweeps
    if sweeps is not None and sweeps.generations_complete:  # a sweep's table is whole or absent
        files["popcons.dat"] = _sweep_dat("I", sweeps.generations, "generations")
    if sweeps is not None and sweeps.population_complete:
        files["itercons.dat"] = _sweep_dat("P", sweeps.population, "population")
    return files


def _save(figure: Figure, stem: str, out: dict[str, bytes]) -> None:
    """PNG for viewing, SVG (vector, deterministic ids) for papers."""
    import io as _io

    for fmt in ("png", "svg"):
        buffer = _io.BytesIO()
        figure.savefig(buffer, format=fmt, dpi=110, bbox_inches="tight", metadata={"Date": None} if fmt == "svg" else None)
        out[f"{stem}.{fmt}"] = buffer.getvalue()


def _log_scale_wanted(values: Sequence[float]) -> bool:
    """True when the positive values span two orders of magnitude or more."""
    positive = [v for v in values if v > 0]
    return len(positive) >= 2 and max(positive) / min(positive) >= 100


def _fig3(result: Reproduction, fig3: SimilarityByState, out: dict[str, bytes]) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    positions = list(range(len(fig3.states)))
    every: list[float] = []
    for source in fig3.sources:
        values = [_similarity_of(s, source) for s in fig3.states]
        every += values
        ax.plot(positions, values, marker="o", label=source)
    ax.set_xticks(positions, [f"{s.label}\n{s.state}" for s in fig3.states], fontsize=7)
    if _log_scale_wanted(every):
        positive = min(v for v in every if v > 0)
        if min(every) > 0:
            ax.set_yscale("log")
        else:
            ax.set_yscale("symlog", linthresh=positive)
    ax.set_xlabel("target state (number and cell)")
    ax.set_ylabel(f"similarity Υ_i(b^T) ({fig3.fitness} fitness)")
    ax.set_title(f"{result.spec_name}: similarity of each source to each target state (Fig. 3)", fontsize=9)
    ax.legend()
    _save(fig, "fig3_similarity", out)
    plt.close(fig)


REFERENCES = (
    ("target_q_learning", "black", "-", "target CMAC Q-learning"),
    ("core_test_projection", "red", "--", "core-test projection"),
    ("pbvi", "blue", ":", "PBVI"),
    ("random", "magenta", "-.", "random"),
)


def _sweep_figure(
    result: Reproduction, points: Sequence[SweepPoint], axis: str, title: str, stem: str, out: dict[str, bytes]
) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    sweeps = result.sweeps
    fig, ax = plt.subplots(figsize=(6.5, 4))
    xs = [getattr(p, axis) for p in points]
    ax.plot(xs, [p.result.mean for p in points], marker="^", color="darkgreen", label="validating-test transfer")
    ax.fill_between(
        xs, [p.result.ci95[0] for p in points], [p.result.ci95[1] for p in points],
        color="darkgreen", alpha=0.2, label="validating-test transfer, 95% CI",
    )
    for key, color, style, label in REFERENCES:
        ref: TrialSummary = getattr(sweeps, key)
        lo, hi = ref.ci95
        ax.axhline(ref.mean, linestyle=style, color=color, label=f"{label} {ref.mean:.2f} [{lo:.2f}, {hi:.2f}]")
        if hi > lo:
            ax.axhspan(lo, hi, color=color, alpha=0.07, linewidth=0)
    ax.axhline(1.9, color="grey", linewidth=0.8, label="paper's Q-learning return (1.9)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(f"No. of {axis}")
    ax.set_ylabel("cumulative reward (shaded: 95% CI across trials)")
    ax.set_title(f"{result.spec_name}: return of transfer, {title}", fontsize=9)
    ax.legend(fontsize=6, loc="best")
    _save(fig, stem, out)
    plt.close(fig)


def reproduce_figures(result: Reproduction) -> dict[str, bytes]:
    """Figs. 3-5 as PNG and SVG (matplotlib, Agg backend); a figure whose sweep or references
    did not all finish is skipped (a figure is whole or absent)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.hashsalt"] = "psrverify"  # same ids in every run

    figures: dict[str, bytes] = {}
    if result.similarity:
        _fig3(result, result.similarity[0], figures)
    sweeps = result.sweeps
    if sweeps is not None and sweeps.generations_complete and sweeps.references_complete:
        _sweep_figure(result, sweeps.generations, "generations", f"population {sweeps.fixed_population} (Fig. 4)",
                      "fig4_generations", figures)
    if sweeps is not None and sweeps.population_complete and sweeps.references_complete:
        _sweep_figure(result, sweeps.population, "population", f"{sweeps.fixed_generations} generations (Fig. 5)",
                      "fig5_population", figures)
    return figures


def _summary(value: TrialSummary | None) -> str:
    if value is None:
        return "not finished"
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}]"


def _decision_rows(decision: StateSimilarity) -> list[list[object]]:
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


def reproduce_markdown(result: Reproduction, info: Mapping[str, object] | None = None) -> str:
    """``report.md`` of ``reproduce``: the claims table first, then every figure's numbers."""
    sweeps = result.sweeps
    parts = [
        f"# psrverify reproduce: {result.spec_name}",
        "",
        f"Seed {result.seed}; {sweeps.trials} trials x {sweeps.episodes} episodes per setting; "
        f"{sweeps.workers} worker(s); {result.seconds:.0f} s. Fitness variant of the sweeps: "
        f"`{sweeps.fitness}`.",
        "",
        *_provenance_markdown(info or provenance()),
        *_partial_markdown(result),
        "",
        "## Claims of the paper against this run",
        "",
        _md_table(
            ["claim", "paper", "measured", "holds", "note", *(["over designs"] if result.designs else [])],
            [
                [
                    c.name, c.paper_value, c.measured, {True: "yes", False: "**no**", None: "-"}[c.holds], c.note,
                    *([representativeness(result.designs, c.name, c.key, c.holds)] if result.designs else []),
                ]
                for c in result.claims
            ],
        ),
        "",
        *design_markdown(result.designs),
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
                *[
                    [f"control: {CONTROL_TITLES.get(name, name)} ({sweeps.fitness}, P={sweeps.fixed_population}, "
                     f"G={sweeps.fixed_generations})", _summary(value)]
                    for name, value in sweeps.controls
                ],
                ["PBVI", _summary(sweeps.pbvi)],
                ["random", _summary(sweeps.random)],
                ["MDP bound (exact expected return)",
                 "not computed" if sweeps.mdp_expected_return is None else f"{sweeps.mdp_expected_return:.2f}"],
            ],
        ),
        "",
        "Algorithm 3 decision time: "
        + ("not measured (no trial at the fixed setting finished)." if math.isnan(sweeps.decision_ms) else
           f"{sweeps.decision_ms:.2f} ms per decision (amortised over episodes run in lockstep)."),
        *(["", *[f"**Warning**: {w}" for w in result.warnings]] if result.warnings else []),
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
    if result.discriminability:
        parts += [
            "",
            "## Discriminability: max over beliefs of P(v | b) = max over states (exact; DESIGN gap 5)",
            "",
            _md_table(
                ["task", "role", "test", "bound", "≈", "at state"],
                [
                    [d.task, d.role or "-", b.test, short(b.bound), f"{b.value:.4g}", b.state]
                    for d in result.discriminability
                    for b in d.bounds
                ],
            ),
        ]
    parts += ["", "## Validating tests: exact probability from each task's start", ""]
    parts.append(
        _md_table(
            ["test", "task", "probability", "≈"],
            [[p.test, p.task, str(p.probability), f"{p.value:.4g}"] for p in result.probabilities],
        )
    )
    return "\n".join(parts) + "\n"


#: Every file ``write_reproduce_folder`` may write, as ``fnmatch`` patterns: an earlier
#: run's are removed before a run's files are written, so the folder never mixes two runs.
REPRODUCE_FILES = (
    "report.md", "results.json", "simi.dat", "simi_*.dat", "popcons.dat", "itercons.dat",
    "fig3_similarity.png", "fig3_similarity.svg", "fig4_generations.png", "fig4_generations.svg",
    "fig5_population.png", "fig5_population.svg",
)


def write_reproduce_folder(
    folder: Path,
    result: Reproduction,
    *,
    partial: bool | None = None,
    command: str | None = None,
    reduced: bool = False,
) -> list[Path]:
    """Write ``report.md``, ``results.json``, the ``.dat`` tables and the PNG/SVG figures.

    A partial run (``result.stopped``, or ``partial=True``: an interrupted run, a failed
    sweep) is marked in ``report.md`` and ``results.json``, which name what finished,
    what did not and what stopped it; a table or figure whose sweep did not finish is
    not written.  ``command`` is the command line that made the run (``cli`` passes
    it), ``reduced`` whether it was ``--quick``.

    Everything is rendered in memory first (a failure writes nothing), then the folder
    is created (its parent must exist), the report files of an earlier run are removed
    (a symlink is kept and written through), and each file is written atomically: the
    tables, ``report.md``, ``results.json``, then the figures.  So an interruption
    leaves whole files of this run only; one during the slow rendering of the figures
    (seconds) still writes the text files, which take milliseconds, then re-raises.
    """
    is_partial = bool(result.stopped is not None if partial is None else partial)
    stopped = result.stopped.message if result.stopped is not None else None
    info = provenance(command=command, reduced=reduced, partial=is_partial, stopped=stopped)
    data = {**result.to_dict(), "provenance": info}
    data["partial"] = is_partial
    texts: list[tuple[str, str | bytes]] = [
        *reproduce_dat_files(result).items(),
        ("report.md", reproduce_markdown(result, info)),
        ("results.json", json_text(data)),
    ]
    try:
        pictures = reproduce_figures(result)
    except KeyboardInterrupt:
        _replace_report_files(folder, texts)  # the numbers, at least
        raise
    return _replace_report_files(folder, [*texts, *pictures.items()])


def _replace_report_files(folder: Path, files: Sequence[tuple[str, str | bytes]]) -> list[Path]:
    """Create ``folder``, remove an earlier run's report files, write ``files`` in order."""
    import fnmatch

    make_folder(folder, parents=True)
    for old in sorted(folder.iterdir()):  # an earlier run's files: none may stand beside this run's
        if any(fnmatch.fnmatchcase(old.name, p) for p in REPRODUCE_FILES) and old.is_file() and not old.is_symlink():
            old.unlink()
    written = []
    for name, payload in files:
        write_atomic(folder / name, payload)
        written.append(folder / name)
    return written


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
    console.print(f"wrote {folder}/ (report.md, results.json, .dat tables, PNG and SVG figures)")


# --------------------------------------------------------------- equivalent
def render_equivalence(console: Console, run: EquivalenceRun) -> None:
    """``equivalent A B``: the two models, then the verdict of the proof or the distinguishing pair."""
    from psrverify.numeric import short

    table = Table(title="Models")
    for column in ("", "argument", "task", "kind", "states / core tests", "actions", "observations"):
        table.add_column(column, overflow="fold")
    for label, side in (("A", run.a), ("B", run.b)):
        model = side.model
        table.add_row(label, side.argument, side.task, side.kind, str(side.size), str(len(model.actions)), str(len(model.observations)))
    console.print(table)
    result = run.result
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


def equivalence_json(run: EquivalenceRun) -> dict[str, object]:
    """The ``equivalent --json`` document."""
    result = run.result
    found = result.counterexample
    return {
        "a": {"argument": run.a.argument, "task": run.a.task, "kind": run.a.kind, "size": run.a.size},
        "b": {"argument": run.b.argument, "task": run.b.task, "kind": run.b.kind, "size": run.b.size},
        "equivalent": result.equivalent,
        "proof": result.proof,
        "dimension": result.dimension,
        "letters": result.letters,
        "rounds": result.rounds,
        "counterexample": None
        if found is None
        else {
            "history": run.describe(found.history),
            "test": run.describe(found.test),
            "p_a": str(found.p_a),
            "p_b": str(found.p_b),
        },
        "seconds": dict(run.seconds),
    }



def render_facts(console: Console, results: Sequence[FactResult]) -> None:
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
    conf = data.get("confirmation") or {}
    for column in ("claim", "spec's design", "screen: holds in", "of", "share", "confirmed: holds in", "screen agrees"):
        claims.add_column(column, overflow="fold")
    for row in data["summary"]:
        screened = row.get("screened", True)
        share = f"{100 * row['holds_in'] / row['of']:.1f} %" if screened and row["of"] else "-"
        claims.add_row(
            row["claim"],
            {True: "holds", False: "fails", None: "-"}[row.get("spec_design")],
            str(row["holds_in"]) if screened else "not screened (needs episodes)",
            str(row["of"]) if screened else "-",
            share,
            _count_or_dash(row.get("confirmed_holds_in"), row.get("confirmed_of")),
            f"{row['agree']} of {row['compared']}" if row.get("compared") else "-",
        )
    console.print(claims)
    if conf:
        console.print(
            f"confirmed: {conf['sample']} design(s) drawn at random ({conf['sampling']}) (seed {conf['seed']}); "
            f"{conf['offsets']} at population {conf['population']}, {conf['generations']} generations; "
            f"{conf['source_policy']}; {conf['trials']} trials x {conf['episodes']} episodes"
            + (" (indicative: fewer trials than the paper's)" if conf.get("indicative") else ""),
            markup=False,
        )
    confirmed = [d for d in data["designs"] if d.get("confirmed")]
    for d in (confirmed or data["designs"])[:mazes]:
        key = "confirmed" if d.get("confirmed") else "claims"
        held = sum(1 for c in d[key] if c["holds"])
        console.print(
            f"design {d.get('index', '?')}, probe {d['probe_state']}: {held} of {len(d[key])} "
            f"{'confirmed' if key == 'confirmed' else 'screened'} claims hold"
        )
        console.print("\n".join(_mazes_side_by_side(d["tasks"])), markup=False, highlight=False)
    for line in data.get("not_done", ()):
        console.print(f"not done: {line}", markup=False)


# ------------------------------------------------------- design sensitivity
def _section_row(section: Mapping[str, Any], name: str, key: str = "") -> Mapping[str, Any] | None:
    """The section's row for a claim of the claims table (by its ``paper:`` key, else its name)."""
    wanted = section.get("keys", {}).get(key, name)
    return next((r for r in section["claims"] if r["claim"] == wanted), None)


def _share(k: object, n: object) -> str:
    if not isinstance(k, int) or not isinstance(n, int) or not n:
        return ""
    return f"{k} of {n} ({100 * k / n:.1f} %)"


def representativeness(section: Mapping[str, Any], name: str, key: str = "", holds: bool | None = None) -> str:
    """How representative the spec's design is for one claim of the claims table: the table's
    verdict on the spec's design and in how many designs the claim holds by the screen and by
    the confirmation ("" when the design-sensitivity section has no such claim)."""
    row = _section_row(section, name, key)
    if row is None:
        return ""
    parts = []
    if holds is not None:
        parts.append(f"{'holds' if holds else 'fails'} in the spec's design")
    screened = _share(row["holds_in"], row["of"])
    if screened:
        parts.append(f"screen: holds in {screened} designs")
    elif not row["screened"]:
        parts.append("not screened (needs episodes)")
    confirmed = _share(row["confirmed_holds_in"], row["confirmed_of"])
    if confirmed:
        parts.append(f"confirmed: holds in {confirmed}")
    return "; ".join(parts)


def _mazes_side_by_side(tasks: Mapping[str, Sequence[str]]) -> list[str]:
    names = list(tasks)
    height = max(len(rows) for rows in tasks.values())
    width = {n: max(len(n), max(len(r) for r in tasks[n])) for n in names}
    lines = ["   ".join(n.ljust(width[n]) for n in names).rstrip()]
    for i in range(height):
        lines.append("   ".join((tasks[n][i] if i < len(tasks[n]) else "").ljust(width[n]) for n in names).rstrip())
    return lines


def _count_or_dash(k: object, n: object) -> str:
    return _share(k, n) or "-"


def design_markdown(section: Mapping[str, Any] | None) -> list[str]:
    """The design-sensitivity section of ``report.md`` (lines), or a line saying how to get one."""
    if not section:
        return [
            "## Design sensitivity",
            "",
            "Not run: give `reproduce --designs FILE` (a JSON written by `designs --json`) or "
            "`--design-box RxC` to report each claim over every design the spec's facts allow.",
        ]
    conf = section.get("confirmation") or {}
    screen = section.get("screen") or {}
    lines = [
        "## Design sensitivity: each claim over every design the spec's facts allow",
        "",
        f"{section['total_designs']} designs in a {section['box']} box (from {section['source']}). "
        f"Screen: {screen.get('offsets') or 'not run'}, {screen.get('source_policy') or ''}"
        f"{', fitness ' + str(screen['fitness']) if screen.get('fitness') else ''}. "
        + (
            f"Confirmation: {conf['sample']} design(s) drawn at random ({conf['sampling']}) (seed {conf['seed']}), "
            f"{conf['offsets']} (population {conf['population']}, {conf['generations']} generations), "
            f"{conf['source_policy']}, {conf['trials']} trials x {conf['episodes']} episodes"
            + (" (indicative: fewer trials than the paper's)" if conf.get("indicative") else "")
            + "."
            if conf
            else "No design was confirmed."
        ),
        "",
        _md_table(
            ["claim", "spec's design (screen)", "screen: holds in", "confirmed: holds in", "screen agrees with confirmation"],
            [
                [
                    r["claim"],
                    {True: "holds", False: "fails", None: "-"}[r.get("spec_design")],
                    _count_or_dash(r["holds_in"], r["of"]) if r["screened"] else "not screened (needs episodes)",
                    _count_or_dash(r["confirmed_holds_in"], r["confirmed_of"]),
                    f"{r['agree']} of {r['compared']}" if r.get("compared") else "-",
                ]
                for r in section["claims"]
            ],
        ),
        "",
        "Which fact eliminated how many candidates (the first failing fact, cheapest first):",
        "",
        _md_table(
            ["task", "placed in the box", "consistent", "eliminated by"],
            [
                [
                    task,
                    n,
                    section["consistent"].get(task, 0),
                    "; ".join(
                        f"{fact}: {k}"
                        for fact, k in sorted(section["eliminated_by"].get(task, {}).items(), key=lambda x: -x[1])
                    ),
                ]
                for task, n in section["enumerated"].items()
            ],
        ),
    ]
    drawn = {d["index"]: d for d in section.get("drawn", ())}
    if drawn:
        lines += ["", "Designs drawn as mazes, where a claim holds and where it fails:", ""]
        for e in section.get("examples", ()):
            refs = [f"{w} in design {e[w]} (by the {e[w + '_judged_by']})" for w in ("holds", "fails") if e[w] is not None]
            lines.append(f"- {e['claim']}: {'; '.join(refs)}")
        for n, d in drawn.items():
            probe = f"probe state {d['probe_state']}" if d["probe_state"] else "no probe state"
            lines += ["", f"Design {n} ({probe}):", "", "```", *_mazes_side_by_side(d["tasks"]), "```"]
    for item in section.get("not_done", ()):
        lines += ["", f"Not done: {item}."]
    return lines


def render_design_section(console: Console, section: Mapping[str, Any]) -> None:
    """The design-sensitivity section on the console: per claim, the screen and confirmation counts."""
    table = Table(title=f"each claim over {section['total_designs']} designs in a {section['box']} box ({section['source']})")
    for column in ("claim", "spec's design", "screen: holds in", "confirmed: holds in"):
        table.add_column(column, overflow="fold")
    for r in section["claims"]:
        table.add_row(
            r["claim"],
            {True: "holds", False: "fails", None: "-"}[r.get("spec_design")],
            _count_or_dash(r["holds_in"], r["of"]) if r["screened"] else "not screened",
            _count_or_dash(r["confirmed_holds_in"], r["confirmed_of"]),
        )
    console.print(table)
