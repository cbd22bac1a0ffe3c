"""``learn --curve``: the learning curve as a console table, a pgfplots ``.dat`` table, a figure
(PNG and SVG) and JSON."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.table import Table

from psrverify.report.dat import _dat

if TYPE_CHECKING:  # types only
    from rich.console import Console

    from psrverify.experiments.learning_curve import LearningCurve
    from psrverify.results import LearnRun

__all__ = ["render_curve", "curve_dat", "curve_figure", "curve_json", "learned_provenance", "learn_json"]


def _value(x: float | None) -> str:
    return "inf" if x is None else f"{x:.4g}"


def render_curve(console: Console, curve: LearningCurve) -> None:
    table = Table(title=f"Distance to the truth against N ({curve.model}, true rank {curve.true_rank}, "
                        f"trajectories of {curve.length} steps, basis {curve.basis}, seed {curve.seed})")
    table.add_column("N", justify="right")
    for learner in curve.learners:
        table.add_column(f"{learner}: D", justify="right")
        table.add_column("max |error|", justify="right")
    for n in sorted({p.episodes for p in curve.points}):
        row = [f"{n:,}"]
        for learner in curve.learners:
            p = next(q for q in curve.points if q.episodes == n and q.learner == learner)
            row += [_value(p.distance) + ("" if p.valid else " (invalid)"), f"{p.max_error:.3g}"]
        table.add_row(*row)
    console.print(table)
    for note in curve.notes:
        console.print(f"note: {note}")


def curve_dat(curve: LearningCurve) -> str:
    """One row per N: the distance and the largest error of every learner (``inf``: diverges)."""
    header = ["N"] + [f"{learner}_{what}" for learner in curve.learners for what in ("distance", "max_error")]
    rows: list[list[float | int | str]] = []
    for n in sorted({p.episodes for p in curve.points}):
        row: list[float | int | str] = [n]
        for learner in curve.learners:
            p = next(q for q in curve.points if q.episodes == n and q.learner == learner)
            row += ["inf" if p.distance is None else p.distance, p.max_error]
        rows.append(row)
    return _dat(header, rows)


def curve_figure(curve: LearningCurve) -> dict[str, bytes]:
    """``learning_curve.{png,svg}``: D against N on log-log axes, one line per learner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from psrverify.report.figures import _save

    figure, axis = plt.subplots(figsize=(6.4, 4.4))
    for learner, marker in zip(curve.learners, "osd^"):
        points = [p for p in curve.points if p.learner == learner and p.distance is not None and p.distance > 0]
        axis.plot([p.episodes for p in points], [float(p.distance or 0.0) for p in points], marker=marker, label=learner)
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel("trajectories N")
    axis.set_ylabel("discounted L2 distance to the truth (λ = 1/2)")
    axis.set_title(f"{curve.model}: PSRs learned at rank {curve.points[0].rank if curve.points else '?'}")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend()
    out: dict[str, bytes] = {}
    _save(figure, "learning_curve", out)
    plt.close(figure)
    return out


def curve_json(curve: LearningCurve) -> dict[str, object]:
    return {
        "model": curve.model, "true_rank": curve.true_rank, "length": curve.length, "basis": curve.basis,
        "basis_length": curve.basis_length,
        "seed": curve.seed, "learners": list(curve.learners), "notes": list(curve.notes),
        "points": [
            {"episodes": p.episodes, "learner": p.learner, "rank": p.rank, "distance": p.distance, "exact": p.exact,
             "max_error": p.max_error, "valid": p.valid, "seconds": p.seconds}
            for p in curve.points
        ],
    }


def learned_provenance(run: LearnRun) -> dict[str, object]:
    """How a learned PSR was made, kept in its file (``learned``)."""
    from psrverify.report.provenance import psrverify_version

    lr = run.learned
    return {
        "model": run.side.argument, "task": run.side.task, "method": lr.method, "policy": "uniform",
        "episodes": lr.episodes, "length": lr.length, "seed": run.seed, "basis": lr.basis, "histories": lr.histories,
        "tests": lr.tests, "rank": lr.rank, "rank_rule": lr.rank_rule, "singular_values": list(lr.singular_values),
        "noise": lr.noise, "psrverify": psrverify_version(),
    }


def learn_json(run: LearnRun) -> dict[str, object]:
    """The ``learn --json`` document: how the PSR was learned and its verification."""
    from psrverify.report.text import learned_word

    check, d = run.check, run.check.distance
    return {
        "learned": learned_provenance(run),
        "true_rank": check.true_rank,
        "distance": None if d is None else {
            "discount": str(d.discount), "value": d.value, "squared": str(d.squared) if d.squared is not None else None,
            "exact": d.exact, "error_bound": d.error_bound,
        },
        "divergent": check.divergent,
        "valid": check.valid,
        "first_invalid": None if check.first_invalid is None else learned_word(run.learned, check.first_invalid),
        "lengths": [
            {"length": r.length, "tests": r.tests, "max_error": r.max_error, "at": learned_word(run.learned, r.worst),
             "min_prediction": r.min_prediction, "max_prediction": r.max_prediction,
             "normalisation_gap": r.normalisation_gap}
            for r in check.lengths
        ],
        "seconds": dict(run.seconds),
    }
