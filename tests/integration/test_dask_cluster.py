"""A design sweep with confirmation on a real Dask cluster: a ``dask scheduler`` process and a
``dask worker`` process (two worker processes) on localhost, driven by ``psrverify designs
--scheduler``, gives the same JSON as the same sweep in one local process (timings aside).

This is the cluster a user starts by hand, not ``LocalCluster``: the job functions and the
shared setup travel by pickle to other interpreters, which import psrverify themselves."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed")


def _with_facts(corridor: str) -> str:
    """The corridor spec with structured facts, so that ``designs`` has a design space to enumerate."""
    return corridor.replace("tasks:\n", "facts:\n  - sensors: [W, E]\ntasks:\n").replace(
        "    role: target\n", "    role: target\n    facts:\n      - free_cells: 3\n"
    )

ROOT = Path(__file__).resolve().parents[2]


def _dask() -> str:
    """The ``dask`` command of this interpreter's environment."""
    found = Path(sys.executable).with_name("dask")
    path = str(found) if found.exists() else shutil.which("dask")
    if path is None:
        pytest.fail("the 'dask' command (package distributed, in the test extras) is not installed")
    return path


def _stop(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler and a worker (2 processes, 1 thread each) as separate processes; yields the address."""
    from distributed import Client

    folder = tmp_path_factory.mktemp("dask")
    info = folder / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    common = {"cwd": folder, "env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    sched = subprocess.Popen(
        [_dask(), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(info)],
        **common,  # type: ignore[call-overload]
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            if time.monotonic() > deadline or sched.poll() is not None:
                pytest.fail("the dask scheduler did not start within 60 s")
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        worker = subprocess.Popen(
            [_dask(), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard", "--memory-limit", "0"],
            **common,  # type: ignore[call-overload]
        )
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        if worker is not None:
            _stop(worker)
        _stop(sched)


def _designs(spec: Path, out: Path, *extra: str) -> dict[str, object]:
    args = [sys.executable, "-m", "psrverify", "designs", str(spec), "--box", "1x3", "--confirm", "2", "--seed", "3"]
    done = subprocess.run([*args, "--json", str(out), *extra], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    data.pop("seconds")
    data.pop("command")  # the command line: it names the output file and the executor, which differ
    return data


def test_the_sweep_on_a_dask_cluster_gives_the_same_json_as_one_process(
    scheduler: str, tmp_path: Path, corridor_spec: Path
) -> None:
    spec = tmp_path / "corridor.yaml"
    spec.write_text(_with_facts(corridor_spec.read_text()))
    assert "free_cells: 3" in spec.read_text()
    local = _designs(spec, tmp_path / "local.json", "--workers", "1")
    remote = _designs(spec, tmp_path / "remote.json", "--scheduler", scheduler)
    assert remote == local
    assert local["confirmation"]["sample"] == 2  # type: ignore[index]
    assert sum(d["confirmed"] is not None for d in local["designs"]) == 2  # type: ignore[union-attr]
