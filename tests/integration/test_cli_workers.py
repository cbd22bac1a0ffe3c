"""Local workers and Dask addresses as a user meets them: signals to the parent, a killed worker,
``--workers`` beyond its bound, scheduler addresses that cannot work.

Processes are found by reading ``/proc/*/cmdline`` (no psutil): every command here carries a
path unique to the test, which its forked workers share, so other psrverify runs on the
machine are never counted (nor killed).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="finds processes through /proc"),
]

ROOT = Path(__file__).resolve().parents[2]
ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}
#: A design sweep that runs for minutes on two workers: enumeration and screen in short chunks,
#: then six designs confirmed, each one job of 15-30 s.
LONG_DESIGNS = ("designs", "specs/set2.yaml", "--box", "3x3", "--confirm", "6", "--workers", "2")


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _ppid(pid: int) -> int:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return -1
    return int(stat.rsplit(")", 1)[1].split()[1])  # the command name may hold spaces and parentheses


def _pids() -> Iterator[int]:
    return (int(entry) for entry in os.listdir("/proc") if entry.isdigit())


def _with_marker(marker: str) -> list[int]:
    """Live (not zombie) processes whose command line holds ``marker``."""
    found = []
    for pid in _pids():
        if marker in _cmdline(pid):
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":
                found.append(pid)
    return found


def _children(pid: int, marker: str) -> list[int]:
    return [p for p in _with_marker(marker) if _ppid(p) == pid]


def _wait_for(predicate, seconds: float, step: float = 0.1) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def _kill_left(marker: str) -> None:
    for pid in _with_marker(marker):  # only this test's processes: they carry its marker
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "psrverify", *args], cwd=ROOT, env=ENV,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "psrverify", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and "Exception ignored" not in result.stderr, result.stderr
    lines = _lines(result.stderr)
    assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), result.stderr
    return lines[0]


# ------------------------------------------------- signals to the parent
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_stopped_designs_run_leaves_no_process(tmp_path, signum):
    marker = str(tmp_path / "designs.json")
    checkpoint = tmp_path / "checkpoint.json"
    process = _start(*LONG_DESIGNS, "--json", marker, "--checkpoint", str(checkpoint))
    try:
        # The first confirmed design is in the checkpoint: both workers are busy with long jobs now
        # (killed there, the parent of the previous release left a worker behind for minutes).
        assert _wait_for(checkpoint.exists, 300, step=0.2), "no design was confirmed"
        assert len(_children(process.pid, marker)) == 2
        process.send_signal(signum)
        process.wait(timeout=15)
        gone = _wait_for(lambda: not _with_marker(marker), 5.0)
        left = _with_marker(marker)
    finally:
        process.kill()
        _kill_left(marker)
    _, stderr = process.communicate(timeout=15)  # a worker left behind would hold the pipe open
    assert gone, f"psrverify processes left 5 s after {signum.name} of their parent: {left}"
    if signum == signal.SIGTERM:
        assert process.returncode == 143, stderr
        assert _lines(stderr) == ["psrverify: terminated (SIGTERM)"], stderr
    else:
        assert process.returncode == -signal.SIGKILL
    # No half-written file: the JSON is written at the end only, the checkpoint atomically.
    assert not Path(marker).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.json"]
    kept = json.loads(checkpoint.read_text())
    assert kept["format"] == "psrverify-confirm-checkpoint/1" and 1 <= len(kept["designs"]) < 6


def test_sigterm_of_check_is_one_line_and_exit_143():
    process = _start("check", "specs/set2.yaml")
    time.sleep(3.0)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=15)
    assert process.returncode == 143, stderr
    assert _lines(stderr) == ["psrverify: terminated (SIGTERM)"], stderr


def test_a_killed_worker_of_designs_is_one_line_and_exit_1(tmp_path):
    marker = str(tmp_path / "designs.json")
    process = _start(*LONG_DESIGNS, "--json", marker)
    try:
        assert _wait_for(lambda: len(_children(process.pid, marker)) == 2, 120), "the two workers did not start"
        os.kill(_children(process.pid, marker)[0], signal.SIGKILL)
        _, stderr = process.communicate(timeout=30)
        gone = _wait_for(lambda: not _with_marker(marker), 5.0)
    finally:
        process.kill()
        _kill_left(marker)
    assert process.returncode == 1, stderr
    lines = _lines(stderr)
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith("psrverify: error: sweep job ") and "died (exit code -9)" in lines[0]
    assert len(lines[0]) < 600  # the job named in a few words, not its whole data
    assert gone


_MARK_DESIGN_SWEEP = """\
import sys
from pathlib import Path
import psrverify.experiments.designs as designs
flag = Path(sys.argv[1])
original = designs.enumerate_designs
def marked(*args, **kwargs):  # tells the test that reproduce's design sweep has begun
    flag.write_text("design sweep")
    return original(*args, **kwargs)
designs.enumerate_designs = marked
from psrverify.cli import run
sys.argv = ["psrverify", *sys.argv[2:]]
run()
"""


def test_a_killed_worker_of_reproduces_design_sweep_writes_the_finished_part(tmp_path):
    """README: a worker that dies ends reproduce with exit 1 after one line, the report written partial."""
    flag, out = tmp_path / "design-sweep-started", tmp_path / "report"
    marker = str(out)
    process = subprocess.Popen(
        [sys.executable, "-c", _MARK_DESIGN_SWEEP, str(flag), "reproduce", "specs/set2.yaml", "--quick",
         "--design-box", "3x3", "--workers", "2", "--out", marker],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert _wait_for(flag.exists, 300, step=0.2), "reproduce did not reach its design sweep"
        assert _wait_for(lambda: len(_children(process.pid, marker)) == 2, 60), "no design-sweep workers"
        os.kill(_children(process.pid, marker)[0], signal.SIGKILL)
        _, stderr = process.communicate(timeout=300)
    finally:
        process.kill()
        _kill_left(marker)
    assert process.returncode == 1, stderr
    assert "Traceback" not in stderr, stderr
    lines = _lines(stderr)
    assert lines[0].startswith("psrverify: error: sweep job ") and "died (exit code -9)" in lines[0], stderr
    assert lines[-1].startswith(f"psrverify: wrote the finished part to {out}/, marked partial"), stderr
    results = json.loads((out / "results.json").read_text())
    assert results["partial"] is True
    assert results["stopped"]["reason"] == "failed" and results["stopped"]["during"] == "design sweep"
    assert "**Partial results**" in (out / "report.md").read_text()


# ------------------------------------------------------------- --workers
@pytest.mark.parametrize("command", [LONG_DESIGNS[:2], ("reproduce", "specs/set2.yaml", "--quick")])
def test_workers_beyond_four_per_core_are_refused_at_once(command):
    bound = 4 * (os.cpu_count() or 1)
    start = time.monotonic()
    line = _one_error_line(_run(*command, "--workers", "100000"))
    assert time.monotonic() - start < 15
    assert line.startswith("psrverify: error: --workers: ")
    assert f"expected from 1 to {bound} worker processes" in line and "got 100000" in line
    assert f"from 1 to {bound} " in _one_error_line(_run(*command, "--workers", str(bound + 1)))
    assert "--workers" in _one_error_line(_run(*command, "--workers", "0"))


# ------------------------------------------------------------- scheduler
@pytest.mark.parametrize(
    ("address", "needle"),
    [
        ("", "is empty"),
        ("   ", "is empty"),
        ("tls://127.0.0.1:8786", "the scheme tls:// of 'tls://127.0.0.1:8786' is not supported"),
        ("ucx://127.0.0.1:8786", "the scheme ucx:// of 'ucx://127.0.0.1:8786' is not supported"),
        ("inproc://127.0.0.1/1/1", "the scheme inproc:// of 'inproc://127.0.0.1/1/1' is not supported"),
        ("tcp://127.0.0.1", "has no HOST:PORT"),
        ("tcp://127.0.0.1:99999", "the port '99999' is not a number from 1 to 65535"),
        ("tcp://[::1:8786", "no closing ']'"),
        ("tcp://::1:8786", "an IPv6 address goes in brackets"),
        ("tcp://300.1.1.1:8786", "300.1.1.1 is not an IPv4 address"),
        ("tcp://no such host:8786", "'no such host' is not a host name"),
        ("nonsense", "has no HOST:PORT"),
        # well formed, but nothing answers there
        ("tcp://[::1]:1", "cannot reach a Dask scheduler at tcp://[::1]:1: "),  # IPv6 is an address
        ("tcp://127.0.0.1:1", "cannot reach a Dask scheduler at tcp://127.0.0.1:1: the connection was refused"),
        ("tcp://no-such-host.invalid:8786", "cannot reach a Dask scheduler at tcp://no-such-host.invalid:8786"),
    ],
)
def test_a_bad_scheduler_is_refused_within_15_s_in_one_line(address, needle):
    start = time.monotonic()
    line = _one_error_line(_run("designs", "specs/set2.yaml", "--box", "2x2", "--scheduler", address, timeout=60))
    assert time.monotonic() - start < 15
    assert line.startswith("psrverify: error: --scheduler: ") and needle in line, line


@pytest.fixture()
def not_a_scheduler() -> Iterator[int]:
    """A TCP port on localhost that answers every connection with bytes that are not Dask's."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    server.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            with conn:
                try:
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n" * 64)
                except OSError:
                    pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join(2)
    server.close()


def test_a_port_that_is_not_a_dask_scheduler_is_refused(not_a_scheduler):
    start = time.monotonic()
    line = _one_error_line(_run("designs", "specs/set2.yaml", "--box", "2x2",
                                "--scheduler", f"127.0.0.1:{not_a_scheduler}", timeout=60))
    assert time.monotonic() - start < 15
    assert f"cannot reach a Dask scheduler at tcp://127.0.0.1:{not_a_scheduler}: what answered there is not a Dask scheduler" in line, line
