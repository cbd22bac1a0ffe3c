"""The JSON Schemas (draft 2020-12) of every JSON document psrverify writes, shipped as package data.

Each ``--json`` document (and ``check``'s and ``reproduce``'s ``results.json``, ``learn
--curve``'s ``learning_curve.json``) names its schema in its ``schema_version`` key, e.g.
``"psrverify-check/1"``; a saved PSR names it in its ``format`` key (``psrverify-psr/2``,
``psrverify-float-psr/1``).  :func:`schema` reads one; :func:`validate` checks a document
against it with the third-party ``jsonschema`` library (a test extra, not a dependency).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import lru_cache
from importlib.resources import files
from typing import Any

from psrverify.errors import InvalidArgument, PsrVerifyError

__all__ = ["VERSIONS", "NAMES", "SchemaViolation", "schema", "schema_version", "validate"]

#: Each schema's name (its file ``<name>.schema.json``) -> the version its documents carry
#: (``schema_version``, or ``format`` for the saved PSRs).
VERSIONS: dict[str, str] = {
    "check": "psrverify-check/1",
    "predict": "psrverify-predict/1",
    "equivalent": "psrverify-equivalent/1",
    "distance": "psrverify-distance/1",
    "learn": "psrverify-learn/1",
    "learning-curve": "psrverify-learning-curve/1",
    "designs": "psrverify-designs/1",
    "reproduce": "psrverify-reproduce/1",
    "psr-check": "psrverify-psr-check/1",
    "psr-predict": "psrverify-psr-predict/1",
    "psr": "psrverify-psr/2",
    "float-psr": "psrverify-float-psr/1",
}

#: The schemas' names, in the order above.
NAMES: tuple[str, ...] = tuple(VERSIONS)


class SchemaViolation(PsrVerifyError):
    """A document does not match its schema (``where``: the JSON path of the first error)."""


def _name(name: object) -> str:
    if not isinstance(name, str) or name not in VERSIONS:
        raise InvalidArgument(f"name: expected one of {', '.join(NAMES)}, got {name!r:.60}")
    return name


def schema_version(name: str) -> str:
    """The version string documents of schema ``name`` carry, e.g. ``"psrverify-check/1"``."""
    return VERSIONS[_name(name)]


@lru_cache(maxsize=None)
def _text(name: str) -> str:
    return files(__name__).joinpath(f"{name}.schema.json").read_text(encoding="utf-8")


def schema(name: str) -> dict[str, Any]:
    """The JSON Schema of the documents ``name`` (one of :data:`NAMES`), a fresh dict each call.

    >>> schema("predict")["properties"]["schema_version"]["const"]
    'psrverify-predict/1'
    """
    loaded: dict[str, Any] = json.loads(_text(_name(name)))
    return loaded


def validate(name: str, document: Mapping[str, Any]) -> None:
    """Check ``document`` against schema ``name``; raise :class:`SchemaViolation` naming the
    first error's JSON path and message.  Needs ``jsonschema`` (``pip install jsonschema``)."""
    try:
        import jsonschema
    except ImportError:  # a test extra: say how to get it
        raise InvalidArgument("validate needs the jsonschema library: pip install jsonschema") from None
    checker = jsonschema.Draft202012Validator(schema(name), format_checker=jsonschema.FormatChecker())
    errors = list(checker.iter_errors(document))
    if errors:
        first = jsonschema.exceptions.best_match(errors)
        path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in first.absolute_path) or "(top level)"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise SchemaViolation(f"{first.message:.200}{more}", where=f"{VERSIONS[name]} {path}")
