"""``psrverify export``: write a task as a Cassandra ``.POMDP`` file."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from psrverify.cli import common
from psrverify.errors import PsrVerifyError

if TYPE_CHECKING:
    from rich.console import Console

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    export = common.add_command(sub, "export", "write a task as a Cassandra .POMDP file")
    export.add_argument("spec", help="a YAML spec or a .POMDP file")
    export.add_argument("--task", help="the task to export (default: the target, else the only task)")
    export.add_argument("-o", "--output", required=True, metavar="FILE", type=common.OUTPUT,
                        help="the .POMDP file to write ('-': standard output)")
    export.add_argument("--discount", metavar="D", default=None,
                        help="the discount line, exact, 0 < D <= 1 (default: the model's, else 0.95 with a warning)")
    export.add_argument("--decimals", type=common.POSITIVE, default=None, metavar="N",
                        help="round every probability to N decimal places (default: exact where every value "
                        "has a finite decimal expansion, else enough places that rows sum to 1 within 1e-5)")
    export.add_argument("--keep-extensions", action="store_true",
                        help="keep psrverify's OO: lines and exact p/q numbers (no solver reads them)")
    common.model_options(export)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify.cassandra import export
    from psrverify.io import write_atomic
    from psrverify.numeric import parse_exact
    from psrverify.spec import load_model, pick_task

    common.check_outputs(args)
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
    return common.EXIT_OK
