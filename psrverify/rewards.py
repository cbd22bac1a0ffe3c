"""Rewards ``R(a, s, s', o)`` stored as ordered rules, the way ``.POMDP`` files write them.

A :class:`Rewards` value is a tuple of rules ``(a, s, s', o, value)`` where each
position is an index or ``None`` (``*``, every element) and the *later* rule
wins where two overlap, exactly as successive ``R:`` lines of a Cassandra file.
Nothing is expanded: ``R: * : * : * : * 0`` over the 870-state Tag problem is
no rule at all (rewards not given are 0), and ``R: * : * : 56 : * 1`` is one.
Lookups go through one dictionary per wildcard pattern, so ``reward`` costs at
most 16 dictionary probes whatever the number of rules.

>>> r = Rewards(((None, None, None, None, Fraction(-1)), (0, 1, None, None, Fraction(10))))
>>> r.reward(0, 1, 0, 0), r.reward(1, 1, 0, 0)
(Fraction(10, 1), Fraction(-1, 1))
>>> Rewards.from_entries({(0, 0, 1, 2): Fraction(3)}).rules
((0, 0, 1, 2, Fraction(3, 1)),)
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from typing import TYPE_CHECKING, Union

import numpy as np

from psrverify import limits
from psrverify.errors import InvalidArgument, ModelError
from psrverify.validation import is_integer

if TYPE_CHECKING:  # pragma: no cover - typing only
    from psrverify.pomdp.model import POMDP

__all__ = ["Rule", "Pattern", "Key", "Rewards", "RewardsBuilder"]

#: ``(a, s, s', o, value)``; ``None`` in a position means every element (``*``).
Rule = tuple[Union[int, None], Union[int, None], Union[int, None], Union[int, None], Fraction]
#: The ``(a, s, s', o)`` of a rule.
Pattern = tuple[Union[int, None], Union[int, None], Union[int, None], Union[int, None]]
#: One fully specified ``(a, s, s', o)``.
Key = tuple[int, int, int, int]
_Pattern = tuple[Union[int, None], ...]
_ZERO = Fraction(0)


def _mask(pattern: _Pattern) -> tuple[bool, ...]:
    return tuple(x is not None for x in pattern)


class _Index:
    """The rules by wildcard mask: ``mask -> {concrete positions -> (order, value)}``."""

    def __init__(self) -> None:
        self.by_mask: dict[tuple[bool, ...], dict[tuple[int, ...], tuple[int, Fraction]]] = {}

    def add(self, order: int, pattern: _Pattern, value: Fraction) -> None:
        mask = _mask(pattern)
        self.by_mask.setdefault(mask, {})[tuple(x for x in pattern if x is not None)] = (order, value)

    def lookup(self, key: tuple[int, ...]) -> Fraction:
        best, value = -1, _ZERO
        for mask, table in self.by_mask.items():
            hit = table.get(tuple(k for k, m in zip(key, mask) if m))
            if hit is not None and hit[0] > best:
                best, value = hit
        return value


@dataclass(frozen=True)
class Rewards:
    """``R(a, s, s', o)`` as ordered rules, later rule wins; every reward not covered is 0.

    (Longer than a screen: validation, lookups and the three numpy/model views
    belong to the one value; each method is short.)
    """

    rules: tuple[Rule, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.rules, tuple):
            raise InvalidArgument(f"Rewards.rules must be a tuple of rules, got {type(self.rules).__name__}")
        for rule in self.rules:
            ok = isinstance(rule, tuple) and len(rule) == 5 and isinstance(rule[4], Fraction)
            ok = ok and all(x is None or (is_integer(x) and x >= 0) for x in rule[:4])
            if not ok:
                raise InvalidArgument(
                    f"a reward rule must be (a, s, s', o, Fraction) with indices >= 0 or None, got {rule!r}"
                )

    @classmethod
    def from_entries(cls, entries: Mapping[Key, Fraction] | Iterable[tuple[Key, Fraction]]) -> Rewards:
        """From the old sparse ``((a, s, s', o), value)`` entries (zeros dropped, sorted)."""
        items = entries.items() if isinstance(entries, Mapping) else entries
        rules: list[Rule] = [(a, s, t, o, Fraction(value)) for (a, s, t, o), value in items if value]
        return cls(tuple(sorted(rules, key=lambda r: r[:4])))

    @classmethod
    def coerce(cls, value: Rewards | Mapping[Key, Fraction] | Iterable[tuple[Key, Fraction]]) -> Rewards:
        """A :class:`Rewards` as it is, or one built from old sparse entries."""
        return value if isinstance(value, Rewards) else cls.from_entries(value)

    def __bool__(self) -> bool:
        return any(rule[4] for rule in self.rules)

    @cached_property
    def _index(self) -> _Index:
        index = _Index()
        for order, rule in enumerate(self.rules):
            index.add(order, rule[:4], rule[4])
        return index

    def reward(self, a: int, s: int, s2: int, o: int) -> Fraction:
        """R(a, s, s', o): the value of the last rule covering it, else 0."""
        return self._index.lookup((a, s, s2, o))

    def check_sizes(self, n_actions: int, n_states: int, n_observations: int, *, task: str = "model") -> None:
        """Raise :class:`ModelError` if a rule names an index outside the model."""
        bounds = (n_actions, n_states, n_states, n_observations)
        for rule in self.rules:
            if any(x is not None and x >= n for x, n in zip(rule[:4], bounds)):
                raise ModelError(f"task {task!r}: reward rule {rule[:4]} is out of range for sizes {bounds}")

    def entries(self, n_actions: int, n_states: int, n_observations: int) -> dict[Key, Fraction]:
        """Every nonzero reward, expanded (for small models and tests: it can be huge)."""
        bounds = (n_actions, n_states, n_states, n_observations)
        covered: set[Key] = set()
        for rule in self.rules:
            ranges = [range(n) if x is None else (x,) for x, n in zip(rule[:4], bounds)]
            covered.update((a, s, s2, o) for a, s, s2, o in itertools.product(*ranges))
        out = {key: self.reward(*key) for key in sorted(covered)}
        return {key: value for key, value in out.items() if value}

    def iter_rules(self) -> Iterator[Rule]:
        """The rules in order, those that change nothing (a leading 0) left out."""
        seen_nonzero = False
        for rule in self.rules:
            seen_nonzero = seen_nonzero or bool(rule[4])
            if seen_nonzero:
                yield rule

    # ------------------------------------------------------------ with the model
    def expected(self, model: POMDP, a: int, s: int) -> Fraction:
        """E[R | a, s] = sum over s', o of T(s'|s,a) O(o|a,s,s') R(a, s, s', o), exactly."""
        total = _ZERO
        for s2, p in model.transition[a].row(s):
            for o, q in model.observation_pairs(a, s, s2):
                r = self.reward(a, s, s2, o)
                if r:
                    total += p * q * r
        return total

    def expected_array(self, model: POMDP) -> np.ndarray:
        """``E[R | a, s]`` for every action and state, float64, shape ``(|A|, |S|)``."""
        out = np.zeros((model.n_actions, model.n_states))
        if self:
            for a in range(model.n_actions):
                for s in range(model.n_states):
                    out[a, s] = float(self.expected(model, a, s))
        return out

    def to_array(self, n_actions: int, n_states: int, n_observations: int) -> np.ndarray:
        """The dense float64 array ``R[a, s, s', o]`` (refused beyond ``max_entries``)."""
        size = n_actions * n_states * n_states * n_observations
        limits.require("max_entries", size, f"a dense reward array of {size} entries")
        out = np.zeros((n_actions, n_states, n_states, n_observations))
        for rule in self.rules:
            out[tuple(slice(None) if x is None else x for x in rule[:4])] = float(rule[4])
        return out


class RewardsBuilder:
    """Collects rules line by line (the reader); drops rules that change nothing."""

    def __init__(self) -> None:
        self._rules: list[Rule] = []
        self._index = _Index()

    def set(self, pattern: Pattern, value: Fraction) -> None:
        """Add the rule ``pattern -> value`` (later rules win)."""
        concrete = tuple(x for x in pattern if x is not None)
        if len(concrete) == len(pattern):
            if self._index.lookup(concrete) == value:
                return  # already that value: a no-op (most explicit zeros)
        elif not value and not self._rules:
            return  # a leading zero over a range: rewards start at 0
        self._index.add(len(self._rules), pattern, value)
        self._rules.append((*pattern, value))

    def build(self) -> Rewards:
        return Rewards(tuple(self._rules))
