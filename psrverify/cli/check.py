"""``psrverify check``: build every task's PSR exactly and run every check."""

from __future__ import annotations

import argparse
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
    check.add_argument("spec", help="a YAML spec or a Cassandra .POMDP file")
    check.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write all results as JSON ('-': standard output)")
    check.add_argument("--out", metavar="DIR", type=common.FOLDER, help="also write results.json and report.md in this folder")
    common.seed_option(check)
    common.mapping_option(check)
    check.add_argument("--quick", action="store_true", help="fewer episodes and samples (for smoke tests)")
    check.add_argument("--length", type=common.POSITIVE, default=None, metavar="L",
                       help="check every test and history up to length L (default: as long as the budget allows)")
    check.add_argument("--no-planning", action="store_true", help="skip Q-learning, bounds and transfer")
    check.add_argument("--psr-out", metavar="FILE", type=common.OUTPUT, default=None,
                       help="save each task's exact PSR as JSON (+ .npz floats beside it); a spec with several "
                       "tasks writes FILE with '-<task>' before the suffix")
    common.validating_option(check)
    common.model_options(check)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_check
    from psrverify.spec import load_model

    common.check_outputs(args)
    spec = common.with_validating(args, load_model(args.spec, renormalise=args.renormalise))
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


def _save_psrs(path: str, run: CheckRun, err: Console) -> None:
    """``check --psr-out``: one file per task (``FILE`` itself for a single task)."""
    from psrverify.psr.io import save_psr

    target = Path(path)
    if path == "-":
        raise PsrVerifyError("a saved PSR is a .json file with an .npz beside it; standard output cannot hold both", where="--psr-out")
    for verified in run.tasks:
        out = target if len(run.tasks) == 1 else target.with_name(f"{target.stem}-{verified.name}{target.suffix}")
        save_psr(verified.psr, out, source=verified.pomdp)
        err.print(f"saved the PSR of task {verified.name!r} to {out} (+ {out.with_suffix('.npz').name})")
