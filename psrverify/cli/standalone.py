"""``check PSR.json`` and ``predict PSR.json``: a saved PSR (exact, format ``psrverify-psr/2``,
or float, ``psrverify-float-psr/1``) used on its own, with no POMDP beside it."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psrverify.cli import common

if TYPE_CHECKING:
    from rich.console import Console

    from psrverify.psr.model import FloatPSR, LinearPSR

__all__ = ["is_psr_file", "load_any_psr", "check_psr_file", "predict_psr_file", "DEFAULT_LENGTH"]

#: Tests checked by ``check PSR.json`` without ``--length``: up to this many steps, shortened to
#: the longest length whose tests fit :data:`psrverify.psr.standalone.MAX_TESTS`.
DEFAULT_LENGTH = 4


def is_psr_file(path: str) -> bool:
    """A saved PSR is a ``.json`` file (a spec is YAML, a model ``.POMDP``)."""
    return str(path).lower().endswith(".json")


def load_any_psr(path: str, flag: str | None = None) -> tuple[LinearPSR | FloatPSR, tuple[str, ...], tuple[str, ...]]:
    """The PSR saved at ``path`` (exact or float) with its action and observation names."""
    from psrverify.psr.io import load_any_psr
    from psrverify.psr.model import LinearPSR

    saved = load_any_psr(path, flag=flag)
    if isinstance(saved, LinearPSR):
        return saved, saved.actions, saved.observations
    fpsr, actions, observations, _ = saved
    return fpsr, actions, observations


def _encode(steps: object, actions: tuple[str, ...], observations: tuple[str, ...], where: str) -> tuple[tuple[int, int], ...]:
    """(action, observation) names (or indices) as the PSR's indices."""
    from psrverify.errors import PsrVerifyError, did_you_mean

    def index(value: object, names: tuple[str, ...], what: str) -> int:
        if isinstance(value, int) and 0 <= value < len(names):
            return value
        if isinstance(value, str) and value in names:
            return names.index(value)
        raise PsrVerifyError(f"unknown {what} {str(value)[:40]!r}" + did_you_mean(str(value), list(names)), where=where)

    return tuple((index(a, actions, "action"), index(o, observations, "observation")) for a, o in steps)  # type: ignore[attr-defined]


def _length(args: argparse.Namespace, letters: int) -> int:
    from psrverify.psr.standalone import MAX_TESTS

    if args.length is not None:
        return int(args.length)
    length = DEFAULT_LENGTH
    while length > 1 and sum(letters**k for k in range(1, length + 1)) > MAX_TESTS:
        length -= 1
    return length


def check_psr_file(args: argparse.Namespace, console: Console) -> int:
    """``check PSR.json``: the checks that need no POMDP (:mod:`psrverify.psr.standalone`)."""
    from psrverify import report
    from psrverify.errors import PsrVerifyError
    from psrverify.psr.standalone import check_standalone

    for flag, given in (("--psr-out", args.psr_out), ("--out", args.out)):
        if given is not None:
            raise PsrVerifyError("a saved PSR checked on its own writes no PSR or report folder: use --json", where=flag)
    psr, actions, observations = load_any_psr(args.spec)
    result = check_standalone(psr, length=_length(args, len(actions) * len(observations)))
    report.render_standalone(console, args.spec, psr, actions, observations, result)
    if args.json:
        data = report.standalone_json(args.spec, psr, actions, observations, result)
        report.write_json_atomic(args.json, report.stamped("psr-check", data, command=args.arguments), flag="--json")
    return common.EXIT_OK if result.passed else common.EXIT_FAILED


def predict_psr_file(args: argparse.Namespace, console: Console) -> int:
    """``predict PSR.json --test T [--history H]``: the PSR's own prediction (exact for an exact
    PSR), with nothing to compare it with."""
    from psrverify import report
    from psrverify.errors import PsrVerifyError
    from psrverify.limits import require
    from psrverify.psr.model import LinearPSR

    if args.psr is not None:
        raise PsrVerifyError("MODEL is a saved PSR already: --psr takes a PSR to compare with a model", where="--psr")
    psr, actions, observations = load_any_psr(args.model)
    history = _encode(common.parse_steps(args.history, "--history"), actions, observations, "--history")
    test = _encode(common.parse_steps(args.test, "--test"), actions, observations, "--test")
    require("max_length", len(history), f"a history of {len(history)} steps", where="--history")
    require("max_length", len(test), f"a test of {len(test)} steps", where="--test")
    if isinstance(psr, LinearPSR) and psr.predict(history) == 0:
        raise PsrVerifyError("the history has probability 0 in this PSR", where="--history")
    value: object = psr.predict(test, history)  # exact for an exact PSR; a float PSR's own Eq. (2)
    report.render_psr_prediction(console, args.model, actions, observations, history, test, value)
    if args.json:
        data = report.psr_prediction_json(args.model, actions, observations, history, test, value)
        report.write_json_atomic(args.json, report.stamped("psr-predict", data, command=args.arguments), flag="--json")
    return common.EXIT_OK
