"""What every command shares: exit codes, the parser and its option types, output paths, consoles.

The option types are built by one factory, :func:`option_type`, on the checks of
:mod:`psrverify.validation`; each refusal is one line ``expected <what>, got <text>``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
import traceback
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, NoReturn, TypeVar

from psrverify.errors import InvalidArgument
from psrverify.validation import check_int, check_seed

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.notation import Steps
    from psrverify.spec import Spec, Task

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 130, 141
#: Stopped by SIGTERM (128 + 15, as the shell reports it); ``reproduce`` writes what finished first.
EXIT_TERMINATED = 143

#: Console width when standard output is not a terminal and ``COLUMNS`` is unset.
PIPED_WIDTH = 160

LIMIT_HELP = {
    "max_digits": "largest number of decimal digits in one exact number of a model (default: %(default)s)",
    "max_exponent": "largest decimal exponent in a model's numbers, as in 1e400 (default: %(default)s)",
    "max_entries": "most exact entries a model stores: the nonzero entries of a .POMDP file's T and O "
    "(a dense table, as a YAML matrix, counts every entry) (default: %(default)s)",
    "max_length": "most steps in one test or history after ^k repeats (default: %(default)s)",
    "max_predictions": "most exact probabilities one table or sampled check may compute (default: %(default)s)",
}

EPILOG = """\
examples:
  psrverify check specs/set2.yaml --quick          verify SET-2's PSRs, plan, transfer
  psrverify check data/pomdp-files/tiger.aaai.POMDP --json -
  psrverify predict specs/set2.yaml --test '(S2-1)^2(E1-1)^2'
  psrverify predict tiger.aaai.POMDP --history listen:tiger-left --test listen:tiger-left --json out.json
  psrverify reproduce specs/set2.yaml --quick --out /tmp/set2
  psrverify export specs/set2.yaml --task target -o target.POMDP
  psrverify equivalent data/pomdp-files/floatreset.pomdp exported.POMDP
  psrverify designs specs/set2.yaml --box 3x3 --json designs.json

output paths: '-' is standard output; a symlink is written through to its target; a
missing folder is an error (the report folder of --out is created, its parent must exist).

exit status:
  0    every check passed
  1    a check failed
  2    bad input or an unusable path (one line: where, what, what was expected)
  3    internal error: a bug, reported with its traceback
  130  interrupted (Ctrl-C)
  141  standard output closed early (e.g. piped into head)
  143  terminated (SIGTERM); local workers die with psrverify, however it ends
  reproduce, stopped by Ctrl-C, SIGTERM or a failed sweep job (exit 1), first writes what
  finished to its folder, marked partial; elsewhere a worker that died is exit 1, one line
"""


#: The longest error line the command line prints (:func:`error_line`).
MAX_ERROR_LINE = 300
#: The longest ``where`` of an error line, before its ``what`` is shortened.
_MAX_WHERE = 120


def _printable(text: str) -> str:
    """``text`` on one line: newlines, tabs and control characters (a terminal's escape
    sequences from a hostile file) shown escaped."""
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in text)


def _middle(text: str, size: int) -> str:
    """``text`` in at most ``size`` characters: its middle replaced by ``...``, keeping both ends."""
    if len(text) <= size:
        return text
    keep = max(size - 3, 2)
    head = keep * 2 // 5
    return text[:head] + "..." + text[len(text) - (keep - head):]


_LONG_WORD = re.compile(r"\S{41,}")


def _short_words(text: str) -> str:
    """Every run of more than 40 characters without a space (a path, a hash) cut to 40 in its middle."""
    return _LONG_WORD.sub(lambda m: _middle(m.group(), 40), text)


def error_line(what: str, where: str | None = None, *, label: str = "error") -> str:
    """The one line the command line prints for a refusal: ``psrverify: error: <where>: <what>``,
    at most :data:`MAX_ERROR_LINE` characters, on one line.  A longer line first has each word of
    more than 40 characters of its ``what`` (a path, a hash) cut to 40, then a long ``where``
    and a long ``what`` cut in their middle, so the place and the end stay.

    >>> line = error_line("x" * 10_000 + " the end", "spec.yaml:3: paper.claims")
    >>> len(line) <= MAX_ERROR_LINE, line.startswith("psrverify: error: spec.yaml:3: paper.claims: xx"), line.endswith(" the end")
    (True, True, True)
    """
    where, what = _printable(where or ""), _printable(what)
    line = f"psrverify: {label}: {where}: {what}" if where else f"psrverify: {label}: {what}"
    if len(line) <= MAX_ERROR_LINE:
        return line
    what = _short_words(what)  # first the long paths and hashes, then the middle of the message
    prefix = f"psrverify: {label}: " + (_middle(where, _MAX_WHERE) + ": " if where else "")
    return prefix + _middle(what, MAX_ERROR_LINE - len(prefix))


def print_error(exc: BaseException) -> None:
    """Print a :class:`~psrverify.errors.PsrVerifyError` (or any message) as its one bounded line."""
    where, what = getattr(exc, "where", None), getattr(exc, "what", None)
    print(error_line(str(exc)) if what is None else error_line(what, where), file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``psrverify: error: <what> (see '<prog> --help')``."""

    def error(self, message: str) -> NoReturn:
        where, what = self.prog, message
        if message.startswith("argument ") and ": " in message:  # "argument --seed: expected ..."
            where, what = message[len("argument "):].split(": ", 1)
        print(error_line(f"{what} (see '{self.prog} --help')", where), file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


# ----------------------------------------------------------- option types
T = TypeVar("T")


def option_type(
    expected: str,
    parse: Callable[[str], T],
    check: Callable[[T], object] | None = None,
    *,
    as_typed: bool = False,
) -> Callable[[str], T]:
    """An argparse ``type``: ``parse`` the text (a ``ValueError`` refuses it), then ``check``
    the value (a :mod:`psrverify.validation` check; its ``InvalidArgument`` refuses it).

    The refusal reads ``expected <expected>, got <text>``: the text quoted as typed when it
    does not parse (or with ``as_typed``), else the parsed value.
    """

    def convert(text: str) -> T:
        try:
            value = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if check is not None:
            try:
                check(value)
            except InvalidArgument:
                shown = repr(text) if as_typed else str(value)
                raise argparse.ArgumentTypeError(f"expected {expected}, got {shown}") from None
        return value

    return convert


def _named(text: str) -> str:
    if text == "":
        raise ValueError("an empty name")
    return text


def _box(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"([1-9][0-9]?)x([1-9][0-9]?)", text.strip())
    if match is None:
        raise ValueError(f"not ROWSxCOLUMNS: {text!r}")
    return int(match[1]), int(match[2])


def _box_type(text: str) -> tuple[int, int]:
    """``--box``/``--design-box``: ``RxC`` of at most the enumeration's cells, refused while parsing."""
    from psrverify.experiments.designs.sweep import MAX_BOX_CELLS

    box = option_type("ROWSxCOLUMNS such as 4x4", _box)(text)
    if box[0] * box[1] > MAX_BOX_CELLS:
        raise argparse.ArgumentTypeError(
            f"expected a box of at most {MAX_BOX_CELLS} cells (rows x columns), got {box[0]}x{box[1]} "
            f"({box[0] * box[1]} cells)"
        )
    return box


def _workers(text: str) -> int:
    """``--workers N``: 1 <= N <= :func:`psrverify.executor.max_workers` (4 per core)."""
    from psrverify.executor import WORKERS_PER_CORE, max_workers

    bound = max_workers()
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if not 1 <= value <= bound:
        raise argparse.ArgumentTypeError(
            f"expected from 1 to {bound} worker processes ({WORKERS_PER_CORE} per core, {os.cpu_count() or 1} "
            f"core(s) here), got {value}"
        )
    return value


def _scheduler(text: str) -> str:
    """``--scheduler ADDRESS``: ``[tcp://]HOST:PORT`` (:func:`psrverify.scheduler.scheduler_address`)."""
    from psrverify.errors import PsrVerifyError
    from psrverify.scheduler import scheduler_address

    try:
        return scheduler_address(text)
    except PsrVerifyError as err:
        raise argparse.ArgumentTypeError(err.what) from None


POSITIVE = option_type("a positive integer", int, lambda value: check_int("N", value, min_value=1))
COUNT = option_type("an integer >= 0", int, lambda value: check_int("N", value, min_value=0))
SEED = option_type("a non-negative integer below 2**63", int, lambda value: check_seed("--seed", value), as_typed=True)
OUTPUT = option_type("a file name or '-' for standard output", _named)
FOLDER = option_type("a folder name", _named)
BOX = _box_type
WORKERS = _workers
SCHEDULER = _scheduler


# ----------------------------------------------------------------- parser
def _version() -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("psrverify")
    except (ImportError, PackageNotFoundError):
        from psrverify import __version__

        return __version__


def top_parser() -> argparse.ArgumentParser:
    """``psrverify`` itself, with ``--version``; the commands are added to its subparsers."""
    parser = _Parser(
        prog="psrverify",
        description="Exact, verified linear PSRs and the transfer algorithms of "
        "'Transfer from Multiple Linear PSRs'.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"psrverify {_version()}")
    return parser


def add_command(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, help: str) -> argparse.ArgumentParser:
    """One command's parser: its help line is also its description, with the common epilog."""
    return sub.add_parser(name, help=help, description=help, epilog=EPILOG,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def model_options(p: argparse.ArgumentParser) -> None:
    """``--renormalise`` and one flag per limit (:data:`psrverify.limits.FLAGS`)."""
    from psrverify.limits import FLAGS, Limits

    p.add_argument(
        "--renormalise",
        action="store_true",
        help="divide .POMDP rows that do not sum to exactly 1 by their exact sum",
    )
    limits = p.add_argument_group("limits (a larger request is refused, naming the flag)")
    for field in dataclasses.fields(Limits):
        limits.add_argument(
            FLAGS[field.name],
            dest=field.name,
            type=POSITIVE,
            default=field.default,
            metavar="N",
            help=LIMIT_HELP[field.name],
        )


def mapping_option(p: argparse.ArgumentParser) -> None:
    """``--mapping {identity,auto}``: how every source's letters are matched with the target's
    (default: each source's own ``mapping:`` in the spec, identity when absent)."""
    p.add_argument(
        "--mapping",
        choices=("identity", "auto"),
        default=None,
        help="match every source's actions and observations with the target's by name (identity) or by the "
        "exact mapping chosen per source (auto: proved equivalent, else the closest by an exact distance); "
        "default: each source's 'mapping:' in the spec",
    )


def mapping_mode(args: argparse.Namespace) -> str:
    """``--mapping`` as :func:`psrverify.experiments.mapping.map_sources`'s mode."""
    return "spec" if args.mapping is None else str(args.mapping)


def seed_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--seed",
        type=SEED,
        default=None,
        metavar="N",
        help="seed of every random choice, 0 <= N < 2**63 (default: the spec's experiment.seed)",
    )


def validating_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--validating",
        choices=("spec", "auto"),
        default="spec",
        help="validating tests of Algorithm 3: the spec's (default) or 'auto', chosen exactly from the sources' "
        "models and optimal actions (psrverify.transfer.choice), replacing the spec's for the run",
    )


def with_validating(args: argparse.Namespace, spec: Spec) -> Spec:
    """``--validating auto``: the spec as if it said ``validating_tests: auto`` (its own
    ``auto:`` settings kept; the hand-coded tests stay for the reports)."""
    if getattr(args, "validating", "spec") != "auto":
        return spec
    from psrverify.params import ChoiceParams

    return dataclasses.replace(spec, validating_auto=spec.validating_auto or ChoiceParams())


# ---------------------------------------------------------------- helpers

def parse_steps(text: str, where: str) -> Steps:
    """Parse a ``--test``/``--history`` string; errors say which flag was wrong."""
    from psrverify.notation import parse_sequence

    return parse_sequence(text, where=where)


def executor_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--workers N`` (at most 4 per core) and ``--scheduler ADDRESS`` (``[tcp://]HOST:PORT``)."""
    p.add_argument("--workers", type=WORKERS, default=None, metavar="N",
                   help=f"local worker processes for {what}, at most 4 per core (default: the number of cores)")
    p.add_argument("--scheduler", type=SCHEDULER, metavar="ADDRESS", default=None,
                   help=f"run {what} on a Dask cluster at ADDRESS, tcp://HOST:PORT (an IPv6 host in brackets), "
                        "instead of locally; a scheduler that does not answer within 10 s is refused")


def workers(args: argparse.Namespace) -> int:
    """``--workers N``, or one worker per core when it is not given."""
    return int(args.workers or os.cpu_count() or 1)


def check_scheduler(args: argparse.Namespace) -> None:
    """``--scheduler ADDRESS``: refuse it (one line) before any work unless a Dask scheduler answers there."""
    if getattr(args, "scheduler", None) is not None:
        from psrverify.scheduler import probe_scheduler

        probe_scheduler(args.scheduler)


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse unusable output paths before the work, not after it."""
    from psrverify.io import check_folder, check_output

    for flag, attribute in (("--json", "json"), ("-o", "output")):
        if getattr(args, attribute, None) is not None:
            check_output(getattr(args, attribute), flag=flag)
    if getattr(args, "out", None) is not None:
        check_folder(args.out, flag="--out")


def make_consoles(json_to_stdout: bool) -> tuple[Console, Console]:
    """The console of the tables and the one of progress and notes (standard error)."""
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:  # rich >= 13.4 would exit 1 itself; main() exits 141
            raise BrokenPipeError

    err = _Console(stderr=True)
    if json_to_stdout:  # standard output carries only the JSON: tables go to stderr
        return err, err
    if sys.stdout.isatty() or os.environ.get("COLUMNS"):
        return _Console(), err  # rich reads COLUMNS itself
    return _Console(width=PIPED_WIDTH), err


def progress_bars(err: Console) -> AbstractContextManager[Callable[[str, int, int], None] | None]:
    """Progress bars on standard error when it is a terminal; the callback is None otherwise."""
    from psrverify import report

    return report.progress_bar(err, enabled=err.is_terminal)


def stage(progress: Callable[[str, int, int], None] | None, label: str) -> Callable[[int, int], None] | None:
    """The ``(done, total)`` callback of one labelled bar of ``progress``, or None without bars."""
    return None if progress is None else (lambda done, total: progress(label, done, total))


# ---------------------------------------------------------- error handling
def quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the exit-time flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def internal_error(exc: BaseException) -> int:
    """Exit 3: one summary line, then the traceback."""
    summary = " ".join(f"{type(exc).__name__}: {exc}".split())
    print(error_line(summary, label="internal error (a bug, please report it)"), file=sys.stderr)
    traceback.print_exception(exc, file=sys.stderr)
    return EXIT_INTERNAL
