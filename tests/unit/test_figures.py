"""The figures of ``reproduce``: 200 dpi PNG, PDF and SVG whose bytes repeat, a zoom panel when the
good references crowd the top of Figs. 4/5, markers only on Fig. 3's categorical axis; report.md
embeds every figure it writes; the provenance records the git commit or says why there is none."""

from __future__ import annotations

import dataclasses
import json
import pickle
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from psrverify import report
from psrverify.experiments.sweeps import TrialSummary
from psrverify.report import figures
from psrverify.report.provenance import git_state

ROOT = Path(__file__).resolve().parents[2]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny() -> Any:
    from psrverify.experiments import run_reproduce
    from psrverify.pipeline import quick_reproduce_spec
    from psrverify.spec import load_spec

    spec = quick_reproduce_spec(load_spec(ROOT / "specs/examples/tiny-maze.yaml"))
    return run_reproduce(spec, seed=3, workers=1)


def _summary(mean: float, lo: float, hi: float) -> TrialSummary:
    return TrialSummary(mean=mean, ci95=(lo, hi), trials=10, episodes=100, trial_means=(mean,) * 10)


def _with_references(result: Any, **refs: tuple[float, float, float]) -> Any:
    sweeps = dataclasses.replace(result.sweeps, **{k: _summary(*v) for k, v in refs.items()})
    return dataclasses.replace(result, sweeps=sweeps)


#: SET-2's references of the full run (reports/set2): Q-learning and PBVI crowd the top of -100..5.
SET2_REFERENCES = {
    "target_q_learning": (4.16, 3.75, 4.57), "pbvi": (4.97, 4.87, 5.07),
    "core_test_projection": (-99.92, -100.10, -99.75), "random": (-59.57, -61.84, -57.30),
}


def _png_size_and_dpi(data: bytes) -> tuple[int, int, float]:
    """Width and height from IHDR, dots per inch from pHYs (pixels per metre), read by hand."""
    assert data[:8] == PNG_SIGNATURE
    width, height = struct.unpack(">II", data[16:24])
    at = data.index(b"pHYs")
    per_metre_x, per_metre_y, unit = struct.unpack(">IIB", data[at + 4 : at + 13])
    assert unit == 1 and per_metre_x == per_metre_y
    return width, height, per_metre_x * 0.0254


@pytest.mark.slow
def test_every_figure_is_a_200_dpi_png_a_pdf_and_an_svg(tiny: Any) -> None:
    drawn = figures.reproduce_figures(tiny)
    stems = {"fig3_similarity", "fig4_generations", "fig5_population"}
    assert set(drawn) == {f"{s}.{fmt}" for s in stems for fmt in ("png", "pdf", "svg")}
    for stem in stems:
        width, height, dpi = _png_size_and_dpi(drawn[f"{stem}.png"])
        assert round(dpi) == 200
        assert width >= 1200 and height >= 700  # a 6-7.5 inch figure at 200 dpi, not 640x440
        pdf = drawn[f"{stem}.pdf"]
        assert pdf.startswith(b"%PDF-") and pdf.rstrip().endswith(b"%%EOF")
        assert b"/CreationDate" not in pdf and b"/ModDate" not in pdf
        assert b"<dc:date>" not in drawn[f"{stem}.svg"]


@pytest.mark.slow
def test_pdf_and_svg_bytes_repeat_in_another_process(tiny: Any, tmp_path: Path) -> None:
    """Another interpreter (fresh hash seeds, font caches) draws the same PDF and SVG bytes."""
    here = figures.reproduce_figures(tiny)
    (tmp_path / "r.pkl").write_bytes(pickle.dumps(tiny))
    script = (
        "import pickle, sys\n"
        "from psrverify.report.figures import reproduce_figures\n"
        "drawn = reproduce_figures(pickle.load(open(sys.argv[1], 'rb')))\n"
        "for name, data in drawn.items():\n"
        "    open(sys.argv[2] + '/' + name, 'wb').write(data)\n"
    )
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "r.pkl"), str(tmp_path)], check=True, timeout=300)
    vectors = [name for name in here if name.endswith((".pdf", ".svg"))]
    assert len(vectors) == 6
    for name in vectors:
        assert (tmp_path / name).read_bytes() == here[name], name


def _figures_drawn(monkeypatch: pytest.MonkeyPatch, result: Any) -> dict[str, Any]:
    """The matplotlib figures themselves, by stem, caught on their way to the files."""
    caught: dict[str, Any] = {}

    def keep(figure: Any, stem: str, out: dict[str, bytes]) -> None:
        caught[stem] = [
            (ax.get_ylim(), [(line.get_linestyle(), line.get_marker()) for line in ax.get_lines()
                             if not line.get_label().startswith("_")])  # the legend's: the data
            for ax in figure.get_axes()
        ]
        out[f"{stem}.png"] = b""

    monkeypatch.setattr(figures, "_save", keep)
    figures.reproduce_figures(result)
    return caught


@pytest.mark.slow
def test_fig3_draws_markers_without_lines(tiny: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    [(_, lines)] = _figures_drawn(monkeypatch, tiny)["fig3_similarity"]
    assert len(lines) == len(tiny.similarity[0].sources)
    assert all(style == "None" and marker not in (None, "", "None") for style, marker in lines)
    assert len({marker for _, marker in lines}) == len(lines)  # one shape per source


@pytest.mark.slow
def test_figs_4_and_5_zoom_on_references_crowding_the_top(tiny: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    crowded = _figures_drawn(monkeypatch, _with_references(tiny, **SET2_REFERENCES))
    for stem in ("fig4_generations", "fig5_population"):
        axes = crowded[stem]
        assert len(axes) == 2, stem
        zoom = [ylim for ylim, _ in axes if ylim[1] - ylim[0] < 10]
        assert len(zoom) == 1
        low, high = zoom[0]
        assert low < 1.9 and 5.07 < high and high - low < 5  # the paper's 1.9, Q-learning and PBVI, apart
    spread = {**SET2_REFERENCES, "target_q_learning": (-40.0, -45.0, -35.0)}
    assert all(len(axes) == 1 for axes in _figures_drawn(monkeypatch, _with_references(tiny, **spread)).values())


def test_zoom_range_covers_the_good_references_and_the_paper_value() -> None:
    class Sweeps:
        target_q_learning = _summary(4.16, 3.75, 4.57)
        pbvi = _summary(4.97, 4.87, 5.07)

    low, high = figures.zoom_range(Sweeps(), -105.0, 10.0)  # type: ignore[arg-type, misc]
    assert low < 1.9 < 3.75 and 5.07 < high < 6
    assert figures.zoom_range(Sweeps(), -1.0, 6.0) is None  # they already fill the axis  # type: ignore[arg-type]

    class Unfinished(Sweeps):
        pbvi = _summary(float("nan"), float("nan"), float("nan"))

    assert figures.zoom_range(Unfinished(), -105.0, 10.0) is None  # type: ignore[arg-type]


@pytest.mark.slow
def test_report_md_embeds_every_figure_written_and_records_the_commit(tiny: Any, tmp_path: Path) -> None:
    out = tmp_path / "r"
    for stale in ("fig4_generations.pdf", "future_work_rates.png", "future_work_rates.pdf"):  # an earlier run's
        out.mkdir(exist_ok=True)
        (out / stale).write_bytes(b"old")
    partial = dataclasses.replace(tiny, sweeps=dataclasses.replace(tiny.sweeps, generations=()))
    report.write_reproduce_folder(out, partial, partial=True, command="c")
    written = {p.name for p in out.iterdir() if p.suffix in (".png", ".pdf", ".svg")}
    assert written == {f"{s}.{fmt}" for s in ("fig3_similarity", "fig5_population") for fmt in ("png", "pdf", "svg")}
    markdown = (out / "report.md").read_text()
    embedded = set(re.findall(r"!\[[^\]]+\]\(([^)]+)\)", markdown))
    linked = set(re.findall(r"\]\(([^)]+)\)", markdown))
    assert embedded == {n for n in written if n.endswith(".png")}
    assert linked == written  # every figure file is linked, and no link points at a file not written
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    git = json.loads((out / "results.json").read_text())["provenance"]["git"]
    assert git["commit"] == head.stdout.strip() and isinstance(git["dirty"], bool)
    assert f"Git commit: `{git['commit']}`" in markdown


def _git(folder: Path, *words: str) -> None:
    subprocess.run(["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t", *words],
                   check=True, capture_output=True)


def test_git_state_names_the_commit_and_a_dirty_tree(tmp_path: Path) -> None:
    _git(tmp_path, "init", "-q")
    (tmp_path / "a.txt").write_text("1")
    _git(tmp_path, "add", "a.txt")
    _git(tmp_path, "commit", "-q", "-m", "one")
    head = subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    assert git_state(tmp_path) == {"commit": head.strip(), "dirty": False}
    (tmp_path / "b.txt").write_text("untracked files do not count")
    assert git_state(tmp_path)["dirty"] is False
    (tmp_path / "a.txt").write_text("2")
    assert git_state(tmp_path) == {"commit": head.strip(), "dirty": True}
    inner = tmp_path / "site-packages"  # a package installed inside another project's repository
    inner.mkdir()
    assert git_state(inner) == {"commit": None, "reason": "not a git checkout"}


def test_git_state_outside_a_checkout_says_why(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert git_state(tmp_path) == {"commit": None, "reason": "not a git checkout"}
    monkeypatch.setenv("PATH", str(tmp_path))  # no git program at all
    assert git_state(ROOT) == {"commit": None, "reason": "not a git checkout (no git program found)"}


def test_markdown_names_the_commit_or_why_there_is_none() -> None:
    from psrverify.report.markdown import _git_line

    assert _git_line({"commit": "abc", "dirty": True}) == "Git commit: `abc` (with uncommitted changes to tracked files)."
    assert _git_line({"commit": "abc", "dirty": False}) == "Git commit: `abc` (clean tree)."
    assert _git_line({"commit": None, "reason": "not a git checkout"}) == "Git commit: none (not a git checkout)."
