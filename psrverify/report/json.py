"""The whole JSON contract: every document psrverify writes, shaped from the result values.

``check --json`` (DESIGN.md's contract, plus figures and ``provenance``), ``predict --json``,
``equivalent --json`` and ``reproduce``'s ``results.json``.  (The facts' entries and the
``designs --json`` document are still shaped by ``FactResult.to_dict`` and
``DesignSweep.to_json``.)  The CLI writes each through :func:`stamped`, which puts the
document's ``schema_version``, the ``psrverify`` version and the ``command`` first; the JSON
Schema of each is shipped in :mod:`psrverify.schemas`.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields, is_dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any

from psrverify.io import write_atomic
from psrverify.report.provenance import provenance, psrverify_version
from psrverify.schemas import schema_version
from psrverify.report.text import POLICIES

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from psrverify.checks import CheckResult
    from psrverify.experiments.chosen_tests import ChoiceComparison
    from psrverify.experiments.coverage import Coverage, UncoveredState
    from psrverify.experiments.designs import Design, DesignClaim, DesignSweep
    from psrverify.experiments.sweeps import TrialSummary
    from psrverify.facts import FactResult
    from psrverify.planning.evaluation import Return
    from psrverify.psr.mapping import LabelMapping
    from psrverify.transfer.choice import ValidatingChoice
    from psrverify.transfer.mapping import MappingChoice
    from psrverify.results import (
        CheckRun,
        CheckTransfer,
        DistanceRun,
        EquivalenceRun,
        PlanningResult,
        Prediction,
        Reproduction,
        TaskVerification,
    )

__all__ = [
    "STAMP_KEYS",
    "stamped",
    "json_text",
    "write_json_atomic",
    "check_result_json",
    "fact_json",
    "designs_json",
    "return_json",
    "trial_summary_json",
    "task_json",
    "planning_json",
    "transfer_json",
    "choice_json",
    "validating_choice_json",
    "mapping_choice_json",
    "coverage_json",
    "check_json",
    "prediction_json",
    "equivalence_json",
    "distance_json",
    "standalone_json",
    "psr_prediction_json",
    "reproduction_json",
]


def _jsonable(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _jsonable(value.item())
    return value


def json_text(data: Mapping[str, object]) -> str:
    """The JSON text psrverify writes: indented, non-finite floats as strings, numpy scalars as numbers."""
    return json.dumps(_jsonable(data), indent=2) + "\n"


def write_json_atomic(path: str | os.PathLike[str], data: Mapping[str, object], *, flag: str | None = None) -> None:
    """Write ``data`` as JSON to ``path`` atomically (``-`` is standard output)."""
    write_atomic(path, json_text(data), flag=flag)


#: The keys :func:`stamped` puts first in every document.
STAMP_KEYS = ("schema_version", "psrverify", "command")


def stamped(name: str, data: Mapping[str, object], *, command: Sequence[str] | None = None) -> dict[str, object]:
    """``data`` as the document of schema ``name`` (:mod:`psrverify.schemas`): first its
    ``schema_version`` (e.g. ``"psrverify-check/1"``), the ``psrverify`` version and the
    ``command`` line as the CLI received it (a list of strings, the arguments after
    ``psrverify``; by default this process's ``sys.argv[1:]``), then every key of ``data``."""
    arguments = list(sys.argv[1:] if command is None else command)
    head: dict[str, object] = {"schema_version": schema_version(name), "psrverify": psrverify_version(), "command": arguments}
    clash = [k for k in STAMP_KEYS if k in data]
    if clash:
        from psrverify.errors import InvalidArgument

        raise InvalidArgument(f"data: already has {', '.join(clash)}")
    return {**head, **data}


def prediction_json(prediction: Prediction) -> dict[str, object]:
    """``predict --json``: exact values as ``"p/q"`` strings beside their floats."""
    from psrverify.numeric import to_float

    return {
        "model": prediction.model,
        "task": prediction.task,
        "history": prediction.history,
        "test": prediction.test,
        "pomdp": {"exact": str(prediction.pomdp), "float": to_float(prediction.pomdp, what="a probability")},
        "psr": {"exact": str(prediction.psr), "float": to_float(prediction.psr, what="a probability"), "rank": prediction.rank},
        "equal": prediction.equal,
    }


def check_result_json(check: CheckResult) -> dict[str, object]:
    """One check of a task: its name, verdict, detail and the figures it rests on."""
    return {"name": check.name, "passed": check.passed, "detail": check.detail, "figures": dict(check.figures)}


def return_json(value: Return) -> dict[str, object]:
    """The JSON shape of DESIGN.md: ``{"mean", "ci95": [lo, hi], "episodes"}``."""
    return {"mean": value.mean, "ci95": [value.ci95[0], value.ci95[1]], "episodes": value.episodes}


def trial_summary_json(value: TrialSummary) -> dict[str, object]:
    """A return over trials: :func:`return_json`'s keys (episodes over all trials), the trials and their means."""
    return {
        "mean": value.mean,
        "ci95": [value.ci95[0], value.ci95[1]],
        "episodes": value.episodes * value.trials,
        "trials": value.trials,
        "trial_means": list(value.trial_means),
    }


def task_json(r: TaskVerification) -> dict[str, object]:
    """One task's entry in the ``check --json`` contract (DESIGN.md)."""
    return {
        "name": r.name,
        "role": r.role,
        "states": r.pomdp.n_states,
        "actions": r.pomdp.n_actions,
        "observations": r.pomdp.n_observations,
        "rank": r.discovery.rank,
        "adl_rank": r.adl_rank,
        "float_rank": r.float_rank,
        "core_tests": list(r.core_tests),
        "core_histories": [r.pomdp.describe(h) for h in r.psr.core_histories],
        "longest_core_test": r.discovery.longest_core_test,
        "belief_dimension": r.discovery.belief_dimension,
        "test_dimension": r.discovery.test_dimension,
        "checks": [check_result_json(c) for c in r.checks],
        "seconds": dict(r.seconds),
    }


def planning_json(plan: PlanningResult) -> dict[str, object]:
    out: dict[str, object] = {name: return_json(plan.returns[name]) for name in POLICIES}
    out.update(
        mdp_expected=plan.mdp_expected,
        pbvi_bound=plan.pbvi_bound,
        training_seconds=plan.training_seconds,
        updates=plan.updates,
        max_steps=plan.max_steps,
        discount=plan.discount,
        tail_bound=plan.tail_bound,
        qmdp_bound=plan.qmdp_bound,
    )
    return out


def check_json(run: CheckRun, *, command: str | None = None, reduced: bool = False) -> dict[str, object]:
    """The ``check --json`` document (DESIGN.md's contract, plus figures and ``provenance``)."""
    tasks = []
    for result in run.tasks:
        entry = task_json(result)
        entry["facts"] = [fact_json(f) for f in run.facts if f.task == result.name]
        if result.name in run.planning:
            entry["planning"] = planning_json(run.planning[result.name])
        if result.name in run.planning_skipped:
            entry["planning_skipped"] = run.planning_skipped[result.name]
        tasks.append(entry)
    data: dict[str, object] = {
        "source": run.source,
        "passed": run.passed,
        "seed": run.seed,
        "tasks": tasks,
        "facts": [fact_json(f) for f in run.facts],
    }
    if run.transfer is not None:
        data["transfer"] = transfer_json(run.transfer)
    data["provenance"] = provenance(command=command, reduced=reduced)
    return data


def transfer_json(transfer: CheckTransfer) -> dict[str, object]:
    """The ``"transfer"`` object of the ``check --json`` output (DESIGN.md)."""
    return {
        "target_q_learning": return_json(transfer.target_q_learning),
        "core_test_projection": return_json(transfer.core_test_projection),
        "validating_test_projection": return_json(transfer.validating_test_projection),
        "random": return_json(transfer.random),
        "decision_ms": transfer.decision_ms,
        "fitness": transfer.fitness,
        "sources_chosen": dict(transfer.sources_chosen),
        "controls": {name: return_json(r) for name, r in transfer.controls.items()},
        "discriminability": [
            {
                "task": d.task,
                "role": d.role,
                "bounds": [{"test": b.test, "bound": str(b.bound), "value": b.value, "state": b.state} for b in d.bounds],
                "warning": d.warning,
            }
            for d in transfer.discriminability
        ],
        "warnings": list(transfer.warnings),
        "indicative": transfer.indicative,
        "mappings": [mapping_choice_json(name, choice) for name, choice in transfer.mappings],
        "coverage": None if transfer.coverage is None else coverage_json(transfer.coverage),
        "validating_choice": None if transfer.validating_choice is None else validating_choice_json(transfer.validating_choice),
        "source_distances": [{"source": name, "distance": d} for name, d in transfer.source_distances],
    }


def mapping_choice_json(source: str, choice: MappingChoice | None) -> dict[str, object]:
    """One source's mapping into the target's letters: ``label`` (``identity`` when matched by
    name), ``equivalent`` (proved), ``distance`` D (float) and ``squared`` D^2 (exact text), the
    discounted L2 distance at ``discount`` λ, the mapping's ``actions``/``observations`` (source name -> target name) and every
    ``candidate`` scored; ``chosen`` is false when the source was matched by name."""
    if choice is None:
        return {"source": source, "chosen": False, "label": "identity", "equivalent": None, "distance": None,
                "squared": None, "discount": None, "actions": None, "observations": None, "candidates": []}
    return {
        "source": source,
        "chosen": True,
        "label": choice.label,
        "equivalent": choice.equivalent,
        "distance": choice.distance,
        "squared": str(choice.squared),
        "discount": str(choice.discount),
        "actions": dict(choice.mapping.actions),
        "observations": dict(choice.mapping.observations),
        "candidates": [{"label": m.label, "distance": math.sqrt(d), "squared": str(d)} for m, d in choice.candidates],
    }


def coverage_json(coverage: Coverage) -> dict[str, object]:
    """The target's states whose optimal actions no source offers (exact MDPs), by name
    (``identity``) and under the mappings (``mapped``), with the actions offered."""

    def states(items: Iterable[UncoveredState]) -> list[dict[str, object]]:
        return [{"state": u.state, "optimal": list(u.optimal)} for u in items]

    return {
        "states": coverage.states,
        "uncovered": coverage.uncovered,
        "identity": {"uncovered": states(coverage.identity), "offered": list(coverage.offered_identity)},
        "mapped": {"uncovered": states(coverage.mapped), "offered": list(coverage.offered_mapped)},
    }


def _exact(x: Fraction | None) -> dict[str, object] | None:
    return None if x is None else {"exact": str(x), "value": float(x)}


def choice_json(choice: ValidatingChoice) -> dict[str, object]:
    """One :class:`~psrverify.transfer.choice.ValidatingChoice`: its criterion (``oracle`` is
    labelled), parameters, objective and each chosen test with its bound and the separation it adds."""
    return {
        "criterion": choice.criterion,
        "label": choice.label,
        "oracle": choice.is_oracle,
        "max_length": choice.max_length,
        "count": choice.count,
        "target_length": choice.target_length,
        "candidates": choice.candidates,
        "pairs": choice.pairs,
        "unseparable": choice.unseparable,
        "objective": _exact(choice.objective),
        "secondary": _exact(choice.secondary),
        "tests": [
            {
                "test": c.text,
                "bound": str(c.bound),
                "value": float(c.bound),
                "state": c.state,
                "separation": str(c.separation),
                "gain": str(c.gain),
                "pairs_raised": c.raised,
            }
            for c in choice.chosen
        ],
    }


def validating_choice_json(comparison: ChoiceComparison) -> dict[str, object]:
    """The ``"validating_choice"`` object of ``check --json``: the chosen tests beside the
    hand-coded ones, and the oracle's choice (a yardstick, labelled)."""
    return {
        "in_use": comparison.in_use,
        "seconds": comparison.seconds,
        "chosen": choice_json(comparison.chosen),
        "chosen_separation": _exact(comparison.chosen_separation),
        "hand_coded": [
            {"test": b.test, "bound": str(b.bound), "value": b.value, "state": b.state} for b in comparison.hand_coded
        ],
        "hand_coded_separation": _exact(comparison.hand_coded_separation),
        "oracle": choice_json(comparison.oracle),
    }


def equivalence_json(run: EquivalenceRun) -> dict[str, object]:
    """The ``equivalent --json`` document (with ``--map auto``: ``mapping`` and ``mapping_search``)."""
    result = run.result
    if run.mapping is not None:
        return _mapped_equivalence_json(run)
    assert result is not None, "without --map auto there is always a verdict"
    found = result.counterexample
    return {
        **_equivalence_sides(run),
        "equivalent": result.equivalent,
        "proof": result.proof,
        "dimension": result.dimension,
        "letters": result.letters,
        "rounds": result.rounds,
        "counterexample": None
        if found is None
        else {
            "history": run.describe(found.history),
            "test": run.describe(found.test),
            "p_a": str(found.p_a),
            "p_b": str(found.p_b),
        },
        "seconds": dict(run.seconds),
    }


def distance_json(run: DistanceRun) -> dict[str, object]:
    """The ``distance --json`` document: D, D^2 (exact text, or null in float64), the error bound,
    and each sequence length's share of D^2 (``share`` a float, ``exact`` its p/q text or null)."""
    d = run.result

    def share(x: Fraction | float) -> dict[str, object]:
        return {"share": float(x), "exact": str(x) if d.exact else None}

    return {
        **_equivalence_sides(run),
        "discount": str(d.discount),
        "distance": d.value,
        "squared": str(d.squared) if d.squared is not None else None,
        "exact": d.exact,
        "error_bound": d.error_bound,
        "by_length": [{"length": k, **share(x)} for k, x in enumerate(d.by_length)],
        "tail": share(d.tail),
        "unknowns": d.unknowns,
        "seconds": dict(run.seconds),
    }


def standalone_json(path: str, psr: Any, actions: Sequence[str], observations: Sequence[str], result: Any) -> dict[str, object]:
    """``check PSR.json --json``: the PSR alone on every test up to ``length`` steps."""
    from psrverify.psr.equivalence import describe_steps

    pairs = lambda letters: tuple(divmod(x, len(observations)) for x in letters)  # noqa: E731
    unbalanced = result.first_unbalanced
    return {
        "psr": path, "exact": result.exact, "rank": psr.rank, "length": result.length, "tests": result.tests,
        "passed": result.passed, "min_prediction": result.min_prediction, "max_prediction": result.max_prediction,
        "max_gap": result.max_gap,
        "first_invalid": None if result.first_invalid is None else describe_steps(pairs(result.first_invalid), actions, observations),
        "first_unbalanced": None if unbalanced is None else {
            "test": describe_steps(pairs(unbalanced[0]), actions, observations), "action": actions[unbalanced[1]]},
    }


def psr_prediction_json(path: str, actions: Sequence[str], observations: Sequence[str], history: Any, test: Any,
                        value: Any) -> dict[str, object]:
    """``predict PSR.json --json``: the PSR's own prediction (``exact``: p/q text, or null for a float PSR)."""
    from psrverify.psr.equivalence import describe_steps

    return {
        "psr": path, "history": describe_steps(history, actions, observations), "test": describe_steps(test, actions, observations),
        "prediction": float(value), "exact": str(value) if isinstance(value, Fraction) else None,
    }


def _equivalence_sides(run: EquivalenceRun | DistanceRun) -> dict[str, object]:
    return {
        label: {"argument": side.argument, "task": side.task, "kind": side.kind, "size": side.size}
        for label, side in (("a", run.a), ("b", run.b))
    }


def _mapping_json(mapping: LabelMapping | None) -> dict[str, object] | None:
    if mapping is None:
        return None
    return {"label": mapping.label, "actions": dict(mapping.actions), "observations": dict(mapping.observations)}


def _mapped_equivalence_json(run: EquivalenceRun) -> dict[str, object]:
    """``equivalent --map auto --json``: the mapping found (A name -> B name, or null), what was
    searched, and the verdict under the mapping found or under the first candidate decided."""
    search, result = run.mapping, run.result
    assert search is not None
    found = None if result is None else result.counterexample
    return {
        **_equivalence_sides(run),
        "equivalent": search.found,
        "proof": True,
        "mapping": _mapping_json(search.mapping),
        "mapping_search": {
            "action_bijections": search.action_bijections,
            "action_candidates": search.action_candidates,
            "observation_bijections": str(search.observation_bijections),
            "observation_candidates": str(search.observation_candidates),
            "consistent": search.consistent,
            "decided": search.decided,
            "symmetries": search.symmetries,
            "bound": search.bound,
        },
        "dimension": None if result is None else result.dimension,
        "letters": None if result is None else result.letters,
        "rounds": None if result is None else result.rounds,
        "counterexample": None
        if found is None
        else {
            "mapping": _mapping_json(search.tried),
            "history": run.describe(found.history),
            "test": run.describe(found.test),
            "p_a": str(found.p_a),
            "p_b": str(found.p_b),
        },
        "seconds": dict(run.seconds),
    }


def _data(value: object) -> object:
    """Result values as plain data: dataclasses as dicts (with their ``gap``/``value``
    properties), Fractions as exact text, tuples as lists, numpy scalars as Python numbers;
    a :class:`Return` and a :class:`TrialSummary` in their own shapes.  (Non-finite floats
    are left to :func:`json_text`.)"""
    import numpy as np

    from psrverify.experiments.sweeps import TrialSummary
    from psrverify.planning.evaluation import Return

    if isinstance(value, Return):
        return return_json(value)
    if isinstance(value, TrialSummary):
        return trial_summary_json(value)
    if isinstance(value, Fraction):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_data(v) for v in value]
    if is_dataclass(value) and not isinstance(value, type):
        out = {f.name: _data(getattr(value, f.name)) for f in fields(value)}
        for name in ("gap", "value"):
            if isinstance(getattr(type(value), name, None), property):
                out[name] = _data(getattr(value, name))
        return out
    return value


def reproduction_json(result: Reproduction) -> dict[str, object]:
    """``reproduce``'s results as JSON-ready data (``results.json`` adds its provenance)."""
    data: dict[str, object] = {f.name: _data(getattr(result, f.name)) for f in fields(result)}
    data["mappings"] = [mapping_choice_json(name, choice) for name, choice in result.mappings]
    data["warnings"] = list(result.warnings)
    data["partial"] = result.partial
    data["finished"] = list(result.finished)
    data["missing"] = list(result.missing)
    return data


def fact_json(result: FactResult) -> dict[str, object]:
    """One fact of a spec checked: the fact, whether it holds, the numbers behind it, its task."""
    return {"fact": result.fact, "holds": result.holds, "detail": result.detail, "task": result.task}


def _design_claims_json(items: Iterable[DesignClaim]) -> list[dict[str, object]]:
    return [{"claim": c.claim, "holds": c.holds, "measured": c.measured} for c in items]


def _design_json(d: Design) -> dict[str, object]:
    return {
        "index": d.index,
        "tasks": {name: list(rows) for name, rows in d.tasks},
        "probe_state": d.probe_state,
        "claims": _design_claims_json(d.claims),
        "confirmed": None if d.confirmed is None else _design_claims_json(d.confirmed),
        "methods": None
        if d.methods is None
        else [{"method": o.method, "converged": o.converged, "mean": o.mean, "ci95": list(o.ci95)} for o in d.methods],
        "uncovered": d.uncovered,
    }


def designs_json(sweep: DesignSweep) -> dict[str, object]:
    """The JSON contract of ``python -m psrverify designs``.

    Keys: the spec's name and its file's sha256 (``spec_sha256``, null when not given), the box, the designs enumerated and consistent per task, eliminations by fact,
    the listed designs with their screened and confirmed claims (and each confirmed method's
    verdict and return), the per-claim summary
    (:meth:`~psrverify.experiments.designs.DesignSweep.summary_rows`), the per-method
    convergence over the confirmed designs (``methods``, :meth:`~psrverify.experiments.designs.DesignSweep.method_rows`), the confirmation,
    the spec's own design, how the screen was made, what was not done, and the seconds.
    """
    own = sweep.spec_design
    return {
        "spec": sweep.spec,
        "spec_sha256": sweep.spec_sha256,
        "box": f"{sweep.box[0]}x{sweep.box[1]}",
        "enumerated": dict(sweep.enumerated),
        "consistent": dict(sweep.consistent),
        "eliminated_by": {t: dict(v) for t, v in sweep.eliminated_by.items()},
        "total_designs": sweep.total,
        "listed_designs": len(sweep.designs),
        "designs": [_design_json(d) for d in sweep.designs],
        "summary": sweep.summary_rows(),
        "methods": sweep.method_rows(),
        "uncovered_designs": None
        if sweep.uncovered_designs is None
        else {"with_uncovered": sweep.uncovered_designs[0], "of": sweep.uncovered_designs[1]},
        "confirmation": dict(sweep.confirmation) or None,
        "spec_design": None
        if own is None
        else {
            "tasks": {name: list(rows) for name, rows in own.tasks},
            "probe_state": own.probe_state,
            "claims": _design_claims_json(own.claims),
            "uncovered": own.uncovered,
        },
        "screen": {
            "screened": sweep.screened,
            "offsets": f"exhaustive optimum up to {sweep.exhaustive_length} steps" if sweep.screened else None,
            "source_policy": "exact MDP Q-values weighted by the exact belief after the offset (QMDP)"
            if sweep.screened
            else None,
            "fitness": sweep.fitness or None,
        },
        "not_done": list(sweep.not_done),
        "seconds": dict(sweep.seconds),
    }
