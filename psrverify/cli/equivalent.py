"""``psrverify equivalent``: prove two models equivalent, or print a shortest distinguishing pair."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psrverify.cli import common

if TYPE_CHECKING:
    from rich.console import Console

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    eq = common.add_command(sub, "equivalent", "prove two models equivalent, or print a shortest distinguishing (history, test)")
    eq.add_argument("a", metavar="A", help="a .POMDP file, a YAML spec (its target or only task), SPEC.yaml:TASK, "
                    "or a PSR saved by 'check --psr-out' (.json)")
    eq.add_argument("b", metavar="B", help="the same kinds as A")
    eq.add_argument("--task-a", metavar="NAME", help="the task of A when A is a spec")
    eq.add_argument("--task-b", metavar="NAME", help="the task of B when B is a spec")
    eq.add_argument("--map", choices=("identity", "auto"), default="identity",
                    help="identity (default): match actions and observations by name; auto: search exactly for a "
                    "bijection of actions and observations under which A and B are equivalent, and print it")
    eq.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write the verdict as JSON ('-': standard output)")
    common.model_options(eq)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_equivalent

    common.check_outputs(args)
    with common.progress_bars(err) as progress:
        run = run_equivalent(args.a, args.b, task_a=args.task_a, task_b=args.task_b,
                             renormalise=args.renormalise, mapping=args.map, progress=progress)
    report.render_equivalence(console, run)
    if args.json:
        report.write_json_atomic(args.json, report.stamped("equivalent", report.equivalence_json(run), command=args.arguments),
                                 flag="--json")
    return common.EXIT_OK if run.passed else common.EXIT_FAILED
