"""Exact rank backends on system-dynamics blocks, as ratios to python-flint in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_linalg.py

A block is D[h, t] = P(t | h) for 200 histories and 200 tests of a generated
model of dimension S (probabilities with denominators 20/40, histories and tests
breadth first, so entries have growing denominators).  Each backend of
psrverify.linalg.ExactMatrix (``from_fractions(block, backend=...).rank()``) computes the
same exact rank; the slow ones only run on the small blocks.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from models import generated  # noqa: E402

from psrverify.linalg import ExactMatrix, float_rank  # noqa: E402


def dynamics_block(dimension: int, size: int = 200) -> list[list]:
    model = generated(2 * dimension, np.random.default_rng(dimension))
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    histories, frontier = [()], [()]
    while len(histories) < size:
        frontier = [h + (p,) for h in frontier for p in pairs if model.history_probability(h + (p,)) > 0]
        histories.extend(frontier)
    tests, layer = [], [()]
    while len(tests) < size:
        layer = [(p,) + t for t in layer for p in pairs]
        tests.extend(layer)
    histories, tests = histories[:size], tests[:size]
    beliefs = [model.belief_after(h) for h in histories]
    outcomes = [model.outcome_vector(t) for t in tests]
    return [[sum(b * u for b, u in zip(belief, out)) for out in outcomes] for belief in beliefs]


def seconds(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), value


def main() -> None:
    print(f"{'S':>4}{'backend':>10}{'seconds':>10}{'x flint':>9}{'rank':>6}")
    for dimension, backends in ((8, ("flint", "sympy", "fraction")), (32, ("flint", "sympy"))):
        block = dynamics_block(dimension)
        base = None
        for backend in backends:
            s, r = seconds(lambda: ExactMatrix.from_fractions(block, backend=backend).rank(), repeats=3 if backend == "flint" else 1)
            base = base or s
            print(f"{dimension:>4}{backend:>10}{s:>10.3f}{s / base:>9.1f}{r:>6}")
        f = np.array([[float(x) for x in row] for row in block])
        s, r = seconds(lambda: float_rank(f))
        print(f"{dimension:>4}{'numpy':>10}{s:>10.4f}{s / base:>9.3f}{r:>6}  (float, proves nothing)")


if __name__ == "__main__":
    main()
