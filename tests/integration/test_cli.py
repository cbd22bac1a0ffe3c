"""The command line as a user runs it: a subprocess, its exit status, its output."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONTRACT_TASK_KEYS = {
    "name", "role", "states", "actions", "observations", "rank", "adl_rank", "float_rank", "core_tests", "checks",
}


def run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200"},
    )


def test_check_set2_json_has_the_contract_and_the_designed_ranks(tmp_path):
    out = tmp_path / "set2.json"
    result = run("check", "specs/set2.yaml", "--json", str(out), "--quick")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["source"] == "specs/set2.yaml" and data["passed"] is True
    ranks = {t["name"]: t["rank"] for t in data["tasks"]}
    assert ranks == {"source-1": 4, "source-2": 4, "target": 8}  # paper: sources 4, target 8
    for task in data["tasks"]:
        assert CONTRACT_TASK_KEYS <= task.keys()
        assert {c["name"] for c in task["checks"]} >= {"psr_equals_pomdp", "adl_complete", "float_matches_exact"}
        assert all({"name", "passed", "detail"} <= c.keys() for c in task["checks"])
        planning = task["planning"]
        for policy in ("random", "cmac_q", "qmdp", "pbvi", "mdp"):
            assert {"mean", "ci95", "episodes"} <= planning[policy].keys()
            lo, hi = planning[policy]["ci95"]
            assert lo <= planning[policy]["mean"] <= hi
    transfer = data["transfer"]
    for key in ("target_q_learning", "core_test_projection", "validating_test_projection"):
        assert {"mean", "ci95", "episodes"} <= transfer[key].keys()
    assert "all checks passed" in result.stdout


def test_check_pomdp_file_is_one_task_named_after_the_file(tmp_path):
    out = tmp_path / "tiger.json"
    result = run("check", "data/pomdp-files/tiger.aaai.POMDP", "--json", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert [t["name"] for t in data["tasks"]] == ["tiger.aaai"]
    assert data["tasks"][0]["rank"] == 2 and data["tasks"][0]["role"] is None


def test_check_fails_with_status_1_when_adl_stops_early(tmp_path):
    spec = tmp_path / "counter.yaml"
    spec.write_text(
        "tasks:\n"
        "  - name: counter\n"
        "    pomdp:\n"
        "      states: [c0, c1, c2, c3, c4, c5]\n"
        "      actions: [tick]\n"
        "      observations: [quiet, ring]\n"
        "      start: {c0: 1}\n"
        "      T:\n"
        "        tick: {c0: {c1: 1}, c1: {c2: 1}, c2: {c3: 1}, c3: {c4: 1}, c4: {c5: 1}, c5: {c0: 1}}\n"
        "      O:\n"
        "        tick: {c0: {quiet: 1}, c1: {quiet: 1}, c2: {quiet: 1}, c3: {quiet: 1}, c4: {quiet: 1}, c5: {ring: 1}}\n"
    )
    out = tmp_path / "counter.json"
    result = run("check", str(spec), "--json", str(out))
    assert result.returncode == 1, result.stdout + result.stderr
    task = json.loads(out.read_text())["tasks"][0]
    assert task["rank"] == 6 and task["adl_rank"] == 1
    verdicts = {c["name"]: c["passed"] for c in task["checks"]}
    assert verdicts["adl_complete"] is False and verdicts["psr_equals_pomdp"] is True


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("check", "data/pomdp-files/1d.POMDP"), "1d.POMDP:13"),
        (("check", "no/such/spec.yaml"), "no/such/spec.yaml"),
        (("predict", "data/pomdp-files/tiger.aaai.POMDP", "--test", "lisen:tiger-left"), "did you mean 'listen'"),
        (("predict", "specs/set2.yaml", "--test", "(S2-1(E1-1)"), "at character 6"),
    ],
)
def test_bad_input_is_one_line_exit_2_no_traceback(args, needle):
    result = run(*args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], result.stderr


def test_bad_spec_names_file_line_and_key(tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text("tasks:\n  - name: t\n    maze: |\n      S.P\n    rol: target\n")
    result = run("check", str(spec))
    assert result.returncode == 2
    assert f"{spec}:5" in result.stderr and "did you mean 'role'" in result.stderr


def test_renormalise_option_loads_1d():
    result = run("check", "data/pomdp-files/1d.POMDP", "--renormalise", "--no-planning")
    assert result.returncode == 0, result.stderr


def test_predict_prints_the_exact_fraction_from_both_models():
    result = run(
        "predict", "data/pomdp-files/tiger.aaai.POMDP", "--history", "listen:tiger-left", "--test", "listen:tiger-left"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("149/200") == 2


def test_predict_in_paper_notation_on_set2():
    result = run("predict", "specs/set2.yaml", "--test", "(S2-1)^2(E1-1)^2")
    assert result.returncode == 0, result.stderr
    assert "POMDP target" in result.stdout and "PSR (rank 8)" in result.stdout


def test_export_round_trips(tmp_path):
    out = tmp_path / "target.POMDP"
    result = run("export", "specs/set2.yaml", "--task", "target", "-o", str(out))
    assert result.returncode == 0, result.stderr
    check = run("check", str(out), "--no-planning")
    assert check.returncode == 0, check.stderr


def _without_timings(data):
    if isinstance(data, dict):
        return {
            k: _without_timings(v)
            for k, v in data.items()
            if k not in ("seconds", "training_seconds", "decision_ms", "provenance")
        }
    if isinstance(data, list):
        return [_without_timings(v) for v in data]
    return data


def test_same_seed_same_results(tmp_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / f"{name}.json"
        result = run("check", "specs/examples/tiny-maze.yaml", "--seed", "11", "--json", str(out))
        assert result.returncode == 0, result.stderr
        runs.append(_without_timings(json.loads(out.read_text())))
    assert runs[0] == runs[1]
    other = tmp_path / "c.json"
    run("check", "specs/examples/tiny-maze.yaml", "--seed", "12", "--json", str(other))
    assert _without_timings(json.loads(other.read_text())) != runs[0]


def test_check_out_writes_results_and_markdown(tmp_path):
    out = tmp_path / "out"
    result = run("check", "specs/examples/tiny-maze.yaml", "--quick", "--out", str(out), "--json", str(tmp_path / "r.json"))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["report.md", "results.json"]
    assert json.loads((out / "results.json").read_text()) == json.loads((tmp_path / "r.json").read_text())
    markdown = (out / "report.md").read_text()
    assert "| task | role | \\|S\\| |" in markdown and "## Transfer" in markdown
