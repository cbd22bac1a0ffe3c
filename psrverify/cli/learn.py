"""``psrverify learn``: learn a PSR from trajectories sampled from a model, and verify it against the model."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psrverify.cli import common

if TYPE_CHECKING:
    from rich.console import Console

__all__ = ["declare", "execute"]

#: The most trajectories and steps one run samples (episodes x length): ~1.6 GB of letters at most.
MAX_SAMPLES = 200_000_000


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    learn = common.add_command(sub, "learn", "learn a PSR from trajectories sampled from a model and verify it against the model")
    learn.add_argument("model", metavar="MODEL", help="a .POMDP file, a YAML spec (its target or only task) or SPEC.yaml:TASK")
    learn.add_argument("--task", metavar="NAME", help="the task when MODEL is a spec")
    learn.add_argument("--episodes", type=common.POSITIVE, required=True, metavar="N", help="trajectories sampled")
    learn.add_argument("--length", type=common.POSITIVE, default=6, metavar="L",
                       help="steps per trajectory (at least the basis's longest word + 1; default: 6)")
    learn.add_argument("--method", choices=("spectral", "tpsr"), default="spectral",
                       help="spectral (Hsu-Kakade-Zhang, on the importance-weighted Hankel) or TPSR (Boots-Siddiqi-"
                       "Gordon, histories weighted as the data saw them); default: spectral")
    learn.add_argument("--policy", choices=("uniform",), default="uniform", help="the sampling policy (uniform)")
    learn.add_argument("--rank", type=common.POSITIVE, default=None, metavar="R",
                       help="the rank of the truncated SVD (default: the singular values above the noise estimate)")
    learn.add_argument("--basis", choices=("data", "exact"), default="data",
                       help="tests and histories: the frequent words of the data (default) or the model's certified "
                       "core tests and histories (to tell the basis's error from the estimate's)")
    learn.add_argument("--basis-length", type=common.POSITIVE, default=2, metavar="K",
                       help="longest word of a basis from data (default: 2)")
    learn.add_argument("--test-length", type=common.POSITIVE, default=4, metavar="K",
                       help="tests up to K steps are compared with the model and checked in [0, 1] (default: 4)")
    learn.add_argument("--discount", metavar="λ", default="1/2", help="the distance's discount (default: 1/2)")
    learn.add_argument("-o", "--output", metavar="FILE", type=common.OUTPUT, default=None,
                       help="write the learned PSR (format psrverify-float-psr/1, JSON)")
    learn.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="write the verification as JSON ('-': standard output)")
    common.seed_option(learn)
    common.model_options(learn)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.errors import PsrVerifyError
    from psrverify.pipeline import run_learn
    from psrverify.psr.float_io import save_float_psr
    from psrverify.psr.l2distance import parse_discount

    common.check_outputs(args)
    discount = parse_discount(args.discount)
    if args.episodes * args.length > MAX_SAMPLES:
        raise PsrVerifyError(f"{args.episodes} x {args.length} steps is more than {MAX_SAMPLES:,} sampled steps",
                             where="--episodes")
    if args.output is not None and args.output == "-":
        raise PsrVerifyError("the learned PSR is a file: name one", where="-o")
    with common.progress_bars(err) as progress:
        run = run_learn(args.model, task=args.task, renormalise=args.renormalise, episodes=args.episodes,
                        length=args.length, method=args.method, rank=args.rank, basis=args.basis,
                        basis_length=args.basis_length, seed=int(args.seed or 0), test_length=args.test_length,
                        discount=discount, progress=progress)
    report.render_learn(console, run)
    if args.output is not None:
        learned = run.learned
        save_float_psr(args.output, learned.psr, learned.actions, learned.observations, report.learned_provenance(run),
                       flag="-o")
    if args.json:
        report.write_json_atomic(args.json, report.learn_json(run), flag="--json")
    return common.EXIT_OK
