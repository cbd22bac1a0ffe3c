"""Generated models for the benchmarks: sparse random POMDPs with small denominators.

``generated(n_states, rng)`` builds a model whose states come in pairs that
share their dynamics (each state's mass split over its pair), so its PSR
dimension is at most n/2 and the certification of the closure has real work to
do (a kernel of dimension >= n/2), unlike a full-rank random model.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from psrverify.pomdp import POMDP


def _row(rng: np.random.Generator, size: int, support: int, denominator: int) -> list[Fraction]:
    cells = rng.choice(size, size=min(support, size), replace=False)
    cuts = np.sort(rng.choice(np.arange(1, denominator), size=len(cells) - 1, replace=False)) if len(cells) > 1 else []
    weights = np.diff(np.concatenate([[0], cuts, [denominator]]))
    row = [Fraction(0)] * size
    for cell, weight in zip(cells, weights):
        row[int(cell)] += Fraction(int(weight), denominator)
    return row


def generated(n_states: int, rng: np.random.Generator, *, actions: int = 2, observations: int = 3) -> POMDP:
    """A paired sparse POMDP with ``n_states`` (even) states; denominators 20 and 40."""
    if n_states % 2:
        raise ValueError("n_states must be even")
    half = n_states // 2
    transition, observation = [], []
    for _ in range(actions):
        base = [_row(rng, half, 3, 20) for _ in range(half)]
        # state 2i and 2i+1 both move like base state i; mass to base j is split over 2j, 2j+1
        rows = []
        for i in range(n_states):
            r = base[i // 2]
            rows.append(tuple(x / 2 for x in r for _ in range(2)))
        transition.append(tuple(rows))
        obs_base = [_row(rng, observations, 2, 20) for _ in range(half)]
        observation.append(tuple(tuple(obs_base[i // 2]) for i in range(n_states)))
    start = tuple([Fraction(1, n_states)] * n_states)
    return POMDP(
        name=f"generated-{n_states}",
        states=tuple(f"s{i}" for i in range(n_states)),
        actions=tuple(f"a{i}" for i in range(actions)),
        observations=tuple(f"o{i}" for i in range(observations)),
        transition=tuple(transition),
        observation=tuple(observation),
        start=start,
    )
