"""Reports name the git commit of the psrverify that ran them, or say that it was not a checkout."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow  # the command line as a subprocess
SPEC = ROOT / "specs/examples/tiny-maze.yaml"


def _check(source: Path, cwd: Path, out: Path) -> dict:
    result = subprocess.run(
        [sys.executable, "-m", "psrverify", "check", str(SPEC), "--out", str(out), "--json", "-"],
        cwd=cwd, capture_output=True, text=True, timeout=600,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(source)},
    )
    assert result.returncode == 0, result.stderr
    assert Path(json.loads(result.stdout)["source"]).name == SPEC.name  # psrverify from `source` ran
    return json.loads(result.stdout)["provenance"]["git"]


def test_a_checkout_names_its_commit(tmp_path: Path) -> None:
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    status = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                            capture_output=True, text=True, check=True)
    git = _check(ROOT, tmp_path, tmp_path / "r")  # run from another folder: the commit is the source tree's
    assert git == {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}
    assert f"Git commit: `{head.stdout.strip()}`" in (tmp_path / "r" / "report.md").read_text()


def test_a_copy_outside_any_checkout_says_so(tmp_path: Path) -> None:
    source = tmp_path / "site"
    shutil.copytree(ROOT / "psrverify", source / "psrverify", ignore=shutil.ignore_patterns("__pycache__"))
    elsewhere = tmp_path / "project"  # run from another project's checkout: its commit is not psrverify's
    elsewhere.mkdir()
    for words in (["init", "-q"], ["commit", "-q", "--allow-empty", "-m", "other"]):
        subprocess.run(["git", "-C", str(elsewhere), "-c", "user.name=t", "-c", "user.email=t@t", *words], check=True)
    git = _check(source, elsewhere, tmp_path / "r")
    assert git == {"commit": None, "reason": "not a git checkout"}
    assert "Git commit: none (not a git checkout)." in (tmp_path / "r" / "report.md").read_text()
