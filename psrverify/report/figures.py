"""Figs. 3-5 of ``reproduce`` as PNG (200 dpi), PDF and SVG (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from psrverify.report.dat import similarity_of
from psrverify.report.future_work import FIGURE_STEM, future_work_figure, future_work_has_figure

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from psrverify.experiments.similarity import SimilarityByState
    from psrverify.experiments.sweeps import SweepPoint, Sweeps, TrialSummary
    from psrverify.results import Reproduction

__all__ = ["REFERENCES", "FORMATS", "PNG_DPI", "PAPER_Q_LEARNING", "FIGURE_STEMS", "zoom_range", "planned_figures",
           "reproduce_figures"]

#: Every figure is written in each of these formats: PNG to view, PDF and SVG (vector) for papers.
FORMATS = ("png", "pdf", "svg")
PNG_DPI = 200
#: Figs. 3-5's file names without extension (the future-work figure is ``future_work.FIGURE_STEM``).
FIGURE_STEMS = ("fig3_similarity", "fig4_generations", "fig5_population")
#: The paper's target Q-learning return (Fig. 4), drawn as a reference line.
PAPER_Q_LEARNING = 1.9
#: Metadata without dates, so that the same figure gives the same PDF and SVG bytes in every run.
_METADATA: dict[str, dict[str, None]] = {"png": {}, "pdf": {"CreationDate": None, "ModDate": None}, "svg": {"Date": None}}


def _save(figure: Figure, stem: str, out: dict[str, bytes]) -> None:
    """The figure as ``stem.png`` (200 dpi), ``stem.pdf`` and ``stem.svg``; PDF and SVG carry no
    date (and the SVG fixed ids, ``svg.hashsalt``), so their bytes repeat from run to run."""
    import io as _io

    for fmt in FORMATS:
        buffer = _io.BytesIO()
        figure.savefig(buffer, format=fmt, dpi=PNG_DPI, bbox_inches="tight", metadata=_METADATA[fmt] or None)
        out[f"{stem}.{fmt}"] = buffer.getvalue()


def _log_scale_wanted(values: Sequence[float]) -> bool:
    """True when the positive values span two orders of magnitude or more."""
    positive = [v for v in values if v > 0]
    return len(positive) >= 2 and max(positive) / min(positive) >= 100


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _fig3(result: Reproduction, fig3: SimilarityByState, out: dict[str, bytes]) -> None:
    """Markers only, one shape per source, set side by side: the target states are categories."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4))
    positions = list(range(len(fig3.states)))
    width = 0.5 / max(len(fig3.sources), 1)
    every: list[float] = []
    for k, source in enumerate(fig3.sources):
        values = [similarity_of(s, source) for s in fig3.states]
        every += values
        shift = (k - (len(fig3.sources) - 1) / 2) * width
        ax.plot([p + shift for p in positions], values, linestyle="none", marker=_MARKERS[k % len(_MARKERS)],
                markersize=6, label=source)
    ax.set_xticks(positions, [f"{s.label}\n{s.state}" for s in fig3.states], fontsize=7)
    ax.set_xlim(-0.6, len(positions) - 0.4)
    for boundary in positions[1:]:
        ax.axvline(boundary - 0.5, color="0.9", linewidth=0.6, zorder=0)
    if _log_scale_wanted(every):
        positive = min(v for v in every if v > 0)
        if min(every) > 0:
            ax.set_yscale("log")
        else:
            ax.set_yscale("symlog", linthresh=positive)
    ax.set_xlabel("target state (number and cell)")
    ax.set_ylabel(f"similarity Υ_i(b^T) ({fig3.fitness} fitness)")
    ax.set_title(f"{result.spec_name}: similarity of each source to each target state (Fig. 3)", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="source", title_fontsize=8)
    _save(fig, "fig3_similarity", out)
    plt.close(fig)


REFERENCES = (
    ("target_q_learning", "black", "-", "target CMAC Q-learning"),
    ("core_test_projection", "red", "--", "core-test projection"),
    ("pbvi", "blue", ":", "PBVI"),
    ("random", "magenta", "-.", "random"),
)
#: The references the upper panel of Figs. 4 and 5 zooms on: the good policies, near the top.
_ZOOMED = ("target_q_learning", "pbvi")


def _draw_sweep(
    ax: Axes, sweeps: Sweeps, xs: Sequence[int], points: Sequence[SweepPoint], bands: Sequence[str]
) -> None:
    """The transfer's return with its band and every reference line, with the bands of the
    references in ``bands``, on one panel; the transfer's band is drawn over the references'."""
    ax.plot(xs, [p.result.mean for p in points], marker="^", color="darkgreen", label="validating-test transfer",
            zorder=4)
    ax.fill_between(
        xs, [p.result.ci95[0] for p in points], [p.result.ci95[1] for p in points],
        color="darkgreen", alpha=0.3, linewidth=0, label="validating-test transfer, 95% CI", zorder=3,
    )
    for key, color, style, label in REFERENCES:
        ref: TrialSummary = getattr(sweeps, key)
        lo, hi = ref.ci95
        ax.axhline(ref.mean, linestyle=style, color=color, label=f"{label} {ref.mean:.2f} [{lo:.2f}, {hi:.2f}]")
        if hi > lo and key in bands:
            ax.axhspan(lo, hi, color=color, alpha=0.08, linewidth=0, zorder=1)
    ax.axhline(PAPER_Q_LEARNING, color="grey", linewidth=0.8, label=f"paper's Q-learning return ({PAPER_Q_LEARNING})")


def zoom_range(sweeps: Sweeps, low: float, high: float) -> tuple[float, float] | None:
    """The y range of the upper panel: target Q-learning's and PBVI's intervals and the paper's
    1.9, padded; None when they already take a fifth or more of the full range ``low..high``, or
    when a value is not finite."""
    values = [PAPER_Q_LEARNING]
    for key in _ZOOMED:
        ref: TrialSummary = getattr(sweeps, key)
        values += [ref.mean, *ref.ci95]
    if not all(math.isfinite(v) for v in (*values, low, high)):
        return None
    lo, hi = min(values), max(values)
    pad = max(0.15 * (hi - lo), 0.25)
    if (hi - lo + 2 * pad) >= 0.2 * (high - low):
        return None
    return lo - pad, hi + pad


def _label_zoomed(ax: Axes, sweeps: Sweeps, window: tuple[float, float]) -> None:
    """Name each line of the zoom in the right margin, spread apart so close values stay readable,
    each joined to its line."""
    lines = [(getattr(sweeps, key).mean, label) for key, _, _, label in REFERENCES if key in _ZOOMED]
    lines.append((PAPER_Q_LEARNING, "paper's Q-learning"))
    lo, hi = window
    placed = -1.0
    for value, label in sorted(lines):
        placed = max((value - lo) / (hi - lo), placed + 0.12)
        ax.annotate(
            f"{label} {value:.2f}", xy=(1.0, value), xycoords=("axes fraction", "data"), xytext=(1.03, placed),
            textcoords="axes fraction", va="center", fontsize=7, arrowprops={"arrowstyle": "-", "color": "0.5", "lw": 0.6},
        )


def _sweep_figure(
    result: Reproduction, points: Sequence[SweepPoint], axis: str, title: str, stem: str, out: dict[str, bytes]
) -> None:
    """Figs. 4 and 5: the full range below and, when the good references crowd the top of it, a
    zoom on them above; the legend beneath both panels, where it covers nothing."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    sweeps = result.sweeps
    xs = [getattr(p, axis) for p in points]
    fig = plt.figure(figsize=(7.5, 6.0))
    main = fig.add_subplot(1, 1, 1)
    _draw_sweep(main, sweeps, xs, points, [key for key, *_ in REFERENCES])
    low, high = main.get_ylim()
    window = zoom_range(sweeps, low, high)
    top = main
    if window is not None:
        grid = fig.add_gridspec(2, 1, height_ratios=(1, 2), hspace=0.12)
        main.set_subplotspec(grid[1])
        top = fig.add_subplot(grid[0], sharex=main)
        _draw_sweep(top, sweeps, xs, points, _ZOOMED)  # a wide band from below would tint the whole zoom
        top.set_ylim(*window)
        _label_zoomed(top, sweeps, window)
        top.set_ylabel("zoom on the top", fontsize=8)
        top.tick_params(labelbottom=False)
        main.axhspan(*window, facecolor="none", edgecolor="0.4", linestyle=":", linewidth=0.8, zorder=4)
    main.xaxis.set_major_locator(MaxNLocator(integer=True))
    main.set_xlabel(f"No. of {axis}")
    main.set_ylabel("cumulative reward (shaded: 95% CI across trials)", fontsize=8)
    top.set_title(f"{result.spec_name}: return of transfer, {title}"
                  + (" (upper panel: zoom on the dotted box)" if window is not None else ""), fontsize=9)
    handles, labels = main.get_legend_handles_labels()
    main.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)
    _save(fig, stem, out)
    plt.close(fig)


def planned_figures(result: Reproduction) -> dict[str, str]:
    """The figures :func:`reproduce_figures` draws for ``result``, stem to caption: a figure whose
    sweep or references did not all finish is absent (a figure is whole or absent)."""
    planned: dict[str, str] = {}
    if result.similarity:
        planned["fig3_similarity"] = (
            f"Fig. 3: similarity of each source to each target state ({result.similarity[0].fitness} fitness)"
        )
    sweeps = result.sweeps
    if sweeps is not None and sweeps.generations_complete and sweeps.references_complete:
        planned["fig4_generations"] = f"Fig. 4: return of transfer against generations (population {sweeps.fixed_population})"
    if sweeps is not None and sweeps.population_complete and sweeps.references_complete:
        planned["fig5_population"] = f"Fig. 5: return of transfer against population ({sweeps.fixed_generations} generations)"
    if future_work_has_figure(result.future_work):
        planned[FIGURE_STEM] = "The paper's future work: rate of convergence per method over designs (Wilson 95% intervals)"
    return planned


def reproduce_figures(result: Reproduction) -> dict[str, bytes]:
    """The figures of :func:`planned_figures`, each as PNG, PDF and SVG (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.hashsalt"] = "psrverify"  # same ids in every run

    planned = planned_figures(result)
    figures: dict[str, bytes] = {}
    sweeps = result.sweeps
    if "fig3_similarity" in planned:
        _fig3(result, result.similarity[0], figures)
    if "fig4_generations" in planned:
        _sweep_figure(result, sweeps.generations, "generations", f"population {sweeps.fixed_population} (Fig. 4)",
                      "fig4_generations", figures)
    if "fig5_population" in planned:
        _sweep_figure(result, sweeps.population, "population", f"{sweeps.fixed_generations} generations (Fig. 5)",
                      "fig5_population", figures)
    if FIGURE_STEM in planned:
        future_work_figure(result.future_work, figures, _save)
    return figures
