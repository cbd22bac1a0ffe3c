"""Exact invariants of an (action, observation) relabelling, and the pruned search they allow.

A mapping (φ on actions, ψ on observations) makes A equivalent to B only if
``P_A(w) = P_B(φψ(w))`` for every word w; this module uses the words of length 1 and 2
from the start (``P(a o)`` and ``P(a1 o1 a2 o2)``, exact :class:`~fractions.Fraction`,
:class:`Statistics`) as necessary conditions:

* an action a can go to a' only if the multiset of its one-step observation
  probabilities, and the multisets ``{P(a o1 b o2) : o1, o2}`` over every b (as first
  and as second action), agree; a pair (a, b) -> (a', b') only if
  ``{P(a o1 b o2)}`` = ``{P(a' o1 b' o2)}`` (:func:`action_bijections`);
* given φ, an observation o can go to o' only if ``P(o | a)`` agrees for every action
  and the length-2 multisets with o first and with o second agree for every (a1, a2),
  and the folded reward of a Pocman label (``2-1``) is the same
  (:func:`observation_classes`); a pair (o, x) -> (o', x') only if every
  ``P(a1 o a2 x)`` agrees (:func:`observation_bijections`).

These prune; they prove nothing.  Each complete candidate that passes is decided by
:func:`psrverify.psr.equivalence.equivalent` (:mod:`psrverify.psr.mapping`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from fractions import Fraction

from psrverify.linalg import ExactMatrix, fraction_of
from psrverify.notation import is_paper_label, split_observation_label
from psrverify.pomdp import POMDP
from psrverify.psr.automaton import automaton_of
from psrverify.psr.model import LinearPSR

__all__ = ["Statistics", "action_bijections", "observation_classes", "observation_bijections", "class_space", "Nogood", "keeps_invariants"]

Multiset = tuple[Fraction, ...]


def _scalar(matrix: object) -> Fraction:
    return fraction_of(ExactMatrix(matrix).to_list()[0][0])


def _reward(label: str) -> int | None:
    return split_observation_label(label)[1] if is_paper_label(label) else None


class Statistics:
    """``p1[a][o] = P(a o)`` and ``p2[a1][o1][a2][o2] = P(a1 o1 a2 o2)`` from the start, exact.

    Made from the model's linear automaton (:mod:`psrverify.psr.automaton`): one row
    ``initial · S_l`` and one column ``S_l · final`` per letter, then one dot product per
    pair of letters (|A|²|O|² of them).
    """

    def __init__(self, model: POMDP | LinearPSR) -> None:
        auto = automaton_of(model)
        n_a, n_o = len(auto.actions), len(auto.observations)
        rows = [auto.initial * step for step in auto.steps]
        cols = [step * auto.final for step in auto.steps]
        values = [[_scalar(r * c) for c in cols] for r in rows]
        self.n_a, self.n_o = n_a, n_o
        self.rewards = tuple(_reward(o) for o in auto.observations)
        self.p1 = [[_scalar(rows[a * n_o + o] * auto.final) for o in range(n_o)] for a in range(n_a)]
        self.p2 = [
            [[[values[a1 * n_o + o1][a2 * n_o + o2] for o2 in range(n_o)] for a2 in range(n_a)] for o1 in range(n_o)]
            for a1 in range(n_a)
        ]
        self.pair = [
            [tuple(sorted(self.p2[a][o1][b][o2] for o1 in range(n_o) for o2 in range(n_o))) for b in range(n_a)]
            for a in range(n_a)
        ]

    def action_signature(self, a: int) -> tuple[object, ...]:
        """What any φ keeps of action a: its one-step multiset, its pair multisets (as first, as second)."""
        n = range(self.n_a)
        return (
            tuple(sorted(self.p1[a])),
            tuple(sorted(self.pair[a][b] for b in n)),
            tuple(sorted(self.pair[b][a] for b in n)),
            self.pair[a][a],
        )

    def observation_signature(self, o: int, phi: Sequence[int]) -> tuple[object, ...]:
        """What ψ keeps of observation o, the actions read through φ (A's order)."""
        acts = [phi[a] for a in range(self.n_a)]
        xs = range(self.n_o)
        first = tuple(tuple(sorted(self.p2[a1][o][a2][x] for x in xs)) for a1 in acts for a2 in acts)
        second = tuple(tuple(sorted(self.p2[a1][x][a2][o] for x in xs)) for a1 in acts for a2 in acts)
        return (self.rewards[o], tuple(self.p1[a][o] for a in acts), first, second)


def action_bijections(sa: Statistics, sb: Statistics, cap: int) -> list[tuple[int, ...]]:
    """Every φ (A's action index -> B's) that keeps the action invariants, in lexicographic
    order; stops after ``cap + 1`` (the caller refuses a space over its bound)."""
    n = sa.n_a
    sig_a = [sa.action_signature(a) for a in range(n)]
    sig_b = [sb.action_signature(b) for b in range(n)]
    out: list[tuple[int, ...]] = []

    def extend(prefix: list[int]) -> None:
        i = len(prefix)
        if i == n:
            out.append(tuple(prefix))
            return
        for j in range(n):
            if len(out) > cap:
                return
            if j in prefix or sig_a[i] != sig_b[j]:
                continue
            if all(sa.pair[i][k] == sb.pair[j][prefix[k]] and sa.pair[k][i] == sb.pair[prefix[k]][j] for k in range(i)):
                extend(prefix + [j])

    extend([])
    return out


def observation_classes(sa: Statistics, sb: Statistics, phi: Sequence[int]) -> list[tuple[list[int], list[int]]] | None:
    """A's and B's observations grouped by their signature under φ; None if the groups'
    sizes differ (no ψ exists for this φ)."""
    identity = list(range(sa.n_a))
    groups: dict[tuple[object, ...], tuple[list[int], list[int]]] = {}
    for o in range(sa.n_o):
        groups.setdefault(sa.observation_signature(o, identity), ([], []))[0].append(o)
    for o in range(sb.n_o):
        key = sb.observation_signature(o, phi)
        if key not in groups:
            return None
        groups[key][1].append(o)
    classes = list(groups.values())
    if any(len(xs) != len(ys) for xs, ys in classes):
        return None
    return classes


def class_space(classes: Sequence[tuple[list[int], list[int]]]) -> int:
    """How many ψ pair observations within their classes: the product of the classes' factorials."""
    return math.prod(math.factorial(len(xs)) for xs, _ in classes)


def _fits(sa: Statistics, sb: Statistics, phi: Sequence[int], psi: dict[int, int], o: int, o2: int) -> bool:
    """Whether ψ(o) = o2 keeps every length-2 probability with the observations already paired."""
    pa, pb = sa.p2, sb.p2
    n = range(sa.n_a)
    for x, y in list(psi.items()) + [(o, o2)]:
        for a1 in n:
            b1 = phi[a1]
            for a2 in n:
                b2 = phi[a2]
                if pa[a1][o][a2][x] != pb[b1][o2][b2][y] or pa[a1][x][a2][o] != pb[b1][y][b2][o2]:
                    return False
    return True


#: A word known to tell A and B apart, as the assignments it needs: (φ part, ψ part).
Nogood = tuple[dict[int, int], dict[int, int]]


def _blocked(nogoods: Sequence[Nogood], phi: Sequence[int], psi: dict[int, int]) -> bool:
    """Whether the partial ψ completes a nogood: a mapping that agrees with a failed one on
    every letter of its distinguishing word gives that word the same two probabilities."""
    return any(
        all(phi[a] == b for a, b in actions.items()) and all(psi.get(x) == y for x, y in observations.items())
        for actions, observations in nogoods
    )


def observation_bijections(
    sa: Statistics,
    sb: Statistics,
    phi: Sequence[int],
    classes: Sequence[tuple[list[int], list[int]]],
    nogoods: Sequence[Nogood] = (),
) -> Iterator[tuple[int, ...]]:
    """Every ψ within the classes that keeps all length-2 probabilities under (φ, ψ) and
    completes no nogood (``nogoods`` may grow while this runs: the caller adds each
    candidate's distinguishing word), smallest classes first (backtracking with the
    pairwise check of :func:`_fits`)."""
    order = [(o, ys) for xs, ys in sorted(classes, key=lambda c: (len(c[0]), c[0])) for o in xs]
    psi: dict[int, int] = {}

    def extend(i: int) -> Iterator[tuple[int, ...]]:
        if i == len(order):
            yield tuple(psi[o] for o in range(sa.n_o))
            return
        o, choices = order[i]
        used = set(psi.values())
        for o2 in choices:
            if _blocked(nogoods, phi, psi):
                return  # a nogood learnt below holds already here: jump back
            if o2 not in used and _fits(sa, sb, phi, psi, o, o2):
                psi[o] = o2
                if not _blocked(nogoods, phi, psi):
                    yield from extend(i + 1)
                del psi[o]

    yield from extend(0)


def keeps_invariants(sa: Statistics, sb: Statistics, phi: Sequence[int], psi: Sequence[int]) -> bool:
    """Whether a given (φ, ψ) keeps every length-1 and length-2 probability."""
    ra, ca = range(sa.n_a), range(sa.n_o)
    return all(sa.p1[a][o] == sb.p1[phi[a]][psi[o]] for a in ra for o in ca) and all(
        sa.p2[a1][o1][a2][o2] == sb.p2[phi[a1]][psi[o1]][phi[a2]][psi[o2]]
        for a1 in ra for o1 in ca for a2 in ra for o2 in ca
    )
