"""Exact equivalence of two models as linear (weighted) automata over the letters (a, o)
(:mod:`psrverify.psr.automaton`: a POMDP's steps are its ``T_ao``, a PSR's
``[[M_ao, m_ao], [0, 0]]``).

Two automata A, B agree on every word of every length iff the forward space of
their difference automaton, ``V = span{[x_A S^A_w, x_B S^B_w]}`` (dimension at most
``n_A + n_B``), is orthogonal to ``[η_A, -η_B]`` (Schützenberger 1961; Tzeng 1992,
SIAM J. Comput. 21(2), polynomial-time equivalence of probabilistic automata).

The decision (:func:`equivalent`), for one small prime after another (the technique
of complete discovery, :mod:`psrverify.psr.discovery.closure`):

1. ``V`` is spanned breadth first modulo the prime, every candidate's difference
   ``f_A(w) - f_B(w)`` read modulo p on the way.
2. If some candidate differs modulo p, it differs exactly (a nonzero residue is a
   nonzero number); the first such word of the round is recomputed exactly and
   returned with both exact probabilities.  Its length is the shortest modulo p:
   a shorter word could be missed only if p divided its exact difference.
3. Otherwise the basis is certified closed and orthogonal to the finals with
   integer arithmetic only (:mod:`psrverify.psr.certify.equivalence`).  A failed
   certificate (an unlucky prime) repeats the search with the next prime.

For a POMDP and a PSR of it there is a shortcut with no search
(:func:`psr_matches_pomdp`): complete discovery has already certified a basis B of
the reachable beliefs' span, closed under every step; with U the outcome vectors of
the PSR's core tests, ``b0 U = P(Q|ε)``, ``P(Q|ε)·m_ε = 1`` and
``B T_ao [U | 1] = (B U) [M_ao | m_ao]`` for every letter (exact integer
identities) prove the two equal on every word, by induction on its length.  The
identities are sufficient, not necessary; when they fail, :func:`equivalent` decides.

>>> from fractions import Fraction as F
>>> from psrverify.pomdp import from_arrays
>>> coin = from_arrays("coin", [[[1]]], [[[F(1, 2), F(1, 2)]]], [1])
>>> split = from_arrays("split", [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]],
...                     [[[F(1, 2), F(1, 2)], [F(1, 2), F(1, 2)]]], [F(1, 3), F(2, 3)])
>>> result = equivalent(coin, split)
>>> result.equivalent, result.proof, result.dimension, result.letters
(True, True, 2, 2)
>>> biased = from_arrays("biased", [[[1]]], [[[F(1, 3), F(2, 3)]]], [1])
>>> equivalent(coin, biased).counterexample
Counterexample(history=(), test=((0, 0),), p_a=Fraction(1, 2), p_b=Fraction(1, 3))
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from fractions import Fraction
from typing import NamedTuple

from psrverify.errors import DiscoveryError, LimitExceeded, PsrVerifyError
from psrverify.linalg import SMALL_PRIMES, ExactMatrix, fraction_of
from psrverify.notation import format_pairs, format_paper, is_paper_label
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.automaton import LinearAutomaton, automaton_of
from psrverify.psr.certify.belief_basis import proves_psr
from psrverify.psr.certify.equivalence import certify, exact_rows, search_mod_p
from psrverify.psr.model import LinearPSR

__all__ = [
    "MAX_DIMENSION",
    "Counterexample",
    "Equivalence",
    "equivalent",
    "psr_matches_pomdp",
    "describe_steps",
]

#: Largest n_A + n_B: :class:`~psrverify.linalg.EchelonMod` sums at most 2048 int64 products.
MAX_DIMENSION = 2048


class Counterexample(NamedTuple):
    """A distinguishing pair: P(test | history) is ``p_a`` in A and ``p_b`` in B (exact).

    ``history`` is the longest proper prefix of the shortest distinguishing word
    whose probability is the same nonzero number in both models (the empty
    history if there is none), ``test`` the rest of the word; steps are indices
    of model A.
    """

    history: Encoded
    test: Encoded
    p_a: Fraction
    p_b: Fraction


@dataclass(frozen=True)
class Equivalence:
    """The verdict of :func:`equivalent`, with what it rests on.

    ``dimension`` is the dimension of the forward space of the difference
    automaton (at most ``n_A + n_B``), ``letters`` the number of (a, o) letters,
    ``rounds`` the breadth-first rounds, ``prime`` the prime that chose the basis.
    ``proof`` is always True: both verdicts are exact (module docstring).
    """

    equivalent: bool
    proof: bool
    dimension: int
    letters: int
    counterexample: Counterexample | None
    rounds: int
    prime: int
    names: tuple[str, str] = ("A", "B")
    #: ``"forward_space"`` (the search of :func:`equivalent`) or ``"belief_basis"``
    #: (:func:`psr_matches_pomdp`: no search, complete discovery's certified basis;
    #: ``prime`` is then 0 and ``rounds`` the discovery's).
    method: str = "forward_space"

    def figures(self) -> dict[str, object]:
        out: dict[str, object] = {
            "proof": self.proof,
            "equivalent": self.equivalent,
            "dimension": self.dimension,
            "letters": self.letters,
            "rounds": self.rounds,
            "method": self.method,
        }
        if self.counterexample is not None:
            out["counterexample_length"] = len(self.counterexample.history) + len(self.counterexample.test)
        return out


def describe_steps(steps: Encoded, actions: Sequence[str], observations: Sequence[str]) -> str:
    """Steps in the paper's notation where the names allow, else ``a:o`` pairs."""
    named = tuple((actions[a], observations[o]) for a, o in steps)
    paper = all(a.isalpha() for a in actions) and all(is_paper_label(o) for o in observations)
    return format_paper(named) if paper else format_pairs(named)


# ----------------------------------------------------------------- alphabets
def _differences(what: str, a: Sequence[str], b: Sequence[str]) -> str:
    only_a = [x for x in a if x not in b]
    only_b = [x for x in b if x not in a]
    parts = []
    if only_a:
        parts.append(f"only in A: {', '.join(only_a[:8])}{' ...' if len(only_a) > 8 else ''}")
    if only_b:
        parts.append(f"only in B: {', '.join(only_b[:8])}{' ...' if len(only_b) > 8 else ''}")
    if not parts and len(a) != len(b):
        parts.append(f"A has {len(a)}, B has {len(b)} (a name is repeated)")
    return f"the {what} differ ({'; '.join(parts)})"


def _letter_map(a: LinearAutomaton, b: LinearAutomaton) -> list[int]:
    """For each letter of A, the same (action, observation) names' letter of B."""
    problems = []
    if sorted(a.actions) != sorted(b.actions):
        problems.append(_differences("actions", a.actions, b.actions))
    if sorted(a.observations) != sorted(b.observations):
        problems.append(_differences("observations", a.observations, b.observations))
    if problems:
        raise PsrVerifyError(
            f"cannot compare {a.kind} {a.name!r} with {b.kind} {b.name!r}: " + "; ".join(problems)
            + " — two models are compared on the same (action, observation) names"
        )
    actions = {name: i for i, name in enumerate(b.actions)}
    observations = {name: i for i, name in enumerate(b.observations)}
    return [
        b.letter(actions[x], observations[y]) for x in a.actions for y in a.observations
    ]



def _counterexample(
    a: LinearAutomaton, b: LinearAutomaton, word: Encoded, letter_b: Sequence[int]
) -> Counterexample | None:
    """The exact pair for a word that differs modulo p (None if it does not differ exactly)."""
    identity = list(range(len(a.integer_steps)))
    prefixes = [word[:k] for k in range(len(word) + 1)]
    rows_a = exact_rows(a, prefixes, identity)
    rows_b = exact_rows(b, prefixes, letter_b)
    values_a = [fraction_of(ExactMatrix(r * a.final).to_list()[0][0]) for r in rows_a]
    values_b = [fraction_of(ExactMatrix(r * b.final).to_list()[0][0]) for r in rows_b]
    if values_a[-1] == values_b[-1]:
        return None
    for k in range(len(word) - 1, -1, -1):
        if values_a[k] == values_b[k] != 0:
            return Counterexample(word[:k], word[k:], values_a[-1] / values_a[k], values_b[-1] / values_b[k])
    return Counterexample((), word, values_a[-1], values_b[-1])


def equivalent(
    a: POMDP | LinearPSR, b: POMDP | LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> Equivalence:
    """Whether ``a`` and ``b`` give every (action, observation) sequence the same probability.

    Either side may be a POMDP or a linear PSR; both must have the same action and
    observation names (matched by name).  Exact in both outcomes (module docstring).
    ``progress(dimension spanned, n_A + n_B)`` is called after each breadth-first round.
    """
    auto_a, auto_b = automaton_of(a), automaton_of(b)
    letter_b = _letter_map(auto_a, auto_b)
    if auto_a.dimension + auto_b.dimension > MAX_DIMENSION:
        raise LimitExceeded(
            f"comparing {auto_a.name!r} ({auto_a.dimension}) with {auto_b.name!r} ({auto_b.dimension}) needs a "
            f"difference automaton of dimension {auto_a.dimension + auto_b.dimension}; the modular search "
            f"handles at most {MAX_DIMENSION}"
        )
    pairs = [(x, y) for x in range(len(auto_a.actions)) for y in range(len(auto_a.observations))]
    for p in SMALL_PRIMES:
        search = search_mod_p(auto_a, auto_b, pairs, letter_b, p, progress)
        if search is None:
            continue
        verdict = partial(
            Equivalence,
            proof=True,
            dimension=len(search.words),
            letters=len(pairs),
            rounds=search.rounds,
            prime=p,
            names=(auto_a.name, auto_b.name),
        )
        if search.differing is not None:
            found = _counterexample(auto_a, auto_b, search.differing, letter_b)
            if found is None:
                continue  # p divides the exact difference: try another prime
            return verdict(equivalent=False, counterexample=found)
        if certify(auto_a, auto_b, search.words, search.pivots, letter_b):
            return verdict(equivalent=True, counterexample=None)
    raise DiscoveryError(
        f"could not decide the equivalence of {auto_a.name!r} and {auto_b.name!r} with any of the primes "
        f"{', '.join(map(str, SMALL_PRIMES))} (each divides a denominator or failed its certificate)"
    )


# ------------------------------------------------- the proof from the belief basis
def psr_matches_pomdp(
    model: POMDP, psr: LinearPSR, *, progress: Callable[[int, int], None] | None = None
) -> Equivalence | None:
    """A proof, with no search, that ``psr`` gives every sequence the probability ``model``
    gives it, from the belief basis B that complete discovery certified
    (:mod:`psrverify.psr.discovery.closure`: its row space holds b0 and is closed under
    every step).

    With U the outcome vectors of the PSR's core tests, it checks exactly, in integers:
    ``b0 U = P(Q|ε)``, ``P(Q|ε) · m_ε = 1`` and, for every letter,
    ``B T_ao [U | 1] = (B U) [M_ao | m_ao]``.  Then by induction every reachable
    belief ``b = b0 T_w`` (a combination of B's rows) has ``b U = P(Q|ε) M_w`` (the PSR's
    unnormalised state) and ``b T_ao 1 = (b U) m_ao``: P(w) agrees for every word
    (:func:`psrverify.psr.certify.belief_basis.proves_psr`).

    The identities are sufficient, not necessary (a PSR with other internal
    coordinates can be equivalent too): None means "not proven this way", and the
    caller decides with :func:`equivalent`, which also finds a counterexample.
    ``progress(letters checked, letters)`` is called as the letters are checked.
    """
    from psrverify.psr.discovery.closure import exact_basis

    if psr.actions != model.actions or psr.observations != model.observations or psr.rank == 0:
        return None
    basis = exact_basis(model)
    rows = basis.belief_basis
    if rows is None or rows.nrows() == 0:
        return None
    if not proves_psr(model, psr, rows, progress):
        return None
    return Equivalence(
        equivalent=True,
        proof=True,
        dimension=rows.nrows(),
        letters=len(model.pairs),
        counterexample=None,
        rounds=basis.discovery.rounds,
        prime=0,
        names=(model.name, psr.name),
        method="belief_basis",
    )
