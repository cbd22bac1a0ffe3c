"""``psrverify predict``: P(test | history) exactly, from the POMDP and from the PSR."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psrverify.cli import common
from psrverify.errors import PsrVerifyError

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.pomdp import POMDP
    from psrverify.psr.model import LinearPSR

__all__ = ["declare", "execute"]


def declare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    predict = common.add_command(sub, "predict", "P(test | history) exactly, from the POMDP and from the PSR")
    predict.add_argument("model", help="a YAML spec, a .POMDP file, a shipped model's name, or a saved PSR (.json) used on its own")
    predict.add_argument("--task", help="the task of a spec (default: the target, else the only task)")
    predict.add_argument("--history", default="", help="e.g. '(S2-1)^2' or 'listen:tiger-left' (default: empty)")
    predict.add_argument("--test", required=True, help="e.g. '(E1-1)' or 'listen:tiger-left'")
    predict.add_argument("--json", metavar="FILE", type=common.OUTPUT, help="also write the answer as JSON ('-': standard output)")
    predict.add_argument("--psr", metavar="FILE", default=None,
                         help="use a PSR saved by 'check --psr-out' instead of building one (it must come from this model)")
    common.model_options(predict)


def execute(args: argparse.Namespace, console: Console, err: Console) -> int:
    from psrverify import report
    from psrverify.limits import require
    from psrverify.psr.build import build_psr
    from psrverify.spec import load_model, pick_task

    common.check_outputs(args)
    from psrverify.cli.standalone import is_psr_file, predict_psr_file

    if is_psr_file(args.model):
        return predict_psr_file(args, console)
    spec = load_model(args.model, renormalise=args.renormalise)
    task = pick_task(spec, args.task)
    model = task.pomdp
    history = model.encode(common.parse_steps(args.history, "--history"), where="--history")
    test = model.encode(common.parse_steps(args.test, "--test"), where="--test")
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
        report.write_json_atomic(args.json, report.stamped("predict", report.prediction_json(prediction),
                                                           command=args.arguments), flag="--json")
    return common.EXIT_OK if prediction.equal else common.EXIT_FAILED


def _saved_psr(path: str, model: POMDP) -> LinearPSR:
    """A PSR saved by ``check --psr-out``, refused unless it was built from ``model``."""
    from psrverify.psr.io import load_psr

    psr = load_psr(path, flag="--psr")
    if psr.source_fingerprint is not None and psr.source_fingerprint != model.fingerprint():
        raise PsrVerifyError(
            f"the saved PSR was built from another model (fingerprint {psr.source_fingerprint[:12]}..., "
            f"task {model.name!r} has {model.fingerprint()[:12]}...)",
            where=path,
        )
    if (psr.actions, psr.observations) != (model.actions, model.observations):
        raise PsrVerifyError(f"the saved PSR's action and observation names differ from task {model.name!r}'s", where=path)
    return psr
