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
memory) is reported as :class:`JobFailed` instead of a hang.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import sys
import re
import traceback
from collections.abc import Callable, Generator, Sequence
from contextlib import closing
from typing import Any, Protocol, TypeVar

from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.validation import check_int

__all__ = [
    "JobFailed",
    "Executor",
    "InProcessExecutor",
    "LocalExecutor",
    "DaskExecutor",
    "executor_for",
    "run_jobs",
]

S = TypeVar("S")
J = TypeVar("J")
R = TypeVar("R")

Progress = Callable[[int, int], None]

#: Seconds a terminated local worker gets before it is killed.
TERMINATE_GRACE = 2.0
#: How often (seconds) the parent checks that its local workers are still alive.
POLL_SECONDS = 0.2


class JobFailed(RuntimeError):
    """A job of a sweep raised (or its worker died); names the job and carries the traceback."""

    def __init__(self, index: int, job: object, message: str, worker_traceback: str = "") -> None:
        self.index = index
        self.job = job
        self.worker_traceback = worker_traceback
        text = f"sweep job {index} ({job!r}) failed: {message}"
        if worker_traceback:
            text += "\n--- traceback in the worker ---\n" + worker_traceback.rstrip()
        super().__init__(text)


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
def _worker_main(
    fn: Callable[[Any, Any], Any],
    setup: Any,
    tasks: Any,
    results: Any,
    current: Any,
    slot: int,
) -> None:
    # The terminal's Ctrl-C reaches the whole process group: the parent decides.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    while True:
        if os.getppid() != parent:  # the parent was killed outright: do not work on alone
            return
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
        self.workers = check_int("workers", workers, min_value=1)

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
                args=(fn, setup, tasks, results, current, i),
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
                        raise JobFailed(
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
#: A Dask scheduler address: ``[protocol://]host:port`` (``inproc://`` addresses have no port).
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?[^\s/:]+:[0-9]{1,5}|inproc://\S+")
#: How long to wait for a Dask scheduler before saying it cannot be reached.
CONNECT_TIMEOUT = "10s"


class DaskExecutor:
    """Jobs as futures on a Dask ``distributed`` cluster (``address``: its scheduler, or a ``client``)."""

    def __init__(self, address: str | None = None, *, client: Any = None) -> None:
        if (address is None) == (client is None):
            raise InvalidArgument("DaskExecutor needs exactly one of a scheduler address or a client")
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise InvalidArgument(f"scheduler address must be a non-empty string like tcp://host:8786, got {address!r}")
        if address is not None and not _ADDRESS.fullmatch(address.strip()):
            raise PsrVerifyError(
                f"{address!r} is not a scheduler address; expected what 'dask scheduler' prints, such as tcp://HOST:8786",
                where="--scheduler",
            )
        self.address = address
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
            try:
                client = distributed.Client(self.address, set_as_default=False, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as err:  # unreachable, refused, or not an address
                raise PsrVerifyError(
                    f"cannot reach the Dask scheduler at {self.address!r} within {CONNECT_TIMEOUT}: {err}; "
                    "expected the address 'dask scheduler' prints, such as tcp://HOST:8786",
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
