"""A learning curve: the distance to the truth of PSRs learned from growing samples, for
psrverify's spectral and TPSR learners and, on the same samples, scikit-splearn's spectral
learner (:mod:`psrverify.psr.peers`) when it is installed.

The samples are nested: the largest size is drawn once (one Generator from the seed), and
size N uses its first N trajectories, so every learner at every N sees the same data and
the curve moves only with N. Every learner gets the same basis length and the same rank: the
given one, else the true rank (so the curve measures estimation, not rank selection; the
rank rule is measured by ``learn`` itself).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.pomdp import POMDP
from psrverify.psr.l2distance import DEFAULT_DISCOUNT
from psrverify.psr.learning import Learned, Samples, learn_psr, sample_trajectories
from psrverify.psr.learning_checks import check_learned
from psrverify.validation import check_int

__all__ = ["CurvePoint", "LearningCurve", "parse_sizes", "learning_curve"]

#: Most sizes on one curve, and the largest size.
MAX_SIZES = 12
MAX_EPISODES = 10_000_000


@dataclass(frozen=True)
class CurvePoint:
    """One learner at one sample size: the distance to the truth (None: infinite), whether it was
    exact, the largest prediction error over the tests checked, validity, and the time to learn."""

    episodes: int
    learner: str
    rank: int
    distance: float | None
    exact: bool
    max_error: float
    valid: bool
    seconds: float


@dataclass(frozen=True)
class LearningCurve:
    model: str
    true_rank: int
    length: int
    basis_length: int
    seed: int
    learners: tuple[str, ...]
    points: tuple[CurvePoint, ...]
    notes: tuple[str, ...]
    basis: str = "data"


def parse_sizes(text: str) -> tuple[int, ...]:
    """``"100,1000,10000"`` (``_`` allowed in numbers): increasing sizes, each 1..MAX_EPISODES."""
    try:
        sizes = tuple(int(x.strip().replace("_", "")) for x in str(text).split(","))
    except ValueError:
        raise PsrVerifyError(f"expected sizes like 100,1000,10000, got {str(text)[:60]!r}", where="--curve") from None
    if not sizes or len(sizes) > MAX_SIZES or any(not 1 <= n <= MAX_EPISODES for n in sizes) or list(sizes) != sorted(set(sizes)):
        raise PsrVerifyError(
            f"expected 1 to {MAX_SIZES} increasing sizes in 1..{MAX_EPISODES:,}, got {str(text)[:60]!r}", where="--curve"
        )
    return sizes


def _learners(peer: bool, letters: int, basis_length: int) -> tuple[list[str], list[str]]:
    names, notes = ["spectral", "tpsr"], []
    if peer:
        from psrverify.psr.peers import MAX_PEER_BYTES, SPLEARN_NOTE, splearn_available, splearn_bytes

        need = splearn_bytes(letters, basis_length)
        if not splearn_available():
            notes.append("scikit-splearn is not installed (pip install 'psrverify[peers]'): its curve is left out")
        elif need > MAX_PEER_BYTES:
            notes.append(f"scikit-splearn left out: its dense Hankel blocks would take {need / 2**30:.1f} GiB for "
                         f"{letters} letters at basis length {basis_length} (at most {MAX_PEER_BYTES >> 30} GiB is run)")
        else:
            names.append("splearn")
            notes.append(SPLEARN_NOTE)
    return names, notes


def _learn(model: POMDP, samples: Samples, learner: str, rank: int, basis_length: int, basis: str) -> Learned:
    if learner != "splearn":
        return learn_psr(model, samples, method=learner, rank=rank, basis_length=basis_length, basis=basis)
    from psrverify.psr.peers import splearn_spectral

    psr = splearn_spectral(samples, rank, basis_length, name=f"{model.name}-splearn")
    return Learned(psr, model.actions, model.observations, "splearn", "data", rank, "given", (), 0.0, 0, 0,
                   samples.episodes, samples.length)


def learning_curve(
    model: POMDP,
    sizes: Sequence[int],
    *,
    true_rank: int,
    length: int = 6,
    basis_length: int = 2,
    rank: int | None = None,
    seed: int = 0,
    peer: bool = True,
    test_length: int = 3,
    basis: str = "data",
    progress: Callable[[int, int], None] | None = None,
) -> LearningCurve:
    """Every learner at every size of ``sizes`` (module docstring); ``basis`` is psrverify's
    learners' (scikit-splearn's is always its words up to ``basis_length``)."""
    if not sizes:
        raise InvalidArgument("a learning curve needs at least one size")
    check_int("true_rank", true_rank, min_value=1)
    r = rank if rank is not None else true_rank
    names, notes = _learners(peer, len(model.actions) * len(model.observations), basis_length)
    full = sample_trajectories(model, max(sizes), length, np.random.default_rng(seed))
    points: list[CurvePoint] = []
    total, done = len(sizes) * len(names), 0
    for n in sizes:
        samples = Samples(full.letters[:n], full.n_actions, full.n_observations)
        for learner in names:
            t0 = time.perf_counter()
            learned = _learn(model, samples, learner, r, basis_length, basis)
            seconds = time.perf_counter() - t0
            check = check_learned(model, learned, true_rank=true_rank, max_length=test_length, discount=DEFAULT_DISCOUNT)
            d = check.distance
            points.append(CurvePoint(n, learner, learned.rank, None if d is None else d.value, bool(d and d.exact),
                                     max((row.max_error for row in check.lengths), default=0.0), check.valid, seconds))
            done += 1
            if progress is not None:
                progress(done, total)
    return LearningCurve(model.name, true_rank, length, basis_length, seed, tuple(names), tuple(points), tuple(notes), basis)
