"""SIGTERM as an interrupt, and the interrupt behind another error: what every command shares.

A leaf (signals and threads only), so that the command line installs the handler before it
imports anything heavy.  :mod:`psrverify.experiments.stopping` re-exports these names.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["Terminated", "interrupt_behind", "sigterm_as_interrupt"]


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


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While active (main thread only), SIGTERM raises :class:`Terminated` in this process.

    Forked worker processes get the default action back at once, so that terminating a
    worker still kills it.  Outside the main thread, or inside another one, this does nothing.
    """
    owner = os.getpid()
    if threading.current_thread() is not threading.main_thread() or owner in _ACTIVE:
        yield  # another thread, or already active (the CLI's, around a command's own): nothing to add
        return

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
