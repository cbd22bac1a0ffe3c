"""Design confirmation speed (issue 18): one design's ``--confirm`` cost, old path against new,
as CPU seconds per design and their ratio, measured in one run.

SET-2 (``specs/set2.yaml``) at the paper's settings: 10 trials, 20 Algorithm-3 episodes and
100 reference episodes per trial, the genetic search at population 50 / 30 generations.
The *old* path is the package as it was before the speed work (``--old-ref``, default the
commit the ``speed`` branch started from), extracted with ``git archive`` and run in a
subprocess; the *new* path is this checkout, also in a subprocess.  Each subprocess times
``confirm_designs`` of the same designs, in-process (one worker), with
``time.process_time``, and prints the confirmed claims (compared only for the record: the
random streams differ between versions).  Goal: <= 10 CPU s a design, >= 7x.

Run: ``python benchmarks/bench_confirm.py [--designs N] [--trials T] [--old-ref REF]``.
The new path runs the compiled genetic search when numba imports (``PSRVERIFY_NO_NUMBA=1``
in the environment times its numpy fallback: the same numbers).
Designs are the first N listed in ``reports/set2-designs-4x4.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The commit the speed work started from (one job per trial, rows GA, one-by-one references).
OLD_REF = "a487397"

#: Run in each subprocess: confirm the designs, print CPU seconds and the claims as JSON.
CHILD = r"""
import dataclasses, json, sys, time
import numpy as np
import psrverify
from psrverify.spec import load_spec
from psrverify.experiments.setup import prepare
from psrverify.experiments.confirm import ConfirmBase, confirm_designs
from psrverify.experiments.designs import CLAIM_PROBE, CLAIM_START, target_view
from psrverify.executor import InProcessExecutor

n, trials = int(sys.argv[1]), int(sys.argv[2])
spec = load_spec(sys.argv[3])
spec = dataclasses.replace(spec, experiment=dataclasses.replace(spec.experiment, trials=trials))
listed = json.load(open(sys.argv[4]))["designs"][:n]
designs = [(tuple((k, tuple(v)) for k, v in d["tasks"].items()), d["probe_state"]) for d in listed]
tests = tuple(spec.validating_tests)
optimal = []
for tasks, probe in designs:
    view = target_view(dict(tasks)[spec.target.name], (probe,) if probe else (), spec.target.pocman, tests)
    optimal.append(view.optimal)
base = ConfirmBase.from_spec(spec, prepare(spec))
t0 = time.process_time()
out = confirm_designs(base, designs, optimal, seed=np.random.SeedSequence(0),
                      screened={"start": CLAIM_START, "probe": CLAIM_PROBE}, executor=InProcessExecutor())
cpu = time.process_time() - t0
print(json.dumps({"cpu": cpu, "package": psrverify.__file__, "claims": [[list(c) for c in d.claims] for d in out],
                  "validating": [d.returns["validating"].mean for d in out]}))
"""


def _old_tree(ref: str, into: Path) -> Path:
    """The package at ``ref``, extracted under ``into``."""
    archive = into / "old.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "-C", str(ROOT), "archive", ref, "psrverify"], check=True, stdout=f)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "old", filter="data")
    return into / "old"


def _run(tree: Path, designs: int, trials: int) -> dict[str, object]:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1")
    # -P: the working directory must not shadow PYTHONPATH (both trees are named psrverify).
    args = [sys.executable, "-P", "-c", CHILD, str(designs), str(trials), str(ROOT / "specs/set2.yaml"),
            str(ROOT / "reports/set2-designs-4x4.json")]
    done = subprocess.run(args, env=env, check=True, capture_output=True, text=True, cwd=str(tree))
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if not str(out["package"]).startswith(str(tree)):
        raise RuntimeError(f"the run meant for {tree} imported {out['package']}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=1, help="designs confirmed (default 1)")
    parser.add_argument("--trials", type=int, default=10, help="trials per design (default 10, the paper's)")
    parser.add_argument("--old-ref", default=OLD_REF, help=f"git ref of the old path (default {OLD_REF})")
    parser.add_argument("--skip-old", action="store_true", help="time the new path only")
    parser.add_argument("--skip-new", action="store_true", help="time the old path only")
    args = parser.parse_args()
    if args.skip_new:
        with tempfile.TemporaryDirectory() as tmp:
            old = _run(_old_tree(args.old_ref, Path(tmp)), args.designs, args.trials)
        print(f"old ({args.old_ref}): {old['cpu']:.1f} CPU s: {float(old['cpu']) / args.designs:.1f} CPU s a design")
        return
    new = _run(ROOT, args.designs, args.trials)
    per_new = float(new["cpu"]) / args.designs  # type: ignore[arg-type]
    print(f"new: {new['cpu']:.1f} CPU s for {args.designs} design(s) x {args.trials} trials: {per_new:.1f} CPU s a design")
    print(f"     Algorithm 3 mean return per design: {new['validating']}")
    if args.skip_old:
        return
    with tempfile.TemporaryDirectory() as tmp:
        old = _run(_old_tree(args.old_ref, Path(tmp)), args.designs, args.trials)
    per_old = float(old["cpu"]) / args.designs  # type: ignore[arg-type]
    print(f"old ({args.old_ref}): {old['cpu']:.1f} CPU s: {per_old:.1f} CPU s a design")
    print(f"     Algorithm 3 mean return per design: {old['validating']}")
    print(f"speed-up: {per_old / per_new:.2f}x (goal >= 7x, <= 10 CPU s a design)")


if __name__ == "__main__":
    main()
