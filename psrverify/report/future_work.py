"""The section "The paper's future work" of ``reproduce``: Markdown, console and its figure
(rate of convergence and Wilson 95% interval per method)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from rich.table import Table

from psrverify.report.text import rate_text

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from matplotlib.figure import Figure
    from rich.console import Console

    from psrverify.experiments.future_work import FutureWork, MethodResult
    from psrverify.experiments.sweeps import TrialSummary

__all__ = ["future_work_markdown", "render_future_work", "future_work_figure", "FIGURE_STEM"]

FIGURE_STEM = "future_work_rates"

_PAPER_TEXT = (
    "Paper sec. 6 names the remedies: validating tests found automatically from the source tasks, "
    "searching in belief space instead of histories (\"a closed form solution for the optimal belief\"), and "
    "action mappings (\"a source Pocman where the optimal action consists of only East ... a target ... only North\"). "
    "Each runs here as an option of Algorithm 3; the claims table above keeps the paper's method as the paper ran it."
)


def _summary(value: TrialSummary | None) -> str:
    if value is None:
        return "-"
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}]"


def _verdict(value: bool | None) -> str:
    return {True: "converges", False: "does not converge", None: "-"}[value]


def _over_designs(r: MethodResult) -> str:
    d = r.designs
    if d is None or not d.judged:
        return "-"
    return f"{d.converged} of {d.judged} ({rate_text(d.converged, d.judged)})"


def _rows(fw: FutureWork) -> list[list[str]]:
    rows = []
    for r in fw.methods:
        m = r.method
        rows.append(
            [
                m.name,
                f"{m.validating} / {m.offsets} / {m.mapping}",
                _summary(r.transfer) if not r.error else f"not run: {r.error}",
                _verdict(r.converged),
                _over_designs(r),
            ]
        )
    return rows


_HEADER = ["method", "tests / offsets / mapping", "return on the spec's design", "verdict", "converges over designs"]


def future_work_markdown(fw: FutureWork | None) -> list[str]:
    """The section's Markdown lines (a note when it was not run)."""
    from psrverify.report.markdown import md_source, md_table, md_text

    lines = ["## The paper's future work", ""]
    if fw is None:
        return [*lines, "Not run (the run stopped before it)."]
    lines += [
        _PAPER_TEXT,
        "",
        f"On the spec's design: {fw.trials} trials x {fw.episodes} Algorithm 3 episodes per method, on the same "
        f"training; target Q-learning returns {_summary(fw.q_learning)}. The verdict is the claims table's: the "
        "method's 95% interval overlaps target Q-learning's.",
        "",
        md_table(_HEADER, _rows(fw)),
        "",
    ]
    if fw.designs_source:
        lines += [
            f"Over designs: the confirmed sample of the design sweep {md_source(fw.designs_source)} "
            f"({fw.designs_total} designs in all); rates with Wilson 95% intervals (figure `{FIGURE_STEM}.png`).",
            "",
        ]
    else:
        lines += ["Over designs: not run here (give `reproduce --designs FILE` from `designs --methods all`).", ""]
    lines += ["What each method chose on the spec's design:", ""]
    for r in fw.methods:
        for line in r.chosen or (f"not run: {r.error}",):
            lines.append(f"- {md_text(r.method.name)}: {md_text(line)}")
    return lines


def render_future_work(console: Console, fw: FutureWork | None) -> None:
    """The section's table on the console."""
    if fw is None:
        return
    table = Table(title=f"the paper's future work: every remedy on the spec's design (target Q-learning {_summary(fw.q_learning)})")
    for column in _HEADER:
        table.add_column(column, overflow="fold")
    for row in _rows(fw):
        table.add_row(*row)
    console.print(table)


def future_work_figure(
    fw: FutureWork | None, out: dict[str, bytes], save: Callable[[Figure, str, dict[str, bytes]], None]
) -> None:
    """Rate of convergence over the confirmed designs with its Wilson 95% interval, per method
    (skipped when no method has designs)."""
    if fw is None:
        return
    rated = [r for r in fw.methods if r.designs is not None and r.designs.judged and r.designs.interval95]
    if not rated:
        return
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    xs = list(range(len(rated)))
    rates = [r.designs.converged / r.designs.judged for r in rated]  # type: ignore[union-attr]
    low = [rate - r.designs.interval95[0] for rate, r in zip(rates, rated)]  # type: ignore[union-attr,index]
    high = [r.designs.interval95[1] - rate for rate, r in zip(rates, rated)]  # type: ignore[union-attr,index]
    ax.errorbar(xs, rates, yerr=[low, high], fmt="o", capsize=4)
    ax.set_xticks(xs, [f"{r.method.name}\n(n={r.designs.judged})" for r in rated], fontsize=8)  # type: ignore[union-attr]
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("converges to target Q-learning")
    ax.set_title("Algorithm 3 and the paper's remedies over designs (Wilson 95% intervals)", fontsize=9)
    save(fig, FIGURE_STEM, out)
    plt.close(fig)
