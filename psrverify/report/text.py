"""Words and numbers the console and the Markdown report share: returns, titles, design counts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Protocol

from psrverify.stats import wilson_interval

if TYPE_CHECKING:  # types only
    from psrverify.experiments.chosen_tests import ChoiceComparison
    from psrverify.psr.learning import Learned

__all__ = [
    "planning_horizon_text",
    "rate_text",
    "Summary",
    "format_return",
    "format_return_short",
    "POLICIES",
    "POLICY_TITLES",
    "TRANSFER_TITLES",
    "CONTROL_TITLES",
    "share",
    "count_or_dash",
    "mazes_side_by_side",
    "representativeness",
    "CHOICE_HEADER",
    "choice_rows",
    "choice_summary",
    "MAPPING_HEADER",
    "mapping_rows",
    "coverage_lines",
]

#: The columns of the sources' mappings table (console and Markdown).
MAPPING_HEADER = ("source", "mapping", "actions (source -> target)", "equivalent", "distance d_k")


class Summary(Protocol):
    """A mean return with its 95 % interval (``Return``, ``TrialSummary``)."""

    @property
    def mean(self) -> float: ...

    @property
    def ci95(self) -> tuple[float, float]: ...

    @property
    def episodes(self) -> int: ...


def format_return(value: Summary) -> str:
    """``mean [lo, hi] (n=episodes)``, for Markdown and wide output."""
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}] (n={value.episodes})"


def format_return_short(value: Summary) -> str:
    """``mean ± half-width`` of the 95% CI, for console tables."""
    lo, hi = value.ci95
    return f"{value.mean:.2f} ± {(hi - lo) / 2:.2f}"


POLICIES = ("random", "cmac_q", "qmdp", "pbvi", "mdp")


POLICY_TITLES = {
    "random": "random",
    "cmac_q": "CMAC-Q",
    "qmdp": "QMDP",
    "pbvi": "PBVI",
    "mdp": "MDP",
}


TRANSFER_TITLES = {
    "target_q_learning": "target CMAC Q-learning",
    "core_test_projection": "core-test projection (Alg. 2)",
    "validating_test_projection": "validating-test projection (Alg. 3)",
    "random": "random",
}


#: The controls of ``check``'s transfer run: Algorithm 3 with one part replaced.
CONTROL_TITLES = {
    "qmdp_source": "Alg. 3, QMDP on the source instead of its Q-learning",
    "exhaustive_offsets": "Alg. 3, exhaustive optimum offsets instead of the GA",
    "belief_offsets": "Alg. 3, the optimal source belief instead of a history offset (sec. 6)",
    "closest_source": "Alg. 3 with only the source closest to the target by the exact L2 distance",
}


def planning_horizon_text(name: str, plan: Any) -> str:
    """What a discounted task's planning values are: ``tiger.aaai: discounted returns, discount
    0.75, 33 steps (values within 0.0301 of the infinite-horizon ones), optimum at the start in
    [1.933, 21.43] (PBVI, QMDP)``."""
    text = (
        f"{name}: discounted returns, discount {plan.discount:g}, {plan.max_steps} steps "
        f"(values within {plan.tail_bound:.3g} of the infinite-horizon ones)"
    )
    if plan.qmdp_bound is not None:
        text += f", optimum at the start in [{plan.pbvi_bound:.4g}, {plan.qmdp_bound:.4g}] (PBVI, QMDP)"
    return text


def share(k: object, n: object) -> str:
    """``k of n (p %, 95% CI [lo, hi] %)``: every rate with its Wilson interval ("" without a count)."""
    if not isinstance(k, int) or not isinstance(n, int) or not n:
        return ""
    return f"{k} of {n} ({rate_text(k, n)})"


def rate_text(k: int, n: int) -> str:
    """``p %, 95% CI [lo, hi] %`` (Wilson, :func:`psrverify.stats.wilson_interval`)."""
    low, high = wilson_interval(k, n)
    return f"{100 * k / n:.1f} %, 95% CI [{100 * low:.1f}, {100 * high:.1f}] %"


def count_or_dash(k: object, n: object) -> str:
    return share(k, n) or "-"


def mazes_side_by_side(tasks: Mapping[str, Sequence[str]]) -> list[str]:
    names = list(tasks)
    height = max(len(rows) for rows in tasks.values())
    width = {n: max(len(n), max(len(r) for r in tasks[n])) for n in names}
    lines = ["   ".join(n.ljust(width[n]) for n in names).rstrip()]
    for i in range(height):
        lines.append("   ".join((tasks[n][i] if i < len(tasks[n]) else "").ljust(width[n]) for n in names).rstrip())
    return lines


def _section_row(section: Mapping[str, Any], name: str, key: str = "") -> Mapping[str, Any] | None:
    """The section's row for a claim of the claims table (by its ``paper:`` key, else its name)."""
    wanted = section.get("keys", {}).get(key, name)
    return next((r for r in section["claims"] if r["claim"] == wanted), None)


def representativeness(section: Mapping[str, Any], name: str, key: str = "", holds: bool | None = None) -> str:
    """How representative the spec's design is for one claim of the claims table: the table's
    verdict on the spec's design and in how many designs the claim holds by the screen and by
    the confirmation ("" when the design-sensitivity section has no such claim)."""
    row = _section_row(section, name, key)
    if row is None:
        return ""
    parts = []
    if holds is not None:
        parts.append(f"{'holds' if holds else 'fails'} in the spec's design")
    screened = share(row["holds_in"], row["of"])
    if screened:
        parts.append(f"screen: holds in {screened} designs")
    elif not row["screened"]:
        parts.append("not screened (needs episodes)")
    confirmed = share(row["confirmed_holds_in"], row["confirmed_of"])
    if confirmed:
        parts.append(f"confirmed: holds in {confirmed}")
    return "; ".join(parts)


#: The columns of the validating-test choice table (``check``).
CHOICE_HEADER = ("tests", "test", "max_s P(v|s) in the sources", "at", "smallest separation (its pairs)", "added")


def _number(x: Fraction | None) -> str:
    return "-" if x is None else f"{float(x):.4g}"


def choice_rows(comparison: ChoiceComparison) -> list[list[str]]:
    """One row per chosen, hand-coded and oracle test (:data:`CHOICE_HEADER`)."""
    rows = []
    for label, choice in (("chosen (separation)", comparison.chosen), ("oracle (yardstick)", comparison.oracle)):
        for c in choice.chosen:
            rows.append([label, c.text, _number(c.bound), c.state, _number(c.separation), _number(c.gain)])
        if label.startswith("chosen"):
            rows += [["hand-coded (spec)", b.test, _number(b.bound), b.state, "", ""] for b in comparison.hand_coded]
    return rows


def choice_summary(comparison: ChoiceComparison) -> str:
    """The comparison in one sentence: which tests are in use and both sets' smallest separation."""
    chosen = comparison.chosen
    text = (
        f"validating tests in use: {'chosen' if comparison.in_use == 'auto' else 'the spec' + chr(39) + 's'}; "
        f"smallest separation of source states with disjoint optimal actions: "
        f"hand-coded {_number(comparison.hand_coded_separation)}, chosen {_number(comparison.chosen_separation)} "
        f"({chosen.candidates} candidates up to {chosen.max_length} steps, {chosen.pairs} pairs"
        + (f", {chosen.unseparable} no test separates" if chosen.unseparable else "")
        + f", {comparison.seconds:.2f} s); the oracle row is {comparison.oracle.label}"
    )
    return text


def mapping_rows(mappings: Sequence[tuple[str, Any]]) -> list[list[str]]:
    """One row per source of ``CheckTransfer.mappings`` (a ``MappingChoice`` or None: by name)."""
    rows = []
    for name, choice in mappings:
        if choice is None:
            rows.append([name, "identity (by name)", "-", "-", "-"])
            continue
        moved = ", ".join(f"{x}->{y}" for x, y in choice.mapping.actions if x != y) or "unchanged"
        distance = f"D = {choice.distance:.4g} (λ = {choice.discount})"
        rows.append([name, choice.label, moved, "proved" if choice.equivalent else "no", distance])
    return rows


def coverage_lines(coverage: Any) -> list[str]:
    """The exact coverage of ``CheckTransfer.coverage`` in words, by name then mapped."""

    def listed(items: Sequence[Any]) -> str:
        return ", ".join(f"{u.state} ({'/'.join(u.optimal)})" for u in items) or "none"

    return [
        f"target states whose optimal actions no source offers (exact MDPs, {coverage.states} states): "
        f"by name {len(coverage.identity)} [{listed(coverage.identity)}], sources offer "
        f"{' '.join(coverage.offered_identity) or 'nothing'}",
        f"under the mappings {len(coverage.mapped)} [{listed(coverage.mapped)}], sources offer "
        f"{' '.join(coverage.offered_mapped) or 'nothing'}",
    ]


def learned_word(learned: Learned, letters: Sequence[int]) -> str:
    """A word of letters ``a·|O| + o`` in the model's names (``a:o a:o ...``; ``ε`` when empty)."""
    n_o = len(learned.observations)
    return " ".join(f"{learned.actions[x // n_o]}:{learned.observations[x % n_o]}" for x in letters) or "ε"
