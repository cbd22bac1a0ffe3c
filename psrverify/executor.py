"""One executor layer for sweeps: local worker processes, or a Dask ``distributed`` cluster.

A sweep is a *job function* ``fn(setup, job) -> result`` (a module-level, pure
function: everything random in it comes from a ``numpy.random.SeedSequence``
carried by the job) and a list of jobs.  :func:`run_jobs` runs them and returns
the results in job order, so a sweep's results are identical whatever runs it:

* ``workers=1`` (and no scheduler): in this process, one job after the other;
* ``workers=N``: ``N`` local processes (:class:`LocalExecutor`), each given the
  setup once when it starts;
* ``scheduler="tcp://host:port"``: a Dask cluster (:class:`DaskExecutor`, through
  ``distributed.Client(address)``); the setup is scattered to every worker once.

Results stream back in completion order (:meth:`Executor.stream`) and
``progress(done, total)`` is called after each job, so a progress bar covers the
whole sweep.  A job that raises stops the sweep with :class:`JobFailed`, which
names the job and carries the worker's traceback.

Interrupts: one Ctrl-C stops everything.  Local workers ignore SIGINT (the
terminal sends it to the whole process group) and the parent, on the
``KeyboardInterrupt``, terminates them (SIGTERM, then SIGKILL after a grace
period) and joins them before re-raising; nothing waits on a worker that will
never answer.  On a Dask cluster the sweep's futures are cancelled and the
client is closed.  A worker process that dies without answering (killed, out of
memory) is reported as :class:`WorkerDied` (a :class:`JobFailed`) instead of a hang.

Workers die with their parent: a parent killed outright (SIGKILL) or stopped by a
signal it does not handle leaves no worker behind.  On Linux the kernel kills each
worker when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``; strictly, when the
parent's thread that started it ends, and :meth:`LocalExecutor.stream` stops its workers
before it returns, so that thread outlives them); everywhere a
thread in each worker watches ``os.getppid()`` and ends the worker within
:data:`POLL_SECONDS` of its parent's death, also while the worker is blocked on a
queue or busy with a job.  At most :func:`max_workers` local workers run at once.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Generator, Sequence
from contextlib import closing
from typing import Any, Protocol, TypeVar

from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.scheduler import API_SCHEMES, CONNECT_SECONDS, probe_scheduler, scheduler_address
from psrverify.validation import check_int

__all__ = [
    "JobFailed",
    "WorkerDied",
    "Executor",
    "InProcessExecutor",
    "LocalExecutor",
    "DaskExecutor",
    "executor_for",
    "max_workers",
    "run_jobs",
]

S = TypeVar("S")
J = TypeVar("J")
R = TypeVar("R")

Progress = Callable[[int, int], None]

#: Seconds a terminated local worker gets before it is killed.
TERMINATE_GRACE = 2.0
#: How often (seconds) the parent checks that its local workers are still alive, and each worker its parent.
POLL_SECONDS = 0.2
#: Local worker processes allowed per core (:func:`max_workers`).
WORKERS_PER_CORE = 4
#: The most characters of a job's ``repr`` a :class:`JobFailed` message quotes.
JOB_REPR_CHARS = 200


def max_workers() -> int:
    """The most local worker processes one sweep may start: :data:`WORKERS_PER_CORE` per core."""
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


def _job_text(job: object) -> str:
    """The job's ``repr`` on one line, cut at :data:`JOB_REPR_CHARS` (a chunk of designs is long)."""
    text = " ".join(repr(job).split())
    return text if len(text) <= JOB_REPR_CHARS else text[:JOB_REPR_CHARS] + " ..."


class JobFailed(RuntimeError):
    """A job of a sweep raised (or its worker died); names the job and carries the traceback."""

    def __init__(self, index: int, job: object, message: str, worker_traceback: str = "") -> None:
        self.index = index
        self.job = job
        self.worker_traceback = worker_traceback
        text = f"sweep job {index} ({_job_text(job)}) failed: {message}"
        if worker_traceback:
            text += "\n--- traceback in the worker ---\n" + worker_traceback.rstrip()
        super().__init__(text)


class WorkerDied(JobFailed):
    """The local worker process running a job died without answering (killed, out of memory)."""


class Executor(Protocol):
    """Runs ``fn(setup, job)`` for every job; yields ``(index, result)`` as jobs complete."""

    workers: int

    def stream(self, fn: Callable[[S, J], R], setup: S, jobs: Sequence[J]) -> Generator[tuple[int, R], None, None]: ...


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class InProcessExecutor:
    """Every job in this process, in order (``workers=1``)."""

    workers = 1

    def stream(self, fn: Callable[[S, J], R], setup: S, jobs: Sequence[J]) -> Generator[tuple[int, R], None, None]:
        for index, job in enumerate(jobs):
            try:
                result = fn(setup, job)
            except Exception as exc:
                raise JobFailed(index, job, _describe(exc), traceback.format_exc()) from exc
            yield index, result


# ------------------------------------------------------------------- local
#: ``prctl`` option: the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """End this worker when ``parent`` (the pid that started it) dies, whatever it is doing."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl in this libc: the watcher below still works
            pass
    if os.getppid() != parent:  # the parent died before the worker got here
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(POLL_SECONDS)
        os._exit(1)  # from a thread: the whole process ends now, not after the job or a blocked put

    threading.Thread(target=watch, name="psrverify-parent-watch", daemon=True).start()


def _worker_main(
    fn: Callable[[Any, Any], Any],
    setup: Any,
    tasks: Any,
    results: Any,
    current: Any,
    slot: int,
    parent: int,
) -> None:
    # The terminal's Ctrl-C reaches the whole process group: the parent decides.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    while True:
        item = tasks.get()
        if item is None:
            return
        index, job = item
        current[slot] = index  # shared memory, written at once: names the job if this worker dies
        try:
            results.put((index, True, fn(setup, job), ""))
        except Exception as exc:  # reported to the parent, which raises JobFailed
            results.put((index, False, _describe(exc), traceback.format_exc()))
        current[slot] = -1


def _context() -> Any:
    # fork shares the setup with the workers for free; elsewhere spawn pickles it once per worker.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods and sys.platform != "darwin" else "spawn")


class LocalExecutor:
    """``workers`` local processes fed from one queue; each gets the setup once at start."""

    def __init__(self, workers: int) -> None:
        self.workers = check_int("workers", workers, min_value=1, max_value=max_workers())

    def stream(self, fn: Callable[[S, J], R], setup: S, jobs: Sequence[J]) -> Generator[tuple[int, R], None, None]:
        if not jobs:
            return
        ctx = _context()
        tasks = ctx.Queue()
        results = ctx.Queue()
        count = min(self.workers, len(jobs))
        for item in enumerate(jobs):
            tasks.put(item)
        for _ in range(count):
            tasks.put(None)
        current = ctx.Array("q", [-1] * count, lock=False)
        processes = [
            ctx.Process(
                target=_worker_main,
                args=(fn, setup, tasks, results, current, i, os.getpid()),
                daemon=True,
                name=f"psrverify-worker-{i}",
            )
            for i in range(count)
        ]
        try:
            for p in processes:
                p.start()
            pending = set(range(len(jobs)))
            while pending:
                try:
                    index, ok, value, tb = results.get(timeout=POLL_SECONDS)
                except queue.Empty:
                    dead = [i for i, p in enumerate(processes) if not p.is_alive() and p.exitcode not in (0, None)]
                    if dead:
                        worker = processes[dead[0]]
                        lost = current[dead[0]] if current[dead[0]] >= 0 else min(pending)
                        raise WorkerDied(
                            lost, jobs[lost], f"its worker {worker.name} died (exit code {worker.exitcode})"
                        ) from None
                    continue
                if not ok:
                    raise JobFailed(index, jobs[index], value, tb)
                pending.discard(index)
                yield index, value
        finally:
            _stop(processes, tasks, results)


def _stop(processes: Sequence[Any], tasks: Any, results: Any) -> None:
    """Terminate and join every worker (kill after :data:`TERMINATE_GRACE`), never blocking on a queue."""
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        if p.pid is not None:
            p.join(TERMINATE_GRACE)
            if p.is_alive():
                p.kill()
                p.join()
    for q in (tasks, results):
        q.cancel_join_thread()  # do not wait at exit to flush items no one will read
        q.close()


# -------------------------------------------------------------------- dask
class DaskExecutor:
    """Jobs as futures on a Dask ``distributed`` cluster (``address``: its scheduler, or a ``client``)."""

    def __init__(self, address: str | None = None, *, client: Any = None) -> None:
        if (address is None) == (client is None):
            raise InvalidArgument("DaskExecutor needs exactly one of a scheduler address or a client")
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise InvalidArgument(f"scheduler address must be a non-empty string like tcp://host:8786, got {address!r}")
        self.address = None if address is None else scheduler_address(address, schemes=API_SCHEMES)
        self.client = client
        self.workers = 0

    def stream(self, fn: Callable[[S, J], R], setup: S, jobs: Sequence[J]) -> Generator[tuple[int, R], None, None]:
        try:
            import distributed
        except ImportError:
            raise PsrVerifyError(
                'running on a Dask cluster needs Dask distributed: pip install "psrverify[dask]"', where="--scheduler"
            ) from None

        if not jobs:
            return
        own = self.client is None
        client = self.client
        if own:
            # Probed first, in a thread with its own deadline: a distributed.Client that fails
            # retries on its own clock and prints "Exception ignored in Client.__del__".
            if str(self.address).startswith("tcp://"):  # inproc:// is this process's own
                probe_scheduler(str(self.address), CONNECT_SECONDS)
            try:
                client = distributed.Client(self.address, set_as_default=False, timeout=f"{CONNECT_SECONDS:g}s")
            except Exception as err:  # noqa: BLE001 - it answered the probe a moment ago: say so, in one line
                raise PsrVerifyError(
                    f"the Dask scheduler at {self.address} answered, then the client could not connect: "
                    + " ".join(f"{type(err).__name__}: {err}".split())[:200],
                    where="--scheduler",
                ) from None
        futures: list[Any] = []
        try:
            self.workers = len(client.scheduler_info().get("workers", {}))
            shared = client.scatter(setup, broadcast=True)
            futures = [client.submit(fn, shared, job, pure=False) for job in jobs]
            index_of = {f.key: i for i, f in enumerate(futures)}
            for future in distributed.as_completed(futures, loop=client.loop):
                index = index_of[future.key]
                if future.status == "error":
                    exc = future.exception()
                    tb = "".join(traceback.format_tb(future.traceback())) if future.traceback() else ""
                    raise JobFailed(index, jobs[index], _describe(exc), tb) from exc
                yield index, future.result()
        finally:
            unfinished = [f for f in futures if not f.done()]
            if unfinished:
                client.cancel(unfinished, force=True)
            if own:
                client.close()


# --------------------------------------------------------------------- api
def executor_for(workers: int = 1, scheduler: str | None = None) -> Executor:
    """The executor for ``--workers N`` / ``--scheduler ADDRESS`` (the scheduler wins)."""
    if scheduler is not None:
        return DaskExecutor(scheduler)
    workers = check_int("workers", workers, min_value=1)
    return InProcessExecutor() if workers == 1 else LocalExecutor(workers)


def run_jobs(
    fn: Callable[[S, J], R],
    setup: S,
    jobs: Sequence[J],
    *,
    executor: Executor | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Progress | None = None,
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[fn(setup, job) for job in jobs]`` on ``executor`` (default :func:`executor_for`),
    ``on_result(index, result)`` as each result arrives (e.g. to keep it on disk), then
    ``progress(done, len(jobs))``; the results in job order."""
    runner = executor if executor is not None else executor_for(workers, scheduler)
    jobs = list(jobs)
    out: dict[int, R] = {}
    # closing(): an interrupt in progress() must stop the workers now, not when the
    # generator is garbage-collected.
    with closing(runner.stream(fn, setup, jobs)) as stream:
        for done, (index, result) in enumerate(stream, start=1):
            out[index] = result
            if on_result is not None:
                on_result(index, result)
            if progress is not None:
                progress(done, len(jobs))
    return [out[i] for i in range(len(jobs))]
