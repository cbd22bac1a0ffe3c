"""``reproduce``'s section "The paper's future work" (paper sec. 6; issue 18, Deliver 6).

For every method of :data:`~psrverify.experiments.methods.METHODS` (the paper's Algorithm 3,
each remedy the paper proposes, and the three together):

* on the spec's own design: Algorithm 3's return over the spec's trials next to target
  Q-learning's, with the claims table's convergence verdict (the intervals overlap), run as a
  confirmation of that one design (:func:`~psrverify.experiments.confirm.confirm_designs`:
  the same training serves every method);
* what the method chose there: the validating tests and each source's mapping;
* over designs: in how many confirmed designs it converges, with the Wilson 95% interval,
  read from a ``designs --json`` file (its ``methods`` rows), when ``reproduce`` is given one.

The claims table is untouched: it judges the paper's method as the paper ran it; the
remedies stand beside it here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from psrverify.errors import PsrVerifyError
from psrverify.executor import Executor
from psrverify.experiments.confirm import ConfirmBase, ConfirmedDesign, confirm_designs
from psrverify.experiments.designs.claims import CLAIM_PROBE, CLAIM_START
from psrverify.experiments.designs.screening import target_view
from psrverify.experiments.methods import METHODS, TransferMethod, method_setup
from psrverify.experiments.setup import TransferSetup
from psrverify.experiments.sweeps import TrialSummary
from psrverify.stats import wilson_interval
from psrverify.transfer.mapping import MappingChoice

if TYPE_CHECKING:
    from psrverify.spec import Spec

__all__ = ["MethodOnDesigns", "MethodResult", "FutureWork", "run_future_work", "with_design_rates", "method_rates"]


@dataclass(frozen=True)
class MethodOnDesigns:
    """A method over the confirmed designs of a design sweep: converged in ``converged`` of
    ``judged`` designs, with the Wilson 95% interval."""

    converged: int
    judged: int
    interval95: tuple[float, float] | None


@dataclass(frozen=True)
class MethodResult:
    """One method in the future-work section (module docstring).  ``chosen``: what the method
    chose on the spec's design, as lines (validating tests, mappings); ``error``: why it could
    not run there (then no return)."""

    method: TransferMethod
    transfer: TrialSummary | None
    converged: bool | None
    chosen: tuple[str, ...]
    designs: MethodOnDesigns | None = None
    error: str = ""


@dataclass(frozen=True)
class FutureWork:
    """The section: target Q-learning on the spec's design, every method's result, and where
    the over-designs rates come from (``designs_source``; empty: no design sweep given)."""

    q_learning: TrialSummary | None
    methods: tuple[MethodResult, ...]
    trials: int
    episodes: int
    designs_source: str = ""
    designs_total: int = 0


def _chosen(setup: TransferSetup) -> tuple[str, ...]:
    """The validating tests and mappings a method's setup runs with, as lines."""
    lines = [f"validating tests: {', '.join(setup.validating_texts)}"]
    for source, choice in zip(setup.sources, setup.mappings):
        if choice is not None:
            lines.append(f"{source.name}: {describe_mapping(choice)}")
    return tuple(lines)


def describe_mapping(choice: MappingChoice) -> str:
    """A chosen mapping in one line (its label, whether it is proved an equivalence, its distance)."""
    if choice.equivalent:
        return f"mapping {choice.label} (equivalent to the target, proved)"
    return f"mapping {choice.label} (L2 distance {choice.distance:.4g})"


def run_future_work(
    spec: Spec,
    setup: TransferSetup,
    *,
    seed: np.random.SeedSequence,
    methods: Sequence[TransferMethod] = METHODS,
    workers: int = 1,
    executor: Executor | None = None,
) -> FutureWork:
    """Every method on the spec's own design (one confirmation job, the spec's trials); the
    over-designs rates are added by :func:`with_design_rates`."""
    usable: list[TransferMethod] = []
    results: dict[str, MethodResult] = {}
    for method in methods:
        try:
            chosen = _chosen(method_setup(setup, method))
        except PsrVerifyError as exc:  # a remedy that cannot run on this spec is reported, not fatal
            results[method.name] = MethodResult(method, None, None, (), error=str(exc))
            continue
        results[method.name] = MethodResult(method, None, None, chosen)
        usable.append(method)
    q_learning = None
    if usable and usable[0].is_paper:
        confirmed = _confirm_spec_design(spec, setup, usable, seed, workers, executor)
        q_learning = confirmed.returns["target_q_learning"]
        for method in usable:
            results[method.name] = MethodResult(
                method, confirmed.methods[method.name], confirmed.converged.get(method.name), results[method.name].chosen
            )
    exp = setup.experiment
    return FutureWork(q_learning, tuple(results[m.name] for m in methods), exp.trials, exp.episodes)


def with_design_rates(fw: FutureWork | None, section: Mapping[str, Any] | None) -> FutureWork | None:
    """``fw`` with each method's rate over the confirmed designs of a design-sensitivity section
    (:func:`~psrverify.experiments.design_section.design_section`: its ``methods`` rows)."""
    if fw is None or section is None:
        return fw
    rates = method_rates(section)
    methods = tuple(replace(r, designs=rates.get(r.method.name)) for r in fw.methods)
    return replace(
        fw, methods=methods, designs_source=str(section.get("source", "")), designs_total=int(section.get("total_designs", 0))
    )


def _confirm_spec_design(
    spec: Spec,
    setup: TransferSetup,
    methods: Sequence[TransferMethod],
    seed: np.random.SeedSequence,
    workers: int,
    executor: Executor | None,
) -> ConfirmedDesign:
    """The spec's own design confirmed with every usable method (no maze replaced)."""
    base = ConfirmBase.from_spec(spec, setup, tuple(methods))
    optimal: tuple[tuple[str, ...], ...] = ()
    target = spec.target
    if target is not None and target.maze is not None and target.pocman is not None:
        probes = (setup.probe_state,) if setup.probe_state else ()
        optimal = target_view(tuple(target.maze.rows), probes, target.pocman, setup.validating_tests).optimal
    (confirmed,) = confirm_designs(
        base,
        [((), setup.probe_state)],
        [optimal],
        seed=seed,
        screened={"start": CLAIM_START, "probe": CLAIM_PROBE},
        workers=workers,
        executor=executor,
    )
    return confirmed


def method_rates(designs: Mapping[str, Any]) -> dict[str, MethodOnDesigns]:
    """Each method's convergence over the confirmed designs of a ``designs --json`` document
    (its ``methods`` rows; empty when the sweep measured none)."""
    out = {}
    for row in designs.get("methods") or ():
        k, n = int(row["converged_in"]), int(row["of"])
        out[str(row["method"])] = MethodOnDesigns(k, n, wilson_interval(k, n) if n else None)
    return out
