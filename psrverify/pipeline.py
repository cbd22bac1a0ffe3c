"""What ``check`` does, as plain functions on values: spec -> verified PSRs -> results.

Nothing here formats output (that is :mod:`psrverify.report`); long steps
call an optional ``progress(description, done, total)`` callback.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from psrverify.checks import (
    CheckResult,
    check_adl_complete,
    check_float_matches_exact,
    check_psr_equals_pomdp,
    check_rank_at_most_states,
    prediction_table,
)
from psrverify.pomdp import POMDP
from psrverify.psr.adl import adl
from psrverify.psr.closure import DEFAULT_FLOAT_TOLERANCE, Discovery, discover, discover_float
from psrverify.psr.model import LinearPSR, build_psr

__all__ = ["TaskVerification", "verify_task", "Progress"]

#: ``progress(description, done, total)``; the CLI draws it with rich.
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, eq=False)
class TaskVerification:
    """Everything ``check`` established about one task's PSR."""

    name: str
    role: str | None
    pomdp: POMDP
    discovery: Discovery
    adl_rank: int
    adl_rounds: int
    float_rank: int
    psr: LinearPSR
    checks: tuple[CheckResult, ...]
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def core_tests(self) -> tuple[str, ...]:
        return tuple(self.pomdp.describe(t) for t in self.psr.core_tests)


def verify_task(
    pomdp: POMDP,
    *,
    role: str | None,
    rng: np.random.Generator,
    history_length: int | None = None,
    test_length: int | None = None,
    samples: int = 30,
) -> TaskVerification:
    """Discover the task's PSR three ways (complete exact, the paper's ADL, float) and check it."""
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    found = discover(pomdp)
    seconds["complete_discovery"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    paper = adl(pomdp)
    seconds["adl"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    floating = discover_float(pomdp)
    seconds["float_discovery"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    psr = build_psr(pomdp)
    seconds["build_psr"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    table = prediction_table(pomdp, psr, history_length=history_length, test_length=test_length)
    checks = (
        check_psr_equals_pomdp(pomdp, psr, table, rng=rng, samples=samples),
        check_adl_complete(found.rank, paper.discovery.rank, len(paper.rounds)),
        check_float_matches_exact(pomdp, psr, table, floating.rank, DEFAULT_FLOAT_TOLERANCE),
        check_rank_at_most_states(found.rank, pomdp.n_states),
    )
    seconds["checks"] = time.perf_counter() - t0
    return TaskVerification(
        name=pomdp.name,
        role=role,
        pomdp=pomdp,
        discovery=found,
        adl_rank=paper.discovery.rank,
        adl_rounds=len(paper.rounds),
        float_rank=floating.rank,
        psr=psr,
        checks=checks,
        seconds=seconds,
    )
