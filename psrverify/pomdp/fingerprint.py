"""The fingerprint of an exact POMDP: a sha256 of its process, serialised canonically."""

from __future__ import annotations

import hashlib
import json
from fractions import Fraction
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - the model module imports this one
    from psrverify.pomdp.model import POMDP

__all__ = ["fingerprint"]


def fingerprint(model: POMDP) -> str:
    """:meth:`POMDP.fingerprint <psrverify.pomdp.POMDP.fingerprint>`: the names, T, O, the
    ``OO:`` overrides and the start belief, exactly, as canonical JSON hashed with sha256."""
    def q(x: Fraction) -> str:
        return f"{x.numerator}/{x.denominator}"

    canonical = {
        "format": "psrverify-pomdp-fingerprint/1",
        "states": list(model.states),
        "actions": list(model.actions),
        "observations": list(model.observations),
        "T": [[a, s, s2, q(v)] for a, m in enumerate(model.transition) for s, s2, v in m.entries()],
        "O": [[a, s, o, q(v)] for a, m in enumerate(model.observation) for s, o, v in m.entries()],
        "OO": sorted([[a, s, s2, [q(v) for v in row]] for (a, s, s2), row in model.observation_overrides]),
        "start": [q(v) for v in model.start],
    }
    text = json.dumps(canonical, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()
