"""Why a long run stopped before its end, so that what finished can still be reported.

``reproduce`` asks :func:`~psrverify.experiments.reproduce.run_reproduce` to keep
what finished (``keep_partial=True``): a Ctrl-C, a SIGTERM (a batch scheduler's
stop, turned into :class:`Terminated` by :func:`sigterm_as_interrupt`) or a sweep
job that raised (:class:`~psrverify.executor.JobFailed`) then ends the run with a
partial result whose ``stopped`` is a :class:`Stopped`, instead of losing it all.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType

from psrverify.errors import InvalidArgument
from psrverify.executor import TERMINATE_GRACE, JobFailed

__all__ = ["Terminated", "Stopped", "STOPS", "sigterm_as_interrupt", "stop_workers", "interrupt_behind"]

#: What ends a run early but keeps what finished: an interrupt (Ctrl-C, SIGTERM) or a failed job.
STOPS: tuple[type[BaseException], ...] = (KeyboardInterrupt, JobFailed)

#: The names :class:`~psrverify.executor.LocalExecutor` gives its worker processes.
WORKER_PREFIX = "psrverify-worker-"

REASONS = ("interrupted", "terminated", "failed")


class Terminated(KeyboardInterrupt):
    """SIGTERM received while :func:`sigterm_as_interrupt` was active: stop as after a Ctrl-C."""


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The interrupt an exception was raised while handling, if any.

    A Ctrl-C that lands inside an import (matplotlib's, while the figures are written)
    can come out as another error raised by the importing code; the chain of causes and
    contexts still holds the KeyboardInterrupt (or :class:`Terminated`).
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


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


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While active (main thread only), SIGTERM raises :class:`Terminated` in this process.

    Forked worker processes get the default action back at once, so that terminating a
    worker still kills it.  Outside the main thread this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    owner = os.getpid()

    def handler(signum: int, frame: FrameType | None) -> None:
        if os.getpid() != owner:  # a forked child that has not reset it yet: die as by default
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    _ACTIVE.add(owner)
    try:
        yield
    finally:
        _ACTIVE.discard(owner)
        signal.signal(signal.SIGTERM, previous)


_ACTIVE: set[int] = set()


def _reset_in_child() -> None:
    if _ACTIVE:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _ACTIVE.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_in_child)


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
