"""Atomic writes: a failure leaves the old file (or none), never half of a new one."""

import json
import os
from pathlib import Path

import pytest

from psrverify import io as io_module
from psrverify import report
from psrverify.report import figures, folders
from psrverify.errors import PsrVerifyError


def test_atomic_write_replaces_whole_file(tmp_path):
    path = tmp_path / "r.json"
    report.write_json_atomic(path, {"a": 1, "nan": float("nan"), "inf": float("inf")})
    assert json.loads(path.read_text()) == {"a": 1, "nan": None, "inf": "inf"}
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    from psrverify.io import current_umask

    return current_umask()


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "report.md"
    path.write_text("old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(io_module.os, "replace", broken_replace)
    with pytest.raises(PsrVerifyError, match="report.md: cannot write: disk full"):
        io_module.write_atomic(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.md"]


def test_reproduce_folder_writes_nothing_when_rendering_fails(tmp_path, monkeypatch):
    class Broken:
        stopped = None

    def boom(result):
        raise RuntimeError("matplotlib failed")

    monkeypatch.setattr(folders, "reproduction_json", lambda result: {})
    monkeypatch.setattr(folders, "reproduce_markdown", lambda result, info, figures=None: "# x\n")
    monkeypatch.setattr(folders, "planned_figures", lambda result: {})
    monkeypatch.setattr(folders, "reproduce_dat_files", lambda result: {"simi.dat": "S $A$\n"})
    monkeypatch.setattr(folders, "reproduce_figures", boom)
    with pytest.raises(RuntimeError):
        report.write_reproduce_folder(tmp_path / "out", Broken())
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def tiny_reproduction():
    from psrverify.experiments import run_reproduce
    from psrverify.pipeline import quick_reproduce_spec
    from psrverify.spec import load_spec

    spec = quick_reproduce_spec(load_spec(Path(__file__).resolve().parents[2] / "specs/examples/tiny-maze.yaml"))
    return run_reproduce(spec, seed=3, workers=1)


@pytest.mark.slow
def test_reproduce_folder_records_provenance_and_vector_figures(tmp_path, tiny_reproduction):
    out = tmp_path / "r"
    report.write_reproduce_folder(out, tiny_reproduction, command="python -m psrverify reproduce x.yaml --quick --seed 3", reduced=True)
    names = {p.name for p in out.iterdir()}
    assert {"fig3_similarity.svg", "fig4_generations.svg", "fig5_population.svg"} <= names
    assert {f"simi_{v.fitness}.dat" for v in tiny_reproduction.similarity} <= names
    assert (out / "fig4_generations.svg").read_text().lstrip().startswith("<?xml")
    markdown = (out / "report.md").read_text()
    assert "Regenerate with `python -m psrverify reproduce x.yaml --quick --seed 3`" in markdown
    assert "**Reduced run**" in markdown and "Partial" not in markdown
    info = json.loads((out / "results.json").read_text())["provenance"]
    assert info["reduced"] is True and info["partial"] is False and info["psrverify"]
    assert "numpy" in info["dependencies"] and info["command"].endswith("--seed 3")
    header, *rows = (out / "popcons.dat").read_text().splitlines()
    assert header == "I $A$ A_lo A_hi"
    for row in rows:
        _, mean, lo, hi = map(float, row.split())
        assert lo <= mean <= hi
    # the legend names the band as a 95% CI
    assert "95% CI" in (out / "fig4_generations.svg").read_text()


@pytest.mark.slow
def test_partial_reproduce_folder_is_marked_and_skips_missing_sweeps(tmp_path, tiny_reproduction):
    import dataclasses

    partial = dataclasses.replace(
        tiny_reproduction, sweeps=dataclasses.replace(tiny_reproduction.sweeps, generations=(), population=())
    )
    out = tmp_path / "p"
    report.write_reproduce_folder(out, partial, partial=True, command="c")
    names = {p.name for p in out.iterdir()}
    assert "popcons.dat" not in names and "fig4_generations.png" not in names and "simi.dat" in names
    assert "**Partial results**" in (out / "report.md").read_text()
    assert json.loads((out / "results.json").read_text())["provenance"]["partial"] is True


def test_log_scale_only_across_orders_of_magnitude():
    assert figures._log_scale_wanted([1.0, 0.001]) and not figures._log_scale_wanted([1.0, 0.5, 0.0])
