"""Choosing each source's action/observation mapping into the target's letters (paper sec. 6:
"Our current approach does not address the problem of finding the appropriate action
mappings").

:func:`choose_mapping` takes, among the candidate bijections of
:func:`psrverify.psr.mapping.candidate_mappings` (the identity when the names agree; for
Pocman the 8 symmetries of the square, each with the observation bijection it induces;
otherwise the pruned search's), the one under which the source is *equivalent* to the
target when one exists (proved by :func:`psrverify.psr.mapping.find_mapping`), else the
one under which the source is *closest* to the target by the exact discounted L2 distance
of :mod:`psrverify.psr.l2distance` (the squared distance compared exactly, at λ = 1/2); ties
go to the earlier candidate (identity first). Deterministic: no randomness, exact arithmetic
throughout.

Transfer then relabels the source (:func:`psrverify.psr.mapping.relabel`: indices kept,
names mapped into the target's) so that matching by name does the rest, while the
source's Q-function, trained on indices, is unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import math

from psrverify.errors import LimitExceeded, PsrVerifyError
from psrverify.psr.l2distance import DEFAULT_DISCOUNT, l2_distance
from psrverify.psr.mapping import MAX_CANDIDATES, LabelMapping, candidate_mappings, find_mapping, relabel
from psrverify.psr.model import LinearPSR
from psrverify.validation import check_int

__all__ = ["MAX_SCORED", "MappingChoice", "choose_mapping"]

#: The most candidates of a general (not Pocman) model :func:`choose_mapping` scores by distance.
MAX_SCORED = 100


@dataclass(frozen=True)
class MappingChoice:
    """The mapping chosen for one source (module docstring).

    ``mapping``: source names -> target names; ``equivalent``: the source relabelled by it
    is proved equivalent to the target; ``squared``: D^2, the squared discounted L2 distance
    of the relabelled source and the target at ``discount`` (0 when equivalent), exactly;
    ``candidates``: every candidate with its D^2, in the order tried.
    """

    mapping: LabelMapping
    equivalent: bool
    squared: Fraction
    candidates: tuple[tuple[LabelMapping, Fraction], ...]
    discount: Fraction = DEFAULT_DISCOUNT

    @property
    def label(self) -> str:
        return self.mapping.label

    @property
    def distance(self) -> float:
        """D, the discounted L2 distance (the square root of :attr:`squared`)."""
        return math.sqrt(self.squared)


def choose_mapping(
    source: LinearPSR,
    target: LinearPSR,
    *,
    sensors: tuple[Sequence[str], Sequence[str]] | None = None,
    discount: Fraction = DEFAULT_DISCOUNT,
    max_candidates: int = MAX_CANDIDATES,
    max_scored: int = MAX_SCORED,
) -> MappingChoice:
    """The mapping of ``source`` into ``target``'s names (module docstring).

    ``sensors`` = (source's, target's) Pocman sensor directions in reading-bit order, when
    both are Pocman mazes (then the candidates are the identity and the square's
    symmetries; otherwise the identity and the pruned search's, at most ``max_scored``);
    ``discount`` = λ of the distance; ``max_candidates`` bounds the exact search.
    """
    check_int("max_candidates", max_candidates, min_value=1)
    check_int("max_scored", max_scored, min_value=1)
    candidates = list(candidate_mappings(source, target, sensors=sensors, search=sensors is None, limit=max_scored))
    try:
        search = find_mapping(source, target, sensors=sensors, max_candidates=max_candidates)
    except LimitExceeded as error:
        raise LimitExceeded(
            f"mapping auto, source {source.name!r}: {error.what.removeprefix('--map auto: ')} "
            "(for transfer: give the source mapping: identity, or --mapping identity)"
        ) from None
    if search.mapping is not None and all(_key(search.mapping) != _key(c) for c in candidates):
        candidates.append(search.mapping)
    if not candidates:
        raise PsrVerifyError(
            f"no candidate mapping of source {source.name!r} into target {target.name!r}: the names differ and "
            "no bijection keeps the exact length-1 and length-2 invariants"
        )
    scored = tuple((c, _squared(_relabelled(source, c), target, discount)) for c in candidates)
    if search.mapping is not None:
        chosen = next(c for c in candidates if _key(c) == _key(search.mapping))
        return MappingChoice(chosen, True, Fraction(0), scored, discount)
    best = min(range(len(scored)), key=lambda i: (scored[i][1], i))
    return MappingChoice(scored[best][0], False, scored[best][1], scored, discount)


def _squared(a: LinearPSR, b: LinearPSR, discount: Fraction) -> Fraction:
    d = l2_distance(a, b, discount=discount, exact=True, lengths=0)
    assert d.squared is not None  # exact=True
    return d.squared


def _relabelled(source: LinearPSR, mapping: LabelMapping) -> LinearPSR:
    out = relabel(source, mapping)
    assert isinstance(out, LinearPSR)  # relabel keeps the model's type
    return out


def _key(mapping: LabelMapping) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    return mapping.actions, mapping.observations
