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
    learn.add_argument("--episodes", type=common.POSITIVE, default=None, metavar="N",
                       help="trajectories sampled (one learned PSR, verified)")
    learn.add_argument("--curve", metavar="N1,N2,...", default=None,
                       help="a learning curve instead: the distance to the truth at each sample size, for the spectral "
                       "and TPSR learners and, on the same samples, scikit-splearn's (if installed), at the given --rank "
                       "or the true one; with --out DIR, writes learning_curve.dat, .png, .svg and .json there")
    learn.add_argument("--out", metavar="DIR", default=None, help="with --curve: the folder of its files (created; its parent must exist)")
    learn.add_argument("--no-peer", action="store_true", help="with --curve: leave scikit-splearn out")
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
    if (args.episodes is None) == (args.curve is None):
        raise PsrVerifyError("give --episodes N (one PSR) or --curve N1,N2,... (a learning curve)", where="--episodes")
    if args.curve is not None:
        return _curve(args, console, err)
    if args.out is not None:
        raise PsrVerifyError("--out is the folder of a learning curve: use -o FILE for the learned PSR", where="--out")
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
        report.write_json_atomic(args.json, report.stamped("learn", report.learn_json(run), command=args.arguments),
                                 flag="--json")
    return common.EXIT_OK


def _curve(args: argparse.Namespace, console: Console, err: Console) -> int:
    """``learn --curve``: the learning curve (:mod:`psrverify.experiments.learning_curve`)."""
    from pathlib import Path

    from psrverify import report
    from psrverify.errors import PsrVerifyError
    from psrverify.experiments.learning_curve import learning_curve, parse_sizes
    from psrverify.io import make_folder, write_atomic
    from psrverify.pipeline import load_equivalence_side
    from psrverify.pomdp import POMDP
    from psrverify.psr.discovery.closure import discover

    sizes = parse_sizes(args.curve)
    if max(sizes) * args.length > MAX_SAMPLES:
        raise PsrVerifyError(f"{max(sizes)} x {args.length} steps is more than {MAX_SAMPLES:,} sampled steps", where="--curve")
    if args.output is not None:
        raise PsrVerifyError("a learning curve writes no PSR: use --out DIR for its files", where="-o")
    if args.out is not None:
        from psrverify.io import check_folder

        check_folder(args.out, flag="--out")
    side = load_equivalence_side(args.model, task=args.task, renormalise=args.renormalise)
    if not isinstance(side.model, POMDP):
        raise PsrVerifyError("learning samples a POMDP: give a .POMDP file or a spec task", where=args.model)
    model = side.model
    with common.progress_bars(err) as progress:
        curve = learning_curve(model, sizes, true_rank=discover(model).rank, length=args.length,
                               basis_length=args.basis_length, rank=args.rank, seed=int(args.seed or 0),
                               peer=not args.no_peer, test_length=args.test_length, basis=args.basis,
                               progress=common.stage(progress, "learning curve"))
    report.render_curve(console, curve)
    data = report.stamped("learning-curve", report.curve_json(curve), command=args.arguments)
    if args.out is not None:
        folder = Path(args.out)
        make_folder(folder, flag="--out")
        write_atomic(folder / "learning_curve.dat", report.curve_dat(curve))
        for name, blob in report.curve_figure(curve).items():
            write_atomic(folder / name, blob)
        report.write_json_atomic(folder / "learning_curve.json", data)
    if args.json:
        report.write_json_atomic(args.json, data, flag="--json")
    return common.EXIT_OK
