"""``reproduce`` on a tiny spec writes every report file, atomically."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow  # a subprocess run of reproduce (cli helper: -m "not slow" deselects it)
FILES = {
    "report.md", "results.json", "simi.dat", "popcons.dat", "itercons.dat",
    "fig3_similarity.png", "fig4_generations.png", "fig5_population.png",
    "fig3_similarity.svg", "fig4_generations.svg", "fig5_population.svg",
    "simi_paper.dat", "simi_product.dat", "simi_cosine.dat",
}


def test_reproduce_tiny_spec_writes_every_file(tmp_path):
    out = tmp_path / "tiny"
    result = subprocess.run(
        [sys.executable, "-m", "psrverify", "reproduce", "specs/examples/tiny-maze.yaml", "--quick",
         "--out", str(out), "--workers", "1", "--seed", "3"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert {p.name for p in out.iterdir()} == FILES  # no temporary files left behind
    assert (out / "simi.dat").read_text().splitlines()[0] == "S $A$ $B$"
    assert (out / "popcons.dat").read_text().splitlines()[0] == "I $A$ A_lo A_hi"
    assert (out / "itercons.dat").read_text().splitlines()[0] == "P $A$ A_lo A_hi"
    simi_rows = (out / "simi.dat").read_text().splitlines()[1:]
    assert [row.split()[0] for row in simi_rows] == ["1", "2", "3"]  # the target's three cells
    data = json.loads((out / "results.json").read_text())
    assert data["seed"] == 3 and data["claims"]
    assert (out / "fig4_generations.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "## Claims of the paper against this run" in (out / "report.md").read_text()
