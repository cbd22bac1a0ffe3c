"""Tile coding and CMAC training speed, as ratios measured in one run.

1. The vectorised :class:`~psrverify.planning.tiles.TileCoder` against a
   straightforward per-tile Python loop (the ``tiles3`` algorithm, with the
   paper's diagonal offsets and an insertion-ordered dict as its index table),
   on 10,000 queries of 8-dimensional states with 4 actions: once on fresh
   states (every tile is new: inserts) and once again on the same states (every
   tile is found).  Both must give identical slots.  Goal: >= 20x.
2. :func:`~psrverify.planning.qlearning.train_q` at the paper's settings
   (100 trajectories x 50 steps = 5,000 updates, 8 tilings) on the SET-2 target
   maze (8 cells, sensors N, W, PSR dimension 8).  Goal: well under a second.

Run: ``python benchmarks/bench_tiles.py [--repeat N]``; the median of N runs is printed.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from psrverify.planning.qlearning import QLearningParams, train_q  # noqa: E402
from psrverify.planning.tiles import TileCoder  # noqa: E402
from psrverify.pocman import Maze, PocmanParams, build_pomdp  # noqa: E402
from psrverify.psr.model import build_psr  # noqa: E402

QUERIES, DIMS, ACTIONS = 10_000, 8, 4
SET2_TARGET = "S..#\n.###\n...P"


class ReferenceTiles:
    """tiles3-style per-tile loop: one Python tuple and one dict lookup per tile."""

    def __init__(self, coder: TileCoder) -> None:
        self.tilings, self.levels, self.offset = coder.tilings, coder.levels, coder.offset
        self.table: dict[tuple[int, ...], int] = {}

    def tiles(self, state: list[float], action: int) -> list[int]:
        out = []
        for k in range(self.tilings):
            shift = k * self.offset
            coords = [k, action]
            for x in state:
                coords.append(math.floor((min(max(x, 0.0), 1.0) + shift) * self.levels))
            out.append(self.table.setdefault(tuple(coords), len(self.table)))
        return out

    def indices(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.array(
            [self.tiles(s, a) for s, a in zip(states.tolist(), actions.tolist())], dtype=np.int64
        )


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def bench_coder(repeat: int) -> None:
    rng = np.random.default_rng(0)
    states, actions = rng.random((QUERIES, DIMS)), rng.integers(ACTIONS, size=QUERIES)
    rows = {"cold (all tiles new)": ([], []), "warm (all tiles stored)": ([], [])}
    for _ in range(repeat):
        fast = TileCoder(DIMS, ACTIONS)
        slow = ReferenceTiles(fast)
        for label in rows:
            t_fast, got = timed(lambda: fast.indices(states, actions))
            t_slow, want = timed(lambda: slow.indices(states, actions))
            if not np.array_equal(got, want):
                raise SystemExit(f"{label}: vectorised and reference slots differ")
            rows[label][0].append(t_fast)
            rows[label][1].append(t_slow)
    print(f"tile coder: {QUERIES} queries, {DIMS}-dim states, {ACTIONS} actions, 8 tilings "
          f"(median of {repeat}; slots identical)")
    for label, (fast_t, slow_t) in rows.items():
        f, s = statistics.median(fast_t), statistics.median(slow_t)
        print(f"  {label:24s} vectorised {f * 1e3:8.2f} ms   per-tile loop {s * 1e3:8.2f} ms   ratio {s / f:6.1f}x")


def bench_training(repeat: int) -> None:
    model = build_pomdp(Maze.parse(SET2_TARGET), PocmanParams(sensors=("N", "W")), name="set2-target")
    psr = build_psr(model).to_float
    k = model.n_observations // 2
    rewards = np.array([-1.0] * k + [10.0] * k)
    terminal = np.array([False] * k + [True] * k)
    params = QLearningParams()
    times = []
    for seed in range(repeat):
        elapsed, q = timed(lambda: train_q(psr, model, rewards, terminal, params, np.random.default_rng(seed)))
        times.append(elapsed)
    stats = q.training
    print(f"train_q: SET-2 target (rank {psr.rank}), {stats.updates} updates at paper settings, "
          f"{stats.tiles} tiles: median {statistics.median(times) * 1e3:.1f} ms "
          f"(min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}) over {repeat} seeds")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    bench_coder(args.repeat)
    bench_training(args.repeat)


if __name__ == "__main__":
    main()
