"""A saved PSR used on its own (issue 19): ``check PSR.json`` runs the checks that need no
POMDP and names the shortest failing test, ``predict PSR.json`` predicts from it alone, and an
entry edited by hand is refused as edited (exit 2, one line)."""

import json
import os
import subprocess
import sys
from fractions import Fraction as F
from pathlib import Path

import pytest

from psrverify.psr.io import content_checksum

ROOT = Path(__file__).resolve().parents[2]
ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}

pytestmark = pytest.mark.slow


def run(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "psrverify", *args], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=ENV)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("psr")
    done = run("check", "tiger.aaai", "--quick", "--no-planning", "--psr-out", str(folder / "tiger.json"))
    assert done.returncode == 0, done.stderr
    return folder / "tiger.json"


def _one_error_line(done):
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and len(lines[0]) <= 300, done.stderr
    return lines[0]


def test_a_saved_psr_passes_its_own_checks_and_predicts_what_the_model_does(saved, tmp_path):
    from psrverify import schemas

    done = run("check", str(saved), "--json", str(tmp_path / "c.json"))
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "c.json").read_text())
    schemas.validate("psr-check", data)
    assert data["passed"] and data["exact"] and data["tests"] == 6 + 36 + 216 + 1296 and data["max_gap"] == 0
    done = run("predict", str(saved), "--test", "listen:tiger-left", "--history", "listen:tiger-left", "--json", "-")
    data = json.loads(done.stdout)
    schemas.validate("psr-predict", data)
    assert data["exact"] == "149/200"  # the model's P(listen:left | listen:left), by hand: (0.85^2 + 0.15^2) / 2 / 0.5


def test_an_entry_edited_by_hand_is_refused_as_edited(saved, tmp_path):
    doc = json.loads(saved.read_text())
    doc["M"][0][0][0][0] = "1/7"
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    for args in (("check", str(edited)), ("predict", str(edited), "--test", "listen:tiger-left"),
                 ("distance", "tiger.aaai", str(edited))):
        line = _one_error_line(run(*args))
        assert "checksum: the file was edited after it was written" in line


def test_a_psr_whose_predictions_leave_the_unit_interval_fails_at_its_shortest_test(saved, tmp_path):
    doc = json.loads(saved.read_text())
    # m of (listen, tiger-left) times 5/2: P(listen:tiger-left) = 5/4 at the start, the shortest bad test.
    doc["m"][0][0] = [str(F(x) * F(5, 2)) for x in doc["m"][0][0]]
    doc["checksum"] = content_checksum(doc)  # a consistent file of a wrong PSR: the checks speak
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    done = run("check", str(bad), "--json", str(tmp_path / "b.json"))
    assert done.returncode == 1, done.stderr
    data = json.loads((tmp_path / "b.json").read_text())
    assert not data["passed"] and data["first_invalid"] == "listen:tiger-left"
    assert data["first_unbalanced"] == {"test": "ε", "action": "listen"}


def test_a_fifo_named_like_a_saved_psr_is_refused_without_blocking(tmp_path):
    # Each command reads a saved PSR once, through the bounded reader: a FIFO is never opened
    # (an earlier peek at its first bytes opened it and waited for a writer).
    pipe = tmp_path / "pipe.json"
    os.mkfifo(pipe)
    for args in (("check", str(pipe)), ("predict", str(pipe), "--test", "listen:tiger-left"),
                 ("distance", "tiger.aaai", str(pipe))):
        line = _one_error_line(run(*args))
        assert "FIFO" in line and "expected a regular file" in line
