"""Tests and histories in the paper's notation, and in ``action:observation`` pairs.

A test or history is a sequence of (action, observation) pairs.  With rewards
folded into observations (paper, sec. 3.1) a Pocman observation is a sensor
reading and a reward, written ``2-1`` or ``2+10``; the paper writes a step as
``(S2-1)`` and a repeated step as ``(S2-1)^2``.

Here a *step* is a pair of names ``(action, observation)``; which indices
those names have is the model's business (:meth:`psrverify.pomdp.POMDP.encode`).

>>> parse_paper("(S2-1)^2(E1-1)")
(('S', '2-1'), ('S', '2-1'), ('E', '1-1'))
>>> format_paper(parse_paper("(N2-1)(N0-1)(E2-1)(E2+10)"))
'(N2-1)(N0-1)(E2-1)(E2+10)'
>>> format_paper(parse_paper("(E1-1)(E1-1)"))
'(E1-1)^2'

Lengths are checked before anything is expanded (limit ``max_length`` of
:mod:`psrverify.limits`), and every error says which input was wrong:

>>> parse_paper("(N0-1)^100000", where="--test")
Traceback (most recent call last):
...
psrverify.errors.LimitExceeded: --test: the test or history '(N0-1)^100000' (100000 steps) exceeds the limit max_length = 200 (raise it with --max-length)
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from psrverify import limits
from psrverify.errors import NotationError

__all__ = [
    "Step",
    "Steps",
    "EMPTY",
    "observation_label",
    "split_observation_label",
    "is_paper_label",
    "parse_paper",
    "format_paper",
    "parse_pairs",
    "format_pairs",
    "parse_sequence",
]

Step = tuple[str, str]
Steps = tuple[Step, ...]

#: How the empty test/history is written (also accepted: "", "ε", "()" is not).
EMPTY = "ε"

_LABEL = re.compile(r"(0|[1-9][0-9]*)([+-](?:0|[1-9][0-9]*))\Z")
_ACTION = re.compile(r"[A-Za-z][A-Za-z_]*")
_INT = re.compile(r"[0-9]+")
_SIGNED = re.compile(r"[+-][0-9]+")


def observation_label(sensor: int, reward: int) -> str:
    """The observation name for a sensor reading and a reward: ``(2, -1) -> '2-1'``."""
    if sensor < 0:
        raise NotationError(f"sensor reading must be >= 0, got {sensor}")
    return f"{sensor}{reward:+d}"


def split_observation_label(label: str) -> tuple[int, int]:
    """Inverse of :func:`observation_label`: ``'2+10' -> (2, 10)``."""
    match = _LABEL.match(label)
    if match is None:
        raise NotationError(
            f"{_clip(label)!r} is not a sensor-reading/reward label such as '2-1' or '0+10'"
        )
    _require_digits(match.group(1), "sensor reading", label, None)
    _require_digits(match.group(2).lstrip("+-"), "reward", label, None)
    return int(match.group(1)), int(match.group(2))


def _clip(text: str, width: int = 40) -> str:
    return text if len(text) <= width else f"{text[: width // 2]}...{text[-8:]}"


def _require_digits(digits: str, what: str, text: str, where: str | None) -> None:
    """Refuse a number of more than ``max_digits`` digits before ``int()`` builds it."""
    limits.require(
        "max_digits", len(digits), f"the {what} {_clip(digits, 20)} ({len(digits)} digits) in {_clip(text)!r}", where=where
    )


def is_paper_label(label: str) -> bool:
    """Whether ``label`` is a canonical ``<sensor><signed reward>`` observation name."""
    return _LABEL.match(label) is not None


def _fail(text: str, pos: int, expected: str, where: str | None) -> NotationError:
    found = repr(text[pos]) if pos < len(text) else "the end"
    shown = text if len(text) <= 80 else None
    pointer = f" ({text[:pos]}>>>{text[pos:]})" if shown is not None else f" (...{text[max(0, pos - 20):pos]}>>>{text[pos:pos + 20]}...)"
    return NotationError(
        f"at character {pos + 1} of {_clip(text)!r}: expected {expected}, found {found}{pointer}",
        where=where,
    )


def _check_length(steps: int, text: str, what: str, where: str | None) -> None:
    limits.require("max_length", steps, f"the {what} {_clip(text)!r} ({steps} steps)", where=where)


def parse_paper(text: str, *, where: str | None = None, what: str = "test or history") -> Steps:
    """Parse the paper's notation, e.g. ``(S2-1)^2(E1-1)^2``; ``""``/``ε`` is empty.

    ``where`` names the input in errors (``"--test"``, ``"file:line: key"``) and
    ``what`` what it is; more than ``max_length`` steps is refused before expanding.
    """
    stripped = text.strip()
    if stripped in ("", EMPTY):
        return ()
    runs: list[tuple[Step, int]] = []
    total = 0
    pos = 0
    n = len(text)
    while True:
        while pos < n and text[pos].isspace():
            pos += 1
        if pos == n:
            break
        if text[pos] != "(":
            raise _fail(text, pos, "'(' opening a step such as (S2-1)", where)
        pos += 1
        action = _ACTION.match(text, pos)
        if action is None:
            raise _fail(text, pos, "an action name such as N, E, S or W", where)
        pos = action.end()
        sensor = _INT.match(text, pos)
        if sensor is None:
            raise _fail(text, pos, "a sensor reading (a non-negative integer)", where)
        pos = sensor.end()
        reward = _SIGNED.match(text, pos)
        if reward is None:
            raise _fail(text, pos, "a signed reward such as -1 or +10", where)
        pos = reward.end()
        if pos >= n or text[pos] != ")":
            raise _fail(text, pos, "')' closing the step", where)
        pos += 1
        repeat = 1
        if pos < n and text[pos] == "^":
            power = _INT.match(text, pos + 1)
            if power is None or not power.group().lstrip("0"):
                raise _fail(text, pos + 1, "a repeat count >= 1 after '^'", where)
            digits = power.group().lstrip("0")
            if len(digits) > 18:  # int() of thousands of digits is slow or refused; no limit is that large
                limits.require(
                    "max_length",
                    limits.current().max_length + 1,
                    f"the {what} {_clip(text)!r} (a repeat count of {len(digits)} digits)",
                    where=where,
                )
            repeat = int(digits)
            pos = power.end()
        total += repeat
        _check_length(total, text, what, where)
        _require_digits(sensor.group(), "sensor reading", text, where)
        _require_digits(reward.group()[1:], "reward", text, where)
        runs.append(((action.group(), observation_label(int(sensor.group()), int(reward.group()))), repeat))
    return tuple(step for step, repeat in runs for _ in range(repeat))


def _runs(steps: Sequence[Step]) -> list[tuple[Step, int]]:
    runs: list[tuple[Step, int]] = []
    for step in steps:
        if runs and runs[-1][0] == step:
            runs[-1] = (step, runs[-1][1] + 1)
        else:
            runs.append((step, 1))
    return runs


def format_paper(steps: Sequence[Step]) -> str:
    """Write steps in the paper's notation, repeats as ``^k``; empty is ``ε``."""
    if not steps:
        return EMPTY
    parts = []
    for (action, obs), count in _runs(steps):
        if not is_paper_label(obs):
            raise NotationError(
                f"observation {obs!r} has no paper notation (expected e.g. '2-1')"
            )
        parts.append(f"({action}{obs})" + (f"^{count}" if count > 1 else ""))
    return "".join(parts)


def parse_pairs(text: str, *, where: str | None = None, what: str = "test or history") -> Steps:
    """Parse ``action:observation`` pairs separated by spaces or commas (``where``, ``what``: as in :func:`parse_paper`)."""
    steps: list[Step] = []
    for match in re.finditer(r"[^\s,]+", text):
        token = match.group()
        if token == EMPTY:
            continue
        action, colon, obs = token.partition(":")
        if not colon or not action or not obs or ":" in obs:
            raise _fail(text, match.start(), "a pair 'action:observation' such as listen:tiger-left", where)
        steps.append((action, obs))
        _check_length(len(steps), text, what, where)
    return tuple(steps)


def format_pairs(steps: Sequence[Step]) -> str:
    """Write steps as ``a:o a:o``; empty is ``ε``."""
    return " ".join(f"{a}:{o}" for a, o in steps) if steps else EMPTY


def parse_sequence(text: str, *, where: str | None = None, what: str = "test or history") -> Steps:
    """Parse either notation: the paper's if the text starts with ``(``, else pairs.

    ``where`` names the input in every error, e.g. ``"--history"``.
    """
    if text.lstrip().startswith("("):
        return parse_paper(text, where=where, what=what)
    return parse_pairs(text, where=where, what=what)
