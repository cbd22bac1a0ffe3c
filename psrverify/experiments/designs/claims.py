"""Step 4 of the sweep, over designs: Algorithm 3's decisions on the grid of source picks and
the paper's claims judged on them (:func:`claim_grid`)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from psrverify.experiments.designs.returns import return_grid
from psrverify.experiments.designs.screening import SourceScreen, TargetView
from psrverify.pocman import DIRECTIONS
from psrverify.spec import Spec

__all__ = [
    "DesignClaim",
    "Decisions",
    "SET2_DECISIONS",
    "CLAIM_START",
    "CLAIM_PROBE",
    "Side",
    "side_of",
    "decision_grid",
    "proxy_grid",
    "pick",
    "claim_grid",
    "measured",
    "decisions_from_paper",
    "decisions_for",
]


@dataclass(frozen=True)
class DesignClaim:
    """One claim on one design: ``holds`` (None: not meaningful here) and what was measured."""

    claim: str
    holds: bool | None
    measured: str


@dataclass(frozen=True)
class Decisions:
    """The paper's numbers for Algorithm 3's decisions (SET-2, sec. 5), for :func:`claim_grid`."""

    start_offsets: tuple[str, ...]
    probe_offsets: tuple[str, ...]
    start_action: str
    start_source: int
    probe_action: str
    correlation_first: float
    correlation_others: float
    probe_similarities: tuple[float, ...]
    similarity_tolerance: float


#: SET-2's reported decisions (sec. 5); the thresholds are those of ``paper_claims``.
SET2_DECISIONS = Decisions(
    start_offsets=("(N0-1)", "(E2-1)"),
    probe_offsets=("(S2-1)^2", "(N2-1)(W2-1)(N0-1)"),
    start_action="S",
    start_source=0,
    probe_action="E",
    correlation_first=0.8,
    correlation_others=0.1,
    probe_similarities=(0.73, 0.42),
    similarity_tolerance=0.05,
)

CLAIM_START = "screen: transferred action at the start is optimal in the target"
CLAIM_PROBE = "screen: transferred action at the probe state is optimal in the target"


@dataclass(frozen=True)
class Side:
    """One source's screen entries at one configuration, over its candidates (arrays [C]);
    actions as indices into :data:`~psrverify.pocman.DIRECTIONS`."""

    similarity: np.ndarray
    correlation: np.ndarray
    offsets: np.ndarray  # str objects
    actions: np.ndarray  # int8


def side_of(screens: Sequence[SourceScreen], index: int) -> Side:
    return Side(
        similarity=np.array([s.similarity[index] for s in screens]),
        correlation=np.array([s.correlation[index] for s in screens]),
        offsets=np.array([s.offsets[index] for s in screens], dtype=object),
        actions=np.array([DIRECTIONS.index(s.actions[index]) for s in screens], dtype=np.int8),
    )


def _grid(sides: Sequence[Side], name: str) -> list[np.ndarray]:
    """Each source's array of attribute ``name``, shaped to broadcast over the design grid."""
    n = len(sides)
    out = []
    for i, side in enumerate(sides):
        shape = [1] * n
        shape[i] = -1
        out.append(getattr(side, name).reshape(shape))
    return out


def decision_grid(sides: Sequence[Side]) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 3's choice over the grid (the most similar source, the first among equals)
    and the chosen source's action (an index into DIRECTIONS)."""
    sims = _grid(sides, "similarity")
    actions = _grid(sides, "actions")
    if len(sides) == 2:
        chosen = (sims[1] > sims[0]).astype(np.int64)
        return chosen, np.where(chosen == 1, actions[1], actions[0])
    chosen = np.argmax(np.stack(np.broadcast_arrays(*sims)), axis=0)
    return chosen, np.choose(chosen, np.broadcast_arrays(*actions))


def proxy_grid(
    view: TargetView, candidates: Sequence[Sequence[SourceScreen]], offset: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The return screen over the grid of source picks (``candidates[i]``: source ``i``'s
    screens; ``offset``: the index of the target's first configuration in them): whether the
    proxy policy is optimal from the start, and its expected return
    (:mod:`~psrverify.experiments.designs.returns`); None when the view has no cells."""
    if view.cells is None:
        return None
    at_cells = [
        decision_grid([side_of(c, offset + view.cell_offset + i) for c in candidates])[1]
        for i in range(len(view.cells.cells))
    ]
    return return_grid(view.cells, at_cells)


def _optimal_mask(actions: tuple[str, ...]) -> np.ndarray:
    return np.array([d in actions for d in DIRECTIONS])


def claim_grid(
    view: TargetView,
    start: Sequence[Side],
    probe: Sequence[Side] | None,
    k: int | None,
    decisions: Decisions | None,
) -> dict[str, np.ndarray]:
    """Every screened claim over the grid of source combinations (one axis per source):
    whether Algorithm 3's transferred action is optimal in the target at the start and at
    the probe, and, with ``decisions``, the paper's offsets, correlations, actions and
    similarities, judged as ``paper_claims`` judges them."""
    out: dict[str, np.ndarray] = {}
    chosen, action = decision_grid(start)
    out[CLAIM_START] = _optimal_mask(view.optimal[0])[action]
    if probe is not None and k is not None:
        pchosen, paction = decision_grid(probe)
        out[CLAIM_PROBE] = _optimal_mask(view.optimal[k])[paction]
    if decisions is None or len(start) != len(decisions.start_offsets):
        return out
    d = decisions

    def all_of(arrays: Iterable[np.ndarray]) -> np.ndarray:
        result = np.ones(chosen.shape, dtype=bool)
        for a in arrays:
            result = result & a
        return result

    out["history offsets at the start (source-1 / source-2)"] = all_of(
        o == e for o, e in zip(_grid(start, "offsets"), d.start_offsets)
    )
    corr = _grid(start, "correlation")
    out["projection correlation at the start (source-1 / source-2)"] = all_of(
        [corr[0] >= d.correlation_first, *(np.abs(c) <= d.correlation_others for c in corr[1:])]
    )
    out["action at the start"] = (action == DIRECTIONS.index(d.start_action)) & (chosen == d.start_source)
    if probe is not None:
        out["history offsets at the red dot (source-1 / source-2)"] = all_of(
            o == e for o, e in zip(_grid(probe, "offsets"), d.probe_offsets)
        )
        east = DIRECTIONS.index(d.probe_action)
        out["action at the red dot (both sources after their offsets)"] = all_of(
            [paction == east, *(a == east for a in _grid(probe, "actions"))]
        )
        out["similarities at the red dot (source-1 / source-2)"] = all_of(
            np.abs(s - e) <= d.similarity_tolerance for s, e in zip(_grid(probe, "similarity"), d.probe_similarities)
        )
    return {name: np.broadcast_to(v, chosen.shape) for name, v in out.items()}


def measured(
    names: Sequence[str], view: TargetView, start: Sequence[Side], probe: Sequence[Side] | None, k: int | None
) -> dict[str, str]:
    """What was measured, for one design (every side has one candidate)."""
    c, a = decision_grid(start)
    chosen, action = int(c.item()), DIRECTIONS[int(a.item())]
    out = {
        CLAIM_START: f"{action} from {names[chosen]}; target optimal {'/'.join(view.optimal[0])}",
        "history offsets at the start (source-1 / source-2)": " / ".join(str(s.offsets[0]) for s in start),
        "projection correlation at the start (source-1 / source-2)": " / ".join(f"{s.correlation[0]:.3f}" for s in start),
        "action at the start": f"{action} (from {names[chosen]})",
    }
    if probe is not None and k is not None:
        pc, pa = decision_grid(probe)
        pchosen, paction = int(pc.item()), DIRECTIONS[int(pa.item())]
        out[CLAIM_PROBE] = f"{paction} from {names[pchosen]}; target optimal {'/'.join(view.optimal[k])}"
        out["history offsets at the red dot (source-1 / source-2)"] = " / ".join(str(s.offsets[0]) for s in probe)
        out["action at the red dot (both sources after their offsets)"] = (
            f"{paction} (from {names[pchosen]}; {' / '.join(DIRECTIONS[int(s.actions[0])] for s in probe)})"
        )
        out["similarities at the red dot (source-1 / source-2)"] = " / ".join(f"{s.similarity[0]:.3g}" for s in probe)
    return out


def pick(side: Side, i: int) -> Side:
    return Side(side.similarity[i : i + 1], side.correlation[i : i + 1], side.offsets[i : i + 1], side.actions[i : i + 1])


def decisions_from_paper(spec: Spec) -> Decisions | None:
    """The paper's decisions stated in the spec's ``paper:`` block (``offsets``, ``actions``,
    ``correlations``, ``similarities``; see :mod:`psrverify.experiments.claims`), or None
    when the block does not state them all.  Correlations: the first source's at least its
    stated value minus the tolerance, the others' at most theirs plus it."""
    paper = getattr(spec, "paper", None) or {}
    try:
        offsets, actions = paper["offsets"], paper["actions"]
        correlations, similarities = paper["correlations"], paper["similarities"]
        sources = [t.name for t in spec.sources]
        corr = [float(x) for x in correlations["start"]]
        corr_tol = float(correlations.get("tolerance", Fraction(1, 10)))
        return Decisions(
            start_offsets=tuple(str(x) for x in offsets["start"]),
            probe_offsets=tuple(str(x) for x in offsets["probe"]),
            start_action=str(actions["start"]["action"]),
            start_source=sources.index(str(actions["start"]["source"])),
            probe_action=str(actions["probe"]["action"]),
            correlation_first=corr[0] - corr_tol,
            correlation_others=max(abs(c) for c in corr[1:]) + corr_tol,
            probe_similarities=tuple(float(x) for x in similarities["probe"]),
            similarity_tolerance=float(similarities.get("tolerance", Fraction(1, 20))),
        )
    except (KeyError, TypeError, ValueError, IndexError, AttributeError):
        return None


def decisions_for(spec: Spec, n_sources: int, decisions: Decisions | None) -> Decisions | None:
    if decisions is not None:
        return decisions
    found = decisions_from_paper(spec)
    return found if found is not None and len(found.probe_similarities) == n_sources else None
