"""Expanding ``OO:`` overrides into a standard POMDP on more states, with the same process.

The construction: for every override key ``k = (a, s, s')`` (the observation of the
transition ``s -> s'`` under ``a`` follows its own row ``OO[k]``), add one state
``x_k``, a copy of ``s'`` that also remembers the transition that led to it.

- ``base(x_k) = s'``; ``base(s) = s`` for the original states.
- From any state ``u`` under action ``b``, the next state is drawn from
  ``T(base(u), b)``; mass on ``t`` goes to ``x_(b, base(u), t)`` when that key is
  overridden, else to ``t`` itself.
- ``O'(b, t) = O(b, t)`` for original states; ``O'(a, x_k) = OO[k]``.  ``x_k`` is
  only ever entered under ``a``, so ``O'(b, x_k)`` for ``b != a`` is never used
  (it is set to ``O(b, s')``, any distribution would do).
- ``R'(b, u, v, o) = R(b, base(u), base(v), o)``; the start belief is unchanged.

By induction over a history, the new belief summed over each ``base`` class is
the old belief, and the step ``(b, o)`` multiplies both by the same
``T(s'|s,b)·O(o|b,s,s')``: every ``(action, observation)`` sequence has the same
probability (the tests check this by brute force up to length 3; the exact proof
is :mod:`psrverify.psr.equivalence`).
"""

from __future__ import annotations

from fractions import Fraction

from psrverify.cassandra.lexer import is_token
from psrverify.pomdp import POMDP, Pairs, SparseRows
from psrverify.rewards import Rewards, Rule

__all__ = ["expand_overrides"]

_ZERO = Fraction(0)


def expand_overrides(model: POMDP, rewards: Rewards) -> tuple[POMDP, int]:
    """An equivalent POMDP without ``observation_overrides`` (and how many states were added)."""
    keys = [key for key, _ in model.observation_overrides]
    if not keys:
        return model, 0
    n_s = model.n_states
    copy_of = {key: n_s + i for i, key in enumerate(keys)}
    base = list(range(n_s)) + [s2 for (_, _, s2) in keys]
    n = len(base)

    def t_row(b: int, u: int) -> Pairs:
        row: dict[int, Fraction] = {}
        src = base[u]
        for t, p in model.transition[b].row(src):
            j = copy_of.get((b, src, t), t)
            row[j] = row.get(j, _ZERO) + p
        return tuple(sorted(row.items()))

    transition = tuple(SparseRows([t_row(b, u) for u in range(n)], n) for b in range(model.n_actions))
    overrides = {key: tuple((o, v) for o, v in enumerate(row) if v) for key, row in model.observation_overrides}
    observation = tuple(
        SparseRows(
            [
                overrides[keys[u - n_s]] if u >= n_s and keys[u - n_s][0] == b else model.observation[b].row(base[u])
                for u in range(n)
            ],
            model.n_observations,
        )
        for b in range(model.n_actions)
    )
    expanded = POMDP(
        name=model.name,
        states=model.states + _copy_names(model, keys),
        actions=model.actions,
        observations=model.observations,
        transition=transition,
        observation=observation,
        start=model.start + (_ZERO,) * len(keys),
        rewards=_expand_rules(rewards, base, n_s),
        discount=model.discount,
        values=model.values,
        origin=model.origin,
    )
    return expanded, len(keys)


def _copy_names(model: POMDP, keys: list[tuple[int, int, int]]) -> tuple[str, ...]:
    taken = set(model.states)
    names = []
    for a, s, s2 in keys:
        name = f"{model.states[s2]}-after-{model.states[s]}-{model.actions[a]}"
        if not is_token(name):
            name = f"{model.states[s2]} (after {model.states[s]}, {model.actions[a]})"
        while name in taken:
            name += "-"
        taken.add(name)
        names.append(name)
    return tuple(names)


def _expand_rules(rewards: Rewards, base: list[int], n_s: int) -> Rewards:
    """Each rule naming state ``s`` (as source or next state) also covers the copies of ``s``,
    right after it, so that the order of precedence is kept."""
    copies: dict[int, list[int]] = {}
    for u in range(n_s, len(base)):
        copies.setdefault(base[u], []).append(u)
    out: list[Rule] = []
    for a, s, s2, o, v in rewards.rules:
        sources = [s] if s is None else [s, *copies.get(s, [])]
        nexts = [s2] if s2 is None else [s2, *copies.get(s2, [])]
        out.extend((a, u, w, o, v) for u in sources for w in nexts)
    return Rewards(tuple(out))
