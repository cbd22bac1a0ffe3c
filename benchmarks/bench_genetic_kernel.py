"""One Algorithm-3 decision's genetic search (SET-2's two sources, the paper's GA 50/30, 50
episodes in lockstep), compiled (numba, :mod:`psrverify.transfer.kernels`) against numpy
(``PSRVERIFY_NO_NUMBA=1``): CPU ms per search (the best of several rounds) and whether both
find the same offsets.  Also the first call's cost in a fresh process: with numba's cache
in a new empty directory (compiling) and with the cache just written (loading).

Run: ``python benchmarks/bench_genetic_kernel.py [--lockstep B] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout's package, not an installed one

FIRST_CALL = r"""
import time
t0 = time.process_time()
import numpy as np
from psrverify.transfer import kernels
from psrverify.transfer.genetic import search_offsets
from psrverify.transfer.offsets import OffsetGroup, OffsetProblem
from psrverify.notation import parse_paper
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.params import GeneticParams
from psrverify.transfer.projection import validating_matrix
pomdp = build_pomdp(Maze.parse("S.\n.P"), PocmanParams(sensors=("N", "W")), name="m")
psr = build_psr(pomdp)
params = GeneticParams(population=4, generations=1)
problem = OffsetProblem.create(psr.to_float(), validating_matrix(pomdp, psr, (parse_paper("(S2-1)"),)), params)
t1 = time.process_time()
search_offsets(problem.group, np.ones(1), params, np.random.default_rng(0))
print(time.process_time() - t1)
"""


def _group():  # type: ignore[no-untyped-def]
    from psrverify.experiments.setup import prepare
    from psrverify.spec import load_spec
    from psrverify.transfer.offsets import OffsetGroup, OffsetProblem

    setup = prepare(load_spec(str(ROOT / "specs/set2.yaml")))
    problems = tuple(OffsetProblem.create(s.psr, m, setup.genetic) for s, m in zip(setup.sources, setup.source_validating))
    return OffsetGroup.create(problems), setup.genetic, setup.target.psr.initial @ setup.target_validating


def _time(group, chis, params, rounds: int, flag: str):  # type: ignore[no-untyped-def]
    from psrverify.transfer.genetic import search_offsets

    os.environ["PSRVERIFY_NO_NUMBA"] = flag
    search_offsets(group, chis, params, np.random.default_rng(0))  # warm (and compile)
    best = float("inf")
    for r in range(rounds):
        t = time.process_time()
        for i in range(5):
            out = search_offsets(group, chis, params, np.random.default_rng(i))
        best = min(best, (time.process_time() - t) / 5)
    return best, out


def _first_call(cache: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=cache, PSRVERIFY_NO_NUMBA="0")
    done = subprocess.run([sys.executable, "-P", "-c", FIRST_CALL], env=env, check=True, capture_output=True, text=True)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", type=int, default=50, help="target configurations at once (default 50)")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of 5 searches; the best is kept")
    args = parser.parse_args()
    import psrverify

    print(f"package: {psrverify.__file__}")
    group, params, chi0 = _group()
    chis = chi0[None, :] + 0.05 * np.random.default_rng(1).standard_normal((args.lockstep, chi0.shape[0]))
    fast, a = _time(group, chis, params, args.rounds, "0")
    slow, b = _time(group, chis, params, args.rounds, "1")
    same = all(x.history == y.history and x.fitness == y.fitness for p, q in zip(a, b) for x, y in zip(p, q))
    print(f"one search, {args.lockstep} episodes x {group.size} sources, GA {params.population}/{params.generations}:")
    print(f"  numpy {slow * 1e3:.1f} CPU ms, compiled {fast * 1e3:.1f} CPU ms: {slow / fast:.2f}x; same offsets: {same}")
    with tempfile.TemporaryDirectory() as cache:
        compile_s = _first_call(cache)
        cached_s = _first_call(cache)
    print(f"  first call in a fresh process: {compile_s:.1f} CPU s compiling, {cached_s:.2f} CPU s from the cache")


if __name__ == "__main__":
    main()
