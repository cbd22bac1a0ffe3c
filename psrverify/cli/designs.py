"""``psrverify designs``: enumerate every maze design the spec's facts allow and screen the claims."""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

from psrverify.cli import common

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.experiments.designs.checkpoint import Checkpoint
    from psrverify.experiments.methods import TransferMethod
    from psrverify.spec import Spec

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    designs = common.add_command(sub, "designs", "enumerate every maze design the spec's facts allow and screen the paper's claims on each")
    designs.add_argument("spec", help="a YAML spec with structured facts (e.g. specs/set2.yaml)")
    designs.add_argument("--box", type=common.BOX, default=(4, 4), metavar="RxC",
                         help="the bounding box of every maze, rows x columns (default: 4x4)")
    common.mapping_option(designs)
    designs.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write the design space as JSON ('-': standard output)")
    common.executor_options(designs, "the sweep")
    designs.add_argument("--max-listed", type=common.POSITIVE, default=100, metavar="N",
                         help="designs listed one by one in the JSON (the summary counts all; default: 100)")
    designs.add_argument("--confirm", type=common.COUNT, default=None, metavar="N",
                         help="designs drawn uniformly and confirmed with the genetic search, Q-learning and the "
                              "spec's trials (0: screen only; default: 10)")
    designs.add_argument("--methods", choices=("paper", "all"), default="paper",
                         help="transfer methods confirmed on each sampled design, on the same training: the paper's "
                              "Algorithm 3 only, or also each remedy of the paper's future work and the three together "
                              "(default: paper)")
    designs.add_argument("--checkpoint", metavar="FILE", default=None,
                         help="keep every confirmed design in FILE as it finishes, and resume from it: a later run "
                              "with the same spec, arguments and psrverify code confirms only the designs FILE lacks")
    common.seed_option(designs)
    common.validating_option(designs)
    common.model_options(designs)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.executor import executor_for
    from psrverify.experiments.designs import DEFAULT_CONFIRM, enumerate_designs
    from psrverify.experiments.designs.checkpoint import spec_sha256
    from psrverify.experiments.methods import METHODS, PAPER
    from psrverify.spec import load_spec

    common.check_outputs(args)
    common.check_scheduler(args)
    spec = common.with_validating(args, load_spec(args.spec, renormalise=args.renormalise))
    confirm = DEFAULT_CONFIRM if args.confirm is None else args.confirm
    methods = METHODS if args.methods == "all" else (PAPER,)
    checkpoint = _checkpoint(args, spec, confirm, methods)
    executor = executor_for(common.workers(args), args.scheduler)
    with common.progress_bars(err) as progress:
        sweep = enumerate_designs(
            spec,
            box=args.box,
            executor=executor,
            progress=common.stage(progress, "designs"),
            max_listed=args.max_listed,
            confirm=confirm,
            seed=args.seed,
            confirm_progress=common.stage(progress, "confirm"),
            methods=methods,
            mapping=common.mapping_mode(args),
            checkpoint=checkpoint,
        )
    sweep = dataclasses.replace(sweep, spec_sha256=spec_sha256(args.spec))
    data = report.stamped("designs", report.designs_json(sweep), command=args.arguments)
    report.render_designs(console, sweep)
    if args.json:
        report.write_json_atomic(args.json, data, flag="--json")
    return common.EXIT_OK


def _checkpoint(args: argparse.Namespace, spec: Spec, confirm: int, methods: Sequence[TransferMethod]) -> Checkpoint | None:
    """``--checkpoint FILE``: opened (and, when it exists, checked against this run) before any work."""
    if args.checkpoint is None:
        return None
    from psrverify.errors import PsrVerifyError
    from psrverify.experiments.designs.checkpoint import checkpoint_key, open_checkpoint

    if args.json not in (None, "-") and os.path.realpath(args.json) == os.path.realpath(args.checkpoint):
        raise PsrVerifyError("--json and --checkpoint name the same file", where="--checkpoint")
    key = checkpoint_key(
        args.spec,
        box=list(args.box),
        seed=int(args.seed if args.seed is not None else spec.experiment.seed),
        confirm=confirm,
        methods=[m.name for m in methods],
        mapping=common.mapping_mode(args),
        validating=str(getattr(args, "validating", "spec")),
        renormalise=bool(args.renormalise),
    )
    return open_checkpoint(args.checkpoint, key)
