"""``psrverify reproduce``: run the paper's sweeps and write a report folder.

Stopped by Ctrl-C, SIGTERM or a failed sweep job, it first writes what finished,
marked partial, and exits 130, 143 or 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from psrverify.cli import common
from psrverify.errors import InvalidArgument, PsrVerifyError

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.experiments.setup import TransferSetup
    from psrverify.results import Reproduction
    from psrverify.spec import Spec

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    reproduce = common.add_command(sub, "reproduce", "run the paper's sweeps and write a report folder")
    reproduce.add_argument("spec", help="a YAML spec with sources, a target and an experiment (e.g. specs/set2.yaml)")
    reproduce.add_argument("--out", metavar="DIR", type=common.FOLDER,
                           help="report folder (default: reports/<spec name>; its parent must exist)")
    common.seed_option(reproduce)
    common.executor_options(reproduce, "the trials")
    common.mapping_option(reproduce)
    reproduce.add_argument("--quick", action="store_true", help="tiny sweeps for smoke tests (verdicts only indicative)")
    reproduce.add_argument("--designs", metavar="FILE", default=None,
                           help="design-sensitivity section from a JSON written by 'designs --json' (same spec)")
    reproduce.add_argument("--design-box", type=common.BOX, default=None, metavar="RxC",
                           help="design-sensitivity section from a design sweep run here in this box")
    reproduce.add_argument("--confirm", type=common.COUNT, default=None, metavar="N",
                           help="with --design-box: designs confirmed with the real pipeline (default: 2, 1 with --quick)")
    common.validating_option(reproduce)
    common.model_options(reproduce)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.experiments import run_reproduce
    from psrverify.experiments.future_work import with_design_rates
    from psrverify.experiments.stopping import STOPS, Stopped, sigterm_as_interrupt
    from psrverify.io import check_folder
    from psrverify.pipeline import quick_reproduce_spec
    from psrverify.spec import load_spec

    common.check_scheduler(args)
    spec = common.with_validating(args, load_spec(args.spec))
    if args.quick:
        spec = quick_reproduce_spec(spec)
    out, default = _report_folder(args, spec)
    check_folder(out, parents=default, flag=None if default else "--out")  # refuse a bad folder before the run
    workers = common.workers(args)
    sensitivity = _designs_file(args, spec)  # a bad --designs file is refused before the run
    with sigterm_as_interrupt():
        with common.progress_bars(err) as progress:
            result = run_reproduce(
                spec,
                setup=_mapped_setup(spec, args),
                seed=args.seed,
                workers=workers,
                progress=common.stage(progress, "sweeps"),
                scheduler=args.scheduler,
                reduced=args.quick,
                keep_partial=True,
            )
            if result.stopped is None and args.design_box is not None:
                try:
                    sensitivity = _design_sweep(args, spec, workers, progress)
                except STOPS as exc:  # keep the reproduction (interrupt, failed job, dead worker): the section is missing
                    result = dataclasses.replace(result, stopped=Stopped.of(exc, during="design sweep"))
        if sensitivity is not None:
            result = dataclasses.replace(
                result, designs=sensitivity, future_work=with_design_rates(result.future_work, sensitivity)
            )
        if result.stopped is None:
            stopped = _write_report(out, result, args, "while writing")
            if stopped is not None:
                return stopped
            report.render_reproduce(console, result, out)
            return common.EXIT_OK
        return _write_partial(out, result, args)


def _mapped_setup(spec: Spec, args: argparse.Namespace) -> TransferSetup:
    """The spec's transfer setup with each source mapped as ``--mapping`` says."""
    from psrverify.experiments import prepare
    from psrverify.experiments.mapping import map_sources

    return map_sources(prepare(spec), common.mapping_mode(args))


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


def _write_report(out: Path, result: Reproduction, args: argparse.Namespace, when: str) -> int | None:
    """Write the report folder; the exit status (after one line) if an interrupt stopped the writing."""
    from psrverify import report
    from psrverify.experiments.stopping import Terminated, interrupt_behind

    try:
        try:
            report.write_reproduce_folder(out, result, command=args.command_line, reduced=args.quick,
                                             arguments=args.arguments)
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
        return common.EXIT_TERMINATED if terminated else common.EXIT_INTERRUPTED
    return None


def _write_partial(out: Path, result: Reproduction, args: argparse.Namespace) -> int:
    """``reproduce`` stopped early: say why (one line), write what finished, exit 130, 143 or 1."""
    stopped = result.stopped
    if stopped is None:
        raise InvalidArgument("_write_partial needs a run that stopped early")
    status = {"interrupted": common.EXIT_INTERRUPTED, "terminated": common.EXIT_TERMINATED}.get(stopped.reason, common.EXIT_FAILED)
    if stopped.reason == "failed":
        print(common.error_line(stopped.message), file=sys.stderr)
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
    from psrverify.experiments.designs.checkpoint import spec_sha256

    if args.designs is not None and args.design_box is not None:
        raise PsrVerifyError("give --designs FILE or --design-box RxC, not both", where="--designs")
    if args.confirm is not None and args.design_box is None:
        raise PsrVerifyError("--confirm needs --design-box (a designs JSON was confirmed when it was written)", where="--confirm")
    if args.design_box is not None:  # a spec the sweep cannot enumerate is refused now, not after the reproduction
        from psrverify.experiments.designs.combine import spec_facts, task_spaces

        try:
            task_spaces(spec, spec_facts(spec, None), args.design_box)
        except PsrVerifyError as err:
            if err.where is not None:  # a fact's file:line says where already
                raise
            raise PsrVerifyError(err.what, where="--design-box") from None
    if args.designs is None:
        return None
    data = read_designs(args.designs, spec.name, spec_sha256(args.spec))
    return design_section(data, source=f"`{args.designs}`")


def _design_sweep(
    args: argparse.Namespace, spec: Spec, workers: int, progress: Callable[[str, int, int], None] | None
) -> dict[str, object]:
    """``reproduce --design-box RxC``: the design-sensitivity section from a sweep run here."""
    from psrverify.executor import executor_for
    from psrverify.experiments.design_section import QUICK_CONFIRM, REPRODUCE_CONFIRM, design_section
    from psrverify.experiments.designs import enumerate_designs
    from psrverify.report import designs_json

    default = QUICK_CONFIRM if args.quick else REPRODUCE_CONFIRM
    sweep = enumerate_designs(
        spec,
        box=args.design_box,
        executor=executor_for(workers, args.scheduler),
        progress=common.stage(progress, "designs"),
        confirm=default if args.confirm is None else args.confirm,
        seed=args.seed,
        confirm_progress=common.stage(progress, "confirm designs"),
        mapping=common.mapping_mode(args),
    )
    return design_section(designs_json(sweep), source=f"`--design-box {args.design_box[0]}x{args.design_box[1]}`")
