"""Exact complete discovery against float discovery of the same model, as ratios in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_discovery.py [--repeats 3]

Models: hallway.POMDP (60 states, 5 actions, 21 observations, dimension 57)
and a generated 250-state model (paired states, dimension <= 125).
Reports median seconds of `discover` (exact, certified) and `discover_float`
(float64, tolerance stated in psrverify.psr.closure), their ratio, and the
ranks each found.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from models import generated  # noqa: E402

from psrverify import cassandra  # noqa: E402
from psrverify.psr.closure import _discover_exact, discover, discover_float  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def median_seconds(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        _discover_exact.cache_clear()
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    models = [
        cassandra.load(ROOT / "data" / "pomdp-files" / "hallway.POMDP"),
        generated(250, np.random.default_rng(1)),
    ]
    print(f"{'model':<16}{'|S|':>5}{'exact s':>10}{'float s':>10}{'exact/float':>13}{'rank':>6}{'float rank':>12}")
    for model in models:
        exact_s, exact = median_seconds(lambda: discover(model), args.repeats)
        float_s, floating = median_seconds(lambda: discover_float(model), args.repeats)
        print(
            f"{model.name:<16}{model.n_states:>5}{exact_s:>10.3f}{float_s:>10.3f}"
            f"{exact_s / float_s:>13.2f}{exact.rank:>6}{floating.rank:>12}"
        )


if __name__ == "__main__":
    main()
