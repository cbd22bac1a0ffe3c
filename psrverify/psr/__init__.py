"""Exact linear PSRs: the value types (:mod:`~psrverify.psr.model`), building one from a
POMDP (:mod:`~psrverify.psr.build`), saving it (:mod:`~psrverify.psr.io`), the
discoveries (:mod:`~psrverify.psr.discovery`: the paper's ADL and complete discovery),
equivalence (:mod:`~psrverify.psr.equivalence`) and the exact certificates behind them
(:mod:`~psrverify.psr.certify`).

The main names are re-exported lazily (PEP 562): importing the value types does not load
the discoveries.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LinearPSR": "psrverify.psr.model",
    "FloatPSR": "psrverify.psr.model",
    "build_psr": "psrverify.psr.build",
    "discover": "psrverify.psr.discovery.closure",
    "adl": "psrverify.psr.discovery.adl",
    "equivalent": "psrverify.psr.equivalence",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'psrverify.psr' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
