"""The step matrices ``T_ao[s][s'] = P(s', o | s, a)`` of an exact POMDP, built per action from
the sparse T and O rows (and the ``OO:`` overrides) and cached: as exact sparse rows
(:meth:`StepCache.rows`) and as integer numerators over one denominator
(:meth:`StepCache.integer`)."""

from __future__ import annotations

from fractions import Fraction
from math import gcd, lcm

from psrverify import limits
from psrverify.pomdp.base import Matrix, Pairs, Vector
from psrverify.pomdp.sparse import SparseRows

__all__ = ["StepCache", "IntegerSteps"]

_EMPTY: Pairs = ()

#: One step matrix as ``(entries, d)``: the nonzero ``(s, s', N)`` with ``P(s', o | s, a) = N / d``.
IntegerSteps = tuple[tuple[tuple[int, int, int], ...], int]


class StepCache:
    """The step matrices of one model (task ``name``, its sparse T and O and ``OO:`` overrides),
    computed per action on first use, and the overrides by ``(a, s, s')``: dense
    (``overrides``) and as nonzero pairs (``override_pairs``)."""

    __slots__ = ("name", "transition", "observation", "overrides", "override_pairs", "_rows", "_integer")

    def __init__(
        self,
        name: str,
        transition: tuple[SparseRows, ...],
        observation: tuple[SparseRows, ...],
        observation_overrides: tuple[tuple[tuple[int, int, int], Vector], ...],
    ) -> None:
        self.name = name
        self.transition = transition
        self.observation = observation
        self.overrides: dict[tuple[int, int, int], Vector] = dict(observation_overrides)
        self.override_pairs: dict[tuple[int, int, int], Pairs] = {
            key: tuple((o, v) for o, v in enumerate(row) if v) for key, row in observation_overrides
        }
        self._rows: dict[int, tuple[tuple[Pairs, ...], ...]] = {}
        self._integer: dict[int, tuple[IntegerSteps, ...]] = {}

    def rows(self, a: int) -> tuple[tuple[Pairs, ...], ...]:
        """``[o][s]``: the nonzero ``(s', P(s', o | s, a))`` of every step matrix of action ``a``,
        from the sparse T and O rows (cost: the nonzeros of T times those of O)."""
        found = self._rows.get(a)
        if found is None:
            found = self._rows[a] = _action_rows(self.transition[a], self.observation[a], self.override_pairs, a)
        return found

    def integer(self, a: int) -> tuple[IntegerSteps, ...]:
        """``[o]``: :meth:`~psrverify.pomdp.POMDP.integer_step_entries` of action ``a``."""
        found = self._integer.get(a)
        if found is None:
            found = self._integer[a] = _integer_action_steps(self.transition[a], self.observation[a], self.override_pairs, a)
        return found

    def dense(self) -> tuple[tuple[Matrix, ...], ...]:
        """:attr:`~psrverify.pomdp.POMDP.step_matrices`: every step matrix densely (refused
        beyond ``max_entries``)."""
        n_a, (n_s, n_o) = len(self.transition), self.observation[0].shape
        size = n_a * n_o * n_s * n_s
        limits.require("max_entries", size, f"the dense exact step matrices of task {self.name!r} ({size} entries)")
        out = []
        for a in range(n_a):
            per_o = []
            for o in range(n_o):
                per_o.append(SparseRows(self.rows(a)[o], n_s).to_dense())
            out.append(tuple(per_o))
        return tuple(out)


def _action_rows(
    t: SparseRows, observation: SparseRows, overrides: dict[tuple[int, int, int], Pairs], a: int
) -> tuple[tuple[Pairs, ...], ...]:
    n_s, n_o = observation.shape
    per_o: list[dict[int, list[tuple[int, Fraction]]]] = [{} for _ in range(n_o)]
    o_rows = observation.rows
    for s in range(n_s):
        for s2, p in t.rows[s]:
            pairs = overrides.get((a, s, s2)) if overrides else None
            for o, q in pairs if pairs is not None else o_rows[s2]:
                per_o[o].setdefault(s, []).append((s2, p * q))
    return tuple(tuple(tuple(rows[s]) if s in rows else _EMPTY for s in range(n_s)) for rows in per_o)


def _integer_action_steps(
    transition: SparseRows, observation: SparseRows, override_pairs: dict[tuple[int, int, int], Pairs], a: int
) -> tuple[IntegerSteps, ...]:
    t_rows = transition.rows
    o_rows = observation.rows
    overrides = {key: row for key, row in override_pairs.items() if key[0] == a}
    t_den = lcm(*(p.denominator for row in t_rows for _, p in row))
    o_den = lcm(
        *(q.denominator for row in o_rows for _, q in row),
        *(q.denominator for row in overrides.values() for _, q in row),
    )
    t_int = [[(s2, p.numerator * (t_den // p.denominator)) for s2, p in row] for row in t_rows]
    o_cache: dict[int, list[tuple[int, int]]] = {}

    def o_int(pairs: Pairs) -> list[tuple[int, int]]:
        key = id(pairs)
        got = o_cache.get(key)
        if got is None:
            got = o_cache[key] = [(o, q.numerator * (o_den // q.denominator)) for o, q in pairs]
        return got

    per_o: list[list[tuple[int, int, int]]] = [[] for _ in range(observation.n_cols)]
    for s, row in enumerate(t_int):
        for s2, p in row:
            pairs = overrides.get((a, s, s2)) if overrides else None
            for o, q in o_int(pairs if pairs is not None else o_rows[s2]):
                per_o[o].append((s, s2, p * q))
    out = []
    for entries in per_o:
        den = t_den * o_den
        g = gcd(den, *(x for _, _, x in entries))
        out.append((tuple((s, s2, x // g) for s, s2, x in entries) if g > 1 else tuple(entries), den // g))
    return tuple(out)
