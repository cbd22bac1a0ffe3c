"""``psrverify distance`` on the shipped .POMDP files: zero (exactly, or within the float path's
proven bound) against the file's own export, positive against a perturbed copy; the CLI's
output and refusals."""

import dataclasses
import json
import subprocess
import sys
from fractions import Fraction as F
from pathlib import Path

import pytest

from psrverify.cassandra import loads
from psrverify.cassandra.writer import export
from psrverify.pomdp.sparse import SparseRows
from psrverify.psr.l2distance import l2_distance
from psrverify.spec import load_model

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(p for p in (ROOT / "data" / "pomdp-files").iterdir() if p.suffix.lower() == ".pomdp")


def _model(path):
    return load_model(path, renormalise=True).tasks[0].pomdp


def _perturbed(model):
    """Every observation row mixed 1/10 toward uniform (OO: overrides dropped)."""
    n_o = len(model.observations)
    mixed = tuple(
        SparseRows.from_dense([[F(9, 10) * p + F(1, 10 * n_o) for p in row] for row in rows.to_dense()])
        for rows in model.observation
    )
    return dataclasses.replace(model, name=model.name + "-perturbed", observation=mixed, observation_overrides=())


def _is_zero(d):
    return d.squared == 0 if d.exact else d.value**2 <= d.error_bound


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_shipped_file_is_at_distance_zero_from_its_export_and_positive_from_a_perturbed_copy(path):
    model = _model(path)
    exact = loads(export(model, keep_extensions=True).text, source="export", name="export")
    same = l2_distance(model, exact)
    assert _is_zero(same), (same.squared, same.value, same.error_bound)
    # The solver-readable export rounds rows without an exact decimal (and says so): then the
    # distance measures the rounding (small, positive); otherwise, OO: overrides expanded into
    # extra states included ("an equivalent process"), it is zero.
    written = export(model)
    rounded = l2_distance(model, loads(written.text, source="export", name="export"))
    if any("were rounded" in w for w in written.warnings):
        assert 0 < rounded.value < 1e-3
    else:
        assert _is_zero(rounded)
    changed = l2_distance(model, _perturbed(model))
    assert changed.value > 0 and not _is_zero(changed)


def run(*args):
    return subprocess.run([sys.executable, "-m", "psrverify", *args], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)})


def test_the_cli_prints_the_distance_and_writes_its_json(tmp_path):
    done = run("distance", "specs/set2.yaml:source-1", "specs/set2.yaml:source-2", "--discount", "0.9", "--json", "-")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert set(data) == {"schema_version", "psrverify", "command", "a", "b", "discount", "distance", "squared", "exact", "error_bound", "by_length", "tail",
                         "unknowns", "seconds"}
    assert data["discount"] == "9/10" and data["exact"] is True and data["squared"] != "0"
    assert abs(float(F(data["squared"])) - data["distance"] ** 2) < 1e-12
    shares = [row["share"] for row in data["by_length"]] + [data["tail"]["share"]]
    assert abs(sum(shares) - 1) < 1e-12 and [row["length"] for row in data["by_length"]] == list(range(8))
    assert "D(A, B) =" in done.stderr  # with --json -, the tables go to standard error
    floats = run("distance", "data/pomdp-files/tiger.aaai.POMDP", "data/pomdp-files/tiger.aaai.POMDP", "--method", "float",
                 "--json", str(tmp_path / "d.json"))
    assert floats.returncode == 0, floats.stderr
    data = json.loads((tmp_path / "d.json").read_text())
    assert data["exact"] is False and data["squared"] is None and data["error_bound"] < 1e-12


@pytest.mark.parametrize(
    "args, message",
    [
        (("--discount", "1"), "--discount: expected 0 < λ < 1, got 1"),
        (("--discount", "abc"), "--discount: expected a number 0 < λ < 1"),
    ],
)
def test_the_cli_refuses_bad_arguments_with_one_line(args, message):
    done = run("distance", "data/pomdp-files/tiger.aaai.POMDP", "data/pomdp-files/tiger.aaai.POMDP", *args)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], done.stderr


def test_models_over_different_names_are_refused():
    done = run("distance", "data/pomdp-files/tiger.aaai.POMDP", "data/pomdp-files/network.POMDP")
    assert done.returncode == 2 and "the same action and observation names" in done.stderr and "Traceback" not in done.stderr


def test_check_ranks_the_sources_by_distance_and_runs_the_closest_alone(tmp_path):
    done = run("check", "specs/set2.yaml", "--quick", "--json", str(tmp_path / "c.json"))
    assert done.returncode == 0, done.stderr
    transfer = json.loads((tmp_path / "c.json").read_text())["transfer"]
    spec = load_model(ROOT / "specs" / "set2.yaml")
    models = {t.name: t.pomdp for t in spec.tasks}
    # Independent: the distance of each source's POMDP to the target's (identity mapping here).
    want = {name: l2_distance(models[name], models["target"]).value for name in ("source-1", "source-2")}
    got = {row["source"]: row["distance"] for row in transfer["source_distances"]}
    assert got.keys() == want.keys() and all(abs(got[k] - want[k]) < 1e-12 for k in want)
    assert "closest_source" in transfer["controls"] and "by their exact L2 distance" in done.stdout
