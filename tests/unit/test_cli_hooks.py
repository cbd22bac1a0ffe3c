"""The CLI's process-wide hooks: a Ctrl-C that lands in a callback Python cannot raise from (an
import lock's weakref callback, a finaliser) is dropped instead of printed with a traceback;
every other unraisable exception still reaches the previous hook."""

import sys

from psrverify.cli import _ignore_interrupts_in_callbacks


class _Raises:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __del__(self) -> None:
        raise self.exc


def test_an_interrupt_in_a_finaliser_is_dropped_other_errors_are_not(monkeypatch):
    seen: list[str] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(type(u.exc_value).__name__))
    _ignore_interrupts_in_callbacks()
    _ignore_interrupts_in_callbacks()  # installed once, not stacked
    x = _Raises(KeyboardInterrupt())
    del x
    y = _Raises(ValueError("a real bug"))
    del y
    assert seen == ["ValueError"]
