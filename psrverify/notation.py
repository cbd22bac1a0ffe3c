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
"""

from __future__ import annotations

import re
from collections.abc import Sequence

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
            f"{label!r} is not a sensor-reading/reward label such as '2-1' or '0+10'"
        )
    return int(match.group(1)), int(match.group(2))


def is_paper_label(label: str) -> bool:
    """Whether ``label`` is a canonical ``<sensor><signed reward>`` observation name."""
    return _LABEL.match(label) is not None


def _fail(text: str, pos: int, expected: str) -> NotationError:
    found = repr(text[pos]) if pos < len(text) else "the end"
    pointer = f"{text[:pos]}>>>{text[pos:]}"
    return NotationError(
        f"at character {pos + 1} of {text!r}: expected {expected}, found {found} ({pointer})"
    )


def parse_paper(text: str) -> Steps:
    """Parse the paper's notation, e.g. ``(S2-1)^2(E1-1)^2``; ``""``/``ε`` is empty."""
    stripped = text.strip()
    if stripped in ("", EMPTY):
        return ()
    steps: list[Step] = []
    pos = 0
    n = len(text)
    while True:
        while pos < n and text[pos].isspace():
            pos += 1
        if pos == n:
            break
        if text[pos] != "(":
            raise _fail(text, pos, "'(' opening a step such as (S2-1)")
        pos += 1
        action = _ACTION.match(text, pos)
        if action is None:
            raise _fail(text, pos, "an action name such as N, E, S or W")
        pos = action.end()
        sensor = _INT.match(text, pos)
        if sensor is None:
            raise _fail(text, pos, "a sensor reading (a non-negative integer)")
        pos = sensor.end()
        reward = _SIGNED.match(text, pos)
        if reward is None:
            raise _fail(text, pos, "a signed reward such as -1 or +10")
        pos = reward.end()
        if pos >= n or text[pos] != ")":
            raise _fail(text, pos, "')' closing the step")
        pos += 1
        repeat = 1
        if pos < n and text[pos] == "^":
            power = _INT.match(text, pos + 1)
            if power is None or int(power.group()) < 1:
                raise _fail(text, pos + 1, "a repeat count >= 1 after '^'")
            repeat = int(power.group())
            pos = power.end()
        step = (action.group(), observation_label(int(sensor.group()), int(reward.group())))
        steps.extend([step] * repeat)
    return tuple(steps)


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


def parse_pairs(text: str) -> Steps:
    """Parse ``action:observation`` pairs separated by spaces or commas."""
    steps: list[Step] = []
    for match in re.finditer(r"[^\s,]+", text):
        token = match.group()
        if token == EMPTY:
            continue
        action, colon, obs = token.partition(":")
        if not colon or not action or not obs or ":" in obs:
            raise _fail(text, match.start(), "a pair 'action:observation' such as listen:tiger-left")
        steps.append((action, obs))
    return tuple(steps)


def format_pairs(steps: Sequence[Step]) -> str:
    """Write steps as ``a:o a:o``; empty is ``ε``."""
    return " ".join(f"{a}:{o}" for a, o in steps) if steps else EMPTY


def parse_sequence(text: str) -> Steps:
    """Parse either notation: the paper's if the text starts with ``(``, else pairs."""
    return parse_paper(text) if text.lstrip().startswith("(") else parse_pairs(text)
