"""The exact checks of ``check`` end to end, against the float-only path and against the
release's slower exact paths, as ratios in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_checks.py [--repeats 3] [--large] [--cli]

Models:
- hallway.POMDP (60 states, 5 actions, 21 observations, dimension 57);
- an open 10x10 Pocman maze with sensors N, W (100 states, dimension 100);
- a generated 90-state, 30-action, 3-observation model (``models.generated``, as
  ``bench_discovery``: the size of pomdp.org's aloha.30);
- a valid 2-state model with probabilities within 1e-999 of 0 and 1;
- with ``--large``: a 17x17 Pocman maze with 5 pillars (284 cells), sensors N, E, S, W.

For each: median seconds of every phase of ``verify_task`` (what ``check
--no-planning`` does per task, fresh model objects so no cache helps), and of the
float-only path on the same model: float discovery, a float PSR solved from the float
core tests and histories, and the float predictions of the same exhaustive table.
Ratios: exact checks (proof + table + float check) / float path, the whole task / float
path, ADL / complete discovery; the belief-basis proof / the forward-space search it
replaced as the verdict (same PSR); the new ``build_psr`` / the release's per-letter solve;
``discover_float`` / the release's (``closure.py`` of commit :data:`RELEASE`, read with
``git show``; same result asserted).
``--cli`` also times ``python -m psrverify check hallway.POMDP --no-planning`` as a
subprocess (wall clock, import and parsing included).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from fractions import Fraction
from math import lcm
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_discovery import previous_closure  # noqa: E402
from models import generated  # noqa: E402

from psrverify import cassandra, linalg  # noqa: E402
from psrverify.checks import check_psr_equals_pomdp, choose_lengths  # noqa: E402
from psrverify.pipeline import PHASES, verify_task  # noqa: E402
from psrverify.pocman import Maze, PocmanParams, build_pomdp  # noqa: E402
from psrverify.pomdp import POMDP, from_arrays  # noqa: E402
from psrverify.psr.build import build_psr  # noqa: E402
from psrverify.psr.discovery.closure import discover_float, exact_basis  # noqa: E402
from psrverify.psr.equivalence import equivalent  # noqa: E402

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


def generated_90() -> POMDP:
    return generated(90, np.random.default_rng(30), actions=30, observations=3)


def maze_284() -> POMDP:
    grid = [["."] * 17 for _ in range(17)]
    for i, j in [(4, 4), (4, 12), (8, 8), (12, 4), (12, 12)]:
        grid[i][j] = "#"
    grid[0][0], grid[16][16] = "S", "P"
    rows = tuple("".join(row) for row in grid)
    return build_pomdp(Maze(rows), PocmanParams(sensors=("N", "E", "S", "W")), name="maze-284")


def old_build(model: POMDP) -> None:
    """The release's build_psr: per letter, the core histories' adjugate times B_H S_ao [U' | L 1],
    reduced to Fractions by flint (discovery already cached)."""
    basis = exact_basis(model)
    r, n = basis.discovery.rank, model.n_states
    common = lcm(*basis.outcome_denominators)
    scaled = linalg.ExactMatrix(basis.outcome_rows).scaled_rows([common // d for d in basis.outcome_denominators])
    outcomes = scaled.transpose()
    extended = linalg.ExactMatrix.hstack([outcomes, linalg.ExactMatrix.from_rows([[common]] * n).rep]).rep
    adjugate, determinant = linalg.ExactMatrix(basis.belief_rows * outcomes).inv_den()
    for a, o in model.pairs:
        sparse_step, step_den = linalg.SparseInteger.from_fractions(n, n, model.step_entries(a, o))
        step = sparse_step.dense()
        linalg.ExactMatrix(adjugate * (basis.belief_rows * (step * extended))).to_fractions(determinant * step_den)
    model.fingerprint()  # as build_psr records it


#: The release whose ``discover_float`` is timed against today's.
RELEASE = "c63f888"


@functools.cache
def release_closure():
    """The release's ``closure.py`` (read from git, as ``bench_discovery.py --previous``
    reads its previous closure); loaded before anything is timed."""
    return previous_closure(RELEASE)


def release_discover_float(model: POMDP):
    return release_closure().discover_float(model)


def seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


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
    parser.add_argument("--large", action="store_true", help="also the 284-cell maze (minutes)")
    parser.add_argument("--cli", action="store_true", help="also time `check hallway.POMDP --no-planning`")
    args = parser.parse_args()
    release_closure()  # read and compiled before anything is timed
    print(f"median of {args.repeats} runs; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    makers: list[Callable[[], POMDP]] = [hallway, open_maze, generated_90, extreme]
    if args.large:
        makers.append(maze_284)
    for make in makers:
        repeats = 1 if make is maze_284 else args.repeats
        phases: dict[str, list[float]] = {p: [] for p in PHASES}
        totals, fast, search, new_build, release_build = [], [], [], [], []
        for _ in range(repeats):
            fresh = make()  # a new model object: no cached discovery, automaton or product
            t0 = time.perf_counter()
            result = verify_task(fresh, role=None, rng=np.random.default_rng(0))
            totals.append(time.perf_counter() - t0)
            for p in PHASES:
                phases[p].append(result.seconds[p])
            # The same PSR, proven both ways (the search's own automata are built inside its time).
            fast.append(seconds(lambda: check_psr_equals_pomdp(fresh, result.psr)))
            if make is not maze_284:
                search.append(seconds(lambda: equivalent(fresh, result.psr)))
            # Each build on its own model object (discovery cached, nothing else): no
            # fingerprint, step matrix or product is shared between the two.
            mine, theirs = make(), make()
            exact_basis(mine)
            exact_basis(theirs)
            new_build.append(seconds(lambda: build_psr(mine)))
            release_build.append(seconds(lambda: old_build(theirs)))
        model, psr = fresh, result.psr
        h, t = choose_lengths(model, psr)
        float_s = statistics.median(float_path(model, h, t) for _ in range(repeats))
        med = {p: statistics.median(v) for p, v in phases.items()}
        total = statistics.median(totals)
        print(f"\n{model.name}: {model.n_states} states, {len(model.pairs)} letters, rank {psr.rank}, "
              f"table {h}/{t}; verdicts {[c.passed for c in result.checks]}")
        for p in PHASES:
            print(f"  {p:20s} {med[p]:8.3f} s")
        print(f"  {'verify_task total':20s} {total:8.3f} s")
        checks = med["proof"] + med["table"] + med["float_check"]
        print(f"  float-only path {float_s:.3f} s; exact checks / float path = {checks / float_s:.1f}x; "
              f"whole task / float path = {total / float_s:.1f}x; ADL / complete discovery = "
              f"{med['adl'] / med['complete_discovery']:.2f}x")
        line = f"  proof: belief basis {statistics.median(fast):.3f} s"
        if search:
            line += f", forward-space search {statistics.median(search):.3f} s ({statistics.median(search) / statistics.median(fast):.1f}x)"
        print(line)
        print(f"  build_psr (discovery cached): new {statistics.median(new_build):.3f} s, release "
              f"{statistics.median(release_build):.3f} s ({statistics.median(release_build) / statistics.median(new_build):.2f}x)")
        new_f, old_f = [], []
        for _ in range(repeats):
            new_f.append(seconds(lambda: discover_float(model)))
            old_f.append(seconds(lambda: release_discover_float(model)))
        same = dataclasses.astuple(discover_float(model)) == dataclasses.astuple(release_discover_float(model))
        print(f"  discover_float: new {statistics.median(new_f):.3f} s, release {statistics.median(old_f):.3f} s "
              f"({statistics.median(old_f) / statistics.median(new_f):.2f}x; same result: {same})")
    if args.cli:
        path = ROOT / "data" / "pomdp-files" / "hallway.POMDP"
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "psrverify", "check", str(path), "--no-planning", "--json", os.devnull],
                           check=False, capture_output=True, cwd=ROOT)
            walls.append(time.perf_counter() - t0)
        print(f"\ncheck hallway.POMDP --no-planning (subprocess, wall): median {statistics.median(walls):.2f} s")


if __name__ == "__main__":
    main()
