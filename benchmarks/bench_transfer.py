"""Benchmark: decision latency of validating-test transfer, and batched vs one-at-a-time fitness.

Run from the project root::

    python benchmarks/bench_transfer.py [SPEC] [--decisions N] [--seed S]

At the paper's settings (SET-2: 2 sources, population 50, 30 generations) it
measures, in one run:

* the latency of one Algorithm 3 decision (both sources' genetic searches plus
  the greedy action), over ``N`` target prediction vectors met along random
  trajectories of the target: median and 90th percentile (goal: median < 20 ms);
  and the amortised cost of the searches when 50 decisions are taken at once, as
  :func:`run_validating_episodes` does for episodes run in lockstep;
* the fitness of what one generation evaluates (for each source 2P children and
  ``round(reinit * P)`` fresh histories: 2 x 105 histories) in one batched call
  (:meth:`OffsetGroup.evaluate`, as the search does) against one history at a time
  (:func:`history_fitness`), and the ratio (goal: >= 20x), after checking that both
  agree; and the same for one source's share through :func:`population_fitness`.

``OPENBLAS_NUM_THREADS=1`` is set before numpy loads (multithreaded BLAS on a
busy 2-core machine distorts small matrix products).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from psrverify.experiments import prepare, train_all  # noqa: E402
from psrverify.pomdp import simulate  # noqa: E402
from psrverify.spec import load_spec  # noqa: E402
from psrverify.transfer.fitness import history_fitness  # noqa: E402
from psrverify.transfer.genetic import search_offsets  # noqa: E402
from psrverify.transfer.offsets import population_fitness  # noqa: E402
from psrverify.transfer.operators import random_histories  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _median_ms(samples: list[float]) -> float:
    return float(np.median(samples)) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("spec", nargs="?", default=str(ROOT / "specs" / "set2.yaml"))
    parser.add_argument("--decisions", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    spec = load_spec(args.spec)
    setup = prepare(spec)
    rng = np.random.default_rng(args.seed)
    q = train_all(setup, rng)
    params = setup.genetic
    controller = setup.validating_controller(q, params)
    target = setup.target

    # Target prediction vectors along random trajectories (restarting every 20 steps).
    predictions = []
    while len(predictions) < args.decisions:
        trajectory = simulate(target.pomdp, 20, rng)
        p = target.psr.initial
        predictions.append(p)
        for a, o in trajectory.steps:
            p = target.psr.update(p, a, o)
            predictions.append(p)
    predictions = predictions[: args.decisions]
    controller.decide(predictions[0], rng)  # warm up caches and tile tables
    latencies = []
    for p in predictions:
        t0 = time.perf_counter()
        controller.decide(p, rng)
        latencies.append(time.perf_counter() - t0)
    # The same decisions 50 at a time, as the lockstep episode runner takes them.
    lockstep = []
    chis = np.array(predictions) @ controller.validating
    for start in range(0, len(chis) - 49, 50):
        t0 = time.perf_counter()
        search_offsets(controller.group, chis[start : start + 50], params, rng)
        lockstep.append((time.perf_counter() - t0) / 50)

    # Batched against one-at-a-time fitness on what one generation evaluates: for every
    # source, 2P children and round(reinit * P) fresh histories, all in one call.
    group = controller.group
    chi = predictions[len(predictions) // 2] @ controller.validating
    per = 2 * params.population + int(round(params.reinit * params.population))
    rows, lengths, owners = [], [], []
    for g, source in enumerate(controller.sources):
        problem = source.problem
        steps, lens = random_histories(problem, per, rng)
        # Tweak some steps so that impossible histories are in the mix too.
        flip = (rng.random(steps.shape) < 0.05) & (steps < problem.pad)
        steps = np.where(flip, rng.integers(problem.n_pairs, size=steps.shape), steps)
        width = group.length
        padded = np.full((per, width), group.pad, dtype=np.int64)
        padded[:, : steps.shape[1]] = steps
        rows.append(padded)
        lengths.append(lens)
        owners.append(np.full(per, g, dtype=np.int64))
    steps, lengths, owners = np.concatenate(rows), np.concatenate(lengths), np.concatenate(owners)
    histories = [
        (controller.sources[g].problem, controller.sources[g].problem.decode(row, n))
        for row, n, g in zip(steps, lengths, owners)
    ]
    batched, one = [], []
    for _ in range(30):
        t0 = time.perf_counter()
        fit_b, _, _ = group.evaluate(owners, steps, chi, params.fitness, params.min_probability)
        batched.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fit_1 = np.array(
            [
                history_fitness(p.psr, p.validating, chi, h, params.fitness, params.min_probability)[0]
                for p, h in histories
            ]
        )
        one.append(time.perf_counter() - t0)
    # The single-source entry point on one source's share, for comparison.
    share = owners == 0
    single = []
    for _ in range(30):
        t0 = time.perf_counter()
        population_fitness(controller.sources[0].problem, chi, steps[share], params.fitness, params.min_probability)
        single.append(time.perf_counter() - t0)
    same_support = np.array_equal(np.isfinite(fit_b), np.isfinite(fit_1))
    finite = np.isfinite(fit_b)
    agree = same_support and np.allclose(fit_b[finite], fit_1[finite], rtol=1e-10, atol=0.0)

    median = _median_ms(latencies)
    p90 = float(np.percentile(latencies, 90)) * 1e3
    speedup = float(np.median(one) / np.median(batched))
    print(f"spec: {spec.name} ({len(setup.sources)} sources, ranks "
          f"{', '.join(str(s.psr.rank) for s in setup.sources)}; target rank {target.psr.rank})")
    print(f"genetic: population {params.population}, generations {params.generations}, "
          f"fitness {params.fitness}, offsets up to {[s.problem.max_length for s in controller.sources]} steps")
    print(f"decision latency over {len(latencies)} decisions: median {median:.2f} ms, "
          f"90th percentile {p90:.2f} ms (goal: median < 20 ms) -> {'met' if median < 20 else 'NOT met'}")
    print(f"  the searches of 50 decisions at once (lockstep episodes): {_median_ms(lockstep):.2f} ms "
          f"per decision")
    single_speedup = float(np.median(one) * share.mean() / np.median(single))
    print(f"fitness of one generation's batch ({steps.shape[0]} histories, {per} per source): "
          f"batched {_median_ms(batched):.3f} ms, one at a time {_median_ms(one):.3f} ms, "
          f"speed-up {speedup:.1f}x (goal: >= 20x) -> {'met' if speedup >= 20 else 'NOT met'}; "
          f"results agree: {agree} ({int((~finite).sum())} impossible histories)")
    print(f"  one source's {int(share.sum())} histories alone (population_fitness): "
          f"{_median_ms(single):.3f} ms, speed-up {single_speedup:.1f}x")


if __name__ == "__main__":
    main()
