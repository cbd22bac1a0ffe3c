"""Discovery and PSR building, as ratios measured in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_discovery.py [--repeats 3] [--quick] [--no-build]

For each model, median seconds of:

- ``discover`` (complete discovery, exact, certified) and ``discover_float``;
- ``adl`` (the paper's Algorithm 1, exact) with complete discovery's result cached, as
  in ``check`` (a round reaching its certified rank needs no span certificate), and
  ``adl alone`` with nothing cached — the ratios ADL / complete discovery (goal <= 3x);
- ``build_psr`` (integer adjugate solve, Fractions only for the results) and the
  previous rational path (``fmpq`` inverse times ``fmpq`` products, Fractions
  normalised by Python), kept here as the reference: the ratio old / new.

Models: hallway.POMDP (60 states, 5 actions, 21 observations, dimension 57), a
generated 90-state, 30-action, 3-observation model (the size of pomdp.org's
aloha.30), a generated 250-state model (paired states, dimension <= 125) and
RockSample(4,4) (257 states, 9 actions, written by ``large_models.py``; its PSR
of rank 257 is not built here: ~270 s).
Each model's own caches (step matrices) are warmed first, so every timing is
the algorithm alone.

With ``--previous hallway,maze,tag,rs57`` it then times complete discovery against the
previous implementation (``closure.py`` of commit :data:`PREVIOUS`, read with ``git show``:
FreeColumnEchelonMod, every candidate dense, zeros included), interleaved, alternating
which runs first, and checks that both find the same discovery, belief basis and core
rows: hallway, the 284-cell maze of ``bench_checks.py``, Tag (870 states) and
RockSample(5,7) (3201 states; the previous takes ~6 min per run).
"""

from __future__ import annotations

import argparse
import os
import dataclasses
import statistics
import subprocess
import sys
import time
import types
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import flint  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from large_models import rocksample_text, tag_text  # noqa: E402
from models import generated  # noqa: E402

from psrverify import cassandra, limits  # noqa: E402
from psrverify.pomdp import POMDP  # noqa: E402
from psrverify.psr.build import build_psr  # noqa: E402
from psrverify.psr.discovery import adl as adl_module  # noqa: E402
from psrverify.psr.discovery import closure  # noqa: E402
from psrverify.psr.discovery.closure import clear_cache, discover, discover_float, exact_basis  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def median_seconds(fn: Callable[[], object], repeats: int, *, before: Callable[[], None] = lambda: None) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        before()
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def build_psr_rational(model: POMDP) -> tuple:
    """The previous build: X^{-1} as an fmpq_mat, times fmpq products per (a, o),
    each entry turned into a normalised Fraction (the reference for the ratio)."""
    basis = exact_basis(model)
    beliefs, outcomes = basis.core_beliefs, basis.core_outcomes
    n, r = model.n_states, basis.discovery.rank
    ones = flint.fmpq_mat(n, 1, [1] * n)
    table = [outcomes.table()[i] + ones.table()[i] for i in range(n)]
    extended = flint.fmpq_mat(n, r + 1, [x for row in table for x in row])
    x_inv = (beliefs * outcomes).inv()
    out = []
    for a in range(model.n_actions):
        for o in range(model.n_observations):
            step = flint.fmpq_mat(n, n, [flint.fmpq(v.numerator, v.denominator) for row in model.step_matrices[a][o] for v in row])
            solved = x_inv * (beliefs * step * extended)
            out.append(tuple(tuple(Fraction(int(x.p), int(x.q)) for x in row) for row in solved.tolist()))
    return tuple(out)


#: The commit whose closure.py is the "previous" complete discovery of ``--previous``.
PREVIOUS = "852e362"


def _module_from_git(commit: str, path: str, name: str, text_of: Callable[[str], str] = lambda text: text) -> types.ModuleType:
    """The file ``path`` of ``commit`` (its text through ``text_of``) as the module ``name``."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"], capture_output=True, text=True, check=True).stdout
    module = types.ModuleType(name)
    sys.modules[name] = module  # dataclasses look their module up
    exec(compile(text_of(text), f"{name}.py", "exec"), module.__dict__)
    return module


def previous_closure(commit: str = PREVIOUS) -> types.ModuleType:
    """The ``psrverify.psr.closure`` of ``commit`` (default :data:`PREVIOUS`) as a module,
    importing the ``linalg.py`` of the same commit (today's ``psrverify.linalg`` has
    neither its names nor its old echelon classes)."""
    linalg = _module_from_git(commit, "psrverify/linalg.py", f"linalg_{commit}")
    return _module_from_git(
        commit, "psrverify/psr/closure.py", f"closure_{commit}",
        lambda text: text.replace("from psrverify.linalg import", f"from {linalg.__name__} import"),
    )


def previous_model(name: str) -> POMDP:
    if name == "hallway":
        return cassandra.load(ROOT / "data" / "pomdp-files" / "hallway.POMDP")
    if name == "maze":
        from bench_checks import maze_284

        return maze_284()
    if name == "tag":
        return cassandra.loads(tag_text(), name="tag")
    if name == "rs57":
        return cassandra.loads(rocksample_text(5, 7), name="rocksample-5-7")
    raise SystemExit(f"--previous: unknown model {name!r} (hallway, maze, tag, rs57)")


def same_basis(a: object, b: object) -> bool:
    """Whether two ExactBasis values (of either implementation) hold the same results."""
    return bool(
        dataclasses.astuple(a.discovery) == dataclasses.astuple(b.discovery)  # type: ignore[attr-defined]
        and a.belief_basis == b.belief_basis  # type: ignore[attr-defined]
        and a.belief_rows == b.belief_rows  # type: ignore[attr-defined]
        and a.outcome_rows == b.outcome_rows  # type: ignore[attr-defined]
        and a.outcome_denominators == b.outcome_denominators  # type: ignore[attr-defined]
    )


def compare_previous(names: list[str], repeats: int) -> None:
    """Complete discovery, previous vs now, interleaved (medians of ``repeats``)."""
    previous = previous_closure()
    print(f"\ncomplete discovery, previous ({PREVIOUS}) vs now, interleaved, medians of {repeats}; load {os.getloadavg()[0]:.2f}")
    print(f"{'model':<16}{'|S|':>5}{'rank':>6}{'previous s':>12}{'now s':>9}{'prev/now':>10}  results")
    with limits.using(limits.Limits(max_entries=10**10)):
        for name in names:
            model = previous_model(name)
            for a, o in model.pairs:
                model.integer_step_entries(a, o)  # warm the model's own caches
            times: dict[str, list[float]] = {"previous": [], "now": []}
            found: dict[str, object] = {}
            for r in range(repeats):
                order = [("previous", previous._search_exact), ("now", closure._search_exact)]
                for key, search in order if r % 2 == 0 else order[::-1]:
                    start = time.perf_counter()
                    found[key] = search(model)
                    times[key].append(time.perf_counter() - start)
            old_s, new_s = statistics.median(times["previous"]), statistics.median(times["now"])
            same = "same" if same_basis(found["previous"], found["now"]) else "DIFFER"
            rank = found["now"].discovery.rank  # type: ignore[attr-defined]
            print(f"{model.name:<16}{model.n_states:>5}{rank:>6}{old_s:>12.3f}{new_s:>9.3f}{old_s / new_s:>10.2f}  {same}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="hallway only")
    parser.add_argument("--no-build", action="store_true", help="discovery and ADL only (no PSR builds)")
    parser.add_argument("--previous", metavar="MODELS", help="only: complete discovery vs the previous, e.g. hallway,maze,tag")
    args = parser.parse_args()
    if args.previous:
        compare_previous(args.previous.split(","), args.repeats)
        return
    models = [cassandra.load(ROOT / "data" / "pomdp-files" / "hallway.POMDP")]
    if not args.quick:
        models += [
            generated(90, np.random.default_rng(30), actions=30, observations=3),
            generated(250, np.random.default_rng(1)),
            cassandra.loads(rocksample_text(4, 4), name="rocksample-4-4"),
        ]
    header = (
        f"{'model':<16}{'|S|':>5}{'|A|':>4}{'rank':>6}{'adl rank':>9}{'float rank':>11}"
        f"{'discover s':>11}{'float s':>9}{'adl s':>8}{'adl/disc':>9}{'alone s':>8}{'alone/disc':>11}"
        + ("" if args.no_build else f"{'build s':>9}{'old build s':>12}{'old/new':>8}")
    )
    print(header)
    for model in models:
        model.step_entries(0, 0)  # warm the model's own caches
        _ = model.step_matrices
        exact_s, exact = median_seconds(lambda: discover(model), args.repeats, before=clear_cache)
        float_s, floating = median_seconds(lambda: discover_float(model), args.repeats)
        alone_s, alone = median_seconds(
            lambda: adl_module.adl(model), args.repeats, before=lambda: (clear_cache(), adl_module._CACHE.clear())
        )
        discover(model)  # complete discovery cached, as in `check` (and for both builds)
        adl_s, paper = median_seconds(lambda: adl_module.adl(model), args.repeats, before=adl_module._CACHE.clear)
        differs = "" if alone == paper else "  ADL DIFFERS ALONE"
        adl_cells = (
            f"{exact_s:>11.3f}{float_s:>9.3f}{adl_s:>8.3f}{adl_s / exact_s:>9.2f}{alone_s:>8.3f}{alone_s / exact_s:>11.2f}"
        )
        if exact.rank > 150 or args.no_build:  # type: ignore[attr-defined]
            print(
                f"{model.name:<16}{model.n_states:>5}{model.n_actions:>4}{exact.rank:>6}"  # type: ignore[attr-defined]
                f"{paper.discovery.rank:>9}{floating.rank:>11}"  # type: ignore[attr-defined]
                + adl_cells
                + ("" if args.no_build else f"{'(not built)':>20}")
                + differs
            )
            continue
        build_s, psr = median_seconds(lambda: build_psr(model), args.repeats)
        old_s, old = median_seconds(lambda: build_psr_rational(model), args.repeats)
        new = tuple(tuple(tuple(row) + (v,) for row, v in zip(psr.M[a][o], psr.m[a][o]))  # type: ignore[attr-defined]
                    for a in range(model.n_actions) for o in range(model.n_observations))
        same = old == new
        print(
            f"{model.name:<16}{model.n_states:>5}{model.n_actions:>4}{exact.rank:>6}"  # type: ignore[attr-defined]
            f"{paper.discovery.rank:>9}{floating.rank:>11}"  # type: ignore[attr-defined]
            + adl_cells
            + f"{build_s:>9.3f}{old_s:>12.3f}{old_s / build_s:>8.2f}" + ("" if same else "  MISMATCH") + differs
        )


if __name__ == "__main__":
    main()
