"""The exact checks of ``check`` end to end, against the float-only path, as ratios in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_checks.py [--repeats 3]

Models:
- hallway.POMDP (60 states, 5 actions, 21 observations, dimension 57);
- an open 10x10 Pocman maze with sensors N, W (100 states, dimension 100);
- a valid 2-state model with probabilities within 1e-999 of 0 and 1.

For each: median seconds of every phase of ``verify_task`` (what ``check
--no-planning`` does per task), of the equivalence proof alone (fresh model, so
no cache helps), and of the float-only path on the same model: float discovery,
a float PSR solved from the float core tests and histories, and the float
predictions of the same exhaustive table.  Ratios = exact / float.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from fractions import Fraction
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from psrverify import cassandra  # noqa: E402
from psrverify.checks import choose_lengths  # noqa: E402
from psrverify.pipeline import PHASES, verify_task  # noqa: E402
from psrverify.pocman import Maze, PocmanParams, build_pomdp  # noqa: E402
from psrverify.pomdp import POMDP, from_arrays  # noqa: E402
from psrverify.psr.closure import _discover_exact, discover_float  # noqa: E402
from psrverify.psr.equivalence import equivalent  # noqa: E402
from psrverify.psr.model import build_psr  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def hallway() -> POMDP:
    return cassandra.load(ROOT / "data" / "pomdp-files" / "hallway.POMDP")


def open_maze() -> POMDP:
    rows = ("S" + "." * 9,) + ("." * 10,) * 8 + ("." * 9 + "P",)
    return build_pomdp(Maze(rows), PocmanParams(sensors=("N", "W")), name="open-10x10-NW")


def extreme() -> POMDP:
    eps = Fraction(1, 10**999)
    return from_arrays(
        "extreme-2",
        [[[1 - eps, eps], [eps, 1 - eps]], [[Fraction(1, 2), Fraction(1, 2)], [Fraction(1, 3), Fraction(2, 3)]]],
        [[[eps, 1 - eps], [1 - eps, eps]], [[Fraction(1, 2), Fraction(1, 2)], [1 - eps, eps]]],
        [Fraction(1, 2), Fraction(1, 2)],
    )


def float_path(model: POMDP, history_length: int, test_length: int) -> float:
    """Float discovery + float PSR + float table predictions; returns seconds."""
    start = time.perf_counter()
    found = discover_float(model)
    fm = model.to_float()
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]

    def belief(h):
        b = fm.advance(fm.start, h)
        return b / b.sum()

    def outcome(t):
        u = np.ones(model.n_states)
        for a, o in reversed(t):
            u = fm.steps[a, o] @ u
        return u

    beliefs = np.array([belief(h) for h in found.core_histories])
    outcomes = np.array([outcome(q) for q in found.core_tests]).T
    x = beliefs @ outcomes
    # Least squares: the float core matrix can be singular to working precision (the maze's is).
    M = {pr: np.linalg.lstsq(x, beliefs @ fm.steps[pr] @ outcomes, rcond=None)[0] for pr in pairs}
    m = {pr: np.linalg.lstsq(x, beliefs @ fm.steps[pr] @ np.ones(model.n_states), rcond=None)[0] for pr in pairs}
    p0 = fm.start @ outcomes
    # The same table: every possible history up to history_length, every test up to test_length.
    preds, frontier = [p0], [p0]
    for _ in range(history_length):
        nxt = []
        for p in frontier:
            for pr in pairs:
                den = p @ m[pr]
                if den > 0:
                    nxt.append((p @ M[pr]) / den)
        preds.extend(nxt)
        frontier = nxt
    columns = [m[pr] for pr in pairs]
    layer = list(columns)
    for _ in range(test_length - 1):
        layer = [M[pr] @ c for pr in pairs for c in layer]
        columns.extend(layer)
    _ = np.array(preds) @ np.array(columns).T
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"median of {args.repeats} runs; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    for make in (hallway, open_maze, extreme):
        model = make()
        psr = build_psr(model)
        h, t = choose_lengths(model, psr)
        phases: dict[str, list[float]] = {p: [] for p in PHASES}
        totals = []
        for _ in range(args.repeats):
            _discover_exact.cache_clear()
            fresh = make()
            t0 = time.perf_counter()
            result = verify_task(fresh, role=None, rng=np.random.default_rng(0))
            totals.append(time.perf_counter() - t0)
            for p in PHASES:
                phases[p].append(result.seconds[p])
        proof_times = []
        for _ in range(args.repeats):
            fresh = make()
            fresh_psr = build_psr(fresh)  # fresh objects: no automaton is cached yet
            t0 = time.perf_counter()
            proof = equivalent(fresh, fresh_psr)
            proof_times.append(time.perf_counter() - t0)
        proof_s = statistics.median(proof_times)
        float_s = statistics.median(float_path(model, h, t) for _ in range(args.repeats))
        total = statistics.median(totals)
        print(f"\n{model.name}: {model.n_states} states, {model.n_actions * model.n_observations} letters, "
              f"rank {psr.rank}, table {h}/{t}; verdicts {[c.passed for c in result.checks]}")
        for p in PHASES:
            print(f"  {p:20s} {statistics.median(phases[p]):8.3f} s")
        print(f"  {'verify_task total':20s} {total:8.3f} s")
        print(f"  proof alone (fresh model and PSR, automata included): "
              f"{proof_s:.3f} s (dimension {proof.dimension}, {proof.letters} letters, {proof.rounds} rounds)")
        checks = sum(statistics.median(phases[p]) for p in ("proof", "table", "float_check"))
        print(f"  float-only path {float_s:.3f} s; exact checks / float path = {checks / float_s:.1f}x; "
              f"whole verify_task / float path = {total / float_s:.1f}x")


if __name__ == "__main__":
    main()
