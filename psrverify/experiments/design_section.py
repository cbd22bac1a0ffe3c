"""``reproduce``'s design-sensitivity section: each claim over the designs the paper's text allows.

The section is built from the JSON of ``designs`` (:meth:`DesignSweep.to_json
<psrverify.experiments.designs.DesignSweep.to_json>`), either read from a file
(``reproduce --designs FILE``: a sweep is minutes to hours, so it is run once and reused)
or from a sweep ``reproduce`` runs itself (``--design-box RxC``).  It keeps, per claim,
the screen's and the confirmation's counts and whether the claim holds in the spec's own
design; which fact eliminated how many candidates; and a few designs drawn as mazes,
where a claim holds and where it fails (by the confirmation where one was run, else by
the screen).  ``keys`` maps each ``paper:`` key of the claims table to the section's claim
name, so the claims table can say how representative the spec's design is.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Mapping, Sequence
from typing import Any

from psrverify.errors import PsrVerifyError
from psrverify.experiments.confirm import SCREEN_NAMES
from psrverify.experiments.designs_schema import DESIGNS, SchemaError, check

__all__ = [
    "REPRODUCE_CONFIRM",
    "QUICK_CONFIRM",
    "MAX_DRAWN",
    "MAX_BYTES",
    "read_designs",
    "design_section",
]

#: Designs ``reproduce --design-box`` confirms by default (``--quick``: :data:`QUICK_CONFIRM`).
REPRODUCE_CONFIRM = 2
QUICK_CONFIRM = 1
#: Designs drawn as mazes in the section, at most.
MAX_DRAWN = 6

#: The largest designs JSON read (SET-2's 4x4 sweep with 40 confirmed designs is 0.4 MB).
MAX_BYTES = 64 << 20
_FLAG = "--designs"


def read_designs(path: str, spec_name: str, spec_sha256: str) -> dict[str, Any]:
    """The JSON ``designs --json`` wrote, checked before use (errors name ``--designs``): a
    regular file of at most :data:`MAX_BYTES` bytes, UTF-8 JSON, of the shape
    :data:`~psrverify.experiments.designs_schema.DESIGNS` (the JSON path of the first bad
    value), written for the spec called ``spec_name`` whose file has the sha256
    ``spec_sha256`` (a file without ``spec_sha256``, of a release before it, is refused too)."""
    data = _parse(path, _read(path))
    try:
        check(DESIGNS, data)
    except SchemaError as err:
        raise PsrVerifyError(f"{path}: {err}", where=_FLAG) from None
    if data["spec"] != spec_name:
        raise PsrVerifyError(
            f"{path!r} was written for spec {_short(data['spec'])}, not {spec_name!r}; run 'designs' on this spec",
            where=_FLAG,
        )
    if data.get("spec_sha256") is None:
        raise PsrVerifyError(
            f"{path!r} has no spec_sha256 (it was written before designs files named their spec's content), so it "
            "cannot be told from a file of an edited spec; run 'designs' on this spec again",
            where=_FLAG,
        )
    if data["spec_sha256"] != spec_sha256:
        raise PsrVerifyError(
            f"{path!r} was written for another version of spec {spec_name!r} (its spec_sha256 is "
            f"{data['spec_sha256'][:12]}..., this spec file's is {spec_sha256[:12]}...); run 'designs' on this spec",
            where=_FLAG,
        )
    return data


def _short(text: str) -> str:
    return repr(text) if len(text) <= 60 else repr(text[:57] + "...")


def _read(path: str) -> str:
    """The file's text: a regular file (after symlinks) of at most :data:`MAX_BYTES` bytes,
    opened without blocking (a FIFO is refused, not waited on), UTF-8."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise PsrVerifyError(f"cannot read the designs JSON {path!r}: {err.strerror or err}", where=_FLAG) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise PsrVerifyError(f"{path!r} is not a regular file", where=_FLAG)
        if info.st_size > MAX_BYTES:
            raise PsrVerifyError(f"{path!r} has {info.st_size} bytes, more than {MAX_BYTES}", where=_FLAG)
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise PsrVerifyError(f"cannot read the designs JSON {path!r}: {err.strerror or err}", where=_FLAG) from None
    finally:
        os.close(fd)
    if len(data) > MAX_BYTES:
        raise PsrVerifyError(f"{path!r} grew past {MAX_BYTES} bytes while read", where=_FLAG)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise PsrVerifyError(f"{path!r} is not UTF-8 ({err.reason} at byte {err.start})", where=_FLAG) from None


def _parse(path: str, text: str) -> dict[str, Any]:
    def constant(name: str) -> None:
        raise PsrVerifyError(f"{path!r} holds {name}, which 'designs --json' never writes", where=_FLAG)

    try:
        data = json.loads(text, parse_constant=constant)
    except RecursionError:
        raise PsrVerifyError(f"{path!r} is nested too deeply for a designs JSON", where=_FLAG) from None
    except ValueError as err:
        raise PsrVerifyError(f"{path!r} is not JSON ({err}); expected what 'designs --json' writes", where=_FLAG) from None
    if not isinstance(data, dict):
        raise PsrVerifyError(f"{path!r} holds a {type(data).__name__}, not the object 'designs --json' writes", where=_FLAG)
    return data


def _row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A summary row in today's shape (older files have only ``holds_in`` / ``of``)."""
    screened = row.get("screened", True)
    return {
        "claim": row["claim"],
        "screened": screened,
        "holds_in": row.get("screened_holds_in", row.get("holds_in")) if screened else None,
        "of": row.get("screened_of", row.get("of")) if screened else None,
        "confirmed_holds_in": row.get("confirmed_holds_in"),
        "confirmed_of": row.get("confirmed_of"),
        "agree": row.get("agree"),
        "compared": row.get("compared"),
        "spec_design": row.get("spec_design"),
    }


def _verdicts(design: Mapping[str, Any], key: str) -> dict[str, bool | None]:
    return {c["claim"]: c["holds"] for c in design.get(key) or ()}


def _examples(designs: Sequence[Mapping[str, Any]], claims: Sequence[str]) -> list[dict[str, Any]]:
    """Per claim the first design where it holds and the first where it fails: by the
    confirmation where a confirmed design shows it, else by the screen (``judged_by`` per side)."""
    out = []
    for claim in claims:
        entry: dict[str, Any] = {"claim": claim}
        for side, wanted in (("holds", True), ("fails", False)):
            entry[side] = None
            entry[f"{side}_judged_by"] = None
            for key, by in (("confirmed", "confirmation"), ("claims", "screen")):
                found = next((d for d in designs if _verdicts(d, key).get(claim) is wanted), None)
                if found is not None:
                    entry[side] = int(found.get("index", -1))
                    entry[f"{side}_judged_by"] = by
                    break
        if entry["holds"] is not None or entry["fails"] is not None:
            out.append(entry)
    return out


def design_section(data: Mapping[str, Any], *, source: str) -> dict[str, Any]:
    """The section from a designs JSON: counts per claim, eliminations, and the designs drawn
    (at most :data:`MAX_DRAWN`, the examples' designs in claim order)."""
    rows = [_row(r) for r in data["summary"]]
    designs = list(data["designs"])
    examples = _examples(designs, [str(r["claim"]) for r in rows])
    by_index = {int(d.get("index", i)): d for i, d in enumerate(designs)}
    drawn: list[int] = []
    for e in examples:
        for which in ("holds", "fails"):
            n = e[which]
            if n is not None and n not in drawn and len(drawn) < MAX_DRAWN:
                drawn.append(n)
    return {
        "source": source,
        "spec": data["spec"],
        "spec_sha256": data.get("spec_sha256"),
        "box": data["box"],
        "total_designs": data["total_designs"],
        "enumerated": dict(data["enumerated"]),
        "consistent": dict(data["consistent"]),
        "eliminated_by": {t: dict(v) for t, v in data["eliminated_by"].items()},
        "claims": rows,
        "screen": data.get("screen"),
        "confirmation": data.get("confirmation"),
        "examples": examples,
        "drawn": [
            {"index": n, "tasks": by_index[n]["tasks"], "probe_state": by_index[n].get("probe_state")}
            for n in drawn
            if n in by_index
        ],
        "not_done": list(data.get("not_done", ())),
        "keys": dict(SCREEN_NAMES),
        # each transfer method's convergence over the confirmed designs (``designs --methods``)
        "methods": [dict(row) for row in data.get("methods") or ()],
    }
