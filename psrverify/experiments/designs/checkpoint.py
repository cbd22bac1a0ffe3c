"""A confirmation checkpoint: the designs a sweep has confirmed so far, kept on disk so that a
long confirmation (``designs --confirm 200 --methods all`` is hours) survives an interrupt, a
killed machine or the end of a working day, and resumes where it stopped.

The checkpoint is one JSON object, rewritten atomically after every confirmed design
(:func:`psrverify.io.write_atomic`: a reader or a crash sees the old file or the new one, never
half of one)::

    {"format": "psrverify-confirm-checkpoint/1",
     "key": {...what the results depend on...},
     "designs": [{"design": 1234,
                  "claims": [[claim, holds, measured], ...],
                  "methods": [[method, converged, mean, [low, high]], ...]}, ...]}

``key`` (:func:`checkpoint_key`) names everything a confirmed design's numbers depend on: the
spec file's bytes, the command's arguments that change the run, the seed, and the code that
computes them (a sha256 over the package's source files, numpy's version).  A run resumes from
a checkpoint only when its key is the same, field by field; otherwise it is refused (exit 2,
naming the first field that differs), so numbers of two versions are never mixed.  Each design
keeps its place in the sample and its own seed (``confirm.confirm_jobs``), so a resumed sweep
writes the JSON an uninterrupted one writes (``tests/unit/test_checkpoint.py`` checks it).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from psrverify.errors import PsrVerifyError
from psrverify.experiments.designs.claims import DesignClaim
from psrverify.experiments.designs.records import MethodOutcome
from psrverify.io import write_atomic

__all__ = ["FORMAT", "MAX_BYTES", "Checkpoint", "code_fingerprint", "checkpoint_key", "spec_sha256", "open_checkpoint"]

FORMAT = "psrverify-confirm-checkpoint/1"
#: The largest checkpoint read (a design's record is ~2 KB: room for ~30,000 designs).
MAX_BYTES = 64 << 20
_FLAG = "--checkpoint"
#: Longest value quoted in an error message.
_QUOTE = 60

Record = tuple[tuple[DesignClaim, ...], tuple[MethodOutcome, ...]]


def code_fingerprint() -> str:
    """sha256 (hex) over the package's Python sources (path and bytes, in path order), numpy's
    version and Python's major.minor: what a confirmed design's numbers are computed by."""
    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode("utf-8") + b"\0")
        digest.update(path.read_bytes() + b"\0")
    digest.update(f"numpy {np.__version__}; python {sys.version_info[0]}.{sys.version_info[1]}".encode())
    return digest.hexdigest()


def checkpoint_key(spec_path: str | os.PathLike[str], **arguments: object) -> dict[str, object]:
    """The key of a run: the spec file's sha256, ``arguments`` (JSON values: what the command
    was asked, e.g. box, seed, confirm, methods) and :func:`code_fingerprint`."""
    return {"spec_sha256": spec_sha256(spec_path), **arguments, "code_sha256": code_fingerprint()}


def spec_sha256(spec_path: str | os.PathLike[str]) -> str:
    """sha256 (hex) of the spec file's bytes: what identifies a spec's content (a checkpoint's
    key, a designs JSON's ``spec_sha256``)."""
    try:
        return hashlib.sha256(Path(spec_path).read_bytes()).hexdigest()
    except OSError as err:
        raise PsrVerifyError(f"cannot read the spec again: {err.strerror or err}", where=str(spec_path)) from None


def _quote(value: object) -> str:
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= _QUOTE else text[: _QUOTE - 3] + "..."


@dataclass
class Checkpoint:
    """The designs confirmed so far (``done``: by design number) and where to keep them."""

    path: str
    key: Mapping[str, object]
    done: dict[int, Record] = field(default_factory=dict)

    def record(self, design: int, claims: Sequence[DesignClaim], outcomes: Sequence[MethodOutcome]) -> None:
        """Keep one more confirmed design: the whole file rewritten atomically."""
        self.done[int(design)] = (tuple(claims), tuple(outcomes))
        rows = [
            {
                "design": n,
                "claims": [[c.claim, c.holds, c.measured] for c in cl],
                "methods": [[m.method, m.converged, m.mean, [m.ci95[0], m.ci95[1]]] for m in out],
            }
            for n, (cl, out) in sorted(self.done.items())
        ]
        text = json.dumps({"format": FORMAT, "key": dict(self.key), "designs": rows}, allow_nan=False)
        write_atomic(self.path, text + "\n", flag=_FLAG)

    def check_sample(self, wanted: Sequence[int], methods: Sequence[str]) -> None:
        """Refuse records of designs outside this run's sample or of other methods."""
        sample = set(wanted)
        for n, (_, outcomes) in sorted(self.done.items()):
            if n not in sample:
                raise PsrVerifyError(f"design {n} is not in this run's sample of {len(sample)}", where=f"{self.path}: designs")
            names = [m.method for m in outcomes]
            if names != list(methods):
                raise PsrVerifyError(
                    f"design {n} was confirmed with methods {names}, this run measures {list(methods)}",
                    where=f"{self.path}: designs",
                )


def _read(path: str) -> str:
    """The checkpoint's text: a regular file of at most :data:`MAX_BYTES` bytes, UTF-8."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise PsrVerifyError(f"{path!r} is not a regular file", where=_FLAG)
        if info.st_size > MAX_BYTES:
            raise PsrVerifyError(f"{path!r} has {info.st_size} bytes, more than {MAX_BYTES}", where=_FLAG)
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise PsrVerifyError(f"cannot read {path!r}: {err.strerror or err}", where=_FLAG) from None
    if len(data) > MAX_BYTES:
        raise PsrVerifyError(f"{path!r} grew past {MAX_BYTES} bytes while read", where=_FLAG)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise PsrVerifyError(f"{path!r} is not UTF-8 ({err.reason} at byte {err.start})", where=_FLAG) from None


def _parse(path: str, text: str) -> dict[str, Any]:
    try:
        data = json.loads(text, parse_constant=lambda name: _bad_constant(path, name))
    except RecursionError:
        raise PsrVerifyError(f"{path!r} is nested too deeply for a checkpoint", where=_FLAG) from None
    except ValueError as err:
        raise PsrVerifyError(f"{path!r} is not JSON ({err})", where=_FLAG) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise PsrVerifyError(f"{path!r} is not a confirmation checkpoint (format {_quote(got)}, expected {FORMAT!r})", where=_FLAG)
    if not isinstance(data.get("key"), dict) or not isinstance(data.get("designs"), list):
        raise PsrVerifyError(f"{path!r} needs an object 'key' and a list 'designs'", where=_FLAG)
    return data


def _bad_constant(path: str, name: str) -> None:
    raise PsrVerifyError(f"{path!r} holds {name}, which no checkpoint writes", where=_FLAG)


def _check_key(path: str, found: Mapping[str, object], key: Mapping[str, object]) -> None:
    for name in list(key) + [k for k in found if k not in key]:
        if found.get(name) != key.get(name):
            raise PsrVerifyError(
                f"{path!r} was written by another run: its {name} is {_quote(found.get(name))}, this run's is "
                f"{_quote(key.get(name))} (a checkpoint resumes only the same spec, arguments and code: "
                "name another file, or delete this one to start again)",
                where=_FLAG,
            )


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _claim(where: str, row: object) -> DesignClaim:
    if (
        not isinstance(row, list)
        or len(row) != 3
        or not isinstance(row[0], str)
        or not (row[1] is None or isinstance(row[1], bool))
        or not isinstance(row[2], str)
    ):
        raise PsrVerifyError(f"expected [claim, true|false|null, measured], got {_quote(row)}", where=where)
    return DesignClaim(row[0], row[1], row[2])


def _outcome(where: str, row: object) -> MethodOutcome:
    if (
        not isinstance(row, list)
        or len(row) != 4
        or not isinstance(row[0], str)
        or not (row[1] is None or isinstance(row[1], bool))
        or not _is_number(row[2])
        or not isinstance(row[3], list)
        or len(row[3]) != 2
        or not all(_is_number(x) for x in row[3])
    ):
        raise PsrVerifyError(f"expected [method, true|false|null, mean, [low, high]], got {_quote(row)}", where=where)
    return MethodOutcome(row[0], row[1], float(row[2]), (float(row[3][0]), float(row[3][1])))


def _records(path: str, rows: list[object]) -> dict[int, Record]:
    done: dict[int, Record] = {}
    for i, row in enumerate(rows):
        where = f"{path}: designs[{i}]"
        if not isinstance(row, dict) or set(row) != {"design", "claims", "methods"}:
            raise PsrVerifyError("expected an object with keys design, claims, methods", where=where)
        n = row["design"]
        if not isinstance(n, int) or isinstance(n, bool) or n < 0 or n in done:
            raise PsrVerifyError(f"design must be a new integer >= 0, got {_quote(n)}", where=f"{where}.design")
        if not isinstance(row["claims"], list) or not isinstance(row["methods"], list) or not row["methods"]:
            raise PsrVerifyError("claims and methods must be lists (methods not empty)", where=where)
        claims = tuple(_claim(f"{where}.claims[{j}]", c) for j, c in enumerate(row["claims"]))
        outcomes = tuple(_outcome(f"{where}.methods[{j}]", m) for j, m in enumerate(row["methods"]))
        done[n] = (claims, outcomes)
    return done


def open_checkpoint(path: str | os.PathLike[str], key: Mapping[str, object]) -> Checkpoint:
    """The checkpoint at ``path`` for a run of ``key``: empty if there is no file yet (its
    folder must exist), else the designs it holds, read and checked (exit 2 on a file that is
    not a checkpoint of this run)."""
    text_path = os.fspath(path)
    if not os.path.lexists(text_path):
        parent = os.path.dirname(os.path.abspath(text_path))
        if not os.path.isdir(parent):
            raise PsrVerifyError(f"the folder {parent!r} does not exist", where=_FLAG)
        return Checkpoint(text_path, dict(key))
    data = _parse(text_path, _read(text_path))
    _check_key(text_path, data["key"], key)
    return Checkpoint(text_path, dict(key), _records(text_path, data["designs"]))
