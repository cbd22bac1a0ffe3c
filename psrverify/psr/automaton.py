"""Models as linear (weighted) automata over the letters (a, o).

A POMDP is the automaton ``f(w) = b0 T_{w1} ... T_{wk} 1`` with its exact step
matrices ``T_ao[s][s'] = P(s', o | s, a)`` (``OO:`` overrides included); ``f(w)``
is P(w), the probability of seeing the observations of ``w`` when taking its
actions.  A linear PSR computes ``P(w) = P(Q|ε) M_{w1} ... M_{w(k-1)} m_{wk}``
(Eq. 2 from the empty history; Eq. 1 updates telescope to the same value), which
is the automaton of dimension |Q| + 1 with initial row ``[P(Q|ε), P(Q|ε)·m_ε]``,
steps ``[[M_ao, m_ao], [0, 0]]`` and final vector ``e_{|Q|+1}``: the extra
coordinate carries ``p · m_ao`` of the last step, so every parameter the PSR
predicts with is part of the proof (and ``f(ε) = P(Q|ε)·m_ε``, the PSR's
P(ε | ε)).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.linalg import (
    ExactMatrix,
    IntegerMatrix,
    RationalMatrix,
    fraction_of,
)
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.model import FloatPSR, LinearPSR

__all__ = ["LinearAutomaton", "automaton_of", "automaton_of_float"]


@dataclass(frozen=True, eq=False)
class LinearAutomaton:
    """``f(w) = initial · steps[w1] ... steps[wk] · final``; letter ``a·|O| + o`` is (a, o).

    ``initial`` is 1 x n, ``final`` n x 1, exact; each step is kept as
    ``integer_steps[l] = (numerators, denominator)`` (``steps[l]`` is their exact
    quotient, formed when first used).
    """

    name: str
    kind: str
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    initial: RationalMatrix
    integer_steps: tuple[tuple[IntegerMatrix, int], ...]
    final: RationalMatrix

    @property
    def dimension(self) -> int:
        return self.initial.ncols()

    @cached_property
    def steps(self) -> tuple[RationalMatrix, ...]:
        """Each step as an exact rational matrix."""
        return tuple(ExactMatrix(numerators).divided(den) for numerators, den in self.integer_steps)

    def letter(self, action: int, observation: int) -> int:
        return action * len(self.observations) + observation

    def value(self, word: Encoded) -> Fraction:
        """f(word), exactly."""
        vector = self.initial
        for a, o in word:
            vector = vector * self.steps[self.letter(a, o)]
        return fraction_of(ExactMatrix(vector * self.final).to_list()[0][0])


_AUTOMATA: weakref.WeakKeyDictionary[object, LinearAutomaton] = weakref.WeakKeyDictionary()


def automaton_of(model: POMDP | LinearPSR) -> LinearAutomaton:
    """The model as a linear automaton (module docstring); built once per model object."""
    from psrverify.psr.certify.integer_forms import integer_steps

    if not isinstance(model, (POMDP, LinearPSR)):
        raise InvalidArgument(f"cannot compare a {type(model).__name__}: expected a POMDP or a LinearPSR")
    cached = _AUTOMATA.get(model)
    if cached is not None:
        return cached
    if isinstance(model, POMDP):
        n = model.n_states
        built = LinearAutomaton(
            name=model.name,
            kind="POMDP",
            actions=model.actions,
            observations=model.observations,
            initial=ExactMatrix.from_fractions([model.start]).rep,
            integer_steps=integer_steps(model),
            final=ExactMatrix.from_fractions([[1]] * n).rep,
        )
    else:
        r = model.rank
        m_empty = model.m_test(())
        start = sum((x * y for x, y in zip(model.initial, m_empty)), Fraction(0))
        built = LinearAutomaton(
            name=model.name,
            kind="PSR",
            actions=model.actions,
            observations=model.observations,
            initial=ExactMatrix.from_fractions([list(model.initial) + [start]]).rep,
            # [[M_ao, m_ao], [0, 0]] from the PSR's integer form (equal to its Fractions).
            integer_steps=model.integer_letters,
            final=ExactMatrix.from_fractions([[0]] * r + [[1]]).rep,
        )
    _AUTOMATA[model] = built
    return built



def automaton_of_float(psr: FloatPSR, actions: tuple[str, ...], observations: tuple[str, ...]) -> LinearAutomaton:
    """A float64 PSR (a learned one, or one from another tool) as a linear automaton whose
    entries are its floats *exactly* (each float64 is a binary rational), in the PSR form of
    the module docstring, so an exact distance to a true model is the distance of exactly the
    numbers the float PSR predicts with."""
    M, m, b0 = np.asarray(psr.M), np.asarray(psr.m), np.asarray(psr.initial)
    n_a, n_o, r = M.shape[0], M.shape[1], b0.shape[0]
    if (n_a, n_o) != (len(actions), len(observations)) or M.shape[2:] != (r, r) or m.shape != (n_a, n_o, r):
        raise InvalidArgument(f"float PSR shapes M {M.shape}, m {m.shape}, initial {b0.shape} do not match {n_a} actions, {n_o} observations")
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(m)) and np.all(np.isfinite(b0))):
        raise InvalidArgument(f"float PSR {psr.name!r} has a non-finite parameter")
    exact = lambda x: Fraction(float(x))  # noqa: E731 - exact: a float is a binary rational
    m_empty = [sum((exact(m[0, o, i]) for o in range(n_o)), Fraction(0)) for i in range(r)]
    start = sum((exact(x) * y for x, y in zip(b0, m_empty)), Fraction(0))
    zero = (Fraction(0),) * (r + 1)
    letters = tuple(
        ExactMatrix.numer_denom_of(
            [tuple(exact(x) for x in M[a, o, i]) + (exact(m[a, o, i]),) for i in range(r)] + [zero], r + 1
        )
        for a in range(n_a)
        for o in range(n_o)
    )
    return LinearAutomaton(
        name=psr.name,
        kind="float PSR",
        actions=tuple(actions),
        observations=tuple(observations),
        initial=ExactMatrix.from_fractions([[exact(x) for x in b0] + [start]]).rep,
        integer_steps=letters,
        final=ExactMatrix.from_fractions([[0]] * r + [[1]]).rep,
    )
