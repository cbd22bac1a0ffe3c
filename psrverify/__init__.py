"""psrverify: exact, verified linear PSRs built from POMDPs, and the transfer
algorithms of "Transfer from Multiple Linear PSRs"."""

from psrverify.errors import (
    CassandraError,
    DiscoveryError,
    ModelError,
    NotationError,
    PsrVerifyError,
    SpecError,
)
from psrverify.pomdp import POMDP, FloatPOMDP
from psrverify.psr.closure import Discovery, discover, discover_float
from psrverify.psr.model import FloatPSR, LinearPSR, build_psr

__all__ = [
    "POMDP",
    "FloatPOMDP",
    "LinearPSR",
    "FloatPSR",
    "Discovery",
    "discover",
    "discover_float",
    "build_psr",
    "PsrVerifyError",
    "SpecError",
    "ModelError",
    "NotationError",
    "CassandraError",
    "DiscoveryError",
]

__version__ = "0.1.0"
