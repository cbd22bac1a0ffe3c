"""``python -m psrverify``: check, predict, reproduce, export, equivalent, designs, distance, learn.

One module per command (``declare`` adds its options, ``execute`` runs it);
:mod:`psrverify.cli.common` holds what they share.

Exit status (the contract scripts rely on):

- 0 every check passed;
- 1 a check failed;
- 2 bad input or an unusable path: one line ``psrverify: error: <where>: <what>``
  on stderr, no traceback (also a request beyond a limit, which names the flag
  that raises it);
- 3 an internal error, a bug: one line ``psrverify: internal error (a bug,
  please report it): <summary>``, then the traceback;
- 130 interrupted (Ctrl-C); 141 standard output closed early (``| head``), quietly;
- 143 terminated (SIGTERM): one line ``psrverify: terminated (SIGTERM)``, every worker stopped;
- 1 also when a local worker process died (killed, out of memory): one line naming its job;
- ``reproduce``: on 130, 143, or 1 for a sweep job that failed (one line naming the job
  and its error), it first writes the report folder with what finished, marked partial.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, NoReturn

from psrverify.cli import check, designs, distance, equivalent, export, learn, predict, reproduce
from psrverify.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    error_line,
    internal_error,
    make_consoles,
    print_error,
    quiet_stdout,
    top_parser,
)
from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.interrupts import Terminated, interrupt_behind, sigterm_as_interrupt

if TYPE_CHECKING:
    from rich.console import Console

__all__ = [
    "main",
    "run",
    "build_parser",
    "COMMANDS",
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
    "EXIT_TERMINATED",
]

#: The commands in the order ``--help`` lists them.
_MODULES = (check, predict, reproduce, export, designs, equivalent, distance, learn)

COMMANDS: dict[str, Callable[[argparse.Namespace, Console, Console], int]] = {
    "check": check.execute,
    "predict": predict.execute,
    "reproduce": reproduce.execute,
    "export": export.execute,
    "equivalent": equivalent.execute,
    "distance": distance.execute,
    "learn": learn.execute,
    "designs": designs.execute,
}


def build_parser() -> argparse.ArgumentParser:
    """``psrverify`` and every command with its options."""
    parser = top_parser()
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _MODULES:
        module.declare(sub)
    return parser


@contextmanager
def _limits_from(args: argparse.Namespace) -> Iterator[None]:
    from psrverify.limits import Limits, using

    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(Limits) if hasattr(args, f.name)}
    with using(Limits(**values)):
        yield


def _command_line(argv: Sequence[str]) -> str:
    return shlex.join(["python", "-m", "psrverify", *argv])


def _ignore_interrupts_in_callbacks() -> None:
    """A Ctrl-C that lands inside a callback Python cannot raise from (an import lock's
    weakref callback, a finaliser) is "ignored" by the interpreter, which prints it with a
    traceback through ``sys.unraisablehook``; the command has already handled the interrupt
    (or will see the next one), so such a KeyboardInterrupt is dropped silently.  Every other
    unraisable exception still goes to the previous hook."""
    previous = sys.unraisablehook
    if getattr(previous, "psrverify", False):
        return

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
        previous(unraisable)

    hook.psrverify = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (see the module docstring)."""
    _ignore_interrupts_in_callbacks()
    try:
        # One BLAS thread per process (set before numpy is first imported, which the
        # commands do lazily): the sweeps run a process per core, and a multithreaded
        # OpenBLAS on a busy 2-core machine was measured 70x slower.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        with sigterm_as_interrupt():  # SIGTERM stops every command as Ctrl-C does (exit 143, one line)
            return _run_command(list(sys.argv[1:] if argv is None else argv))
    except InvalidArgument as exc:  # an API misuse reached the CLI: a bug here, not the user's input
        return internal_error(exc)
    except PsrVerifyError as exc:
        # One plain, bounded line (no rich wrapping), so scripts and people read the same thing.
        print_error(exc)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except BrokenPipeError:
        quiet_stdout()
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # noqa: BLE001 - the contract: every other exception is a bug, exit 3
        return _other_error(exc)


def _run_command(arguments: list[str]) -> int:
    try:
        args = build_parser().parse_args(arguments)
    except SystemExit as exit_:  # --help, --version (0) and argument errors (2)
        return exit_.code if isinstance(exit_.code, int) else EXIT_BAD_INPUT
    args.command_line = _command_line(arguments)
    args.arguments = arguments  # the JSON documents' "command"
    console, err = make_consoles(getattr(args, "json", None) == "-" or getattr(args, "output", None) == "-")
    with _limits_from(args):
        status = COMMANDS[args.command](args, console, err)
    sys.stdout.flush()
    return status


def _other_error(exc: Exception) -> int:
    """A local worker that died (killed, out of memory; nothing of psrverify's to trace): one line,
    exit 1; an interrupt that came out of an import as another error; else a bug, exit 3."""
    from psrverify.executor import WorkerDied  # imported already if a sweep ran

    if isinstance(exc, WorkerDied):
        print(error_line(" ".join(str(exc).split())), file=sys.stderr)
        return EXIT_FAILED
    interrupt = interrupt_behind(exc)
    return internal_error(exc) if interrupt is None else _interrupted(interrupt)


def _interrupted(exc: KeyboardInterrupt) -> int:
    """Ctrl-C (130) or SIGTERM (143): one line, no traceback; the workers are already stopped."""
    if isinstance(exc, Terminated):
        print("psrverify: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    print("psrverify: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def run() -> NoReturn:
    """The ``psrverify`` script and ``python -m psrverify``: :func:`main`, then exit with its status.

    After Ctrl-C (or SIGTERM) the process ends with ``os._exit(130)``
    (``143``): a Ctrl-C that lands while a
    C extension runs Python code during its import (``PyRun_String``) leaves
    CPython's "unhandled KeyboardInterrupt" flag set, and the interpreter would
    then kill itself with SIGINT (status -2) however the exception was handled.
    """
    status = main()
    if status in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    sys.exit(status)
