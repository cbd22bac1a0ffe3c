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
    "fig3_similarity.pdf", "fig4_generations.pdf", "fig5_population.pdf",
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
    markdown = (out / "report.md").read_text()
    assert "## Claims of the paper against this run" in markdown
    for stem in ("fig3_similarity", "fig4_generations", "fig5_population"):  # each figure embedded, its vectors linked
        assert f"]({stem}.png)" in markdown and f"]({stem}.pdf)" in markdown and f"]({stem}.svg)" in markdown
    assert "Git commit: `" in markdown and data["provenance"]["git"]["commit"]  # run from this checkout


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



# ------------------------------------------------------- partial results
#: ``reproduce`` whose sweep jobs from index FINISH on never end (they sleep), so that an
#: interrupt lands after a known set of jobs finished; each finished job leaves a mark.
STALLING = """
import pathlib, sys, time
import psrverify.experiments.sweeps as sweeps
marks, finish = pathlib.Path(sys.argv[1]), int(sys.argv[2])
original = sweeps.run_sweep_job
def job(setup, j):
    if j.index >= finish:
        time.sleep(600)
    out = original(setup, j)
    (marks / f"done-{j.index}").touch()
    return out
sweeps.run_sweep_job = job
sys.argv = ["psrverify", *sys.argv[3:]]
from psrverify.cli import run
run()
"""
#: Jobs that finish: the references and the first setting (Fig. 4 at 1 generation), 2 trials each.
FINISH = 4


def _stalled_reproduce(tmp_path: Path, out: Path) -> subprocess.Popen[str]:
    marks = tmp_path / "marks"
    marks.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-c", STALLING, str(marks), str(FINISH), "reproduce", "specs/examples/tiny-maze.yaml",
         "--quick", "--workers", "2", "--seed", "3", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=_as_in_a_terminal,
    )
    deadline = time.monotonic() + 120
    while len(list(marks.iterdir())) < FINISH:
        if proc.poll() is not None or time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"the first {FINISH} sweep jobs never finished: {proc.communicate()}")
        time.sleep(0.05)
    time.sleep(1.0)  # their results reach the parent
    return proc


def _finish(proc: subprocess.Popen[str]) -> str:
    try:
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    deadline = time.monotonic() + 5
    while _group_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _group_members(proc.pid) == []  # no worker left behind
    assert "Traceback" not in stderr, stderr
    return stderr


def _check_partial_folder(out: Path, reason: str, *, figures: bool = True) -> dict:
    names = {p.name for p in out.iterdir()}
    assert names <= FILES, names  # no temporary file
    assert {"report.md", "results.json", "simi.dat"} <= names
    if figures:
        assert {"fig3_similarity.png", "fig3_similarity.svg"} <= names
    # Fig. 4 has one of its two points, Fig. 5 none: neither figure nor table is written
    assert not names & {"popcons.dat", "itercons.dat", "fig4_generations.png", "fig5_population.svg"}
    data = json.loads((out / "results.json").read_text())
    assert data["partial"] is True and data["provenance"]["partial"] is True
    assert data["stopped"]["reason"] == reason and data["stopped"]["during"] == "the sweeps"
    assert data["sweeps"]["target_q_learning"]["trials"] == 2
    (point,) = data["sweeps"]["generations"]
    assert (point["population"], point["generations"], point["result"]["trials"]) == (6, 1, 2)
    assert data["sweeps"]["population"] == [] and data["sweeps"]["pbvi"] is not None
    assert "references (target Q-learning, core-test projection, random, PBVI)" in data["finished"]
    assert "Algorithm 3, product fitness, population 6, 1 generations" in data["finished"]
    assert "Algorithm 3, product fitness, population 6, 3 generations: 0 of 2 trials" in data["missing"]
    markdown = (out / "report.md").read_text()
    assert "**Partial results**" in markdown and "## Partial run" in markdown
    assert "| 1 | " in markdown.split("## Fig. 4")[1].split("##")[0]  # the finished point's row
    return data


def test_ctrl_c_mid_sweep_writes_what_finished(tmp_path):
    out = tmp_path / "out"
    proc = _stalled_reproduce(tmp_path, out)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the parent and its workers
    t0 = time.monotonic()
    stderr = _finish(proc)
    assert time.monotonic() - t0 < 30
    assert proc.returncode == 130, stderr
    assert "psrverify: interrupted (Ctrl-C); writing what finished to" in stderr
    assert "wrote the finished part to" in stderr and "marked partial" in stderr
    _check_partial_folder(out, "interrupted")


def test_sigterm_mid_sweep_writes_what_finished_and_exits_143(tmp_path):
    out = tmp_path / "out"
    proc = _stalled_reproduce(tmp_path, out)
    proc.send_signal(signal.SIGTERM)  # a batch scheduler's stop, to the parent only
    stderr = _finish(proc)
    assert proc.returncode == 143, stderr
    assert "terminated (SIGTERM)" in stderr
    _check_partial_folder(out, "terminated")


def _whole(path: Path) -> bool:
    data = path.read_bytes()
    if path.suffix == ".png":
        return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")
    if path.suffix == ".svg":
        return data.rstrip().endswith(b"</svg>")
    if path.suffix == ".pdf":
        return data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF")
    if path.suffix == ".json":
        return isinstance(json.loads(data), dict)
    return data.endswith(b"\n") and len(data.splitlines()) >= 2


@pytest.mark.parametrize("gap", [0.05, 0.4])
def test_ctrl_c_twice_leaves_whole_files_and_no_workers(tmp_path, gap):
    out = tmp_path / "out"
    proc = _stalled_reproduce(tmp_path, out)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(gap)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    stderr = _finish(proc)
    assert proc.returncode == 130, stderr
    names = [p.name for p in out.iterdir()] if out.exists() else []
    assert set(names) <= FILES, names
    assert all(_whole(out / name) for name in names), names
    if "results.json" in names:  # the numbers are written before the (slow) figures
        _check_partial_folder(out, "interrupted", figures=False)
        assert "interrupted again while writing" in stderr or "wrote the finished part" in stderr


def _reproduce_tiny(out: Path) -> int:
    """``reproduce`` of the tiny maze in this process (quick, one worker, seed 3) into ``out``."""
    from psrverify.cli import main

    return main(["reproduce", "specs/examples/tiny-maze.yaml", "--quick", "--workers", "1", "--seed", "3",
                 "--out", str(out)])


def test_a_failed_sweep_job_writes_what_finished_and_exits_1(tmp_path, monkeypatch, capsys):
    import psrverify.experiments.sweeps as sweeps

    original = sweeps.run_sweep_job

    def job(setup, j):
        if j.index == 5:  # the second setting's second trial
            raise RuntimeError("a bug in trial 1")
        return original(setup, j)

    monkeypatch.setattr(sweeps, "run_sweep_job", job)
    out = tmp_path / "out"
    status = _reproduce_tiny(out)
    stderr = capsys.readouterr().err
    assert status == 1, stderr
    first, second, *rest = stderr.splitlines()
    assert first == "psrverify: error: sweep job 5 (trial 1, product P=6 G=3) failed: RuntimeError: a bug in trial 1"
    assert second.startswith(f"psrverify: wrote the finished part to {out}/, marked partial")
    assert "results.json, stopped.traceback" in second and rest == [] and "Traceback" not in stderr
    data = json.loads((out / "results.json").read_text())
    assert data["stopped"]["reason"] == "failed" and data["stopped"]["message"] == first[len("psrverify: error: "):]
    assert "RuntimeError: a bug in trial 1" in data["stopped"]["traceback"]
    assert "Algorithm 3, product fitness, population 6, 3 generations: 1 of 2 trials" in data["missing"]
    assert len(data["sweeps"]["generations"]) == 1 and "popcons.dat" not in {p.name for p in out.iterdir()}


def test_an_interrupt_inside_an_import_while_writing_still_exits_130(tmp_path, monkeypatch, capsys):
    """A Ctrl-C landing inside matplotlib's import while the figures are written can come out
    as another error raised by the importing code; it is still an interrupt (exit 130, one
    line), not an internal error (exit 3)."""
    from psrverify import report

    def interrupted_import(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise RuntimeError("module 'matplotlib' partially initialised") from None  # as an import may

    monkeypatch.setattr(report, "write_reproduce_folder", interrupted_import)
    out = tmp_path / "out"
    status = _reproduce_tiny(out)
    stderr = capsys.readouterr().err
    assert status == 130, stderr
    assert stderr.strip().splitlines()[-1] == f"psrverify: interrupted while writing {out}/: nothing was written"
    assert "Traceback" not in stderr


def test_a_real_error_while_writing_is_not_taken_for_an_interrupt(tmp_path, monkeypatch):
    from psrverify import report

    def broken(*args, **kwargs):
        raise RuntimeError("a bug in the writer")

    monkeypatch.setattr(report, "write_reproduce_folder", broken)
    status = _reproduce_tiny(tmp_path / "out")
    assert status not in (0, 130, 143)
