"""Each source relabelled into the target's letters by its chosen mapping (paper sec. 6's
action mappings, :mod:`psrverify.transfer.mapping`).

:func:`map_sources` relabels a source's exact POMDP and exact PSR (indices kept, names
mapped into the target's), so that everything matched by name (``action_map``, the
validating tests' M^{S_i}_V, the core-test projection M^T_{Q^{S_i}}) follows the mapping,
while the float PSR, the rewards per observation index and the Q-function trained on
indices are unchanged.  The mapping of each source is recorded in
:attr:`~psrverify.experiments.setup.TransferSetup.mappings`.
"""

from __future__ import annotations

from dataclasses import replace

from psrverify.experiments.setup import TaskModel, TransferSetup, apply_choice
from psrverify.psr.mapping import relabel
from psrverify.psr.model import LinearPSR
from psrverify.pomdp import POMDP
from psrverify.transfer.mapping import MappingChoice, choose_mapping
from psrverify.transfer.projection import core_test_projection_matrix, validating_matrix
from psrverify.validation import check_one_of

__all__ = ["MAPPING_MODES", "source_mapping", "map_sources", "relabel_task"]

#: ``map_sources``'s ``mode``: each source's own ``mapping:``, every source chosen, or none.
MAPPING_MODES = ("spec", "auto", "identity")


def source_mapping(setup: TransferSetup, source: TaskModel) -> MappingChoice:
    """:func:`~psrverify.transfer.mapping.choose_mapping` of one source into the target (with
    both sides' Pocman sensors when both are mazes)."""
    target = setup.target
    sensors = None
    if source.pocman is not None and target.pocman is not None:
        sensors = (source.pocman.sensors, target.pocman.sensors)
    return choose_mapping(source.exact_psr, target.exact_psr, sensors=sensors)


def relabel_task(task: TaskModel, choice: MappingChoice) -> TaskModel:
    """``task`` with its exact POMDP and exact PSR named in the target's letters by ``choice``."""
    pomdp, psr = relabel(task.pomdp, choice.mapping), relabel(task.exact_psr, choice.mapping)
    assert isinstance(pomdp, POMDP) and isinstance(psr, LinearPSR)  # relabel keeps the type
    return replace(task, pomdp=pomdp, exact_psr=psr)


def map_sources(setup: TransferSetup, mode: str = "spec") -> TransferSetup:
    """``setup`` with each source relabelled by its chosen mapping (module docstring).

    ``mode``: ``"spec"`` maps the sources whose ``mapping:`` is ``auto`` (the others are
    matched by name), ``"auto"`` maps every source, ``"identity"`` none.  M^{S_i}_V and
    M^T_{Q^{S_i}} are recomputed exactly; ``mappings`` records each choice (None: by name).
    A source mapped already keeps its mapping (mapping twice is mapping once).  Validating tests
    chosen automatically (``validating_choice``) are chosen again on the mapped sources.
    """
    check_one_of("mode", mode, MAPPING_MODES)
    chosen: list[MappingChoice | None] = []
    sources = []
    done = setup.mappings or (None,) * len(setup.sources)
    for source, before in zip(setup.sources, done):
        if before is not None:  # mapped already: its names are the target's
            chosen.append(before)
            sources.append(source)
            continue
        wanted = mode == "auto" or (mode == "spec" and source.mapping == "auto")
        choice = source_mapping(setup, source) if wanted else None
        chosen.append(choice)
        sources.append(source if choice is None else relabel_task(source, choice))
    if all(c is None or c is b for c, b in zip(chosen, done)):
        return replace(setup, mappings=tuple(chosen))
    target, tests = setup.target, setup.validating_tests
    mapped = replace(
        setup,
        sources=tuple(sources),
        source_validating=tuple(validating_matrix(s.pomdp, s.exact_psr, tests) for s in sources),
        core_projections=tuple(
            core_test_projection_matrix(s.pomdp, s.exact_psr, target.pomdp, target.exact_psr) for s in sources
        ),
        mappings=tuple(chosen),
    )
    if setup.validating_choice is not None:  # chosen in the sources' old letters: chosen again in the target's
        return apply_choice(mapped, setup.choice_params)
    return mapped
