"""``--validating auto`` and ``validating_tests: auto`` from the command line."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the CLI as a subprocess

ROOT = Path(__file__).resolve().parents[2]
ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args], cwd=ROOT, capture_output=True, text=True, timeout=600, env=ENV
    )


def test_check_validating_auto_reports_both_sets(tmp_path):
    out = tmp_path / "set2.json"
    result = run("check", "specs/set2.yaml", "--quick", "--validating", "auto", "--json", str(out))
    assert result.returncode == 0, result.stderr
    choice = json.loads(out.read_text())["transfer"]["validating_choice"]
    assert choice["in_use"] == "auto" and choice["chosen"]["criterion"] == "separation"
    assert len(choice["chosen"]["tests"]) == 4 and len(choice["hand_coded"]) == 4
    assert choice["oracle"]["oracle"] is True and "oracle" in choice["oracle"]["label"]
    # the hand-coded tests are noise from every source state; the chosen ones are not
    assert max(t["value"] for t in choice["hand_coded"]) < 0.0022 < min(t["value"] for t in choice["chosen"]["tests"])
    assert "Validating tests: chosen, hand-coded, oracle" in result.stdout


def test_bad_auto_settings_exit_2_with_file_line_key(tmp_path):
    text = (ROOT / "specs" / "set2.yaml").read_text(encoding="utf-8")
    head, tail = text.split("validating_tests:")[0], text.split("\nprobe_state:")[1]
    spec = tmp_path / "bad.yaml"
    spec.write_text(head + "validating_tests:\n  auto: {count: 0}\nprobe_state:" + tail, encoding="utf-8")
    line = head.count("\n") + 2
    result = run("check", str(spec), "--no-planning")
    assert result.returncode == 2
    assert f"{spec}:{line}: validating_tests.auto.count" in result.stderr and "count=0" in result.stderr
    result = run("check", "specs/set2.yaml", "--validating", "sometimes")
    assert result.returncode == 2 and "--validating" in result.stderr
