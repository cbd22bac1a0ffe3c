"""``python -m psrverify``: check, predict, reproduce, export, equivalent, designs.

Exit status (the contract scripts rely on):

- 0 every check passed;
- 1 a check failed;
- 2 bad input or an unusable path: one line ``psrverify: error: <where>: <what>``
  on stderr, no traceback (also a request beyond a limit, which names the flag
  that raises it);
- 3 an internal error, a bug: one line ``psrverify: internal error (a bug,
  please report it): <summary>``, then the traceback;
- 130 interrupted (Ctrl-C); 141 standard output closed early (``| head``), quietly;
- ``reproduce`` only: 143 terminated (SIGTERM); on 130, 143, or 1 for a sweep job that
  failed (one line naming the job and its error), it first writes the report folder
  with what finished, marked partial.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from psrverify.errors import InvalidArgument, PsrVerifyError, SpecError, did_you_mean

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.notation import Steps
    from psrverify.spec import Spec, Task
    from psrverify.pomdp import POMDP
    from psrverify.psr.model import LinearPSR
    from psrverify.results import CheckRun, Reproduction

__all__ = [
    "main",
    "run",
    "build_parser",
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
    "EXIT_TERMINATED",
]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 130, 141
#: ``reproduce`` stopped by SIGTERM (128 + 15, as the shell reports it), after writing what finished.
EXIT_TERMINATED = 143

#: Seeds are 63-bit non-negative integers (numpy's SeedSequence takes any
#: non-negative int; the bound keeps them portable to JSON and to other tools).
SEED_BOUND = 2**63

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
  143  terminated (SIGTERM; reproduce only)
  reproduce, stopped by Ctrl-C, SIGTERM or a failed sweep job (exit 1), first writes what
  finished to its folder, marked partial
"""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``psrverify: error: <what> (see '<prog> --help')``."""

    def error(self, message: str) -> NoReturn:
        where, what = self.prog, message
        if message.startswith("argument ") and ": " in message:  # "argument --seed: expected ..."
            where, what = message[len("argument "):].split(": ", 1)
        print(f"psrverify: error: {where}: {what} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer below 2**63, got {text!r}") from None
    if not 0 <= value < SEED_BOUND:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer below 2**63, got {text!r}")
    return value


def _output(text: str) -> str:
    if text == "":
        raise argparse.ArgumentTypeError("expected a file name or '-' for standard output, got ''")
    return text


def _folder(text: str) -> str:
    if text == "":
        raise argparse.ArgumentTypeError("expected a folder name, got ''")
    return text


def _box(text: str) -> tuple[int, int]:
    import re

    match = re.fullmatch(r"([1-9][0-9]?)x([1-9][0-9]?)", text.strip())
    if match is None:
        raise argparse.ArgumentTypeError(f"expected ROWSxCOLUMNS such as 4x4, got {text!r}")
    return int(match[1]), int(match[2])


def _version() -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("psrverify")
    except (ImportError, PackageNotFoundError):
        from psrverify import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """Every command and its options (long, as argparse declarations are: one line per option)."""
    from psrverify.limits import FLAGS, Limits

    parser = _Parser(
        prog="psrverify",
        description="Exact, verified linear PSRs and the transfer algorithms of "
        "'Transfer from Multiple Linear PSRs'.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"psrverify {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def model_options(p: argparse.ArgumentParser) -> None:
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
                type=_positive,
                default=field.default,
                metavar="N",
                help=LIMIT_HELP[field.name],
            )

    def seed_option(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--seed",
            type=_seed,
            default=None,
            metavar="N",
            help="seed of every random choice, 0 <= N < 2**63 (default: the spec's experiment.seed)",
        )

    def add(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    check = add("check", "build every task's PSR exactly and run every check")
    check.add_argument("spec", help="a YAML spec or a Cassandra .POMDP file")
    check.add_argument("--json", metavar="FILE", type=_output, help="write all results as JSON ('-': standard output)")
    check.add_argument("--out", metavar="DIR", type=_folder, help="also write results.json and report.md in this folder")
    seed_option(check)
    check.add_argument("--quick", action="store_true", help="fewer episodes and samples (for smoke tests)")
    check.add_argument("--length", type=_positive, default=None, metavar="L",
                       help="check every test and history up to length L (default: as long as the budget allows)")
    check.add_argument("--no-planning", action="store_true", help="skip Q-learning, bounds and transfer")
    check.add_argument("--psr-out", metavar="FILE", type=_output, default=None,
                       help="save each task's exact PSR as JSON (+ .npz floats beside it); a spec with several "
                       "tasks writes FILE with '-<task>' before the suffix")
    model_options(check)

    predict = add("predict", "P(test | history) exactly, from the POMDP and from the PSR")
    predict.add_argument("model", help="a YAML spec or a .POMDP file")
    predict.add_argument("--task", help="the task of a spec (default: the target, else the only task)")
    predict.add_argument("--history", default="", help="e.g. '(S2-1)^2' or 'listen:tiger-left' (default: empty)")
    predict.add_argument("--test", required=True, help="e.g. '(E1-1)' or 'listen:tiger-left'")
    predict.add_argument("--json", metavar="FILE", type=_output, help="also write the answer as JSON ('-': standard output)")
    predict.add_argument("--psr", metavar="FILE", default=None,
                         help="use a PSR saved by 'check --psr-out' instead of building one (it must come from this model)")
    model_options(predict)

    reproduce = add("reproduce", "run the paper's sweeps and write a report folder")
    reproduce.add_argument("spec", help="a YAML spec with sources, a target and an experiment (e.g. specs/set2.yaml)")
    reproduce.add_argument("--out", metavar="DIR", type=_folder,
                           help="report folder (default: reports/<spec name>; its parent must exist)")
    seed_option(reproduce)
    reproduce.add_argument("--workers", type=_positive, default=None, metavar="N",
                           help="processes for the trials (default: the number of cores)")
    reproduce.add_argument("--scheduler", metavar="ADDRESS", default=None,
                           help="run the trials on a Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of locally")
    reproduce.add_argument("--quick", action="store_true", help="tiny sweeps for smoke tests (verdicts only indicative)")
    reproduce.add_argument("--designs", metavar="FILE", default=None,
                           help="design-sensitivity section from a JSON written by 'designs --json' (same spec)")
    reproduce.add_argument("--design-box", type=_box, default=None, metavar="RxC",
                           help="design-sensitivity section from a design sweep run here in this box")
    reproduce.add_argument("--confirm", type=_count, default=None, metavar="N",
                           help="with --design-box: designs confirmed with the real pipeline (default: 2, 1 with --quick)")
    model_options(reproduce)

    export = add("export", "write a task as a Cassandra .POMDP file")
    export.add_argument("spec", help="a YAML spec or a .POMDP file")
    export.add_argument("--task", help="the task to export (default: the target, else the only task)")
    export.add_argument("-o", "--output", required=True, metavar="FILE", type=_output,
                        help="the .POMDP file to write ('-': standard output)")
    export.add_argument("--discount", metavar="D", default=None,
                        help="the discount line, exact, 0 < D <= 1 (default: the model's, else 0.95 with a warning)")
    export.add_argument("--decimals", type=_positive, default=None, metavar="N",
                        help="round every probability to N decimal places (default: exact where every value "
                        "has a finite decimal expansion, else enough places that rows sum to 1 within 1e-5)")
    export.add_argument("--keep-extensions", action="store_true",
                        help="keep psrverify's OO: lines and exact p/q numbers (no solver reads them)")
    model_options(export)

    designs = add("designs", "enumerate every maze design the spec's facts allow and screen the paper's claims on each")
    designs.add_argument("spec", help="a YAML spec with structured facts (e.g. specs/set2.yaml)")
    designs.add_argument("--box", type=_box, default=(4, 4), metavar="RxC",
                         help="the bounding box of every maze, rows x columns (default: 4x4)")
    designs.add_argument("--json", metavar="FILE", type=_output, help="write the design space as JSON ('-': standard output)")
    designs.add_argument("--workers", type=_positive, default=None, metavar="N",
                         help="local worker processes (default: the number of cores)")
    designs.add_argument("--scheduler", metavar="ADDRESS", default=None,
                         help="run on a Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of locally")
    designs.add_argument("--max-listed", type=_positive, default=100, metavar="N",
                         help="designs listed one by one in the JSON (the summary counts all; default: 100)")
    designs.add_argument("--confirm", type=_count, default=None, metavar="N",
                         help="designs drawn uniformly and confirmed with the genetic search, Q-learning and the "
                              "spec's trials (0: screen only; default: 10)")
    seed_option(designs)
    model_options(designs)

    eq = add("equivalent", "prove two models equivalent, or print a shortest distinguishing (history, test)")
    eq.add_argument("a", metavar="A", help="a .POMDP file, a YAML spec (its target or only task), SPEC.yaml:TASK, "
                    "or a PSR saved by 'check --psr-out' (.json)")
    eq.add_argument("b", metavar="B", help="the same kinds as A")
    eq.add_argument("--task-a", metavar="NAME", help="the task of A when A is a spec")
    eq.add_argument("--task-b", metavar="NAME", help="the task of B when B is a spec")
    eq.add_argument("--json", metavar="FILE", type=_output, help="write the verdict as JSON ('-': standard output)")
    model_options(eq)
    return parser


# ----------------------------------------------------------------- helpers
def _parse_steps(text: str, where: str) -> Steps:
    """Parse a ``--test``/``--history`` string; errors say which flag was wrong."""
    from psrverify.notation import parse_sequence

    return parse_sequence(text, where=where)


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse unusable output paths before the work, not after it."""
    from psrverify.io import check_folder, check_output

    for flag, attribute in (("--json", "json"), ("-o", "output")):
        if getattr(args, attribute, None) is not None:
            check_output(getattr(args, attribute), flag=flag)
    if getattr(args, "out", None) is not None:
        check_folder(args.out, flag="--out")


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


def _console(json_to_stdout: bool) -> tuple[Console, Console]:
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


# ---------------------------------------------------------------- commands
def _cmd_check(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_check
    from psrverify.spec import load_model

    _check_outputs(args)
    spec = load_model(args.spec, renormalise=args.renormalise)
    if args.length is not None:
        _check_length_budget(spec, args.length)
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
    if args.psr_out:
        _save_psrs(args.psr_out, run, err)
    data = report.check_json(run, command=args.command_line, reduced=args.quick)
    if args.json:
        report.write_json_atomic(args.json, data, flag="--json")
    if args.out:
        report.write_check_folder(Path(args.out), run, data, command=args.command_line, reduced=args.quick)
    return EXIT_OK if run.passed else EXIT_FAILED


def _cmd_predict(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.limits import require
    from psrverify.psr.build import build_psr
    from psrverify.spec import load_model, pick_task

    _check_outputs(args)
    spec = load_model(args.model, renormalise=args.renormalise)
    task = pick_task(spec, args.task)
    model = task.pomdp
    history = model.encode(_parse_steps(args.history, "--history"), where="--history")
    test = model.encode(_parse_steps(args.test, "--test"), where="--test")
    require("max_length", len(history), f"a history of {len(history)} steps", where="--history")
    require("max_length", len(test), f"a test of {len(test)} steps", where="--test")
    if model.history_probability(history) == 0:
        raise PsrVerifyError(f"history {model.describe(history)} has probability 0 in task {model.name!r}", where="--history")
    exact = model.probability(test, history)
    psr = _saved_psr(args.psr, model) if args.psr else build_psr(model)
    from_psr = psr.predict(test, history)
    prediction = report.Prediction(
        model=str(spec.path),
        task=task.name,
        history=model.describe(history),
        test=model.describe(test),
        pomdp=exact,
        psr=from_psr,
        rank=psr.rank,
    )
    report.render_prediction(console, prediction)
    if args.json:
        report.write_json_atomic(args.json, report.prediction_json(prediction), flag="--json")
    return EXIT_OK if prediction.equal else EXIT_FAILED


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


def _saved_psr(path: str, model: POMDP) -> LinearPSR:
    """A PSR saved by ``check --psr-out``, refused unless it was built from ``model``."""
    from psrverify.psr.io import load_psr

    psr = load_psr(path)
    if psr.source_fingerprint is not None and psr.source_fingerprint != model.fingerprint():
        raise PsrVerifyError(
            f"the saved PSR was built from another model (fingerprint {psr.source_fingerprint[:12]}..., "
            f"task {model.name!r} has {model.fingerprint()[:12]}...)",
            where=path,
        )
    if (psr.actions, psr.observations) != (model.actions, model.observations):
        raise PsrVerifyError(f"the saved PSR's action and observation names differ from task {model.name!r}'s", where=path)
    return psr


def _report_folder(args: argparse.Namespace, spec: Spec) -> tuple[Path, bool]:
    if args.out:
        return Path(args.out), False
    name = spec.name
    if name in ("", ".", "..") or name.startswith(".") or "/" in name or "\\" in name or os.path.isabs(name):
        raise PsrVerifyError(
            f"the spec's name {name!r} is not a plain folder name; choose the report folder with --out",
            where=str(spec.path),
        )
    return Path("reports") / name, True


def _cmd_reproduce(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.experiments import run_reproduce
    from psrverify.experiments.stopping import Stopped, sigterm_as_interrupt
    from psrverify.io import check_folder
    from psrverify.pipeline import quick_reproduce_spec
    from psrverify.spec import load_spec

    spec = load_spec(args.spec)
    if args.quick:
        spec = quick_reproduce_spec(spec)
    out, default = _report_folder(args, spec)
    check_folder(out, parents=default, flag=None if default else "--out")  # refuse a bad folder before the run
    workers = args.workers or os.cpu_count() or 1
    sensitivity = _designs_file(args, spec)  # a bad --designs file is refused before the run
    with sigterm_as_interrupt():
        with report.progress_bar(err, enabled=err.is_terminal) as progress:
            result = run_reproduce(
                spec,
                seed=args.seed,
                workers=workers,
                progress=None if progress is None else (lambda d, t: progress("sweeps", d, t)),
                scheduler=args.scheduler,
                reduced=args.quick,
                keep_partial=True,
            )
            if result.stopped is None and args.design_box is not None:
                try:
                    sensitivity = _design_sweep(args, spec, workers, progress)
                except KeyboardInterrupt as exc:  # keep the reproduction: only the design section is missing
                    result = dataclasses.replace(result, stopped=Stopped.of(exc, during="design sweep"))
        if sensitivity is not None:
            result = dataclasses.replace(result, designs=sensitivity)
        if result.stopped is None:
            stopped = _write_report(out, result, args, "while writing")
            if stopped is not None:
                return stopped
            report.render_reproduce(console, result, out)
            return EXIT_OK
        return _write_partial(out, result, args)


def _write_report(out: Path, result: Reproduction, args: argparse.Namespace, when: str) -> int | None:
    """Write the report folder; the exit status (after one line) if an interrupt stopped the writing."""
    from psrverify import report
    from psrverify.experiments.stopping import Terminated, interrupt_behind

    try:
        try:
            report.write_reproduce_folder(out, result, command=args.command_line, reduced=args.quick)
        except Exception as error:  # an interrupt inside an import can come out as another error
            interrupt = interrupt_behind(error)
            if interrupt is None:
                raise
            raise interrupt from None
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        done = (out / "results.json").exists()
        print(f"psrverify: {'terminated' if terminated else 'interrupted'} {when} {out}/: "
              + ("report.md, results.json and the tables were written, not every figure"
                 if done else "nothing was written"), file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    return None


def _write_partial(out: Path, result: Reproduction, args: argparse.Namespace) -> int:
    """``reproduce`` stopped early: say why (one line), write what finished, exit 130, 143 or 1."""
    stopped = result.stopped
    if stopped is None:
        raise InvalidArgument("_write_partial needs a run that stopped early")
    status = {"interrupted": EXIT_INTERRUPTED, "terminated": EXIT_TERMINATED}.get(stopped.reason, EXIT_FAILED)
    if stopped.reason == "failed":
        print(f"psrverify: error: {stopped.message}", file=sys.stderr)
    else:
        print(f"psrverify: {stopped.message}; writing what finished to {out}/ (Ctrl-C again stops at once)",
              file=sys.stderr)
    again = _write_report(out, result, args, "again while writing")
    if again is not None:
        return again
    where = " (the worker's traceback is in results.json, stopped.traceback)" if stopped.traceback else ""
    print(f"psrverify: wrote the finished part to {out}/, marked partial: {len(result.finished)} part(s) "
          f"finished, {len(result.missing)} not{where}", file=sys.stderr)
    return status


def _designs_file(args: argparse.Namespace, spec: Spec) -> dict[str, object] | None:
    """``reproduce --designs FILE``: the design-sensitivity section from a JSON ``designs --json``
    wrote (checked before the run), or None; also refuses conflicting flags."""
    from psrverify.experiments.design_section import design_section, read_designs

    if args.designs is not None and args.design_box is not None:
        raise PsrVerifyError("give --designs FILE or --design-box RxC, not both", where="--designs")
    if args.confirm is not None and args.design_box is None:
        raise PsrVerifyError("--confirm needs --design-box (a designs JSON was confirmed when it was written)", where="--confirm")
    if args.designs is None:
        return None
    return design_section(read_designs(args.designs, spec.name), source=f"`{args.designs}`")


def _design_sweep(
    args: argparse.Namespace, spec: Spec, workers: int, progress: Callable[[str, int, int], None] | None
) -> dict[str, object]:
    """``reproduce --design-box RxC``: the design-sensitivity section from a sweep run here."""
    from psrverify.executor import executor_for
    from psrverify.experiments.design_section import QUICK_CONFIRM, REPRODUCE_CONFIRM, design_section
    from psrverify.experiments.designs import enumerate_designs

    default = QUICK_CONFIRM if args.quick else REPRODUCE_CONFIRM
    sweep = enumerate_designs(
        spec,
        box=args.design_box,
        executor=executor_for(workers, args.scheduler),
        progress=None if progress is None else (lambda d, t: progress("designs", d, t)),
        confirm=default if args.confirm is None else args.confirm,
        seed=args.seed,
        confirm_progress=None if progress is None else (lambda d, t: progress("confirm designs", d, t)),
    )
    return design_section(sweep.to_json(), source=f"`--design-box {args.design_box[0]}x{args.design_box[1]}`")


def _cmd_export(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.io import write_atomic
    from psrverify.cassandra import export
    from psrverify.numeric import parse_exact
    from psrverify.spec import load_model, pick_task

    _check_outputs(args)
    discount = None
    if args.discount is not None:
        discount = parse_exact(args.discount, where="--discount", what="discount")
        if not 0 < discount <= 1:
            raise PsrVerifyError(f"expected a discount in (0, 1], got {args.discount!r}", where="--discount")
    spec = load_model(args.spec, renormalise=args.renormalise)
    task = pick_task(spec, args.task)
    result = export(task.pomdp, discount=discount, decimals=args.decimals, keep_extensions=args.keep_extensions)
    write_atomic(args.output, result.text, flag="-o")
    for warning in result.warnings:
        print(f"psrverify: warning: {warning}", file=sys.stderr)
    if args.output != "-":
        console.print(f"wrote {args.output} ({task.pomdp.n_states} states, task {task.name!r}, "
                      f"{'exact' if result.exact else 'rounded, not exact'})")
    return EXIT_OK


def _cmd_designs(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.executor import executor_for
    from psrverify.experiments.designs import DEFAULT_CONFIRM, enumerate_designs
    from psrverify.spec import load_spec

    _check_outputs(args)
    spec = load_spec(args.spec, renormalise=args.renormalise)
    executor = executor_for(args.workers or os.cpu_count() or 1, args.scheduler)
    with report.progress_bar(err, enabled=err.is_terminal) as progress:
        sweep = enumerate_designs(
            spec,
            box=args.box,
            executor=executor,
            progress=None if progress is None else (lambda d, t: progress("designs", d, t)),
            max_listed=args.max_listed,
            confirm=DEFAULT_CONFIRM if args.confirm is None else args.confirm,
            seed=args.seed,
            confirm_progress=None if progress is None else (lambda d, t: progress("confirm", d, t)),
        )
    data = sweep.to_json()
    report.render_designs(console, sweep)
    if args.json:
        report.write_json_atomic(args.json, data, flag="--json")
    return EXIT_OK


def _cmd_equivalent(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_equivalent

    _check_outputs(args)
    with report.progress_bar(err, enabled=err.is_terminal) as progress:
        run = run_equivalent(args.a, args.b, task_a=args.task_a, task_b=args.task_b,
                             renormalise=args.renormalise, progress=progress)
    report.render_equivalence(console, run)
    if args.json:
        report.write_json_atomic(args.json, report.equivalence_json(run), flag="--json")
    return EXIT_OK if run.passed else EXIT_FAILED


COMMANDS: dict[str, Callable[[argparse.Namespace, Console, Console], int]] = {
    "check": _cmd_check,
    "predict": _cmd_predict,
    "reproduce": _cmd_reproduce,
    "export": _cmd_export,
    "equivalent": _cmd_equivalent,
    "designs": _cmd_designs,
}


@contextmanager
def _limits_from(args: argparse.Namespace) -> Iterator[None]:
    from psrverify.limits import Limits, using

    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(Limits) if hasattr(args, f.name)}
    with using(Limits(**values)):
        yield


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the exit-time flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _command_line(argv: Sequence[str]) -> str:
    return shlex.join(["python", "-m", "psrverify", *argv])


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (see the module docstring)."""
    try:
        # One BLAS thread per process (set before numpy is first imported, which the
        # commands do lazily): the sweeps run a process per core, and a multithreaded
        # OpenBLAS on a busy 2-core machine was measured 70x slower.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        arguments = list(sys.argv[1:] if argv is None else argv)
        try:
            args = build_parser().parse_args(arguments)
        except SystemExit as exit_:  # --help, --version (0) and argument errors (2)
            return exit_.code if isinstance(exit_.code, int) else EXIT_BAD_INPUT
        args.command_line = _command_line(arguments)
        console, err = _console(getattr(args, "json", None) == "-" or getattr(args, "output", None) == "-")
        with _limits_from(args):
            status = COMMANDS[args.command](args, console, err)
        sys.stdout.flush()
        return status
    except InvalidArgument as exc:  # an API misuse reached the CLI: a bug here, not the user's input
        return _internal_error(exc)
    except PsrVerifyError as exc:
        # One plain line (no rich wrapping), so scripts and people read the same thing.
        print(f"psrverify: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("psrverify: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # noqa: BLE001 - the contract: every other exception is a bug, exit 3
        return _internal_error(exc)


def run() -> NoReturn:
    """The ``psrverify`` script and ``python -m psrverify``: :func:`main`, then exit with its status.

    After Ctrl-C (or ``reproduce``'s SIGTERM) the process ends with ``os._exit(130)``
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


def _internal_error(exc: BaseException) -> int:
    summary = " ".join(f"{type(exc).__name__}: {exc}".split())
    if len(summary) > 300:
        summary = summary[:300] + " ..."
    print(f"psrverify: internal error (a bug, please report it): {summary}", file=sys.stderr)
    traceback.print_exception(exc, file=sys.stderr)
    return EXIT_INTERNAL
