"""The Markdown reports: ``report.md`` of ``check --out`` and of ``reproduce``."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from psrverify.numeric import short
from psrverify.report.future_work import future_work_markdown
from psrverify.report.provenance import provenance
from psrverify.report.text import (
    CHOICE_HEADER,
    CONTROL_TITLES,
    MAPPING_HEADER,
    POLICIES,
    POLICY_TITLES,
    TRANSFER_TITLES,
    choice_rows,
    choice_summary,
    count_or_dash,
    coverage_lines,
    format_return,
    mapping_rows,
    mazes_side_by_side,
    representativeness,
)

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from psrverify.experiments.similarity import StateSimilarity
    from psrverify.experiments.sweeps import TrialSummary
    from psrverify.results import CheckRun, Reproduction

__all__ = [
    "Markup",
    "md_text",
    "md_code",
    "md_code_block",
    "md_source",
    "md_table",
    "check_markdown",
    "DECISION_HEADER",
    "reproduce_markdown",
    "design_markdown",
]


class Markup(str):
    """Text already in Markdown (the report's own emphasis): :func:`md_table` keeps it as it is."""


_HTML = {"&": "&amp;", "<": "&lt;", ">": "&gt;"}
_SPECIALS = re.compile(r"[&<>|`\\]|\](?=[(\[])|\r\n|[\r\n]")


def _escaped(match: re.Match[str]) -> str:
    text = match.group()
    if text in _HTML:
        return _HTML[text]
    if text in ("\r\n", "\r", "\n"):
        return " "
    return "\\" + text


def md_text(value: object) -> str:
    """Text from the input (a name, a claim, a measured value, a message) as literal Markdown:
    ``<``, ``>`` and ``&`` as HTML entities (no tag, no entity), ``|``, backticks and
    backslashes escaped (no cell break, no code span), ``](``/``][`` broken (no link), and
    newlines as spaces (no new block).  Text that is :class:`Markup` is kept as it is.

    >>> md_text('<img src=x onerror=alert(1)> | [a](javascript:x) `b`')
    '&lt;img src=x onerror=alert(1)&gt; \\\\| [a\\\\](javascript:x) \\\\`b\\\\`'
    """
    if isinstance(value, Markup):
        return str(value)
    return _SPECIALS.sub(_escaped, str(value))


def md_code(value: object) -> str:
    """``value`` as an inline code span, whatever backticks it holds (a longer fence), on one line."""
    text = re.sub(r"\r\n|[\r\n]", " ", str(value))
    fence = "`" * (max((len(run) for run in re.findall("`+", text)), default=0) + 1)
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def md_source(value: object) -> str:
    """Where a section came from (``reproduce``'s ```--designs FILE``` or ```--design-box RxC```):
    a code span when the text is one, else literal text."""
    text = str(value)
    if len(text) >= 2 and text[0] == text[-1] == "`":
        return md_code(text[1:-1])
    return md_text(text)


def md_code_block(lines: Sequence[str]) -> list[str]:
    """``lines`` as a fenced code block whose fence no line can close."""
    longest = max((len(run) for line in lines for run in re.findall("`+", line)), default=0)
    fence = "`" * max(3, longest + 1)
    return [fence, *lines, fence]


def _provenance_markdown(info: Mapping[str, object]) -> list[str]:
    deps = info["dependencies"]
    assert isinstance(deps, Mapping)
    lines = [
        f"psrverify {info['psrverify']}, Python {info['python']}; "
        + ", ".join(f"{k} {v}" for k, v in deps.items())
        + ".",
        "",
        f"Regenerate with {md_code(info['command'])} (from the folder it was run in).",
    ]
    if info["reduced"]:
        lines += ["", "**Reduced run** (`--quick`): fewer trials and episodes; verdicts are indicative only."]
    if info["partial"]:
        stopped = info.get("stopped")
        why = f" ({md_text(stopped)})" if stopped else ""
        lines += ["", f"**Partial results**: the run was interrupted or a sweep failed{why}; only finished parts are here."]
    return lines


def _partial_markdown(result: Reproduction) -> list[str]:
    """What a stopped run finished and what it did not (nothing for a complete run)."""
    stopped = result.stopped
    if stopped is None:
        return []
    lines = [
        "",
        "## Partial run",
        "",
        f"Stopped during {md_text(stopped.during)}: {md_text(stopped.message)}."
        + (" The worker's traceback is in `results.json` (`stopped.traceback`)." if stopped.traceback else ""),
        "Each table and figure below covers only what finished; a sweep setting counts once every trial of it "
        "finished, and a figure or `.dat` table is written only when its whole sweep (and, for a figure, "
        "the references) finished.",
        "",
        "Finished:",
        "",
        *([f"- {md_text(name)}" for name in result.finished] or ["- nothing"]),
        "",
        "Not finished:",
        "",
        *[f"- {md_text(name)}" for name in result.missing],
    ]
    return lines


def _md_cell(value: object) -> str:
    return md_text(value)


def md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(map(_md_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in rows]
    return "\n".join(lines)


def check_markdown(run: CheckRun, info: Mapping[str, object] | None = None) -> str:
    """``report.md`` of ``check --out``."""
    parts = [f"# psrverify check: {md_text(run.source)}", "", f"Seed {run.seed}. Verdict: {'PASS' if run.passed else 'FAIL'}.", ""]
    parts += [*_provenance_markdown(info or provenance()), ""]
    parts.append(
        md_table(
            ["task", "role", "|S|", "|A|", "|O|", "rank", "ADL rank", "float rank", "core tests"],
            [
                [r.name, r.role or "-", r.pomdp.n_states, r.pomdp.n_actions, r.pomdp.n_observations,
                 r.discovery.rank, r.adl_rank, r.float_rank, ", ".join(r.core_tests)]
                for r in run.tasks
            ],
        )
    )
    parts += ["", "## Checks", ""]
    parts.append(
        md_table(
            ["task", "check", "result", "detail"],
            [[r.name, c.name, "PASS" if c.passed else "FAIL", c.detail] for r in run.tasks for c in r.checks],
        )
    )
    if run.planning:
        parts += ["", "## Planning (mean return [95% CI])", ""]
        parts.append(
            md_table(
                ["task", *(POLICY_TITLES[p] for p in POLICIES), "MDP exact"],
                [
                    [name, *(format_return(plan.returns[p]) for p in POLICIES), f"{plan.mdp_expected:.2f}"]
                    for name, plan in run.planning.items()
                ],
            )
        )
    if run.transfer is not None:
        parts += ["", "## Transfer (mean return [95% CI])", ""]
        parts.append(
            md_table(["method", "return"], [[key, format_return(getattr(run.transfer, key))] for key in TRANSFER_TITLES])
        )
        if run.transfer.mappings:
            parts += ["", "## Sources' mappings into the target's letters", ""]
            parts.append(md_table(list(MAPPING_HEADER), mapping_rows(run.transfer.mappings)))
        if run.transfer.coverage is not None:
            parts += ["", "## Coverage of the target's optimal actions", ""]
            parts += [f"- {md_text(line)}" for line in coverage_lines(run.transfer.coverage)]
        comparison = run.transfer.validating_choice
        if comparison is not None:
            parts += ["", "## Validating tests: chosen, hand-coded, oracle (exact)", ""]
            parts += [md_table(CHOICE_HEADER, choice_rows(comparison)), "", md_text(choice_summary(comparison))]
    return "\n".join(parts) + "\n"


def _summary(value: TrialSummary | None) -> str:
    if value is None:
        return "not finished"
    lo, hi = value.ci95
    return f"{value.mean:.2f} [{lo:.2f}, {hi:.2f}]"


def _decision_rows(decision: StateSimilarity) -> list[list[object]]:
    return [
        [
            decision.label,
            m.source,
            m.offset,
            f"{m.similarity:.4g}",
            f"{m.probability:.4g}",
            f"{m.dot:.4g}",
            f"{m.correlation:.3f}",
            f"{m.cosine:.3f}",
            m.action,
            f"{m.exhaustive_offset} ({m.exhaustive_similarity:.4g})",
            "*" if m.source == decision.chosen else "",
        ]
        for m in decision.matches
    ]


DECISION_HEADER = [
    "state", "source", "history offset", "similarity", "P(offset)", "dot", "correlation", "cosine",
    "action", "exhaustive optimum (similarity)", "chosen",
]


def reproduce_markdown(result: Reproduction, info: Mapping[str, object] | None = None) -> str:
    """``report.md`` of ``reproduce``: the claims table first, then every figure's numbers."""
    sweeps = result.sweeps
    parts = [
        f"# psrverify reproduce: {md_text(result.spec_name)}",
        "",
        f"Seed {result.seed}; {sweeps.trials} trials x {sweeps.episodes} episodes per setting; "
        f"{sweeps.workers} worker(s); {result.seconds:.0f} s. Fitness variant of the sweeps: "
        f"`{sweeps.fitness}`.",
        "",
        *_provenance_markdown(info or provenance()),
        *_partial_markdown(result),
        "",
        *_claims_markdown(result),
        *_mappings_markdown(result),
        "",
        *design_markdown(result.designs),
        "",
        *future_work_markdown(result.future_work),
        "",
        *_returns_markdown(result),
        "",
        f"## Fig. 4: return against generations (population {sweeps.fixed_population})",
        "",
        md_table(["generations", "return"], [[p.generations, _summary(p.result)] for p in sweeps.generations]),
        "",
        f"## Fig. 5: return against population ({sweeps.fixed_generations} generations)",
        "",
        md_table(["population", "return"], [[p.population, _summary(p.result)] for p in sweeps.population]),
        "",
        "## Decisions at the start and at the probe state (the paper's red dot)",
        *_decisions_markdown(result),
        *_diagnostics_markdown(result),
    ]
    return "\n".join(parts) + "\n"


def _mappings_markdown(result: Reproduction) -> list[str]:
    """The sources' mappings into the target's letters, when one was chosen."""
    if all(choice is None for _, choice in result.mappings):
        return []
    return ["", "## Sources' mappings into the target's letters", "", md_table(list(MAPPING_HEADER), mapping_rows(result.mappings))]


def _claims_markdown(result: Reproduction) -> list[str]:
    """The claims table, with how representative the spec's design is when designs were run."""
    over = ["over designs"] if result.designs else []
    return [
        "## Claims of the paper against this run",
        "",
        md_table(
            ["claim", "paper", "measured", "holds", "note", *over],
            [
                [
                    c.name, c.paper_value, c.measured, {True: "yes", False: Markup("**no**"), None: "-"}[c.holds], c.note,
                    *([representativeness(result.designs, c.name, c.key, c.holds)] if result.designs else []),
                ]
                for c in result.claims
            ],
        ),
    ]


def _returns_markdown(result: Reproduction) -> list[str]:
    """Every method's return in the target at the fixed setting, Algorithm 3's time, the warnings."""
    sweeps = result.sweeps
    at = f"P={sweeps.fixed_population}, G={sweeps.fixed_generations}"
    rows = [
        ["target CMAC Q-learning", _summary(sweeps.target_q_learning)],
        ["core-test projection (Alg. 2)", _summary(sweeps.core_test_projection)],
        *[[f"validating-test projection (Alg. 3), {v} fitness, {at}", _summary(s)] for v, s in sweeps.variants],
        *[
            [f"control: {CONTROL_TITLES.get(name, name)} ({sweeps.fitness}, {at})", _summary(value)]
            for name, value in sweeps.controls
        ],
        ["PBVI", _summary(sweeps.pbvi)],
        ["random", _summary(sweeps.random)],
        ["MDP bound (exact expected return)",
         "not computed" if sweeps.mdp_expected_return is None else f"{sweeps.mdp_expected_return:.2f}"],
    ]
    return [
        "## Returns in the target (mean of trial means [95% CI across trials])",
        "",
        md_table(["method", "return"], rows),
        "",
        "Algorithm 3 decision time: "
        + ("not measured (no trial at the fixed setting finished)." if math.isnan(sweeps.decision_ms) else
           f"{sweeps.decision_ms:.2f} ms per decision (amortised over episodes run in lockstep)."),
        *(["", *[f"**Warning**: {md_text(w)}" for w in result.warnings]] if result.warnings else []),
    ]


def _decisions_markdown(result: Reproduction) -> list[str]:
    """The decisions at the start and the probe state, then Fig. 3, in every fitness variant."""
    parts: list[str] = []
    for variant, start, probe in result.by_variant:
        parts += ["", f"Fitness {md_code(variant)}:", ""]
        rows = _decision_rows(start) + (_decision_rows(probe) if probe is not None else [])
        parts.append(md_table(DECISION_HEADER, rows))
    for fig3 in result.similarity:
        parts += ["", f"## Fig. 3: similarity by target state ({md_code(fig3.fitness)} fitness)", ""]
        parts.append(
            md_table(
                ["state", "cell", *fig3.sources, "chosen", "action"],
                [
                    [s.label, s.state, *(f"{m.similarity:.4g}" for m in s.matches), s.chosen, s.action]
                    for s in fig3.states
                ],
            )
        )
    return parts


def _diagnostics_markdown(result: Reproduction) -> list[str]:
    """The exact diagnostics: the discriminability bounds and the validating tests' probabilities."""
    parts: list[str] = []
    if result.discriminability:
        parts += [
            "",
            "## Discriminability: max over beliefs of P(v | b) = max over states (exact; DESIGN gap 5)",
            "",
            md_table(
                ["task", "role", "test", "bound", "≈", "at state"],
                [
                    [d.task, d.role or "-", b.test, short(b.bound), f"{b.value:.4g}", b.state]
                    for d in result.discriminability
                    for b in d.bounds
                ],
            ),
        ]
    parts += ["", "## Validating tests: exact probability from each task's start", ""]
    parts.append(
        md_table(
            ["test", "task", "probability", "≈"],
            [[p.test, p.task, str(p.probability), f"{p.value:.4g}"] for p in result.probabilities],
        )
    )
    return parts


def design_markdown(section: Mapping[str, Any] | None) -> list[str]:
    """The design-sensitivity section of ``report.md`` (lines), or a line saying how to get one."""
    if not section:
        return [
            "## Design sensitivity",
            "",
            "Not run: give `reproduce --designs FILE` (a JSON written by `designs --json`) or "
            "`--design-box RxC` to report each claim over every design the spec's facts allow.",
        ]
    lines = [
        "## Design sensitivity: each claim over every design the spec's facts allow",
        "",
        _design_summary(section),
        "",
        md_table(
            ["claim", "spec's design (screen)", "screen: holds in", "confirmed: holds in", "screen agrees with confirmation"],
            [
                [
                    r["claim"],
                    {True: "holds", False: "fails", None: "-"}[r.get("spec_design")],
                    count_or_dash(r["holds_in"], r["of"]) if r["screened"] else "not screened (needs episodes)",
                    count_or_dash(r["confirmed_holds_in"], r["confirmed_of"]),
                    f"{r['agree']} of {r['compared']}" if r.get("compared") else "-",
                ]
                for r in section["claims"]
            ],
        ),
        "",
        "Which fact eliminated how many candidates (the first failing fact, cheapest first):",
        "",
        _eliminated_table(section),
        *_drawn_designs(section),
    ]
    for item in section.get("not_done", ()):
        lines += ["", f"Not done: {md_text(item)}."]
    return lines


def _design_summary(section: Mapping[str, Any]) -> str:
    """One paragraph: how many designs, how they were screened and how confirmed (every value
    read from the designs JSON escaped: it is input)."""
    conf = {k: md_text(v) for k, v in (section.get("confirmation") or {}).items()}
    screen = {k: md_text(v) for k, v in (section.get("screen") or {}).items() if v}
    return (
        f"{md_text(section['total_designs'])} designs in a {md_text(section['box'])} box "
        f"(from {md_source(section['source'])}). "
        f"Screen: {screen.get('offsets') or 'not run'}, {screen.get('source_policy') or ''}"
        f"{', fitness ' + screen['fitness'] if screen.get('fitness') else ''}. "
        + (
            f"Confirmation: {conf['sample']} design(s) drawn at random ({conf['sampling']}) (seed {conf['seed']}), "
            f"{conf['offsets']} (population {conf['population']}, {conf['generations']} generations), "
            f"{conf['source_policy']}, {conf['trials']} trials x {conf['episodes']} episodes"
            + (" (indicative: fewer trials than the paper's)" if (section.get("confirmation") or {}).get("indicative") else "")
            + "."
            if conf
            else "No design was confirmed."
        )
    )


def _eliminated_table(section: Mapping[str, Any]) -> str:
    """Per task: mazes placed in the box, consistent with its facts, and what eliminated the others."""
    return md_table(
        ["task", "placed in the box", "consistent", "eliminated by"],
        [
            [
                task,
                n,
                section["consistent"].get(task, 0),
                "; ".join(
                    f"{fact}: {k}"
                    for fact, k in sorted(section["eliminated_by"].get(task, {}).items(), key=lambda x: -x[1])
                ),
            ]
            for task, n in section["enumerated"].items()
        ],
    )


def _drawn_designs(section: Mapping[str, Any]) -> list[str]:
    """The designs drawn as mazes, and for each claim one where it holds and one where it fails."""
    drawn = {d["index"]: d for d in section.get("drawn", ())}
    if not drawn:
        return []
    lines = ["", "Designs drawn as mazes, where a claim holds and where it fails:", ""]
    for e in section.get("examples", ()):
        refs = [f"{w} in design {md_text(e[w])} (by the {md_text(e[w + '_judged_by'])})"
                for w in ("holds", "fails") if e[w] is not None]
        lines.append(f"- {md_text(e['claim'])}: {'; '.join(refs)}")
    for n, d in drawn.items():
        probe = f"probe state {md_text(d['probe_state'])}" if d["probe_state"] else "no probe state"
        lines += ["", f"Design {md_text(n)} ({probe}):", "", *md_code_block(mazes_side_by_side(d["tasks"]))]
    return lines
