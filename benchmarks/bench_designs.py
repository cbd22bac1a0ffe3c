"""Benchmark: exact facts of one candidate, per-candidate enumeration cost, and the SET-2 design sweep.

Run from the project root::

    python benchmarks/bench_designs.py [--box 4x4] [--sample 50] [--full] [--workers 2]

It measures, in one run (CPU seconds of this process, so a busy machine distorts less):

* the exact facts of one 8-cell candidate (SET-2's target: free cells, sensors,
  optimal actions at the start and at the probe by exact policy iteration, PSR
  dimension), fresh each time, with the PSR dimension by the modular certificate
  (:func:`psrverify.facts.rank_bounds`) and by exact complete discovery
  (:func:`psrverify.psr.discovery.closure.discover`): medians and their ratio
  (goal: well under 0.5 s);
* the enumeration's cost per candidate for each SET-2 task on every ``--sample``-th
  shape of the box (what the full enumeration costs, extrapolated);
* with ``--full``, the whole SET-2 sweep in the box (enumeration, screen, claims) with
  1 and ``--workers`` local processes: wall seconds, designs per second, and that both
  give the same JSON (goal: the 4x4 box screened in under 10 minutes on 2 cores);
* with ``--confirm N``, confirmation throughput: N SET-2 designs of a 3x3 sweep confirmed
  with the real pipeline (genetic search, Q-learning, ``--trials`` trials, default the
  spec's 10) in this process and on ``--workers`` local processes: designs per second
  (wall) and that both give the same claims.

The structured SET-2 facts are read from ``tests/data/set2-facts.yaml`` (until the
spec loader parses structured facts).  ``OPENBLAS_NUM_THREADS=1`` is set first.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from psrverify.experiments.designs import enumerate_designs, screen_shape, task_spaces  # noqa: E402
from psrverify.pocman import connected_shapes  # noqa: E402
from psrverify.facts import MazeFacts, check_fact, compile_fact, parse_fact  # noqa: E402
from psrverify.spec import load_spec  # noqa: E402
from psrverify.report.json import designs_json  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def set2_facts() -> list:
    raw = yaml.safe_load((ROOT / "tests" / "data" / "set2-facts.yaml").read_text())
    facts = [parse_fact(f, f"facts[{i}]") for i, f in enumerate(raw["facts"])]
    for t in raw["tasks"]:
        facts += [parse_fact(f, f"{t['name']}.facts[{i}]", t["name"]) for i, f in enumerate(t.get("facts", []))]
    return facts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--box", default="4x4")
    parser.add_argument("--sample", type=int, default=50)
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--full", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--confirm", type=int, default=0)
    parser.add_argument("--trials", type=int, default=None)
    args = parser.parse_args()
    box = tuple(int(x) for x in args.box.split("x"))
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    facts = set2_facts()

    # 1. Exact facts of one 8-cell candidate.
    target = spec.target
    mine = [compile_fact(f) for f in facts if f.kind != "note" and f.task in (None, "target")]
    probe = target.maze.cell_of(spec.probe_state)
    timings: dict[str, list[float]] = {"certificate": [], "discovery": []}
    for _ in range(args.repeat):
        for how in timings:
            t0 = time.process_time()
            ctx = MazeFacts(target.maze, target.pocman, name="target", probe=probe)
            for fact in mine:
                if fact.kind == "psr_dimension" and how == "discovery":
                    assert ctx.rank == fact.integer
                else:
                    assert check_fact(fact, ctx)[0], fact.text
            timings[how].append(time.process_time() - t0)
    cert, disc = (float(np.median(timings[k])) for k in ("certificate", "discovery"))
    print(f"exact facts of SET-2's 8-cell target ({len(mine)} facts), median of {args.repeat}:")
    print(f"  PSR dimension by modular certificate: {cert * 1e3:.1f} ms")
    print(f"  PSR dimension by complete discovery:  {disc * 1e3:.1f} ms  (ratio {disc / cert:.1f}x)")

    # 2. Per-candidate enumeration cost.
    spaces = task_spaces(spec, facts, box)  # type: ignore[arg-type]
    shapes = connected_shapes(box)  # type: ignore[arg-type]
    sample = shapes[:: args.sample]
    print(f"enumeration in a {args.box} box: {len(shapes)} shapes, every {args.sample}th ({len(sample)}):")
    total = 0.0
    for space in spaces:
        t0 = time.process_time()
        n = kept = 0
        for shape in sample:
            out = screen_shape(space, shape)
            n += out.enumerated
            kept += len(out.consistent)
        dt = time.process_time() - t0
        total += dt * args.sample
        print(
            f"  {space.name:9s} {n:6d} candidates, {kept:4d} consistent, {dt / n * 1e6:7.1f} us/candidate, "
            f"full box ~{dt * args.sample:.0f} s"
        )
    print(f"  all tasks: ~{total:.0f} CPU s for the whole box (one core)")

    # 3. The whole sweep with 1 and N workers.
    if args.full:
        results = {}
        for workers in (1, args.workers):
            t0 = time.perf_counter()
            sweep = enumerate_designs(spec, box=box, facts=facts, workers=workers)  # type: ignore[arg-type]
            wall = time.perf_counter() - t0
            out = designs_json(sweep)
            phases = out.pop("seconds")
            results[workers] = out
            print(
                f"full sweep, {workers} worker(s): {wall:.0f} s wall ({', '.join(f'{k} {v:.0f}' for k, v in phases.items())}); "
                f"{sweep.total} designs, {sweep.total / wall:.0f} designs/s"
            )
        print("same JSON for 1 and", args.workers, "workers:", results[1] == results[args.workers])

    # 4. Confirmation throughput.
    if args.confirm:
        confirm_throughput(spec, facts, args.confirm, args.trials, args.workers)


def confirm_throughput(spec: object, facts: list, n: int, trials: int | None, workers: int) -> None:
    """N designs of SET-2's 3x3 space confirmed in-process and on ``workers`` local processes."""
    import dataclasses

    from psrverify.executor import InProcessExecutor, LocalExecutor
    from psrverify.experiments.confirm import ConfirmBase, confirm_designs
    from psrverify.experiments.designs import CLAIM_PROBE, CLAIM_START, target_view
    from psrverify.experiments.setup import prepare

    if trials is not None:
        spec = dataclasses.replace(spec, experiment=dataclasses.replace(spec.experiment, trials=trials))  # type: ignore[type-var]
    sweep = enumerate_designs(spec, box=(3, 3), facts=facts, max_listed=n)  # type: ignore[arg-type]
    designs = [(d.tasks, d.probe_state) for d in sweep.designs[:n]]
    target = spec.target  # type: ignore[attr-defined]
    tests = tuple(spec.validating_tests)  # type: ignore[attr-defined]
    optimal = []
    for tasks, probe in designs:
        view = target_view(dict(tasks)[target.name], (probe,) if probe else (), target.pocman, tests)
        optimal.append(view.optimal)
    base = ConfirmBase.from_spec(spec, prepare(spec))  # type: ignore[arg-type]
    screened = {"start": CLAIM_START, "probe": CLAIM_PROBE}
    out = {}
    for label, executor in (("1 worker (in-process)", InProcessExecutor()), (f"{workers} local workers", LocalExecutor(workers))):
        t0 = time.perf_counter()
        results = confirm_designs(
            base, designs, optimal, seed=np.random.SeedSequence(0), screened=screened, executor=executor
        )
        wall = time.perf_counter() - t0
        out[label] = [r.claims for r in results]
        print(
            f"confirmation, {label}: {len(designs)} designs x {base.setup.experiment.trials} trials in {wall:.1f} s wall: "
            f"{len(designs) / wall:.3f} designs/s ({wall / len(designs):.1f} s a design)"
        )
    first, second = out.values()
    print("same confirmed claims for both:", first == second)


if __name__ == "__main__":
    main()
