"""``psrverify distance``: the discounted L2 distance between two models, in closed form."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psrverify.cli import common

if TYPE_CHECKING:
    from rich.console import Console

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    d = common.add_command(sub, "distance", "the discounted L2 distance between two models, exactly where the size allows")
    d.add_argument("a", metavar="A", help="a .POMDP file, a YAML spec (its target or only task), SPEC.yaml:TASK, "
                   "or a PSR saved by 'check --psr-out' (.json)")
    d.add_argument("b", metavar="B", help="the same kinds as A, over the same action and observation names")
    d.add_argument("--task-a", metavar="NAME", help="the task of A when A is a spec")
    d.add_argument("--task-b", metavar="NAME", help="the task of B when B is a spec")
    d.add_argument("--discount", metavar="λ", default="1/2",
                   help="the weight of each step, 0 < λ < 1, exactly from its text (default: 1/2); each action "
                   "weighs 1/|A|, so a word of length k weighs (λ/|A|)^k")
    d.add_argument("--method", choices=("auto", "exact", "float"), default="auto",
                   help="exact rationals or float64 with a proven error bound (POMDPs); auto: exact up to "
                   "1600 unknowns per linear system (default)")
    d.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write the distance as JSON ('-': standard output)")
    common.model_options(d)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.pipeline import run_distance
    from psrverify.psr.l2distance import parse_discount

    common.check_outputs(args)
    discount = parse_discount(args.discount)
    exact = {"auto": None, "exact": True, "float": False}[args.method]
    with common.progress_bars(err) as progress:
        run = run_distance(args.a, args.b, task_a=args.task_a, task_b=args.task_b, renormalise=args.renormalise,
                           discount=discount, exact=exact, progress=progress)
    report.render_distance(console, run)
    if args.json:
        report.write_json_atomic(args.json, report.stamped("distance", report.distance_json(run), command=args.arguments),
                                 flag="--json")
    return common.EXIT_OK
