"""``reproduce`` on a tiny spec writes every report file, atomically."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow  # a subprocess run of reproduce (cli helper: -m "not slow" deselects it)
FILES = {
    "report.md", "results.json", "simi.dat", "popcons.dat", "itercons.dat",
    "fig3_similarity.png", "fig4_generations.png", "fig5_population.png",
    "fig3_similarity.svg", "fig4_generations.svg", "fig5_population.svg",
    "simi_paper.dat", "simi_product.dat", "simi_cosine.dat", "simi_distance.dat",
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


#: A spec whose sweep jobs each train for a few seconds, so an interrupt lands mid-sweep.
SLOW_SPEC = """name: slow-tiny
pocman:
  sensors: [W, E]
tasks:
  - name: source
    role: source
    maze: |
      S.P
  - name: target
    role: target
    maze: |
      S.P
validating_tests: ["(E2-1)", "(W1-1)"]
planning:
  trajectories: 1000
  trajectory_length: 50
  episodes: 10
  episode_steps: 20
genetic: {population: 6, generations: 3, max_length: 3}
experiment: {trials: 2, episodes: 4, generations_sweep: [1, 2], population_sweep: [4], exhaustive_length: 2}
"""


def _group_members(pgid: int) -> list[int]:
    """Live processes of a process group (psutil if installed, else /proc)."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil is in the test environment
        members = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    stat = (entry / "stat").read_text()
                except OSError:
                    continue
                fields = stat.rsplit(")", 1)[1].split()
                if int(fields[2]) == pgid and fields[0] != "Z":
                    members.append(int(entry.name))
        return members
    out = []
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except (ProcessLookupError, psutil.Error):
            continue
    return out


def test_one_ctrl_c_stops_reproduce_and_its_workers(tmp_path):
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "psrverify", "reproduce", str(spec), "--quick", "--workers", "2", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=_as_in_a_terminal,
    )
    pgid = proc.pid
    try:
        deadline = time.monotonic() + 120
        while len(_group_members(pgid)) < 3:  # the parent and its two workers
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.05)
        time.sleep(0.5)
        os.killpg(pgid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group, once
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=10)
        assert time.monotonic() - t0 < 10
    finally:
        if proc.poll() is None:
            os.killpg(pgid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    deadline = time.monotonic() + 5
    while _group_members(pgid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _group_members(pgid) == []  # no worker left behind
    leftovers = [p.name for p in out.iterdir()] if out.exists() else []
    assert all(name in FILES for name in leftovers), leftovers  # no temporary or partial file


def _as_in_a_terminal() -> None:
    """Ctrl-C's default action in the child, as a command typed at a terminal has it.

    A test suite started in the background (``cmd &`` in a script, a CI runner) inherits
    SIGINT *ignored*, and an ignored signal stays ignored across exec: the child would
    then rightly never see the Ctrl-C this test sends.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)

