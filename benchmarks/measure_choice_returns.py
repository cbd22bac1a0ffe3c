"""Algorithm 3's return in the target with the hand-coded validating tests, the chosen ones
(criteria ``separation`` and ``margin``) and the oracle's (README, "The paper's future work").

Per trial: every task's CMAC Q-learning from one seed, then Algorithm 3 with belief offsets
(exact, cheap) and with the paper's genetic history-offset search, each set of tests on the
same episodes' seeds.

    python benchmarks/measure_choice_returns.py specs/set2.yaml [trials] [episodes] [belief|both]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from psrverify.experiments.setup import apply_choice, choose_tests, prepare, train_all, with_validating_tests
from psrverify.params import ChoiceParams
from psrverify.spec import load_spec
from psrverify.transfer.choice import ChoiceSource, choose_validating_tests


def main() -> None:
    spec = load_spec(sys.argv[1])
    trials = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    episodes = int(sys.argv[3]) if len(sys.argv) > 3 else 100
    kinds = (("belief", episodes),) if len(sys.argv) > 4 and sys.argv[4] == "belief" else (
        ("belief", episodes), ("history", max(2, episodes // 2)))
    base = prepare(spec)
    setups = {"spec": base, "separation": apply_choice(base, ChoiceParams(criterion="separation"))}
    sources = [ChoiceSource(s.name, s.pomdp, s.optimal_actions) for s in base.sources]
    margin = choose_validating_tests(sources, base.target.pomdp, criterion="margin")
    setups["margin"] = with_validating_tests(base, margin.tests, margin.texts)
    oracle = choose_tests(base, oracle=True)
    setups["oracle"] = with_validating_tests(base, oracle.tests, oracle.texts)
    for name, s in setups.items():
        print(name, s.validating_texts)
    results: dict[tuple[str, str], list[float]] = {}
    for trial in range(trials):
        q = train_all(base, np.random.default_rng(trial))
        target_q = base.run(base.target_controller(q), episodes, np.random.default_rng(1000 + trial)).mean
        results.setdefault(("target Q-learning", "-"), []).append(target_q)
        for offsets, n in kinds:
            for name, s in setups.items():
                t0 = time.perf_counter()
                run = s.run_validating(q, n, np.random.default_rng(100 + trial), offsets=offsets)
                results.setdefault((name, offsets), []).append(run.result.mean)
                print(trial, offsets, name, round(run.result.mean, 2), run.sources_chosen,
                      f"{time.perf_counter() - t0:.1f} s", flush=True)
    print("mean return over trials:")
    for (name, offsets), values in results.items():
        print(f"  {name:18s} {offsets:8s} {np.mean(values):7.2f}  (trials: {', '.join(f'{v:.1f}' for v in values)})")


if __name__ == "__main__":
    main()
