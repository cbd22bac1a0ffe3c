"""``psrverify check``: build every task's PSR exactly and run every check."""

from __future__ import annotations

import argparse
import os
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from psrverify.cli import common
from psrverify.errors import PsrVerifyError

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.results import CheckRun
    from psrverify.spec import Spec

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    check = common.add_command(sub, "check", "build every task's PSR exactly and run every check")
    check.add_argument("spec", help="a YAML spec, a Cassandra .POMDP file, a shipped model's name, or a saved PSR (.json) "
                       "checked on its own")
    check.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write all results as JSON ('-': standard output)")
    check.add_argument("--out", metavar="DIR", type=common.FOLDER, help="also write results.json and report.md in this folder")
    common.seed_option(check)
    common.mapping_option(check)
    check.add_argument("--quick", action="store_true", help="fewer episodes and samples (for smoke tests)")
    check.add_argument("--length", type=common.POSITIVE, default=None, metavar="L",
                       help="check every test and history up to length L (default: as long as the budget allows)")
    check.add_argument("--no-planning", action="store_true", help="skip Q-learning, bounds and transfer")
    check.add_argument("--psr-out", metavar="FILE", type=common.OUTPUT, default=None,
                       help="save each task's exact PSR as JSON in FILE.json (a name ending in .json, or without a "
                       "suffix) and its float arrays in FILE.npz beside it; a spec with several tasks writes "
                       "FILE-<task>.json and FILE-<task>.npz")
    common.validating_option(check)
    common.model_options(check)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_check
    from psrverify.spec import load_model

    common.check_outputs(args)
    from psrverify.cli.standalone import check_psr_file, is_psr_file

    if is_psr_file(args.spec):
        return check_psr_file(args, console)
    spec = common.with_validating(args, load_model(args.spec, renormalise=args.renormalise))
    _check_psr_out(args, [t.name for t in spec.tasks])
    if args.length is not None:
        _check_length_budget(spec, args.length)
    report.render_models(console, [t.pomdp for t in spec.tasks], [t.role for t in spec.tasks])
    with common.progress_bars(err) as progress:
        run = run_check(
            spec,
            seed=args.seed,
            quick=args.quick,
            length=args.length,
            planning=not args.no_planning,
            progress=progress,
            mapping=common.mapping_mode(args),
        )
    report.render_check_run(console, run)
    if args.psr_out:
        _save_psrs(args.psr_out, run, err)
    data = report.stamped("check", report.check_json(run, command=args.command_line, reduced=args.quick),
                          command=args.arguments)
    if args.json:
        report.write_json_atomic(args.json, data, flag="--json")
    if args.out:
        report.write_check_folder(Path(args.out), run, data, command=args.command_line, reduced=args.quick)
    return common.EXIT_OK if run.passed else common.EXIT_FAILED


def _check_length_budget(spec: Spec, length: int) -> None:
    """``--length L``: refuse up front when the exhaustive table would be too large."""
    from psrverify.limits import require

    where = f"--length {length}"
    require("max_length", length, f"a length of {length}", where=where)
    for task in spec.tasks:
        pairs = task.pomdp.n_actions * task.pomdp.n_observations
        tests = sum(pairs**k for k in range(1, length + 1))
        require(
            "max_predictions",
            (tests + 1) * tests,
            f"the table of task {task.name!r} ({tests + 1} histories x {tests} tests)",
            where=where,
        )


def _psr_paths(path: str, names: Sequence[str]) -> list[tuple[Path, Path]]:
    """``--psr-out FILE``: each task's (JSON, ``.npz``) pair (``FILE`` itself for a single task)."""
    from psrverify.psr.io import arrays_path

    target = Path(path)
    pairs = []
    for name in names:
        if len(names) > 1 and ("/" in name or "\0" in name or os.sep in name):
            raise PsrVerifyError(f"task {name!r} cannot be part of a file name (FILE-<task>.json): it holds a "
                                 "path separator; rename the task", where="--psr-out")
        out = target if len(names) == 1 else target.with_name(f"{target.stem}-{name}{target.suffix}")
        pairs.append((out, arrays_path(out)))
    return pairs


def _check_psr_out(args: argparse.Namespace, names: Sequence[str]) -> None:
    """Refuse a ``--psr-out`` that would destroy a file or write a device, before the work:
    a ``.json`` name (or none), regular files or new ones, and no output path shared by two
    outputs (``--json``, ``--out``'s files, every JSON and ``.npz`` of ``--psr-out``)."""
    from psrverify.io import check_output, file_kind

    if args.psr_out is None:
        return
    flag = "--psr-out"
    if args.psr_out == "-":
        raise PsrVerifyError("a saved PSR is a .json file with an .npz beside it; standard output cannot hold both", where=flag)
    if Path(args.psr_out).suffix not in ("", ".json"):
        raise PsrVerifyError(f"expected a name ending in .json (its float arrays go to the .npz beside it), "
                             f"got {args.psr_out!r}", where=flag)
    taken: dict[str, str] = {}
    if args.json not in (None, "-"):
        taken[os.path.realpath(args.json)] = "--json"
    if args.out is not None:
        for name in ("results.json", "report.md"):
            taken[os.path.realpath(os.path.join(args.out, name))] = f"--out (its {name})"
    label = f"{flag} {args.psr_out}"
    for path in (p for pair in _psr_paths(args.psr_out, names) for p in pair):
        try:
            mode = os.stat(path).st_mode
        except OSError:
            mode = None  # a new file; check_output says what else is wrong
        if mode is not None and not stat.S_ISREG(mode):
            raise PsrVerifyError(f"{path} is {file_kind(mode)}; a saved PSR is written to regular files (or new ones)",
                                 where=label)
        check_output(str(path), flag=flag)
        real = os.path.realpath(path)
        if real in taken:
            raise PsrVerifyError(f"{path} is also written by {taken[real]}; every output needs its own file", where=flag)
        taken[real] = f"{flag} (as {path.name})"


def _save_psrs(path: str, run: CheckRun, err: Console) -> None:
    """``check --psr-out``: one JSON and one ``.npz`` per task (checked by :func:`_check_psr_out`)."""
    from psrverify.psr.io import save_psr

    for verified, (out, npz) in zip(run.tasks, _psr_paths(path, [t.name for t in run.tasks]), strict=True):
        save_psr(verified.psr, out, source=verified.pomdp)
        err.print(f"saved the PSR of task {verified.name!r} to {out} (+ {npz.name})")
