"""Figs. 3-5 of ``reproduce`` as PNG and SVG (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from psrverify.report.dat import similarity_of
from psrverify.report.future_work import future_work_figure

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from matplotlib.figure import Figure

    from psrverify.experiments.similarity import SimilarityByState
    from psrverify.experiments.sweeps import SweepPoint, TrialSummary
    from psrverify.results import Reproduction

__all__ = ["REFERENCES", "reproduce_figures"]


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
        values = [similarity_of(s, source) for s in fig3.states]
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
    future_work_figure(result.future_work, figures, _save)
    return figures
