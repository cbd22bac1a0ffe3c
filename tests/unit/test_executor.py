"""The executor layer: the same results in-process, on local workers and on a Dask cluster;
failing jobs named; an interrupt stops every worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.executor import (
    DaskExecutor,
    InProcessExecutor,
    JobFailed,
    LocalExecutor,
    WorkerDied,
    executor_for,
    max_workers,
    run_jobs,
)


def draw(setup: dict[str, int], job: np.random.SeedSequence) -> list[float]:
    """A pure job: its numbers come from its own SeedSequence child only."""
    return np.random.default_rng(job).random(setup["n"]).tolist()


def fail_on_three(setup: object, job: int) -> int:
    if job == 3:
        raise ValueError("three is not allowed")
    return job * job


def pid_of_worker(setup: object, job: int) -> int:
    return os.getpid()


JOBS = np.random.SeedSequence(7).spawn(12)


def test_executor_for_picks_the_engine():
    assert isinstance(executor_for(1), InProcessExecutor)
    assert isinstance(executor_for(3), LocalExecutor) and executor_for(3).workers == 3
    assert isinstance(executor_for(2, "tcp://127.0.0.1:1"), DaskExecutor)
    with pytest.raises(InvalidArgument, match="workers"):
        executor_for(0)
    with pytest.raises(InvalidArgument, match="scheduler address"):
        DaskExecutor("  ")


def test_local_workers_give_the_in_process_results_in_job_order():
    seen: list[tuple[int, int]] = []
    serial = run_jobs(draw, {"n": 5}, JOBS, workers=1)
    parallel = run_jobs(draw, {"n": 5}, JOBS, workers=2, progress=lambda d, t: seen.append((d, t)))
    assert serial == parallel
    assert serial[0] != serial[1]  # each job its own stream
    assert seen == [(i, 12) for i in range(1, 13)]
    pids = set(run_jobs(pid_of_worker, None, list(range(8)), workers=2))
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_is_named(workers):
    with pytest.raises(JobFailed, match=r"sweep job 3 \(3\) failed: ValueError: three is not allowed") as info:
        run_jobs(fail_on_three, None, list(range(6)), workers=workers)
    assert info.value.index == 3 and "fail_on_three" in info.value.worker_traceback


def die_on_two(setup: object, job: int) -> int:
    if job == 2:
        os._exit(7)  # a worker killed mid-job (out of memory, kill -9) never answers
    return job


def test_a_dead_worker_is_reported_not_waited_for():
    t0 = time.perf_counter()
    with pytest.raises(WorkerDied, match=r"sweep job 2 \(2\) failed: its worker .* died \(exit code 7\)"):
        run_jobs(die_on_two, None, list(range(5)), workers=2)
    assert time.perf_counter() - t0 < 10


def test_local_workers_are_bounded_at_four_per_core():
    assert max_workers() == 4 * (os.cpu_count() or 1)
    assert LocalExecutor(max_workers()).workers == max_workers()
    for make in (LocalExecutor, executor_for):
        with pytest.raises(InvalidArgument, match=f"workers={max_workers() + 1}"):
            make(max_workers() + 1)


def test_a_failed_job_is_named_in_one_short_line():
    job = {"rows": list(range(10_000))}  # a chunk of designs is this long
    text = str(JobFailed(4, job, "its worker died"))
    assert text.startswith("sweep job 4 ({'rows': [0, 1, 2,") and text.endswith(" ...) failed: its worker died")
    assert len(text) < 300 and "\n" not in text
    assert str(JobFailed(1, "trial 1, product P=6 G=3", "x")) == "sweep job 1 ('trial 1, product P=6 G=3') failed: x"


_ORPHAN = """\
import sys, time
import psrverify.executor as executor
if sys.argv[1] == "watcher":
    executor._PR_SET_PDEATHSIG = 0  # prctl(0, ...) is refused: only the getppid watcher is left
def nap(setup, job):
    time.sleep(120)
    return job
executor.run_jobs(nap, None, [0, 1], workers=2)
"""


def _live_children(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        try:
            state, ppid = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[:2]
        except (OSError, ValueError):
            continue
        if int(ppid) == pid and state != "Z":
            found.append(int(entry))
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="finds processes through /proc")
@pytest.mark.parametrize("guard", ["pdeathsig", "watcher"])
def test_workers_die_with_a_parent_killed_outright(guard):
    parent = subprocess.Popen([sys.executable, "-c", _ORPHAN, guard],
                              env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])})
    try:
        deadline = time.monotonic() + 60
        while len(_live_children(parent.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = _live_children(parent.pid)
        assert len(workers) == 2, "the two workers did not start"
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 5
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [pid for pid in workers if _alive(pid)]
    finally:
        parent.kill()
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == [], "workers outlived their parent by 5 s"


def _children() -> set[int]:
    psutil = pytest.importorskip("psutil")
    return {p.pid for p in psutil.Process().children(recursive=True)}


def test_an_interrupt_stops_every_local_worker_at_once():
    before = _children()

    def interrupt(done: int, total: int) -> None:
        raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        run_jobs(sleepy, None, [0, 30, 30, 30], workers=2, progress=interrupt)
    assert time.perf_counter() - t0 < 10  # the slow jobs were not waited for
    assert _children() == before  # no worker left behind


def sleepy(setup: object, job: int) -> int:
    """Sleeps ``job`` seconds (job 0 returns at once)."""
    time.sleep(job)
    return job


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as local:
        yield local


def test_dask_cluster_gives_the_local_results(cluster):
    local = run_jobs(draw, {"n": 5}, JOBS, workers=2)
    seen: list[int] = []
    remote = run_jobs(draw, {"n": 5}, JOBS, scheduler=cluster.scheduler_address, progress=lambda d, t: seen.append(d))
    assert remote == local
    assert seen == list(range(1, 13))


def test_dask_failing_job_is_named(cluster):
    with pytest.raises(JobFailed, match=r"sweep job 3 \(3\) failed: ValueError: three is not allowed"):
        run_jobs(fail_on_three, None, list(range(6)), scheduler=cluster.scheduler_address)


def test_dask_interrupt_cancels_the_futures(cluster):
    distributed = pytest.importorskip("distributed")
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        executor = DaskExecutor(client=client)

        def interrupt(done: int, total: int) -> None:
            raise KeyboardInterrupt

        t0 = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            # In-process (thread) workers cannot be stopped mid-job: keep the jobs short.
            run_jobs(sleepy, None, [0, 3, 3, 3, 3, 3], executor=executor, progress=interrupt)
        assert time.perf_counter() - t0 < 2.5  # not waiting for the running jobs
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            processing = client.processing()
            if not any(processing.values()):
                break
            time.sleep(0.1)
        assert not any(client.processing().values())  # nothing left running on the cluster
