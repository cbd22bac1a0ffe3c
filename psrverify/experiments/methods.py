"""The transfer methods measured side by side: the paper's Algorithm 3 and the remedies its
"Future work" section proposes (paper sec. 6), alone and combined.

A :class:`TransferMethod` names three independent choices:

- ``validating``: the validating tests: ``"spec"`` (the hand-coded tests of the spec, the
  paper's) or ``"auto"`` (chosen exactly from the sources' PSRs and solved policies and the
  target's PSR, :mod:`psrverify.transfer.choice`);
- ``offsets``: ``"history"`` (the paper's genetic search over history offsets) or
  ``"belief"`` (the exact optimal source belief, :mod:`psrverify.transfer.belief_offsets`);
- ``mapping``: ``"identity"`` (source and target letters matched by name, the paper's) or
  ``"auto"`` (each source's action/observation bijection chosen exactly, transfer maps the
  chosen source action back, :mod:`psrverify.transfer.mapping`).

:func:`method_setup` turns a spec's :class:`~psrverify.experiments.setup.TransferSetup`
into the setup a method runs on; :data:`METHODS` is the list every design sweep measures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from psrverify.validation import check_one_of

if TYPE_CHECKING:
    from psrverify.experiments.setup import TransferSetup

__all__ = ["VALIDATING_CHOICES", "MAPPING_CHOICES", "OFFSET_CHOICES", "TransferMethod", "METHODS", "PAPER", "method_setup"]

#: Where the validating tests come from.
VALIDATING_CHOICES = ("spec", "auto")
#: Where step 2 of Algorithm 3 looks for an offset.
OFFSET_CHOICES = ("history", "belief")
#: How each source's letters are matched with the target's.
MAPPING_CHOICES = ("identity", "auto")


@dataclass(frozen=True)
class TransferMethod:
    """One way of running Algorithm 3 (module docstring); ``name`` is its key in reports and JSON."""

    name: str
    validating: str = "spec"
    offsets: str = "history"
    mapping: str = "identity"

    def __post_init__(self) -> None:
        check_one_of("validating", self.validating, VALIDATING_CHOICES)
        check_one_of("offsets", self.offsets, OFFSET_CHOICES)
        check_one_of("mapping", self.mapping, MAPPING_CHOICES)

    @property
    def is_paper(self) -> bool:
        return (self.validating, self.offsets, self.mapping) == ("spec", "history", "identity")

    def describe(self) -> str:
        """E.g. ``validating tests: auto, offsets: belief, mapping: identity``."""
        return f"validating tests: {self.validating}, offsets: {self.offsets}, mapping: {self.mapping}"


#: The paper's method as the paper ran it.
PAPER = TransferMethod("paper")

#: Every method a design sweep measures: the paper's, each remedy alone, all three together.
METHODS = (
    PAPER,
    TransferMethod("chosen tests", validating="auto"),
    TransferMethod("belief offsets", offsets="belief"),
    TransferMethod("mapping", mapping="auto"),
    TransferMethod("all three", validating="auto", offsets="belief", mapping="auto"),
)


def method_setup(setup: TransferSetup, method: TransferMethod) -> TransferSetup:
    """The setup ``method`` runs Algorithm 3 on: each source relabelled into the target's letters
    by its chosen mapping (``mapping="auto"``) first, then the validating tests chosen on the
    mapped sources (``validating="auto"``); the offsets are the run's option
    (``setup.run_validating(..., offsets=method.offsets)``).  Training is unaffected: a mapping
    renames letters and keeps indices, so each task's Q-function is the same."""
    if method.mapping == "auto":
        from psrverify.experiments.mapping import map_sources

        setup = map_sources(setup, "auto")
    # tests chosen on the sources as they are now: after a mapping their letters are the target's
    if method.validating == "auto" and (setup.validating_choice is None or method.mapping == "auto"):
        from psrverify.experiments.setup import apply_choice

        return apply_choice(setup)
    return setup
