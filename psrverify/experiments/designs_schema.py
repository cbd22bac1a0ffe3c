"""The shape of a ``designs --json`` file, as data, and the small validator that checks it.

``reproduce --designs FILE`` builds its design-sensitivity section from a JSON file the user
names, so every value the section reads (and passes on to ``results.json`` and
``report.md``) is checked here before use: its type, counts as integers >= 0 (and a count
"k of n" with k <= n), numbers finite, strings where strings go.  A value of the wrong shape
is refused with the JSON path of the first bad value, e.g.
``summary[3].holds_in: expected an integer >= 0, got -1``.

The schema (:data:`DESIGNS`) mirrors the JSON contract of :func:`psrverify.report.designs_json`
(README, "designs").  Keys the section does not know are allowed (a newer writer may add
some); a key it reads is required unless older files lack it (those are ``optional``).

>>> check(Record({"k": ListOf(COUNT)}), {"k": [1, -1]})
Traceback (most recent call last):
...
psrverify.experiments.designs_schema.SchemaError: k[1]: expected an integer >= 0, got -1
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import cast

__all__ = [
    "SchemaError",
    "Schema",
    "Count",
    "Number",
    "Text",
    "Flag",
    "Null",
    "Either",
    "ListOf",
    "MapOf",
    "Record",
    "COUNT",
    "DESIGNS",
    "check",
]

#: Longest value quoted in an error message.
_QUOTE = 60
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class SchemaError(Exception):
    """A value that does not fit the schema: ``path`` (JSON path) and ``message``."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path or "(the top level)"
        self.message = message
        super().__init__(f"{self.path}: {message}")


def _quote(value: object) -> str:
    """``value`` as the error message shows it: a scalar as JSON (at most :data:`_QUOTE`
    characters), a list or an object by its size."""
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return f"an object of {len(value)} keys"
    text = json.dumps(value[: _QUOTE + 1] if isinstance(value, str) else value, allow_nan=True)
    return text if len(text) <= _QUOTE else text[: _QUOTE - 3] + "..."


def _child(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    if _IDENTIFIER.match(key):
        return f"{path}.{key}" if path else key
    return f"{path}[{_quote(key)}]"


class Schema:
    """One node of a schema: :meth:`fits` says whether a value has this shape at its top,
    :meth:`check` also checks what it holds (raising :class:`SchemaError`)."""

    def describe(self) -> str:
        """What is expected, as the error message says it ("an integer >= 0")."""
        raise NotImplementedError

    def fits(self, value: object) -> bool:
        raise NotImplementedError

    def check(self, value: object, path: str) -> None:
        if not self.fits(value):
            raise SchemaError(path, f"expected {self.describe()}, got {_quote(value)}")


@dataclass(frozen=True)
class Count(Schema):
    """An integer >= 0 (a bool is not one; nor is ``3.0``)."""

    def describe(self) -> str:
        return "an integer >= 0"

    def fits(self, value: object) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0


@dataclass(frozen=True)
class Number(Schema):
    """A finite number (an integer or a float; never NaN or an infinity)."""

    def describe(self) -> str:
        return "a finite number"

    def fits(self, value: object) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Text(Schema):
    """A string, matching ``pattern`` (a full match) when given."""

    pattern: str | None = None
    described: str = "a string"

    def describe(self) -> str:
        return self.described

    def fits(self, value: object) -> bool:
        return isinstance(value, str) and (self.pattern is None or re.fullmatch(self.pattern, value) is not None)


@dataclass(frozen=True)
class Flag(Schema):
    """``true`` or ``false``."""

    def describe(self) -> str:
        return "true or false"

    def fits(self, value: object) -> bool:
        return isinstance(value, bool)


@dataclass(frozen=True)
class Null(Schema):
    def describe(self) -> str:
        return "null"

    def fits(self, value: object) -> bool:
        return value is None


@dataclass(frozen=True)
class Either(Schema):
    """The first of ``options`` whose top fits; the value is then checked against it."""

    options: tuple[Schema, ...]

    def describe(self) -> str:
        return " or ".join(o.describe() for o in self.options)

    def fits(self, value: object) -> bool:
        return any(o.fits(value) for o in self.options)

    def check(self, value: object, path: str) -> None:
        super().check(value, path)
        next(o for o in self.options if o.fits(value)).check(value, path)


@dataclass(frozen=True)
class ListOf(Schema):
    """A list of ``item`` values: at least ``min_items``, exactly ``length`` when given."""

    item: Schema
    min_items: int = 0
    length: int | None = None

    def describe(self) -> str:
        if self.length is not None:
            return f"a list of {self.length}"
        return "a non-empty list" if self.min_items else "a list"

    def fits(self, value: object) -> bool:
        return (
            isinstance(value, list)
            and len(value) >= self.min_items
            and (self.length is None or len(value) == self.length)
        )

    def check(self, value: object, path: str) -> None:
        super().check(value, path)
        for i, x in enumerate(cast("list[object]", value)):
            self.item.check(x, _child(path, i))


@dataclass(frozen=True)
class MapOf(Schema):
    """An object whose keys are free (task or fact names) and whose values are ``value``."""

    value: Schema
    min_items: int = 0

    def describe(self) -> str:
        return "a non-empty object" if self.min_items else "an object"

    def fits(self, value: object) -> bool:
        return isinstance(value, dict) and len(value) >= self.min_items

    def check(self, value: object, path: str) -> None:
        super().check(value, path)
        for key, x in cast("dict[str, object]", value).items():
            self.value.check(x, _child(path, key))


@dataclass(frozen=True)
class Record(Schema):
    """An object with ``required`` and ``optional`` keys (others are allowed and not read);
    ``at_most``: pairs (k, n) of keys whose values, when both are numbers, have k <= n."""

    required: Mapping[str, Schema]
    optional: Mapping[str, Schema] = field(default_factory=dict)
    at_most: tuple[tuple[str, str], ...] = ()

    def describe(self) -> str:
        return "an object"

    def fits(self, value: object) -> bool:
        return isinstance(value, dict)

    def check(self, value: object, path: str) -> None:
        super().check(value, path)
        obj = cast("dict[str, object]", value)
        missing = [k for k in self.required if k not in obj]
        if missing:
            raise SchemaError(path, f"lacks {', '.join(missing)} (expected what 'designs --json' writes)")
        for key, schema in (*self.required.items(), *self.optional.items()):
            if key in obj:
                schema.check(obj[key], _child(path, key))
        for k, n in self.at_most:
            low, high = obj.get(k), obj.get(n)
            if isinstance(low, int) and isinstance(high, int) and low > high:
                raise SchemaError(_child(path, k), f"{k} {low} is more than {n} {high}")


def check(schema: Schema, value: object) -> None:
    """Raise :class:`SchemaError` at the first value of ``value`` that does not fit ``schema``."""
    schema.check(value, "")


def _nullable(schema: Schema) -> Either:
    return Either((schema, Null()))


COUNT = Count()
_NUMBER = Number()
_TEXT = Text()
_FLAG = Flag()
_VERDICT = _nullable(_FLAG)
_INTERVAL = ListOf(_NUMBER, length=2)
_MAZE = ListOf(_TEXT, min_items=1)
#: a claim's verdict in one design (the screen's ``claims``, the confirmation's ``confirmed``)
_CLAIMS = _nullable(ListOf(Record({"claim": _TEXT, "holds": _VERDICT}, {"measured": _TEXT})))
_DESIGN = Record(
    {"tasks": MapOf(_MAZE, min_items=1)},
    {
        "index": COUNT,
        "probe_state": _nullable(_TEXT),
        "claims": _CLAIMS,
        "confirmed": _CLAIMS,
        "methods": _nullable(
            ListOf(Record({"method": _TEXT, "converged": _VERDICT}, {"mean": _NUMBER, "ci95": _INTERVAL}))
        ),
        "uncovered": _nullable(COUNT),
    },
)
_SUMMARY_ROW = Record(
    {"claim": _TEXT},
    {
        "screened": _FLAG,
        **{
            key: _nullable(COUNT)
            for key in (
                "holds_in", "of", "screened_holds_in", "screened_of",
                "confirmed_holds_in", "confirmed_of", "agree", "compared",
            )
        },
        "screened_interval95": _nullable(_INTERVAL),
        "confirmed_interval95": _nullable(_INTERVAL),
        "spec_design": _VERDICT,
    },
    at_most=(
        ("holds_in", "of"), ("screened_holds_in", "screened_of"),
        ("confirmed_holds_in", "confirmed_of"), ("agree", "compared"),
    ),
)
_METHOD_ROW = Record(
    {"method": _TEXT, "converged_in": COUNT, "of": COUNT},
    {
        "validating": _TEXT,
        "offsets": _TEXT,
        "mapping": _TEXT,
        "rate": _nullable(_NUMBER),
        "interval95": _nullable(_INTERVAL),
    },
    at_most=(("converged_in", "of"),),
)
_CONFIRMATION = Record(
    {
        "sample": COUNT,
        "seed": COUNT,
        "sampling": _TEXT,
        "trials": COUNT,
        "episodes": COUNT,
        "population": COUNT,
        "generations": COUNT,
        "source_policy": _TEXT,
        "offsets": _TEXT,
    },
    {"requested": COUNT, "reference_episodes": COUNT, "fitness": _TEXT, "indicative": _FLAG, "resumed": COUNT},
)
_SCREEN = Record(
    {},
    {"screened": _FLAG, "offsets": _nullable(_TEXT), "source_policy": _nullable(_TEXT), "fitness": _nullable(_TEXT)},
)
#: The whole ``designs --json`` document, as ``reproduce --designs`` reads it.
DESIGNS = Record(
    {
        "spec": _TEXT,
        "box": Text(r"[1-9][0-9]{0,3}x[1-9][0-9]{0,3}", "a box such as \"4x4\""),
        "enumerated": MapOf(COUNT),
        "consistent": MapOf(COUNT),
        "eliminated_by": MapOf(MapOf(COUNT)),
        "total_designs": COUNT,
        "designs": ListOf(_DESIGN),
        "summary": ListOf(_SUMMARY_ROW),
    },
    {
        "spec_sha256": _nullable(Text(r"[0-9a-f]{64}", "a sha256 as 64 lower-case hex digits")),
        "listed_designs": COUNT,
        "methods": _nullable(ListOf(_METHOD_ROW)),
        "confirmation": _nullable(_CONFIRMATION),
        "screen": _nullable(_SCREEN),
        "not_done": ListOf(_TEXT),
        "spec_design": _nullable(
            Record({"tasks": MapOf(_MAZE, min_items=1)}, {"probe_state": _nullable(_TEXT), "claims": _CLAIMS,
                                                         "uncovered": _nullable(COUNT)})
        ),
        "uncovered_designs": _nullable(Record({"with_uncovered": COUNT, "of": COUNT}, at_most=(("with_uncovered", "of"),))),
        "seconds": MapOf(_NUMBER),
    },
)
