"""Why a long run stopped before its end, so that what finished can still be reported.

``reproduce`` asks :func:`~psrverify.experiments.reproduce.run_reproduce` to keep
what finished (``keep_partial=True``): a Ctrl-C, a SIGTERM (a batch scheduler's
stop, turned into :class:`Terminated` by :func:`sigterm_as_interrupt`) or a sweep
job that raised (:class:`~psrverify.executor.JobFailed`) then ends the run with a
partial result whose ``stopped`` is a :class:`Stopped`, instead of losing it all.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass

from psrverify.errors import InvalidArgument
from psrverify.executor import TERMINATE_GRACE, JobFailed
from psrverify.interrupts import Terminated as Terminated
from psrverify.interrupts import interrupt_behind as interrupt_behind
from psrverify.interrupts import sigterm_as_interrupt as sigterm_as_interrupt

__all__ = ["Terminated", "Stopped", "STOPS", "sigterm_as_interrupt", "stop_workers", "interrupt_behind"]

#: What ends a run early but keeps what finished: an interrupt (Ctrl-C, SIGTERM) or a failed job.
STOPS: tuple[type[BaseException], ...] = (KeyboardInterrupt, JobFailed)

#: The names :class:`~psrverify.executor.LocalExecutor` gives its worker processes.
WORKER_PREFIX = "psrverify-worker-"

REASONS = ("interrupted", "terminated", "failed")


@dataclass(frozen=True)
class Stopped:
    """Why and where a run stopped early.

    Attributes:
        reason: ``"interrupted"`` (Ctrl-C), ``"terminated"`` (SIGTERM) or ``"failed"`` (a job raised,
            or its worker died).
        message: one line saying what stopped it (for a failed job: which job and its error).
        during: the part of the run that was going on (``"sweeps"``, ``"analyses"`` ...).
        traceback: the failed job's traceback in its worker ("" for interrupts).
    """

    reason: str
    message: str
    during: str
    traceback: str = ""

    def __post_init__(self) -> None:
        if self.reason not in REASONS:
            raise InvalidArgument(f"Stopped.reason must be one of {REASONS}, got {self.reason!r}")

    @classmethod
    def of(cls, exc: BaseException, *, during: str) -> Stopped:
        """The stop an exception of :data:`STOPS` means."""
        if isinstance(exc, Terminated):
            return cls("terminated", "terminated (SIGTERM)", during)
        if isinstance(exc, KeyboardInterrupt):
            return cls("interrupted", "interrupted (Ctrl-C)", during)
        if isinstance(exc, JobFailed):
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return cls("failed", " ".join(first.split()), during, exc.worker_traceback)
        raise InvalidArgument(f"Stopped.of takes an interrupt or a JobFailed, got {type(exc).__name__}")


def stop_workers() -> int:
    """Terminate (then kill) and join any local worker process of this process still alive; the
    number found.  A safety net after a second Ctrl-C that cut the executor's own clean-up short."""
    found = [p for p in multiprocessing.active_children() if p.name.startswith(WORKER_PREFIX)]
    for p in found:
        p.terminate()
    for p in found:
        p.join(TERMINATE_GRACE)
        if p.is_alive():
            p.kill()
            p.join()
    return len(found)
