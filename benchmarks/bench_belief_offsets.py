"""Benchmark: the cost of one belief-space offset decision against the genetic search.

Run from the project root::

    python benchmarks/bench_belief_offsets.py [SPEC] [--decisions N] [--seed S]

At the spec's genetic parameters (SET-2: 2 sources, population 50, 30 generations) it
measures, in one run and over the same ``N`` target projections chi^T met along random
trajectories of the target (restarting every 20 steps), the time of step 2 of Algorithm 3
for all sources:

* the genetic search (:func:`~psrverify.transfer.genetic.search_offsets`), one decision at
  a time and 50 at once (as the lockstep episode runner takes them);
* the belief-space offset for ``product`` (the vertex argument,
  :func:`~psrverify.transfer.belief_offsets.belief_decision`), one at a time and 50 at once
  (:func:`~psrverify.transfer.belief_offsets.product_belief_states`);
* the belief-space offset for ``distance`` (Wolfe's algorithm in rationals), one at a time;

medians and the ratios, and the mean best fitness each reaches (``product``: the belief
optimum bounds every history's, P(h) <= 1).  Per source it prints |S| and the PSR rank
(rank = |S|: the reachable beliefs span R^|S|, so every belief's P(Q|b) is its PSR state).
With ``--returns E`` it also trains the spec's Q-learners (seeded) and runs ``E`` target
episodes of Algorithm 3 with each offset method, beside the target's own Q-learning: the
mean return and its 95% interval (the belief offsets' effect on the spec's own design).
``OPENBLAS_NUM_THREADS=1`` is set before numpy loads.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from psrverify.experiments import prepare, train_all  # noqa: E402
from psrverify.pomdp import simulate  # noqa: E402
from psrverify.spec import load_spec  # noqa: E402
from psrverify.transfer.belief_offsets import belief_decision, product_belief_states  # noqa: E402
from psrverify.transfer.genetic import search_offsets  # noqa: E402
from psrverify.transfer.offsets import OffsetGroup, OffsetProblem  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _projections(setup, decisions: int, rng: np.random.Generator) -> np.ndarray:
    target = setup.target
    predictions = []
    while len(predictions) < decisions:
        p = target.psr.initial
        predictions.append(p)
        for a, o in simulate(target.pomdp, 20, rng).steps:
            p = target.psr.update(p, a, o)
            predictions.append(p)
    return np.array(predictions[:decisions]) @ setup.target_validating


def _timed(call: Callable[[np.ndarray], object], rows: np.ndarray, per: int) -> tuple[float, list[object]]:
    """Median milliseconds per decision of ``call`` on ``per`` rows at a time, and its results."""
    times, out = [], []
    for start in range(0, len(rows) - per + 1, per):
        t0 = time.perf_counter()
        out.append(call(rows[start : start + per] if per > 1 else rows[start]))
        times.append((time.perf_counter() - t0) / per)
    return float(np.median(times)) * 1e3, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="seed of the trajectories and searches")
    parser.add_argument("--decisions", type=int, default=200, help="target projections (a multiple of 50)")
    parser.add_argument("--returns", type=int, default=0, help="episodes per method (0: latency only)")
    parser.add_argument("spec", nargs="?", default=str(ROOT / "specs" / "set2.yaml"))
    args = parser.parse_args()

    setup = prepare(load_spec(args.spec))
    rng = np.random.default_rng(args.seed)
    params = setup.genetic
    group = OffsetGroup.create(tuple(OffsetProblem.create(s.psr, m, params) for s, m in zip(setup.sources, setup.source_validating)))
    beliefs = [setup.belief_problem(s) for s in setup.sources]
    chis = _projections(setup, args.decisions, rng)
    search_offsets(group, chis[0], params, rng)  # warm up caches
    for b in beliefs:
        belief_decision(b, chis[0], "product")

    def product(chi: np.ndarray) -> list[object]:
        return [belief_decision(b, chi, "product") for b in beliefs]

    def distance(chi: np.ndarray) -> list[object]:
        return [belief_decision(b, chi, "distance") for b in beliefs]

    ga_one, ga_results = _timed(lambda chi: search_offsets(group, chi, params, rng), chis, 1)
    ga_lock, _ = _timed(lambda block: search_offsets(group, block, params, rng), chis, 50)
    pr_one, pr_results = _timed(product, chis, 1)
    pr_lock, _ = _timed(lambda block: [product_belief_states(b, block) for b in beliefs], chis, 50)
    di_one, _ = _timed(distance, chis, 1)
    ga_fit = np.mean([max(o.fitness for o in r) for r in ga_results])  # type: ignore[attr-defined]
    pr_fit = np.mean([max(o.fitness for o in r) for r in pr_results])  # type: ignore[attr-defined]

    print(f"{setup.spec_name}: {len(beliefs)} sources, |V| = {chis.shape[1]}, {args.decisions} decisions, "
          f"population {params.population}, {params.generations} generations, fitness {params.fitness}")
    for s in setup.sources:
        print(f"  source {s.name}: |S| = {s.pomdp.n_states}, PSR rank {s.psr.rank}")
    print(f"genetic search, one decision:          {ga_one:9.3f} ms")
    print(f"genetic search, 50 at once (each):     {ga_lock:9.3f} ms")
    print(f"belief offset product, one decision:   {pr_one:9.4f} ms   ratio {ga_one / pr_one:8.0f}x")
    print(f"belief offset product, 50 at once:     {pr_lock:9.4f} ms   ratio {ga_lock / pr_lock:8.0f}x")
    print(f"belief offset distance (exact), one:   {di_one:9.3f} ms   ratio {ga_one / di_one:8.1f}x")
    print(f"mean best fitness (product): genetic {ga_fit:.6f}, belief optimum {pr_fit:.6f}")
    if args.returns:
        _returns(setup, args.returns, args.seed)


def _returns(setup, episodes: int, seed: int) -> None:
    """Mean target return of each offset method (same trained Q's, same seed per method)."""
    q = train_all(setup, np.random.default_rng(seed))
    runs = {
        "target Q-learning": setup.run(setup.target_controller(q), episodes, np.random.default_rng(seed + 1)),
        "history offsets (genetic)": setup.run_validating(q, episodes, np.random.default_rng(seed + 1)).result,
        "belief offsets (product)": setup.run_validating(q, episodes, np.random.default_rng(seed + 1), offsets="belief").result,
    }
    distance = replace(setup.genetic, fitness="distance")
    runs["belief offsets (distance)"] = setup.run_validating(
        q, episodes, np.random.default_rng(seed + 1), distance, offsets="belief"
    ).result
    for name, result in runs.items():
        low, high = result.ci95
        print(f"  {name:28s} return {result.mean:8.2f}  [{low:.2f}, {high:.2f}]  ({episodes} episodes)")


if __name__ == "__main__":
    main()
