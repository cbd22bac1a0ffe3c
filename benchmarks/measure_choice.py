"""Does the chosen validating-test set do better than the hand-coded one? (README, "The paper's future work")

Screening proxy (experiments/designs/screening.py: exhaustive optimum offsets up to
experiment.exhaustive_length, QMDP-perfect source policy after them): is Algorithm 3's action at
the start / at the probe state optimal in the target?  For the spec's own design and for the
designs listed in a ``designs --json`` file, with the hand-coded tests, the tests chosen by the
``separation`` criterion on that design, and the oracle's.

    python benchmarks/measure_choice.py specs/set2.yaml reports/set2-designs-4x4.json [N]
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

from psrverify.experiments.designs.sweep import screen_design
from psrverify.pocman import Maze, build_pomdp
from psrverify.spec import load_spec
from psrverify.transfer.choice import ChoiceSource, choose_validating_tests, maze_optimal_actions

CLAIMS = {
    "start": "screen: transferred action at the start is optimal in the target",
    "probe": "screen: transferred action at the probe state is optimal in the target",
}


def design_tasks(spec, mazes):
    out = {}
    for t in spec.tasks:
        rows = tuple(mazes.get(t.name, t.maze.rows))
        maze = Maze(rows)
        out[t.name] = (t.role, maze, t.pocman, build_pomdp(maze, t.pocman, name=t.name))
    return out


def choices(spec, mazes):
    tasks = design_tasks(spec, mazes)
    sources = [ChoiceSource(n, p, maze_optimal_actions(m, par)) for n, (r, m, par, p) in tasks.items() if r == "source"]
    (tm, tpar, tp) = next((m, par, p) for n, (r, m, par, p) in tasks.items() if r == "target")
    t0 = time.perf_counter()
    out = {"separation": choose_validating_tests(sources, tp)}
    seconds = time.perf_counter() - t0
    out["margin"] = choose_validating_tests(sources, tp, criterion="margin")
    out["oracle"] = choose_validating_tests(sources, tp, criterion="oracle", target_optimal=maze_optimal_actions(tm, tpar))
    return out, seconds


def screened(spec, mazes, probe, tests=None, texts=None):
    if tests is not None:
        spec = dataclasses.replace(spec, validating_tests=tests, validating_test_texts=texts)
    design = screen_design(spec, mazes or None, probe_state=probe)
    return {k: next(c.holds for c in design.claims if c.claim == name) for k, name in CLAIMS.items()}


def main() -> None:
    spec = load_spec(sys.argv[1])
    designs = [({}, spec.probe_state)]
    if len(sys.argv) > 2:
        data = json.load(open(sys.argv[2]))
        limit = int(sys.argv[3]) if len(sys.argv) > 3 else len(data["designs"])
        designs += [(d["tasks"], d["probe_state"]) for d in data["designs"][:limit]]
    totals = {m: {"start": 0, "probe": 0} for m in ("spec", "separation", "margin", "oracle")}
    cost = []
    for i, (mazes, probe) in enumerate(designs):
        chosen, seconds = choices(spec, mazes)
        cost.append(seconds)
        row = {"spec": screened(spec, mazes, probe)}
        row.update({m: screened(spec, mazes, probe, c.tests, c.texts) for m, c in chosen.items()})
        for m, r in row.items():
            for k, v in r.items():
                totals[m][k] += bool(v)
        label = "spec design" if i == 0 else f"design {i}"
        print(label, {m: "".join("+" if r[k] else "-" for k in ("start", "probe")) for m, r in row.items()},
              chosen["separation"].texts, chosen["margin"].texts, f"{seconds:.2f} s", flush=True)
    n = len(designs)
    print(f"designs: {n} (spec's own first)")
    for m, t in totals.items():
        print(f"{m:7s} start optimal {t['start']}/{n}  probe optimal {t['probe']}/{n}")
    print(f"choice seconds: mean {sum(cost) / n:.2f}, max {max(cost):.2f}")


if __name__ == "__main__":
    main()
