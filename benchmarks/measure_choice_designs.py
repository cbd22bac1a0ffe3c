"""Algorithm 3's return (belief offsets, exact and cheap) on a sample of designs, with the
hand-coded validating tests, the tests each criterion chooses on that design, and the
oracle's (README, "The paper's future work").  One CMAC Q-learning per design (seed = design number).

    python benchmarks/measure_choice_designs.py specs/set2.yaml reports/set2-designs-4x4.json [N] [episodes] [belief|history]

(``history``: the paper's genetic offset search, slower, for the hand-coded and ``separation`` tests only.)
"""

from __future__ import annotations

import json
import sys

import numpy as np

from psrverify.experiments.confirm import ConfirmBase, design_setup
from psrverify.experiments.setup import choose_tests, prepare, train_all, with_validating_tests
from psrverify.params import ChoiceParams
from psrverify.spec import load_spec


def main() -> None:
    spec = load_spec(sys.argv[1])
    data = json.load(open(sys.argv[2]))
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 10
    episodes = int(sys.argv[4]) if len(sys.argv) > 4 else 100
    offsets = sys.argv[5] if len(sys.argv) > 5 else "belief"
    criteria = ("separation", "margin") if offsets == "belief" else ("separation",)
    base = ConfirmBase.from_spec(spec, prepare(spec))
    sums: dict[str, list[float]] = {}
    wins = {name: 0 for name in (*criteria, "oracle")} if offsets == "belief" else {"separation": 0}
    worse = dict.fromkeys(wins, 0)
    for i, d in enumerate(data["designs"][:n]):
        setup = design_setup(base, list(d["tasks"].items()), d["probe_state"])
        variants = {"spec": setup}
        for criterion in criteria:
            c = choose_tests(setup, ChoiceParams(criterion=criterion))
            variants[criterion] = with_validating_tests(setup, c.tests, c.texts)
        if offsets == "belief":
            o = choose_tests(setup, oracle=True)
            variants["oracle"] = with_validating_tests(setup, o.tests, o.texts)
        q = train_all(setup, np.random.default_rng(i))
        row = {"target Q": setup.run(setup.target_controller(q), episodes, np.random.default_rng(10_000 + i)).mean}
        for name, s in variants.items():
            row[name] = s.run_validating(q, episodes, np.random.default_rng(20_000 + i), offsets=offsets).result.mean
        for name, v in row.items():
            sums.setdefault(name, []).append(v)
        for name in wins:
            wins[name] += row[name] > row["spec"]
            worse[name] += row[name] < row["spec"]
        print(i, {k: round(v, 1) for k, v in row.items()}, flush=True)
    print(f"designs: {len(sums['spec'])}, {episodes} episodes each, {offsets} offsets")
    for name, values in sums.items():
        print(f"  {name:10s} mean return {np.mean(values):7.2f}, return > 0 in {sum(v > 0 for v in values)}")
    print("  better than the hand-coded tests:", wins, "worse:", worse)


if __name__ == "__main__":
    main()
