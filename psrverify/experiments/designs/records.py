"""The sweep's results: designs with their claims, and the whole sweep (``to_json``: the JSON
contract of ``python -m psrverify designs``)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

from psrverify.experiments.designs.claims import DesignClaim
from psrverify.experiments.designs.enumeration import Candidate
from psrverify.stats import wilson_interval

__all__ = ["MethodOutcome", "Design", "DesignSweep"]


@dataclass(frozen=True)
class MethodOutcome:
    """One transfer method on one confirmed design: the claims table's verdict on "transfer
    converges to the Q-learning return" for its Algorithm 3 returns, and those returns (mean and
    Student-t 95% interval over the trials)."""

    method: str
    converged: bool | None
    mean: float
    ci95: tuple[float, float]


@dataclass(frozen=True)
class Design:
    """One combination of consistent mazes, its probe state and its screened claims."""

    tasks: tuple[tuple[str, tuple[str, ...]], ...]
    probe_state: str | None
    claims: tuple[DesignClaim, ...] = ()
    #: Its number among all designs (the order of :attr:`DesignSweep.designs`), -1 if unknown.
    index: int = -1
    #: The confirmed claims (:mod:`psrverify.experiments.confirm`), None if not confirmed.
    confirmed: tuple[DesignClaim, ...] | None = None
    #: Every transfer method measured in its confirmation (the paper's first), None if not confirmed.
    methods: tuple[MethodOutcome, ...] | None = None
    #: Target states whose optimal actions no source offers (exact MDPs, letters by name;
    #: :mod:`psrverify.experiments.coverage`), None if not screened.
    uncovered: int | None = None


@dataclass(frozen=True)
class DesignSweep:
    """What :func:`enumerate_designs` found (``to_json`` gives the documented JSON).

    Attributes:
        enumerated, consistent: per task, mazes placed in the box / satisfying its facts.
        eliminated_by: per task, fact text -> candidates it eliminated (the first failing).
        total: how many designs there are; designs: the first ``max_listed`` of them, in
            order (targets, then sources' candidates, then probe cells), with their claims.
        summary: per claim, in how many of all ``total`` designs it holds.
        candidates: each task's consistent mazes.
        screened: whether claims were screened; not_done: what the sweep did not do.
        seconds: wall time per phase.
    """

    spec: str
    box: tuple[int, int]
    enumerated: Mapping[str, int]
    consistent: Mapping[str, int]
    eliminated_by: Mapping[str, Mapping[str, int]]
    total: int
    designs: tuple[Design, ...]
    summary: tuple[tuple[str, int, int], ...] = ()
    candidates: Mapping[str, tuple[Candidate, ...]] = field(default_factory=dict)
    screened: bool = False
    exhaustive_length: int = 0
    fitness: str = ""
    not_done: tuple[str, ...] = ()
    seconds: Mapping[str, float] = field(default_factory=dict)
    #: How the sample was confirmed (empty: not confirmed); see :mod:`psrverify.experiments.confirm`.
    confirmation: Mapping[str, object] = field(default_factory=dict)
    #: The spec's own design, screened (None: not screened or not a maze spec).
    spec_design: Design | None = None
    #: The transfer methods confirmed on every sampled design (``name, validating, offsets,
    #: mapping``; :mod:`psrverify.experiments.methods`), the paper's first.
    methods: tuple[tuple[str, str, str, str], ...] = ()

    def method_rows(self) -> list[dict[str, object]]:
        """Per transfer method: in how many confirmed designs it converges to the target's
        Q-learning return (``converged_in`` of ``of``, the designs where the verdict exists),
        the rate and its Wilson 95% interval (``interval95``)."""
        rows: list[dict[str, object]] = []
        for name, validating, offsets, mapping in self.methods:
            verdicts = [
                o.converged for d in self.designs for o in d.methods or () if o.method == name and o.converged is not None
            ]
            k, n = sum(verdicts), len(verdicts)
            rows.append(
                {
                    "method": name,
                    "validating": validating,
                    "offsets": offsets,
                    "mapping": mapping,
                    "converged_in": k,
                    "of": n,
                    "rate": k / n if n else None,
                    "interval95": _interval(k, n),
                }
            )
        return rows
    #: Screened designs with at least one uncovered target state, and screened designs
    #: (None: not screened).
    uncovered_designs: tuple[int, int] | None = None
    #: sha256 (hex) of the spec file's bytes the sweep was run on (``designs`` sets it; None
    #: when unknown): ``reproduce --designs`` refuses a file of another spec's content.
    spec_sha256: str | None = None

    def summary_rows(self) -> list[dict[str, object]]:
        """Per claim: the screen over every design (``holds_in`` / ``of``, also as
        ``screened_holds_in`` / ``screened_of``), the confirmation over the sample
        (``confirmed_holds_in`` / ``confirmed_of``: designs where it was judged), in how many
        confirmed designs the screen agreed (``agree`` of ``compared``), and the screen's verdict
        on the spec's own design (``spec_design``).  Every rate has its Wilson 95% interval
        (``screened_interval95``, ``confirmed_interval95``; null without designs).  Claims that cannot be screened (the return
        claims) have ``screened: false`` and null screen counts."""
        order = [name for name, _, _ in self.summary]
        screen = {name: (k, n) for name, k, n in self.summary}
        sample = [d for d in self.designs if d.confirmed is not None]
        held: Counter[str] = Counter()
        judged: Counter[str] = Counter()
        agree: Counter[str] = Counter()
        compared: Counter[str] = Counter()
        for d in sample:
            screened = {c.claim: c.holds for c in d.claims}
            for c in d.confirmed or ():
                if c.claim not in order:
                    order.append(c.claim)
                if c.holds is None:
                    continue
                judged[c.claim] += 1
                held[c.claim] += int(c.holds)
                if screened.get(c.claim) is not None:
                    compared[c.claim] += 1
                    agree[c.claim] += int(screened[c.claim] == c.holds)
        own = {c.claim: c.holds for c in self.spec_design.claims} if self.spec_design else {}
        rows: list[dict[str, object]] = []
        for name in order:
            k, n = screen.get(name, (None, None))
            rows.append(
                {
                    "claim": name,
                    "screened": name in screen,
                    "holds_in": k,
                    "of": n,
                    "screened_holds_in": k,
                    "screened_of": n,
                    "confirmed_holds_in": held[name] if sample else None,
                    "confirmed_of": judged[name] if sample else None,
                    "screened_interval95": _interval(k, n),
                    "confirmed_interval95": _interval(held[name], judged[name]) if sample else None,
                    "agree": agree[name] if sample else None,
                    "compared": compared[name] if sample else None,
                    "spec_design": own.get(name),
                }
            )
        return rows


def _interval(k: int | None, n: int | None) -> list[float] | None:
    """The Wilson 95% interval of ``k`` of ``n`` (None without a count or with ``n = 0``)."""
    if k is None or not n:
        return None
    return list(wilson_interval(k, n))
