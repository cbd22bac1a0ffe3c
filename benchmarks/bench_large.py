"""Large sparse models: seconds and peak memory per phase, and sparse vs the old dense path.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_large.py [--models tag rs44 maze rs57]
        [--proof rs44 maze] [--account tag] [--old-commit 96cc47a] [--repeats 3]

Every model runs in its own child process, so each peak RSS (``ru_maxrss``) is that
model's alone.  Phases: ``load`` (the ``.POMDP`` reader, or building the maze),
``discovery`` (complete discovery, exact, certified: mod-p closures, exact
certificates), ``float`` (``discover_float`` on the float mirror) and, for the models
named by ``--proof``, ``build_psr`` and ``proof`` (the exact equivalence proof of the
PSR against the POMDP, as ``check`` gives it: the belief-basis proof, or the forward-space
search where that does not apply).  ``--account`` measures, instead, what the exact PSR would need:
the matrix X = E U' its solve inverts (entry bits, density) and the bits of its exact
determinant (the inverse's common denominator divides it; on RockSample(4,4) the inverse's
numerators and denominator had 6,478 and 6,520 bits, the determinant 19,166).  The peak after
each phase is reported with it.

Models: Tag (870 states, 5 actions, 30 observations; Pineau et al. 2003),
RockSample(4,4) (257 states) and RockSample(5,7) (3201 states; Smith & Simmons 2004),
all written by ``large_models.py``, and an open ``--maze-size`` square Pocman maze
with four sensors (``--maze-size 17``: 289 cells).

The ratio: load + complete discovery of ``hallway.POMDP`` with this tree and with the
tree of ``--old-commit`` (extracted by ``git archive`` into a temporary folder, run in a
child process the same way), medians of ``--repeats``, in this one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent

_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, {here!r})
from psrverify import cassandra, limits

def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

spec = json.loads(sys.argv[1])
out = {{"phases": []}}
def phase(name, fn):
    began = time.perf_counter()
    value = fn()
    out["phases"].append({{"phase": name, "seconds": round(time.perf_counter() - began, 3), "peak_mb": round(peak())}})
    return value

with limits.using(limits.Limits(max_entries=10**10)):
    if spec["kind"] == "file":
        model = phase("load", lambda: cassandra.load(spec["path"]))
    else:
        from psrverify.pocman import Maze, PocmanParams, build_pomdp
        n = spec["size"]
        rows = ["S" + "." * (n - 1)] + ["." * n] * (n - 2) + ["." * (n - 1) + "P"]
        params = PocmanParams(sensors=("N", "E", "S", "W"))
        model = phase("load", lambda: build_pomdp(Maze(tuple(rows)), params, name="maze"))
    out.update(states=model.n_states, actions=model.n_actions, observations=model.n_observations)
    from psrverify.psr.discovery.closure import discover, discover_float
    found = phase("discovery", lambda: discover(model))
    out.update(rank=found.rank, belief_dimension=found.belief_dimension, test_dimension=found.test_dimension,
               rounds=found.rounds, longest_core_test=found.longest_core_test)
    if spec.get("float"):
        out["float_rank"] = phase("float", lambda: discover_float(model)).rank
    if spec.get("account"):
        # What building the exact PSR would take: X = E U' (E the echelon basis of the core
        # beliefs, U' the core tests' outcome vectors), its entries, density and determinant
        # (the inverse's common denominator has at most as many bits; its n^2 numerators had
        # about as many on RockSample(4,4): 6,478 and 6,520 bits against 19,166).
        from psrverify.psr.certify.integer_forms import belief_blocks, outcomes
        echelon = phase("echelon_basis", lambda: belief_blocks(model)[0])
        tests = phase("outcomes", lambda: outcomes(model, found.core_tests))
        X = tests.scaled if echelon.is_one() else echelon * tests.scaled
        entries = X.entries()
        out.update(echelon_is_identity=bool(echelon.is_one()), x_bits=max(int(abs(v)).bit_length() for v in entries),
                   x_nonzero=round(sum(1 for v in entries if v) / len(entries), 4))
        det = phase("determinant", lambda: X.det())
        bits = int(abs(det)).bit_length()
        out.update(det_bits=bits, inverse_gb_at_det_bits=round(X.nrows() ** 2 * bits / 8 / 1e9, 1))
    if spec.get("proof"):
        from psrverify.psr.build import build_psr
        from psrverify.psr.equivalence import equivalent, psr_matches_pomdp
        psr = phase("build_psr", lambda: build_psr(model))
        # check's verdict: the belief-basis proof, the forward-space search if it does not apply
        verdict = phase("proof", lambda: psr_matches_pomdp(model, psr) or equivalent(model, psr))
        out.update(proof=verdict.proof, equivalent=verdict.equivalent, proof_dimension=verdict.dimension,
                   proof_method=verdict.method)
print("RESULT " + json.dumps(out))
"""

_RATIO_CHILD = r"""
import json, statistics, sys, time
from psrverify import cassandra
try:
    from psrverify.psr.discovery import closure
except ImportError:  # the tree of --old-commit predates psr/discovery/
    from psrverify.psr import closure
text = open(sys.argv[1]).read()
load, disc, rank = [], [], None
for _ in range(int(sys.argv[2])):
    began = time.perf_counter(); model = cassandra.loads(text); load.append(time.perf_counter() - began)
    closure.clear_cache()
    began = time.perf_counter(); rank = closure.discover(model).rank; disc.append(time.perf_counter() - began)
import psrverify
print("RESULT " + json.dumps({"load": statistics.median(load), "discovery": statistics.median(disc), "rank": rank,
                             "tree": psrverify.__file__}))
"""


def _run(code: str, args: list[str], pythonpath: Path, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pythonpath), OPENBLAS_NUM_THREADS="1")
    try:
        done = subprocess.run(
            # cwd: ``python -c`` puts it first on sys.path, so it must be the tree under test
            [sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, timeout=timeout,
            cwd=str(pythonpath),
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:.0f} s"}
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    return {"error": (done.stderr.strip().splitlines() or ["no output"])[-1], "returncode": done.returncode}


def _old_tree(commit: str, folder: Path) -> Path:
    archive = folder / "old.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(ROOT), "archive", commit, "psrverify"], stdout=out, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder / "old", filter="data")
    return folder / "old"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--models", nargs="*", default=["tag", "rs44", "maze"],
                        choices=["tag", "rs44", "rs57", "maze"],
                        help="rs57 is not in the default: its discovery takes over 40 minutes")
    parser.add_argument("--proof", nargs="*", default=[], choices=["tag", "rs44", "rs57", "maze"],
                        help="models to build the PSR of and prove (rs44: ~10 minutes)")
    parser.add_argument("--account", nargs="*", default=[], choices=["tag", "rs44", "rs57", "maze"],
                        help="models to measure what the exact PSR needs: X = E U', its determinant's bits, "
                             "the size of the exact inverse were its entries that long (tag: ~15 minutes)")
    parser.add_argument("--maze-size", type=int, default=17)
    parser.add_argument("--old-commit", default="96cc47a", help="the tree to compare on hallway ('' to skip)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per model")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()

    sys.path.insert(0, str(HERE))
    from large_models import rocksample_text, tag_text

    results: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        texts = {"tag": tag_text, "rs44": lambda: rocksample_text(4, 4), "rs57": lambda: rocksample_text(5, 7)}
        for name in args.models:
            if name == "maze":
                spec: dict[str, object] = {"kind": "maze", "size": args.maze_size}
            else:
                path = folder / f"{name}.POMDP"
                path.write_text(texts[name]())
                spec = {"kind": "file", "path": str(path)}
            spec.update(float=True, proof=name in args.proof, account=name in args.account)
            began = time.perf_counter()
            result = _run(_CHILD.format(here=str(HERE)), [json.dumps(spec)], ROOT, args.timeout)
            result["wall_seconds"] = round(time.perf_counter() - began, 1)
            results[name] = result
            print(f"{name}: {json.dumps(result)}", flush=True)
        if args.old_commit:
            hallway = ROOT / "data" / "pomdp-files" / "hallway.POMDP"
            new = _run(_RATIO_CHILD, [str(hallway), str(args.repeats)], ROOT, args.timeout)
            old = _run(_RATIO_CHILD, [str(hallway), str(args.repeats)], _old_tree(args.old_commit, folder), args.timeout)
            ratio = {
                "new": new, "old": old, "old_commit": args.old_commit,
                "load_old_over_new": round(old["load"] / new["load"], 2) if "load" in old and "load" in new else None,
                "discovery_old_over_new": (
                    round(old["discovery"] / new["discovery"], 2) if "discovery" in old and "discovery" in new else None
                ),
            }
            results["hallway_sparse_vs_old"] = ratio
            print(f"hallway sparse vs old: {json.dumps(ratio)}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
