"""Action and observation mappings: relabel a model, and search exactly for a bijection of
actions (with the observation bijection it induces) under which two models are equivalent.

A mapping (φ, ψ) names A's action a ``φ(a)`` and A's observation o ``ψ(o)`` in B's names;
A is equivalent to B under it when ``P_A(w) = P_B(φψ(w))`` for every word w, i.e. when
:func:`relabel` (A, mapping) is :func:`~psrverify.psr.equivalence.equivalent` to B.

:func:`find_mapping` tries, in order, each candidate once:

1. the identity, when A and B have the same names;
2. for Pocman (both sides' sensors given), the 8 symmetries of the square on N, E, S, W
   (:data:`SQUARE_SYMMETRIES`), each with the observation bijection it induces: sensor i
   of A (direction d) reads what B's sensor for direction g(d) reads, so the reading's
   bits are permuted accordingly (first sensor = most significant bit) and the reward
   kept; a symmetry that does not carry A's sensor set onto B's induces none;
3. every φ that keeps the exact action invariants of :mod:`psrverify.psr.invariants`,
   and for each, every ψ pairing observations within their invariant classes that keeps
   every length-2 probability.

Each candidate that keeps the length-1 and length-2 probabilities is decided exactly by
:func:`~psrverify.psr.equivalence.equivalent`; the search stops at the first equivalent
one.  "None exists" is exact too: every bijection not decided broke an exact invariant.
The pruned space (the sum over the kept φ of the product of the classes' factorials)
is refused over ``max_candidates`` (default 10^6).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from psrverify.errors import LimitExceeded, PsrVerifyError
from psrverify.notation import is_paper_label, observation_label, split_observation_label
from psrverify.pomdp import POMDP
from psrverify.psr.equivalence import Equivalence, equivalent
from psrverify.psr.invariants import (
    Nogood,
    Statistics,
    action_bijections,
    class_space,
    keeps_invariants,
    observation_bijections,
    observation_classes,
)
from psrverify.psr.model import LinearPSR
from psrverify.validation import check_int

__all__ = [
    "MAX_CANDIDATES",
    "SQUARE_SYMMETRIES",
    "LabelMapping",
    "MappingSearch",
    "relabel",
    "square_mapping",
    "find_mapping",
    "candidate_mappings",
]

#: The most candidate mappings :func:`find_mapping` decides (and the most action bijections it keeps).
MAX_CANDIDATES = 10_000

_DIRECTIONS = ("N", "E", "S", "W")

#: The symmetries of the square acting on the directions: where each of N, E, S, W goes.
#: Rotations are clockwise: a maze turned 90 degrees clockwise has its north where east was.
SQUARE_SYMMETRIES: tuple[tuple[str, dict[str, str]], ...] = (
    ("identity", {"N": "N", "E": "E", "S": "S", "W": "W"}),
    ("rotate 90", {"N": "E", "E": "S", "S": "W", "W": "N"}),
    ("rotate 180", {"N": "S", "E": "W", "S": "N", "W": "E"}),
    ("rotate 270", {"N": "W", "E": "N", "S": "E", "W": "S"}),
    ("mirror east-west", {"N": "N", "E": "W", "S": "S", "W": "E"}),
    ("mirror north-south", {"N": "S", "E": "E", "S": "N", "W": "W"}),
    ("transpose", {"N": "W", "E": "S", "S": "E", "W": "N"}),
    ("anti-transpose", {"N": "E", "E": "N", "S": "W", "W": "S"}),
)

Model = POMDP | LinearPSR


@dataclass(frozen=True)
class LabelMapping:
    """A's names -> B's names: ``actions`` and ``observations`` as (A name, B name) pairs in
    A's order; ``label`` says where it came from (``identity``, a symmetry, ``search``)."""

    actions: tuple[tuple[str, str], ...]
    observations: tuple[tuple[str, str], ...]
    label: str = "search"

    @property
    def is_identity(self) -> bool:
        return all(x == y for x, y in self.actions + self.observations)


@dataclass(frozen=True)
class MappingSearch:
    """What :func:`find_mapping` searched and found.

    ``mapping`` is the first equivalent mapping (None if there is none) and ``verdict``
    its proof; otherwise ``verdict`` is the counterexample of the first candidate
    decided (``tried``), or None when every bijection broke an invariant.
    ``action_bijections`` is |A|!, ``action_candidates`` the φ keeping the action
    invariants; ``observation_bijections`` is |O|! (per φ), ``observation_candidates``
    the ψ within the classes summed over those φ (the pruned space), ``consistent`` the
    (φ, ψ) reached that keep every length-2 probability, ``decided`` the calls to
    :func:`~psrverify.psr.equivalence.equivalent`, ``symmetries`` the square's symmetries
    that induced a candidate.  The counts stop where the search stopped.
    """

    mapping: LabelMapping | None
    verdict: Equivalence | None
    tried: LabelMapping | None
    action_bijections: int
    action_candidates: int
    observation_bijections: int
    observation_candidates: int
    consistent: int
    decided: int
    symmetries: int
    bound: int

    @property
    def found(self) -> bool:
        return self.mapping is not None


def relabel(model: Model, mapping: LabelMapping) -> Model:
    """``model`` with action a named ``φ(a)`` and observation o named ``ψ(o)`` (B's names);
    the same numbers: indices, states and probabilities are unchanged."""
    actions, observations = dict(mapping.actions), dict(mapping.observations)
    for what, names, table in (("action", model.actions, actions), ("observation", model.observations, observations)):
        if sorted(table) != sorted(names) or len(set(table.values())) != len(table):
            raise PsrVerifyError(f"the {what} mapping must be a bijection from {model.name!r}'s {what}s, got {table}")
    return dataclasses.replace(
        model,
        actions=tuple(actions[a] for a in model.actions),
        observations=tuple(observations[o] for o in model.observations),
    )


def _named(a: Model, b: Model, phi: Sequence[int], psi: Sequence[int], label: str) -> LabelMapping:
    return LabelMapping(
        actions=tuple((x, b.actions[phi[i]]) for i, x in enumerate(a.actions)),
        observations=tuple((x, b.observations[psi[i]]) for i, x in enumerate(a.observations)),
        label=label,
    )


def square_mapping(
    a: Model, b: Model, sensors_a: Sequence[str], sensors_b: Sequence[str], symmetry: dict[str, str]
) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """(φ, ψ) of one symmetry of the square for two Pocman models, or None if it does not
    carry A's sensors onto B's (or a name is missing)."""
    if sorted(a.actions) != sorted(_DIRECTIONS) or sorted(b.actions) != sorted(_DIRECTIONS):
        return None
    if sorted(symmetry[d] for d in sensors_a) != sorted(sensors_b):
        return None
    k = len(sensors_a)
    # bit of A's sensor i (from the top) -> bit of B's sensor for symmetry(direction i)
    target_bit = [k - 1 - list(sensors_b).index(symmetry[d]) for d in sensors_a]
    phi = tuple(b.actions.index(symmetry[x]) for x in a.actions)
    psi = []
    for label in a.observations:
        if not is_paper_label(label):
            return None
        reading, reward = split_observation_label(label)
        mapped = sum(1 << target_bit[i] for i in range(k) if reading >> (k - 1 - i) & 1)
        name = observation_label(mapped, reward)
        if name not in b.observations:
            return None
        psi.append(b.observations.index(name))
    return phi, tuple(psi)


def _first_candidates(
    a: Model, b: Model, sensors: tuple[Sequence[str], Sequence[str]] | None
) -> Iterator[tuple[tuple[int, ...], tuple[int, ...], str]]:
    if sorted(a.actions) == sorted(b.actions) and sorted(a.observations) == sorted(b.observations):
        yield tuple(b.actions.index(x) for x in a.actions), tuple(b.observations.index(x) for x in a.observations), "identity"
    if sensors is not None:
        for name, symmetry in SQUARE_SYMMETRIES:
            found = square_mapping(a, b, sensors[0], sensors[1], symmetry)
            if found is not None:
                yield found[0], found[1], name


def _pruned_space(
    sa: Statistics, sb: Statistics, bound: int, *, refuse: bool
) -> list[tuple[tuple[int, ...], list[tuple[list[int], list[int]]]]]:
    """The φ that keep the action invariants, each with its observation classes (at most
    ``bound + 1`` φ); with ``refuse``, more than ``bound`` of them is refused."""
    phis = action_bijections(sa, sb, bound)
    if refuse and len(phis) > bound:
        raise LimitExceeded(
            f"--map auto: more than {bound} action bijections keep the exact invariants; "
            "compare with --map identity, or relabel one model by hand"
        )
    kept = []
    for phi in phis:
        classes = observation_classes(sa, sb, phi)
        if classes is not None:
            kept.append((phi, classes))
    return kept


class _Decider:
    """Decides candidates once each, counting, and keeps each failure's word as a nogood."""

    def __init__(self, a: Model, b: Model, sa: Statistics, sb: Statistics, bound: int,
                 progress: Callable[[int, int], None] | None) -> None:
        self.a, self.b, self.sa, self.sb, self.bound, self.progress = a, b, sa, sb, bound, progress
        self.seen: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
        self.nogoods: list[Nogood] = []
        self.consistent = self.decided = 0
        self.first: tuple[LabelMapping, Equivalence] | None = None
        self.proof: tuple[LabelMapping, Equivalence] | None = None

    def __call__(self, phi: tuple[int, ...], psi: tuple[int, ...], label: str) -> bool:
        if (phi, psi) in self.seen or not keeps_invariants(self.sa, self.sb, phi, psi):
            self.seen.add((phi, psi))
            return False
        self.seen.add((phi, psi))
        self.consistent += 1
        if self.decided >= self.bound:
            raise LimitExceeded(
                f"--map auto: {self.decided} candidate mappings that keep every length-2 probability were "
                f"decided without an equivalent one, and the search stops at {self.bound}; compare with "
                "--map identity, or relabel one model by hand"
            )
        mapping = _named(self.a, self.b, phi, psi, label)
        verdict = equivalent(relabel(self.a, mapping), self.b)
        self.decided += 1
        if self.progress is not None:
            self.progress(self.decided, self.bound)
        if verdict.equivalent:
            self.proof = (mapping, verdict)
            return True
        if self.first is None:
            self.first = (mapping, verdict)
        found = verdict.counterexample
        if found is not None:
            word = found.history + found.test
            self.nogoods.append(({x: phi[x] for x, _ in word}, {y: psi[y] for _, y in word}))
        return False


def find_mapping(
    a: Model,
    b: Model,
    *,
    sensors: tuple[Sequence[str], Sequence[str]] | None = None,
    max_candidates: int = MAX_CANDIDATES,
    progress: Callable[[int, int], None] | None = None,
) -> MappingSearch:
    """The first mapping (module docstring: the order) under which ``a`` is equivalent to ``b``.

    ``sensors`` = (A's, B's) Pocman sensor directions in reading-bit order, when both are
    Pocman mazes.  ``progress(candidates decided, max_candidates)`` after each decision.
    """
    check_int("max_candidates", max_candidates, min_value=1)
    if (len(a.actions), len(a.observations)) != (len(b.actions), len(b.observations)):
        raise PsrVerifyError(
            f"--map auto: {a.name!r} has {len(a.actions)} actions and {len(a.observations)} observations, "
            f"{b.name!r} {len(b.actions)} and {len(b.observations)}: a mapping needs the same numbers"
        )
    sa, sb = Statistics(a), Statistics(b)
    decide = _Decider(a, b, sa, sb, max_candidates, progress)
    symmetries = 0
    for phi, psi, label in _first_candidates(a, b, sensors):
        symmetries += label != "identity"
        if decide.proof is None:
            decide(phi, psi, label)
    # counted also when a first candidate was equivalent (then never refused)
    kept = _pruned_space(sa, sb, max_candidates, refuse=decide.proof is None)
    for phi, classes in kept if decide.proof is None else ():
        if any(decide(phi, psi, "search") for psi in observation_bijections(sa, sb, phi, classes, decide.nogoods)):
            break
    shown = decide.proof or decide.first
    return MappingSearch(
        mapping=None if decide.proof is None else decide.proof[0],
        verdict=None if shown is None else shown[1],
        tried=None if shown is None else shown[0],
        action_bijections=math.factorial(len(a.actions)),
        action_candidates=len(kept),
        observation_bijections=math.factorial(len(a.observations)),
        observation_candidates=sum(class_space(c) for _, c in kept),
        consistent=decide.consistent,
        decided=decide.decided,
        symmetries=symmetries,
        bound=max_candidates,
    )


def candidate_mappings(
    a: Model,
    b: Model,
    *,
    sensors: tuple[Sequence[str], Sequence[str]] | None = None,
    search: bool = True,
    limit: int = MAX_CANDIDATES,
) -> tuple[LabelMapping, ...]:
    """The bijections :func:`find_mapping` would try, each once, in its order (the identity,
    the square's symmetries, then, with ``search``, those of the pruned search that keep
    every length-2 probability), at most ``limit`` of them; none are decided."""
    check_int("limit", limit, min_value=1)
    if (len(a.actions), len(a.observations)) != (len(b.actions), len(b.observations)):
        return ()
    out: dict[tuple[tuple[int, ...], tuple[int, ...]], LabelMapping] = {}
    for phi, psi, label in _first_candidates(a, b, sensors):
        out.setdefault((phi, psi), _named(a, b, phi, psi, label))
    if not search:
        return tuple(out.values())[:limit]
    sa, sb = Statistics(a), Statistics(b)
    for phi, classes in _pruned_space(sa, sb, limit, refuse=False):
        for psi in observation_bijections(sa, sb, phi, classes, []):
            if len(out) >= limit:
                return tuple(out.values())
            if (phi, psi) not in out and keeps_invariants(sa, sb, phi, psi):
                out[(phi, psi)] = _named(a, b, phi, psi, "search")
    return tuple(out.values())
