"""Tile coding and CMAC training speed, as ratios measured in one run.

1. The vectorised :class:`~psrverify.planning.tiles.TileCoder` against a
   straightforward per-tile Python loop: Sutton's ``tiles3`` algorithm (its
   ``tiles()`` and ``IHT`` index table, with the paper's diagonal offsets),
   and a leaner variant of the same loop with the table inlined as
   ``dict.setdefault``; on 10,000 queries of 8-dimensional states with 4
   actions, once on a fresh table (every tile is new: inserts) and once again
   on the same states (every tile is found).  All must give identical slots.
   Goal: >= 20x.
2. :func:`~psrverify.planning.qlearning.train_q` at the paper's settings
   (100 trajectories x 50 steps = 5,000 updates, 8 tilings) on the SET-2 target
   maze (8 cells, sensors N, W, PSR dimension 8).  Goal: well under a second.

Run: ``python benchmarks/bench_tiles.py [--repeat N]``.  Best and median of N
interleaved runs are printed (on a shared 2-core machine the best is the
figure least disturbed by other load).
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
from psrverify.psr.build import build_psr  # noqa: E402

QUERIES, DIMS, ACTIONS = 10_000, 8, 4
SET2_TARGET = "S..#\n.###\n...P"


class IHT:
    """tiles3's index hash table: a dict from coordinate tuples to indices, in insertion order."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.overfull_count = 0
        self.dictionary: dict[tuple[int, ...], int] = {}

    def count(self) -> int:
        return len(self.dictionary)

    def getindex(self, obj: tuple[int, ...]) -> int:
        d = self.dictionary
        if obj in d:
            return d[obj]
        count = self.count()
        if count >= self.size:
            # tiles3 falls back to hash(obj) here; a fixed stand-in keeps runs comparable
            self.overfull_count += 1
            return sum(obj) % self.size
        d[obj] = count
        return count


class Tiles3Reference:
    """tiles3's ``tiles()``, one tile at a time, with the paper's diagonal offsets
    (displacement ``k`` in every component rather than tiles3's ``1, 3, 5, ...``)."""

    def __init__(self, coder: TileCoder) -> None:
        self.tilings, self.levels = coder.tilings, coder.levels
        self.per_step = round(coder.step / coder.offset)
        self.iht = IHT(coder.memory)

    def tiles(self, floats: list[float], ints: list[int]) -> list[int]:
        scale = self.levels * self.per_step
        qfloats = [math.floor(min(max(f, 0.0), 1.0) * scale) for f in floats]
        tiles = []
        for tiling in range(self.tilings):
            coords = [tiling]
            for q in qfloats:
                coords.append((q + tiling) // self.per_step)
            coords.extend(ints)
            tiles.append(self.iht.getindex(tuple(coords)))
        return tiles

    def indices(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.array(
            [self.tiles(s, [a]) for s, a in zip(states.tolist(), actions.tolist())], dtype=np.int64
        )


class LeanReference(Tiles3Reference):
    """The same loop with the table inlined as ``dict.setdefault`` (a faster baseline)."""

    def tiles(self, floats: list[float], ints: list[int]) -> list[int]:
        scale = self.levels * self.per_step
        qfloats = [math.floor(min(max(f, 0.0), 1.0) * scale) for f in floats]
        table = self.iht.dictionary
        per_step = self.per_step
        return [
            table.setdefault((k, *[(q + k) // per_step for q in qfloats], *ints), len(table))
            for k in range(self.tilings)
        ]


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def bench_coder(repeat: int) -> None:
    rng = np.random.default_rng(0)
    states, actions = rng.random((QUERIES, DIMS)), rng.integers(ACTIONS, size=QUERIES)
    labels = ("fresh table (every tile new)", "warm table (every tile stored)")
    baselines = {"tiles3 loop": Tiles3Reference, "lean loop": LeanReference}
    times = {(label, name): [] for label in labels for name in ("vectorised", *baselines)}
    for _ in range(repeat):
        coders = {"vectorised": TileCoder(DIMS, ACTIONS)}
        coders.update({name: cls(coders["vectorised"]) for name, cls in baselines.items()})
        results = {}
        for name, coder in coders.items():  # interleaved, so all see the same machine load
            for label in labels:  # fresh then warm, back to back for each implementation
                elapsed, results[label, name] = timed(lambda: coder.indices(states, actions))
                times[label, name].append(elapsed)
        for label in labels:
            for name in baselines:
                if not np.array_equal(results[label, "vectorised"], results[label, name]):
                    raise SystemExit(f"{label}: vectorised and {name} slots differ")
    print(
        f"tile coder: {QUERIES} queries of {DIMS}-dim states, {ACTIONS} actions, 8 tilings, "
        f"{repeat} interleaved runs; slots identical to both references"
    )
    for label in labels:
        fast = times[label, "vectorised"]
        line = f"  {label:31s} vectorised {min(fast) * 1e3:6.2f} ms (median {statistics.median(fast) * 1e3:6.2f})"
        for name in baselines:
            slow = times[label, name]
            ratios = [s / f for f, s in zip(fast, slow)]
            line += (
                f" | {name} {min(slow) * 1e3:6.1f} ms: ratio {min(slow) / min(fast):5.1f}x"
                f" (median {statistics.median(ratios):4.1f}x)"
            )
        print(line)
    print("  (ms figures are the best of the runs; ratio = best/best, median = median of per-run ratios)")


def bench_training(repeat: int) -> None:
    model = build_pomdp(Maze.parse(SET2_TARGET), PocmanParams(sensors=("N", "W")), name="set2-target")
    psr = build_psr(model).to_float()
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
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    bench_coder(args.repeat)
    bench_training(args.repeat)


if __name__ == "__main__":
    main()
