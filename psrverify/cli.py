"""``python -m psrverify``: check, predict, reproduce, export.

Exit status: 0 every check passed, 1 a check failed, 2 bad input (one line on
stderr saying what and where, no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console

from psrverify import report
from psrverify.errors import PsrVerifyError

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="psrverify",
        description="Exact, verified linear PSRs and the transfer algorithms of "
        "'Transfer from Multiple Linear PSRs'.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def model_options(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--renormalise",
            action="store_true",
            help="divide .POMDP rows that do not sum to exactly 1 by their exact sum",
        )

    check = sub.add_parser("check", help="build every task's PSR exactly and run every check")
    check.add_argument("spec", help="a YAML spec or a Cassandra .POMDP file")
    check.add_argument("--json", metavar="FILE", help="write all results as JSON")
    check.add_argument("--out", metavar="DIR", help="also write results.json and report.md here")
    check.add_argument("--seed", type=int, default=None, help="seed of every random choice (default: the spec's)")
    check.add_argument("--quick", action="store_true", help="fewer episodes and samples (for smoke tests)")
    check.add_argument("--length", type=_positive, default=None, help="check all tests and histories up to this length")
    check.add_argument("--no-planning", action="store_true", help="skip Q-learning, bounds and transfer")
    model_options(check)

    predict = sub.add_parser("predict", help="P(test | history) exactly, from the POMDP and from the PSR")
    predict.add_argument("model", help="a YAML spec or a .POMDP file")
    predict.add_argument("--task", help="the task of a spec (default: the target, else the only task)")
    predict.add_argument("--history", default="", help="e.g. '(S2-1)^2' or 'listen:tiger-left' (default: empty)")
    predict.add_argument("--test", required=True, help="e.g. '(E1-1)' or 'listen:tiger-left'")
    model_options(predict)

    reproduce = sub.add_parser("reproduce", help="run the paper's sweeps and write reports/<spec name>/")
    reproduce.add_argument("spec")
    reproduce.add_argument("--out", metavar="DIR", help="report folder (default: reports/<spec name>)")
    reproduce.add_argument("--seed", type=int, default=None)
    reproduce.add_argument("--workers", type=_positive, default=None, help="processes for the trials (default: cores)")
    reproduce.add_argument("--quick", action="store_true", help="tiny sweeps (for smoke tests)")

    export = sub.add_parser("export", help="write a task as a Cassandra .POMDP file")
    export.add_argument("spec")
    export.add_argument("--task", help="the task to export (default: the target, else the only task)")
    export.add_argument("-o", "--output", required=True, metavar="FILE")
    model_options(export)
    return parser


def _pick_task(spec, name: str | None):
    from psrverify.errors import SpecError, did_you_mean

    if name is not None:
        for task in spec.tasks:
            if task.name == name:
                return task
        names = [t.name for t in spec.tasks]
        raise SpecError(f"no task {name!r} (tasks: {', '.join(names)})" + did_you_mean(name, names), where=str(spec.path))
    targets = [t for t in spec.tasks if t.role == "target"]
    if targets:
        return targets[0]
    if len(spec.tasks) == 1:
        return spec.tasks[0]
    raise SpecError(f"the spec has {len(spec.tasks)} tasks and no target: choose one with --task", where=str(spec.path))


def _cmd_check(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.pipeline import run_check
    from psrverify.spec import load_model

    spec = load_model(args.spec, renormalise=args.renormalise)
    report.render_models(console, [t.pomdp for t in spec.tasks], [t.role for t in spec.tasks])
    with report.progress_bar(err, enabled=err.is_terminal) as progress:
        run = run_check(
            spec,
            seed=args.seed,
            quick=args.quick,
            length=args.length,
            planning=not args.no_planning,
            progress=progress,
        )
    report.render_check_run(console, run)
    data = report.check_json(run)
    if args.json:
        report.write_json_atomic(args.json, data)
    if args.out:
        report.write_check_folder(Path(args.out), run, data)
    return EXIT_OK if run.passed else EXIT_FAILED


def _cmd_predict(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.notation import parse_sequence
    from psrverify.psr.model import build_psr
    from psrverify.spec import load_model

    spec = load_model(args.model, renormalise=args.renormalise)
    task = _pick_task(spec, args.task)
    model = task.pomdp
    history = model.encode(parse_sequence(args.history), where="--history")
    test = model.encode(parse_sequence(args.test), where="--test")
    if model.history_probability(history) == 0:
        raise PsrVerifyError(f"history {model.describe(history)} has probability 0 in task {model.name!r}", where="--history")
    exact = model.probability(test, history)
    psr = build_psr(model)
    from_psr = psr.predict(test, history)
    report.render_prediction(
        console,
        [
            (f"POMDP {model.name}", str(exact), f"{float(exact):.6g}"),
            (f"PSR (rank {psr.rank})", str(from_psr), f"{float(from_psr):.6g}"),
        ],
    )
    return EXIT_OK if exact == from_psr else EXIT_FAILED


def _cmd_reproduce(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.experiments import run_reproduce
    from psrverify.pipeline import quick_reproduce_spec
    from psrverify.spec import load_spec

    spec = load_spec(args.spec)
    if args.quick:
        spec = quick_reproduce_spec(spec)
    out = Path(args.out) if args.out else Path("reports") / spec.name
    workers = args.workers or os.cpu_count() or 1
    with report.progress_bar(err, enabled=err.is_terminal) as progress:
        result = run_reproduce(
            spec,
            seed=args.seed,
            workers=workers,
            progress=None if progress is None else (lambda d, t: progress("sweeps", d, t)),
        )
    report.write_reproduce_folder(out, result)
    report.render_reproduce(console, result, out)
    return EXIT_OK


def _cmd_export(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.cassandra import dumps
    from psrverify.spec import load_model

    spec = load_model(args.spec, renormalise=args.renormalise)
    task = _pick_task(spec, args.task)
    report.write_text_atomic(args.output, dumps(task.pomdp))
    console.print(f"wrote {args.output} ({task.pomdp.n_states} states, task {task.name!r})")
    return EXIT_OK


COMMANDS = {"check": _cmd_check, "predict": _cmd_predict, "reproduce": _cmd_reproduce, "export": _cmd_export}


def main(argv: Sequence[str] | None = None) -> int:
    # One BLAS thread per process (set before numpy is first imported, which the
    # commands do lazily): the sweeps run a process per core, and a multithreaded
    # OpenBLAS on a busy 2-core machine was measured 70x slower.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    args = build_parser().parse_args(argv)
    # Tables fit a terminal; piped output (CI logs, files) gets room for the wide ones.
    console = Console(width=None if sys.stdout.isatty() else 160)
    err = Console(stderr=True)
    try:
        return COMMANDS[args.command](args, console, err)
    except PsrVerifyError as exc:
        # One plain line (no rich wrapping), so scripts and people read the same thing.
        print(f"psrverify: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("psrverify: interrupted", file=sys.stderr)
        return 130

