"""psrverify: exact, verified linear PSRs built from POMDPs, and the transfer
algorithms of "Transfer from Multiple Linear PSRs".

The names below are re-exported lazily (PEP 562), so that ``python -m
psrverify`` can set up the process (BLAS threads) before numpy is imported.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "POMDP": "psrverify.pomdp",
    "FloatPOMDP": "psrverify.pomdp",
    "LinearPSR": "psrverify.psr.model",
    "FloatPSR": "psrverify.psr.model",
    "build_psr": "psrverify.psr.build",
    "Discovery": "psrverify.psr.discovery.closure",
    "discover": "psrverify.psr.discovery.closure",
    "discover_float": "psrverify.psr.discovery.closure",
    "load_spec": "psrverify.spec",
    "load_model": "psrverify.spec",
    "PsrVerifyError": "psrverify.errors",
    "SpecError": "psrverify.errors",
    "ModelError": "psrverify.errors",
    "NotationError": "psrverify.errors",
    "CassandraError": "psrverify.errors",
    "DiscoveryError": "psrverify.errors",
    "InvalidArgument": "psrverify.errors",
    "NumericalError": "psrverify.errors",
    "LimitExceeded": "psrverify.errors",
    "Limits": "psrverify.limits",
    "write_atomic": "psrverify.io",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'psrverify' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
