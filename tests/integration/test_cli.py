"""The command line as a user runs it: a subprocess, its exit status, its output."""

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from psrverify.schemas import validate

pytestmark = pytest.mark.slow  # every test here runs the CLI as a subprocess (deselect: -m "not slow")

ROOT = Path(__file__).resolve().parents[2]
CONTRACT_TASK_KEYS = {
    "name", "role", "states", "actions", "observations", "rank", "adl_rank", "float_rank", "core_tests", "checks",
}


def run(*args: str, cwd: Path = ROOT, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env=env or {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)},
    )


def test_check_set2_json_has_the_contract_and_the_designed_ranks(tmp_path):
    out = tmp_path / "set2.json"
    result = run("check", "specs/set2.yaml", "--json", str(out), "--quick")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    validate("check", data)  # facts, planning, transfer with its mappings: psrverify/schemas/check.schema.json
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
            if k not in ("seconds", "training_seconds", "decision_ms", "provenance", "command")  # command: names the output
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


# ------------------------------------------------------------ exit codes
TIGER = "data/pomdp-files/tiger.aaai.POMDP"
BASE_ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), result.stderr
    return lines[0]


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120, env=BASE_ENV)


def test_internal_error_is_exit_3_with_summary_then_traceback():
    result = _python(
        "import psrverify.cli as c\n"
        "def boom(*a): raise ZeroDivisionError('a bug')\n"
        "c.COMMANDS['predict'] = boom\n"
        f"raise SystemExit(c.main(['predict', {TIGER!r}, '--test', 'listen:tiger-left']))"
    )
    assert result.returncode == 3
    first, *rest = result.stderr.splitlines()
    assert first == "psrverify: internal error (a bug, please report it): ZeroDivisionError: a bug"
    assert rest[0].startswith("Traceback") and "ZeroDivisionError: a bug" in rest[-1]


def test_invalid_argument_reaching_the_cli_is_a_bug_exit_3():
    result = _python(
        "import psrverify.cli as c\n"
        "from psrverify.errors import InvalidArgument\n"
        "def misuse(*a): raise InvalidArgument('episodes must be >= 2, got 1')\n"
        "c.COMMANDS['export'] = misuse\n"
        f"raise SystemExit(c.main(['export', {TIGER!r}, '-o', '/dev/null']))"
    )
    assert result.returncode == 3 and "internal error (a bug" in result.stderr.splitlines()[0]


def test_keyboard_interrupt_anywhere_is_exit_130():
    result = _python(
        "import psrverify.cli as c\n"
        "def stop(*a): raise KeyboardInterrupt\n"
        "c.COMMANDS['check'] = stop\n"
        f"raise SystemExit(c.main(['check', {TIGER!r}]))"
    )
    assert result.returncode == 130 and result.stderr.strip() == "psrverify: interrupted"


def test_sigint_during_check_exits_130_quickly():
    process = subprocess.Popen(
        [sys.executable, "-m", "psrverify", "check", "specs/set2.yaml"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=BASE_ENV,
        # As typed at a terminal: a suite started in the background inherits SIGINT ignored.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(2.0)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=10)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "psrverify: interrupted" in stderr


def test_closed_stdout_is_quiet_exit_141():
    process = subprocess.Popen(
        [sys.executable, "-m", "psrverify", "check", TIGER, "--no-planning"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**BASE_ENV, "COLUMNS": "40"},
    )
    assert process.stdout is not None and process.stderr is not None
    process.stdout.readline()
    process.stdout.close()  # as `| head -1` does
    stderr = process.stderr.read().decode()
    process.wait(timeout=60)
    assert process.returncode == 141 and stderr == ""


# -------------------------------------------------------------- arguments
@pytest.mark.parametrize("seed", ["-1", str(2**63), "1.5", "x"])
def test_bad_seed_is_one_line(seed):
    line = _one_error_line(run("check", TIGER, "--seed", seed))
    assert "--seed" in line and "non-negative integer below 2**63" in line


def test_largest_seed_is_accepted():
    result = run("check", TIGER, "--seed", str(2**63 - 1), "--no-planning")
    assert result.returncode == 0, result.stderr


def test_argparse_errors_are_one_line():
    for args in (("check",), ("bogus",), ("predict", TIGER), ("check", TIGER, "--bogus")):
        line = _one_error_line(run(*args))
        assert "--help" in line


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("check", TIGER, "--length", "1000"), ("--length 1000", "max_length", "--max-length")),
        (("check", "specs/set2.yaml", "--length", "5"), ("--length 5", "max_predictions", "--max-predictions")),
        (("predict", "specs/set2.yaml", "--test", "(N0-1)^201"), ("--test", "201 steps", "--max-length")),
        (("predict", "specs/set2.yaml", "--test", "(N0-1)^5", "--max-length", "4"), ("--test", "--max-length")),
        (("predict", "specs/set2.yaml", "--history", "(N0-1)^300", "--test", "(N0-1)"), ("--history", "--max-length")),
    ],
)
def test_expensive_requests_are_refused_up_front_naming_the_flag(args, needles):
    started = time.monotonic()
    line = _one_error_line(run(*args))
    assert all(n in line for n in needles), line
    assert time.monotonic() - started < 30


def test_a_dense_pomdp_file_over_max_entries_is_refused_with_exit_2(tmp_path):
    # 5000 states with uniform T rows store 25 million nonzero entries: over the default 20 million.
    path = tmp_path / "dense.POMDP"
    path.write_text("states: 5000\nactions: 1\nobservations: 2\nT: * uniform\nO: * uniform\n")
    started = time.monotonic()
    line = _one_error_line(run("check", str(path), "--no-planning"))
    assert f"{path}:4:" in line and "25000000 nonzero exact entries" in line and "--max-entries" in line, line
    assert time.monotonic() - started < 30
    help_text = run("check", "--help").stdout
    assert "nonzero entries" in " ".join(help_text.split())


def test_raised_limit_lets_the_request_through():
    result = run("predict", "specs/set2.yaml", "--test", "(N0-1)^250", "--max-length", "300")
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize(("flag", "other"), [("--test", "--history"), ("--history", "--test")])
def test_notation_errors_name_the_flag(flag, other):
    args = {flag: "(S2-1", other: "(S2-1)"}
    line = _one_error_line(run("predict", "specs/set2.yaml", *[x for kv in args.items() for x in kv]))
    assert line.startswith(f"psrverify: error: {flag}") and other not in line


# ----------------------------------------------------------- output paths
@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: str(tmp), "is a directory"),
        (lambda tmp: str(tmp / "file.txt" / "x.json"), "is a file, not a folder"),
        (lambda tmp: str(tmp / "missing" / "x.json"), "does not exist"),
        (lambda tmp: "/proc/psrverify.json", "kernel file system"),
        (lambda tmp: "/sys/psrverify.json", "kernel file system"),
        (lambda tmp: "/dev/full", "no space left on device"),
        (lambda tmp: "", "expected a file name or '-'"),
    ],
)
@pytest.mark.parametrize("command", ["predict", "export"])
def test_unusable_output_paths_are_one_line_exit_2(tmp_path, make, needle, command):
    (tmp_path / "file.txt").write_text("keep")
    path = make(tmp_path)
    args = {
        "predict": ("predict", TIGER, "--test", "listen:tiger-left", "--json", path),
        "export": ("export", TIGER, "-o", path),
        "check": ("check", TIGER, "--no-planning", "--json", path),
    }[command]
    line = _one_error_line(run(*args))
    assert needle in line, line
    assert (tmp_path / "file.txt").read_text() == "keep" and not (tmp_path / "missing").exists()


def test_bad_output_is_refused_before_the_work(tmp_path):
    result = run("check", "specs/set2.yaml", "--json", str(tmp_path / "missing" / "x.json"))
    _one_error_line(result)
    assert result.stdout == ""  # nothing ran


def test_json_dash_is_pure_json_on_stdout():
    result = run("predict", TIGER, "--history", "listen:tiger-left", "--test", "listen:tiger-left", "--json", "-")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data) == {"schema_version", "psrverify", "command", "model", "task", "history", "test", "pomdp", "psr", "equal"}
    assert data["schema_version"] == "psrverify-predict/1" and data["command"][-2:] == ["--json", "-"]
    assert data["pomdp"] == {"exact": "149/200", "float": 0.745}
    assert data["psr"] == {"exact": "149/200", "float": 0.745, "rank": 2} and data["equal"] is True
    assert "Prediction" in result.stderr  # the table went to stderr


def test_check_json_dash_is_pure_json():
    result = run("check", TIGER, "--no-planning", "--json", "-")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["passed"] is True and data["provenance"]["command"].endswith("--json -")


def test_export_dash_writes_the_file_to_stdout(tmp_path):
    result = run("export", TIGER, "-o", "-")
    assert result.returncode == 0 and result.stdout.lstrip().startswith(("#", "discount", "values", "states"))
    (tmp_path / "t.POMDP").write_text(result.stdout)
    assert run("check", str(tmp_path / "t.POMDP"), "--no-planning").returncode == 0


def test_dev_stdout_is_written_through_never_replaced(tmp_path):
    out = tmp_path / "out.json"
    with out.open("w") as handle:
        result = subprocess.run(
            [sys.executable, "-m", "psrverify", "predict", TIGER, "--test", "listen:tiger-left", "--json", "/dev/stdout"],
            cwd=ROOT, stdout=handle, stderr=subprocess.PIPE, text=True, timeout=120, env=BASE_ENV,
        )
    assert result.returncode == 0, result.stderr
    assert os.path.islink("/dev/stdout")
    text = out.read_text()
    assert "Prediction" in text and json.loads(text[text.index("{"):])["equal"] is True


def test_symlinked_output_keeps_the_link(tmp_path):
    real = tmp_path / "real.POMDP"
    real.write_text("old")
    link = tmp_path / "link.POMDP"
    link.symlink_to(real)
    assert run("export", TIGER, "-o", str(link)).returncode == 0
    assert link.is_symlink() and "states" in real.read_text()


def test_export_honours_the_umask(tmp_path):
    out = tmp_path / "t.POMDP"
    result = subprocess.run(
        ["sh", "-c", f"umask 027 && {sys.executable} -m psrverify export {TIGER} -o {out}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120, env=BASE_ENV,
    )
    assert result.returncode == 0, result.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o640


def test_check_out_creates_one_folder_not_its_parents(tmp_path):
    line = _one_error_line(run("check", TIGER, "--no-planning", "--out", str(tmp_path / "a" / "b")))
    assert "--out" in line and "does not exist" in line
    assert run("check", TIGER, "--no-planning", "--out", str(tmp_path / "a")).returncode == 0
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["report.md", "results.json"]


def test_reproduce_refuses_a_spec_name_that_leaves_reports(tmp_path):
    spec = tmp_path / "evil.yaml"
    spec.write_text((ROOT / "specs/examples/tiny-maze.yaml").read_text().replace("name: tiny-maze", "name: ../../evil"))
    if "../../evil" not in spec.read_text():
        spec.write_text("name: ../../evil\n" + spec.read_text())
    line = _one_error_line(run("reproduce", str(spec), "--quick", cwd=tmp_path, env={**BASE_ENV}))
    # Refused where it is written (the spec's name: line), before anything runs.
    assert ": name: the spec name '../../evil' is not a plain name" in line and not (tmp_path.parent / "evil").exists()


# ------------------------------------------------------- help and version
def test_version_and_help():
    version = run("--version")
    assert version.returncode == 0 and version.stdout.startswith("psrverify ")
    help_ = run("--help")
    assert help_.returncode == 0
    assert "exit status:" in help_.stdout and "130" in help_.stdout and "examples:" in help_.stdout


def test_every_argument_has_help():
    from psrverify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if a.choices and isinstance(a.choices, dict))
    missing = [
        f"{name} {action.dest}"
        for name, sub in subparsers.choices.items()
        for action in sub._actions
        if not action.help and action.dest != "help"
    ]
    assert missing == []


def test_tables_keep_names_readable_at_80_columns():
    result = run("check", "specs/examples/tiny-maze.yaml", "--quick", env={**BASE_ENV, "COLUMNS": "80"})
    assert result.returncode == 0, result.stderr
    assert max(len(line) for line in result.stdout.splitlines()) <= 80
    planning = result.stdout[result.stdout.index("Planning"):]
    assert "source-east" in planning and "source-west" in planning and "sourc…" not in result.stdout


def test_piped_output_without_columns_is_160_wide():
    result = run("check", "specs/examples/tiny-maze.yaml", "--no-planning", env=BASE_ENV)
    assert result.returncode == 0
    assert 80 < max(len(line) for line in result.stdout.splitlines()) <= 160


# ------------------------------------------- saved PSRs, equivalent, designs
def test_check_saves_the_psr_and_predict_and_equivalent_read_it(tmp_path):
    saved = tmp_path / "tiger.psr.json"
    done = run("check", TIGER, "--no-planning", "--psr-out", str(saved))
    assert done.returncode == 0, done.stderr
    assert saved.is_file() and saved.with_suffix(".npz").is_file()
    predicted = run("predict", TIGER, "--psr", str(saved), "--history", "listen:tiger-left",
                    "--test", "listen:tiger-left", "--json", "-")
    answer = json.loads(predicted.stdout)
    assert predicted.returncode == 0 and answer["psr"]["exact"] == answer["pomdp"]["exact"] == "149/200"
    proven = run("equivalent", TIGER, str(saved), "--json", "-")
    verdict = json.loads(proven.stdout)
    assert proven.returncode == 0 and verdict["equivalent"] and verdict["proof"] and verdict["counterexample"] is None
    other = _one_error_line(run("predict", "data/pomdp-files/paint.95.POMDP", "--psr", str(saved), "--test", "0:0"))
    assert "built from another model" in other


def test_equivalent_prints_a_distinguishing_pair_with_exit_1():
    done = run("equivalent", "specs/set2.yaml:source-1", "specs/set2.yaml", "--task-b", "source-2", "--json", "-")
    verdict = json.loads(done.stdout)
    assert done.returncode == 1 and not verdict["equivalent"]
    assert verdict["counterexample"] == {"history": "ε", "test": "(N0-1)", "p_a": "361/400", "p_b": "19/400"}


def test_designs_writes_the_json_contract_and_refuses_a_bad_scheduler():
    done = run("designs", "specs/set2.yaml", "--box", "2x2", "--workers", "1", "--json", "-")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    validate("designs", data)  # confirmed designs and their methods included
    assert {"spec", "box", "enumerated", "consistent", "designs", "summary"} <= set(data)
    assert set(data["enumerated"]) == {"source-1", "source-2", "target"}
    line = _one_error_line(run("designs", "specs/set2.yaml", "--box", "2x2", "--scheduler", "nonsense"))
    assert line.startswith("psrverify: error: --scheduler:")
    assert "expected ROWSxCOLUMNS" in _one_error_line(run("designs", "specs/set2.yaml", "--box", "4by4"))


def test_designs_checks_its_checkpoint_before_any_work(tmp_path):
    same = tmp_path / "same.json"
    line = _one_error_line(run("designs", "specs/set2.yaml", "--json", str(same), "--checkpoint", str(same)))
    assert line == "psrverify: error: --checkpoint: --json and --checkpoint name the same file"
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "psrverify-confirm-checkpoint/1", "key": {"seed": 9}, "designs": []}))
    line = _one_error_line(run("designs", "specs/set2.yaml", "--checkpoint", str(other)))
    assert "was written by another run: its spec_sha256 is" in line and line.startswith("psrverify: error: --checkpoint:")
    assert other.read_text().startswith('{"format"')  # refused, not overwritten
