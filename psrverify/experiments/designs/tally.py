"""Step 4 of the sweep, counted: every claim over every design, the designs listed one by one,
and the sampled ones kept for confirmation."""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from psrverify.experiments.designs.claims import (
    Decisions,
    DesignClaim,
    claim_grid,
    measured,
    pick,
    proxy_grid,
    side_of,
)
from psrverify.experiments.designs.combine import Combined
from psrverify.experiments.designs.enumeration import Candidate, TaskSpace
from psrverify.experiments.designs.records import Design
from psrverify.experiments.designs.returns import CLAIM_RETURN, return_text
from psrverify.experiments.designs.screening import SourceScreen, TargetView
from psrverify.pocman import DIRECTIONS

__all__ = ["Tally", "tally_claims", "design_of", "uncovered_grid"]


@dataclass(frozen=True)
class Tally:
    """Every claim over every design (in first-seen order) and the designs listed one by one."""

    holds: Counter[str] = field(default_factory=Counter)
    judged: Counter[str] = field(default_factory=Counter)
    order: list[str] = field(default_factory=list)
    listed: list[Design] = field(default_factory=list)
    #: Design numbers to keep besides the listed ones (the confirmation sample), and those kept
    #: with the target's optimal actions at the start (and the probe).
    wanted: frozenset[int] = frozenset()
    sampled: dict[int, tuple[Design, tuple[tuple[str, ...], ...]]] = field(default_factory=dict)
    #: Screened designs with at least one uncovered target state, and screened designs.
    uncovered: Counter[str] = field(default_factory=Counter)


def _mask(actions: Iterable[str]) -> int:
    return sum(1 << i for i, a in enumerate(DIRECTIONS) if a in actions)


def uncovered_grid(view: TargetView, screens: Sequence[Sequence[SourceScreen]]) -> np.ndarray:
    """The number of uncovered target states (:mod:`psrverify.experiments.coverage`, by name)
    of every pick of one candidate per source: shape ``[len(screens[0]), len(screens[1]), ...]``."""
    offered = np.zeros((), dtype=np.int64)
    for i, candidates in enumerate(screens):
        masks = np.array([_mask(c.offered) for c in candidates], dtype=np.int64)
        offered = np.bitwise_or.outer(offered, masks) if i else masks
    count = np.zeros(offered.shape, dtype=np.int64)
    for optimal in view.states:
        count += (offered & _mask(optimal)) == 0
    return count


def _tally_probe(
    tally: Tally,
    combined: Combined,
    tc: Candidate,
    lists: list[list[int]],
    view: TargetView,
    screens: dict[str, list[SourceScreen]],
    probe: str | None,
    offset: int,
    decisions: Decisions | None,
    max_listed: int,
    base: int = 0,
) -> None:
    """The claims of target candidate ``tc`` at ``probe`` with every compatible source pick;
    ``offset`` is the index of the target's first configuration in the screens, ``base`` the
    number of the first of these designs (they are numbered in ``itertools.product`` order)."""
    sources = combined.sources
    names = [s.name for s in sources]
    k = view.configs.index(probe) if probe is not None else None
    start_sides = [side_of([screens[s.name][j] for j in c], offset) for s, c in zip(sources, lists)]
    probe_sides = (
        [side_of([screens[s.name][j] for j in c], offset + k) for s, c in zip(sources, lists)]
        if k is not None
        else None
    )
    grid = claim_grid(view, start_sides, probe_sides, k, decisions)
    screened = proxy_grid(view, [[screens[s.name][j] for j in c] for s, c in zip(sources, lists)], offset)
    proxy = None
    if screened is not None:
        grid[CLAIM_RETURN], proxy = screened
    uncovered = uncovered_grid(view, [[screens[s.name][j] for j in c] for s, c in zip(sources, lists)])
    tally.uncovered["with"] += int((uncovered > 0).sum())
    tally.uncovered["of"] += uncovered.size
    for name, values in grid.items():
        if name not in tally.order:
            tally.order.append(name)
        tally.holds[name] += int(values.sum())
        tally.judged[name] += values.size
    shape = tuple(len(c) for c in lists)
    size = int(np.prod(shape))

    def one(picks: tuple[int, ...], number: int) -> Design:
        one_start = [pick(side, p) for side, p in zip(start_sides, picks)]
        one_probe = [pick(side, p) for side, p in zip(probe_sides, picks)] if probe_sides else None
        text = measured(names, view, one_start, one_probe, k)
        if proxy is not None and view.cells is not None:
            text[CLAIM_RETURN] = return_text(view.cells, bool(grid[CLAIM_RETURN][picks]), float(proxy[picks]), len(view.cells.cells))
        claims = tuple(DesignClaim(name, bool(values[picks]), text[name]) for name, values in grid.items())
        rows = [combined.found[s.name][c[p]].rows for s, c, p in zip(sources, lists, picks)]
        design = design_of(sources, rows, combined.target_space, tc, probe, claims)  # type: ignore[arg-type]
        return replace(design, index=number, uncovered=int(uncovered[picks]))

    for i, picks in enumerate(itertools.product(*(range(n) for n in shape))):
        if len(tally.listed) >= max_listed:
            break
        tally.listed.append(one(picks, base + i))
    optimal = (view.optimal[0],) + ((view.optimal[k],) if k is not None else ())
    for number in sorted(n for n in tally.wanted if base <= n < base + size):
        picks = tuple(int(x) for x in np.unravel_index(number - base, shape))
        tally.sampled[number] = (one(picks, number), optimal)


def tally_claims(
    combined: Combined,
    views: list[TargetView],
    screens: dict[str, list[SourceScreen]],
    decisions: Decisions | None,
    max_listed: int,
    wanted: Iterable[int] = (),
) -> Tally:
    """Every claim over every design, the first ``max_listed`` designs one by one, and (screened
    designs only) those numbered in ``wanted``."""
    tally = Tally(wanted=frozenset(wanted))
    sources = combined.sources
    offset = 0  # index of a target's first configuration in the screens' ``chis``
    number = 0  # of the next design
    for ti, tc in enumerate(combined.targets if sources else []):
        lists = [combined.compatible[s.name][ti] for s in sources]
        count = int(np.prod([len(c) for c in lists]))
        probes: tuple[str | None, ...] = tc.probes or (None,)
        if count and screens:
            for probe in probes:
                _tally_probe(tally, combined, tc, lists, views[ti], screens, probe, offset, decisions, max_listed, number)
                number += count
        elif count:
            for picks in itertools.product(*lists):
                for probe in probes:
                    if len(tally.listed) < max_listed:
                        rows = [combined.found[s.name][p].rows for s, p in zip(sources, picks)]
                        design = design_of(sources, rows, combined.target_space, tc, probe, ())  # type: ignore[arg-type]
                        tally.listed.append(replace(design, index=number))
                    number += 1
        if views:
            offset += len(views[ti].configs)
    return tally


def design_of(
    sources: Sequence[TaskSpace],
    rows: Sequence[tuple[str, ...]],
    target: TaskSpace,
    tc: Candidate,
    probe: str | None,
    claims: tuple[DesignClaim, ...],
) -> Design:
    """The design of these source rows with target candidate ``tc`` at ``probe``."""
    tasks = tuple((s.name, r) for s, r in zip(sources, rows)) + ((target.name, tc.rows),)
    return Design(tasks=tasks, probe_state=probe, claims=claims)
