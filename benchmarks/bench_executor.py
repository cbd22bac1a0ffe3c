"""Benchmark: sweep throughput (jobs per second) of the executor layer, in one run.

Run from the project root::

    python benchmarks/bench_executor.py [SPEC] [--trials N] [--seed S]

Runs the same sweep jobs (:func:`psrverify.experiments.sweeps.sweep_jobs`, the jobs of
``reproduce``) in-process, on 2 local worker processes and on a 2-worker Dask
``LocalCluster`` (separate processes, one thread each), checks that all three give
identical results, and prints jobs/s (median of ``--repeat`` interleaved runs) and Dask's
overhead against the local pool (goal: Dask at most 1.3x the local pool's time).  Every executor starts cold (the
local pool forks its workers, the Dask run starts its cluster before the clock starts
and imports psrverify on its workers before the clock starts, but scatters the setup
inside it).

``OPENBLAS_NUM_THREADS=1`` is set before numpy loads.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from psrverify.executor import DaskExecutor, InProcessExecutor, LocalExecutor, run_jobs  # noqa: E402
from psrverify.experiments import prepare  # noqa: E402
from psrverify.experiments.sweeps import run_sweep_job, sweep_jobs  # noqa: E402
from psrverify.spec import load_spec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _numbers(outputs: list[dict[str, object]]) -> list[object]:
    """The results without timings."""
    return [
        {k: (v.returns if hasattr(v, "returns") else None) for k, v in out.items() if k != "decision_ms"}
        for out in outputs
    ]


def _warm_up() -> None:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import psrverify.experiments.sweeps  # noqa: F401


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("spec", nargs="?", default=str(ROOT / "specs" / "examples" / "tiny-maze.yaml"))
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=20, help="validating-test episodes per job (heavier jobs)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per executor, interleaved; the median is shown")
    args = parser.parse_args()

    import dataclasses

    import distributed

    spec = load_spec(args.spec)
    spec = dataclasses.replace(
        spec, experiment=dataclasses.replace(spec.experiment, trials=args.trials, episodes=args.episodes)
    )
    setup = prepare(spec)
    jobs = sweep_jobs(setup, args.seed)
    print(f"{spec.name}: {len(jobs)} sweep jobs ({args.trials} trials)")

    runs: dict[str, list[float]] = {"in-process": [], "local x2": [], "dask x2": []}
    results: dict[str, list[object]] = {}
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster, set_as_default=False) as client:
        # Workers of a running cluster have imported psrverify already (forked local workers
        # inherit it): import it before the clock starts; the setup is scattered inside it.
        client.run(_warm_up)
        executors = {"in-process": InProcessExecutor(), "local x2": LocalExecutor(2), "dask x2": DaskExecutor(client=client)}
        for _ in range(args.repeat):  # interleaved, so a busy spell of the machine hits all three
            for name, executor in executors.items():
                t0 = time.perf_counter()
                results[name] = _numbers(run_jobs(run_sweep_job, setup, jobs, executor=executor))
                runs[name].append(time.perf_counter() - t0)
    timings = {name: statistics.median(values) for name, values in runs.items()}

    same = results["in-process"] == results["local x2"] == results["dask x2"]
    print(f"identical results across executors: {same}")
    for name, seconds in timings.items():
        print(f"  {name:<11} {seconds:7.2f} s  {len(jobs) / seconds:7.2f} jobs/s  (runs: {', '.join(f'{s:.2f}' for s in runs[name])})")
    ratio = timings["dask x2"] / timings["local x2"]
    print(f"Dask / local pool time: {ratio:.2f}x (goal <= 1.3x); local x2 speed-up {timings['in-process'] / timings['local x2']:.2f}x")
    if not same:
        raise SystemExit("executors disagree")


if __name__ == "__main__":
    main()
