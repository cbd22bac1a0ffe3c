"""Hostile paths and files at the command line (issue 22, classes 1, 4 and 8): arguments
checked before the work, outputs that cannot destroy each other, bounded and non-blocking
reads, error lines that reveal little and stay short, a report.md no input can inject into."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every test here runs the CLI as a subprocess

ROOT = Path(__file__).resolve().parents[2]
TIGER = str(ROOT / "data/pomdp-files/tiger.aaai.POMDP")
SET2 = str(ROOT / "specs/set2.yaml")
ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}
#: What every refusal here must take at most: none of them may start the work (or block).
QUICK = 60


def run(*args: str, cwd: Path = ROOT, timeout: float = QUICK) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=ENV
    )


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), result.stderr
    return lines[0]


def _saved_tiger(tmp_path: Path) -> Path:
    out = tmp_path / "tiger.json"
    result = run("check", TIGER, "--no-planning", "--psr-out", str(out))
    assert result.returncode == 0, result.stderr
    return out


# ------------------------------------------------ 1. arguments before the work
@pytest.mark.parametrize(("command", "flag"), [("designs", "--box"), ("reproduce", "--design-box")])
def test_a_box_over_25_cells_is_refused_while_parsing(command, flag):
    start = time.monotonic()
    line = _one_error_line(run(command, SET2, flag, "6x6", "--quick" if command == "reproduce" else "--confirm=0"))
    assert line.startswith(f"psrverify: error: {flag}: ") and "at most 25 cells" in line and "6x6 (36 cells)" in line
    assert time.monotonic() - start < 30  # refused at parsing: no spec loaded, no sweep run


def test_a_box_of_25_cells_is_still_accepted_by_the_parser():
    result = run("designs", SET2, "--box", "5x5", "--help")  # --help: parsed, nothing run
    assert result.returncode == 0, result.stderr


# --------------------------------------------------------- 1. --psr-out paths
def test_psr_out_npz_name_is_refused_before_the_work(tmp_path):
    out = tmp_path / "x.npz"
    line = _one_error_line(run("check", TIGER, "--no-planning", "--psr-out", str(out)))
    assert "--psr-out" in line and "ending in .json" in line
    assert list(tmp_path.iterdir()) == []


def test_psr_out_to_a_device_is_refused_and_nothing_is_created_beside_it():
    existed = os.path.lexists("/dev/null.npz")  # (a release before this fix made it)
    line = _one_error_line(run("check", TIGER, "--no-planning", "--psr-out", "/dev/null"))
    assert "--psr-out /dev/null" in line and "character device" in line
    assert existed or not os.path.lexists("/dev/null.npz")


@pytest.mark.parametrize(
    ("extra", "clash"),
    [
        (lambda d: ["--json", str(d / "x.json")], "--json"),
        (lambda d: ["--json", str(d / "x.npz")], "--json"),
        (lambda d: ["--out", str(d), "--json", str(d / "other.json")], "--out"),
    ],
)
def test_two_outputs_never_share_a_path(tmp_path, extra, clash):
    psr_out = tmp_path / ("results.json" if clash == "--out" else "x.json")
    (tmp_path / "keep").write_text("keep")
    before = sorted(p.name for p in tmp_path.iterdir())
    line = _one_error_line(run("check", TIGER, "--no-planning", "--psr-out", str(psr_out), *extra(tmp_path)))
    assert "--psr-out" in line and f"also written by {clash}" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # refused before anything was written


def test_a_symlinked_npz_onto_the_json_is_refused(tmp_path):
    (tmp_path / "x.npz").symlink_to(tmp_path / "x.json")
    line = _one_error_line(run("check", TIGER, "--no-planning", "--psr-out", str(tmp_path / "x.json")))
    assert "x.npz is also written by --psr-out" in line


def test_psr_out_without_suffix_saves_file_and_file_npz_both_readable(tmp_path):
    out = tmp_path / "tiger"
    result = run("check", TIGER, "--no-planning", "--psr-out", str(out))
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["format"] == "psrverify-psr/1"
    assert (tmp_path / "tiger.npz").read_bytes()[:2] == b"PK"  # a zip: numpy's .npz, not the JSON again
    again = run("predict", TIGER, "--test", "listen:tiger-left", "--psr", str(out), "--json", "-")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["psr"]["exact"] == "1/2"


# ------------------------------------------------- 2. bounded, non-blocking reads
@pytest.mark.parametrize("kind", ["/dev/zero", "symlink", "fifo"])
def test_predict_psr_refuses_devices_links_to_them_and_fifos_at_once(tmp_path, kind):
    path = {"/dev/zero": "/dev/zero", "symlink": str(tmp_path / "zero.json"), "fifo": str(tmp_path / "pipe.json")}[kind]
    if kind == "symlink":
        os.symlink("/dev/zero", path)
    if kind == "fifo":
        os.mkfifo(path)
    start = time.monotonic()
    line = _one_error_line(run("predict", TIGER, "--test", "listen:tiger-left", "--psr", path))
    assert line.startswith(f"psrverify: error: --psr {path}: is ") and "expected a regular file" in line
    assert ("FIFO" if kind == "fifo" else "character device") in line
    assert time.monotonic() - start < 30


@pytest.mark.parametrize("kind", ["/dev/zero", "symlink", "fifo"])
def test_reproduce_designs_refuses_devices_links_to_them_and_fifos_before_the_run(tmp_path, kind):
    path = {"/dev/zero": "/dev/zero", "symlink": str(tmp_path / "zero.json"), "fifo": str(tmp_path / "pipe.json")}[kind]
    if kind == "symlink":
        os.symlink("/dev/zero", path)
    if kind == "fifo":
        os.mkfifo(path)
    out = tmp_path / "report"
    line = _one_error_line(run("reproduce", SET2, "--quick", "--designs", path, "--out", str(out)))
    assert line.startswith(f"psrverify: error: --designs {path}: is ") and "expected a regular file" in line
    assert not out.exists()


def test_equivalent_refuses_a_json_symlink_to_dev_zero(tmp_path):
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    line = _one_error_line(run("equivalent", str(link), TIGER))
    assert "character device" in line and "expected a regular file" in line


def test_json_into_a_fifo_is_refused_before_the_work(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    result = run("predict", TIGER, "--test", "listen:tiger-left", "--json", str(fifo))
    line = _one_error_line(result)
    assert "--json" in line and "FIFO" in line and result.stdout == ""


def test_saved_psr_over_max_entries_is_refused_from_its_header(tmp_path):
    saved = _saved_tiger(tmp_path)
    doc = json.loads(saved.read_text())
    doc["rank"] = 1500  # 1500 + 6 x (1500^2 + 1500) entries; the lists are not even read
    big = tmp_path / "big.json"
    big.write_text(json.dumps(doc))
    start = time.monotonic()
    line = _one_error_line(run("predict", TIGER, "--test", "listen:tiger-left", "--psr", str(big), "--max-entries", "1000"))
    assert "--max-entries" in line and f"{1500 + 6 * (1500 * 1500 + 1500)} exact entries" in line
    assert time.monotonic() - start < 30


def test_saved_psr_not_utf8_or_nested_too_deep_is_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"format": "\xff"}')
    assert "not UTF-8" in _one_error_line(run("predict", TIGER, "--test", "listen:tiger-left", "--psr", str(bad)))
    bad.write_text("[" * 100_000 + "]" * 100_000)
    assert "nested too deeply" in _one_error_line(run("predict", TIGER, "--test", "listen:tiger-left", "--psr", str(bad)))


# ------------------------------------------------------- 3. what errors reveal
def test_pomdp_file_pointing_at_a_secret_never_prints_it(tmp_path):
    secret = "ghp_" + "S3cr3tT0k3n" * 4
    (tmp_path / "secret.txt").write_text(secret + "\n")
    (tmp_path / "spec.yaml").write_text("tasks:\n  - name: t\n    pomdp_file: secret.txt\n")
    line = _one_error_line(run("check", "spec.yaml", cwd=tmp_path))
    assert "not a .POMDP file" in line and "secret.txt:1" in line
    assert "ghp_" not in line and "S3cr" not in line


def test_an_alias_bomb_sized_message_is_one_line_of_at_most_300_characters(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text("tasks:\n  - name: t\n    pomdp_file: " + "a" * 100_000 + "\n")
    line = _one_error_line(run("check", str(spec)))
    assert len(line) <= 300
    assert line.startswith(f"psrverify: error: {spec}:3: tasks[0].pomdp_file: ") and "..." in line


def test_a_huge_argument_error_is_one_short_line():
    line = _one_error_line(run("check", TIGER, "--seed", "9" * 100_000))
    assert len(line) <= 300 and line.startswith("psrverify: error: --seed: expected a non-negative integer")
    assert line.endswith("(see 'psrverify check --help')")


def test_report_md_escapes_a_hostile_model_name(tmp_path):
    hostile = tmp_path / "<img src=x onerror=alert(1)>|`x`.POMDP"
    hostile.write_text(Path(TIGER).read_text())
    result = run("check", str(hostile), "--no-planning", "--out", str(tmp_path / "rep"))
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "rep" / "report.md").read_text()
    outside_code = text.replace(text[text.index("Regenerate with"):text.index("(from the folder")], "")
    assert "<img" not in outside_code and "&lt;img src=x onerror=alert(1)&gt;\\|\\`x\\`" in outside_code
    rows = [line for line in text.splitlines() if line.startswith("| &lt;img")]
    assert len(rows) >= 2 and rows[0].count(" | ") == 8  # the task row, then its checks: the name's | adds no column
    assert all(row.count(" | ") == 3 for row in rows[1:])


def test_psr_out_refuses_a_task_name_that_is_a_path_before_the_work(tmp_path):
    (tmp_path / "t.POMDP").write_text(Path(TIGER).read_text())
    (tmp_path / "spec.yaml").write_text(
        "tasks:\n  - name: \"a/b\"\n    pomdp_file: t.POMDP\n  - name: c\n    pomdp_file: t.POMDP\n"
    )
    line = _one_error_line(run("check", "spec.yaml", "--no-planning", "--psr-out", "o.json", cwd=tmp_path))
    assert line.startswith("psrverify: error: --psr-out: task 'a/b' cannot be part of a file name")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml", "t.POMDP"]
