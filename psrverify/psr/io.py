"""The saved form of an exact PSR (format ``psrverify-psr/2``): JSON, and its float64
arrays as ``.npz`` beside it.

Format 2 adds ``checksum``: ``"sha256:<hex>"`` of the document without that key, serialised
canonically (keys sorted, no spaces, UTF-8), so an entry edited by hand is reported as *edited*
("the file was changed after it was written"), not as a wrong model. Format 1 files (earlier
releases, no checksum) are still read.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import zipfile
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from psrverify.errors import ModelError, PsrVerifyError
from psrverify.io import MAX_JSON_BYTES, MAX_NPZ_BYTES, read_bounded, read_json, write_atomic
from psrverify.limits import require
from psrverify.notation import format_pairs, format_paper, is_paper_label
from psrverify.numeric import parse_exact
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.model import FloatPSR, LinearPSR, Vector

if TYPE_CHECKING:
    from psrverify.psr.float_io import FloatNamed
from psrverify.validation import is_integer

__all__ = ["PSR_FORMAT", "READ_FORMATS", "content_checksum", "load_any_psr", "psr_to_json", "psr_from_json", "save_psr", "load_psr", "load_psr_arrays", "arrays_path"]

#: The ``"format"`` value of a saved PSR (:func:`save_psr`).
PSR_FORMAT = "psrverify-psr/2"
#: Formats read: format 1 (no checksum) from earlier releases.
READ_FORMATS = ("psrverify-psr/1", PSR_FORMAT)


def content_checksum(doc: dict[str, object]) -> str:
    """``sha256:<hex>`` of ``doc`` without its ``checksum`` key, serialised canonically."""
    body = {k: v for k, v in doc.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def save_psr(
    psr: LinearPSR, path: str | os.PathLike[str], *, source: POMDP | None = None, arrays: bool = True
) -> None:
    """Write the exact PSR as JSON (format ``psrverify-psr/1``, see :func:`psr_to_json`)
    and, with ``arrays``, its float64 arrays beside it (``path.with_suffix('.npz')``).

    ``source`` (the model it was built from) records its fingerprint when the
    PSR does not carry one.  Nothing is written if the float arrays cannot be
    formed (:class:`~psrverify.errors.NumericalError`; pass ``arrays=False``).
    """
    target = Path(path)
    npz = arrays_path(target)
    if arrays and npz == target:
        raise PsrVerifyError("a saved PSR's JSON cannot be named .npz: its float arrays go to FILE.npz",
                             where=str(target))
    text = psr_to_json(psr, source=source)
    blob = _npz_bytes(psr.to_float()) if arrays else None
    write_atomic(target, text)
    if blob is not None:
        write_atomic(npz, blob)


def arrays_path(path: str | os.PathLike[str]) -> Path:
    """Where :func:`save_psr` puts the float arrays of the PSR saved at ``path``: ``FILE.npz``
    for ``FILE.json`` (the suffix replaced, or added to a name without one)."""
    return Path(path).with_suffix(".npz")


def load_any_psr(path: str | os.PathLike[str], *, flag: str | None = None) -> LinearPSR | FloatNamed:
    """A saved PSR of either format, read once (:func:`psrverify.io.read_json`) and parsed by its
    ``format``: the exact :class:`LinearPSR` of :func:`load_psr`, or a float PSR with its names and
    provenance (:func:`psrverify.psr.float_io.load_float_psr`)."""
    from psrverify.psr.float_io import FLOAT_PSR_FORMAT, float_psr_from_document

    where = f"{flag} {os.fspath(path)}" if flag else os.fspath(path)
    doc = read_json(path, limit=MAX_JSON_BYTES, flag=flag, error=ModelError, before=lambda text: _peek_header(text, where))
    if isinstance(doc, dict) and doc.get("format") == FLOAT_PSR_FORMAT:
        return float_psr_from_document(doc, where)
    return _psr_from_document(doc, where)


def load_psr(path: str | os.PathLike[str], *, flag: str | None = None) -> LinearPSR:
    """Read a PSR written by :func:`save_psr`, validating every key (shapes, names, numbers);
    a bad file raises :class:`~psrverify.errors.ModelError` naming ``flag``, the file and key.

    The file must be a regular file of at most :data:`~psrverify.io.MAX_JSON_BYTES` bytes
    (:func:`psrverify.io.read_json`: a device or a FIFO is never read), and its exact entries,
    counted from its rank and letters before any number is parsed, within ``--max-entries``.
    """
    where = f"{flag} {os.fspath(path)}" if flag else os.fspath(path)
    doc = read_json(path, limit=MAX_JSON_BYTES, flag=flag, error=ModelError, before=lambda text: _peek_header(text, where))
    return _psr_from_document(doc, where)


_SPACE = re.compile(r"[ \t\n\r]*")
_HEADER = ("rank", "actions", "observations")


def _skip(text: str, at: int) -> int:
    """The index after the JSON white space at ``at``."""
    match = _SPACE.match(text, at)
    return match.end() if match else at


def _peek_header(text: str, where: str) -> None:
    """``--max-entries`` from the header keys that :func:`save_psr` writes before the arrays
    (``rank``, ``actions``, ``observations``), read one top-level value at a time, so a huge
    PSR is refused before its arrays are parsed; anything unexpected is left to the full parse."""
    decoder = json.JSONDecoder()
    found: dict[str, object] = {}
    try:
        at = _skip(text, 0)
        if text[at:at + 1] != "{":
            return
        at += 1
        while not set(_HEADER) <= found.keys():
            key, at = decoder.raw_decode(text, _skip(text, at))
            at = _skip(text, at)
            if not isinstance(key, str) or text[at:at + 1] != ":" or key in ("M", "m"):
                return
            found[key], at = decoder.raw_decode(text, _skip(text, at + 1))
            at = _skip(text, at)
            if text[at:at + 1] != ",":
                return
            at += 1
    except (ValueError, RecursionError):
        return
    rank, actions, observations = (found[k] for k in _HEADER)
    if is_integer(rank) and isinstance(actions, list) and isinstance(observations, list):
        _require_entries(int(rank), len(actions), len(observations), where)


def load_psr_arrays(path: str | os.PathLike[str], *, flag: str | None = None) -> dict[str, np.ndarray]:
    """The float64 arrays ``M``, ``m`` and ``initial`` of a ``.npz`` :func:`save_psr` wrote:
    a regular file of at most :data:`~psrverify.io.MAX_NPZ_BYTES` bytes, read without pickles."""
    where = f"{flag} {os.fspath(path)}" if flag else os.fspath(path)
    blob = read_bounded(path, limit=MAX_NPZ_BYTES, flag=flag, error=ModelError)
    try:
        unpacked = sum(info.file_size for info in zipfile.ZipFile(io.BytesIO(blob)).infolist())
        if unpacked > MAX_NPZ_BYTES:  # a compressed archive that would unpack past the cap
            raise ModelError(f"unpacks to {unpacked} bytes, more than the {MAX_NPZ_BYTES} bytes psrverify reads",
                             where=where)
        with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
            arrays = {key: np.asarray(archive[key]) for key in archive.files}
    except ModelError:
        raise
    except Exception as err:  # noqa: BLE001 - zipfile and numpy raise many kinds on a bad archive
        raise ModelError(f"not the .npz a saved PSR writes ({type(err).__name__})", where=where) from None
    missing = [key for key in ("M", "m", "initial") if key not in arrays]
    if missing or any(a.dtype != np.float64 for a in arrays.values()):
        raise ModelError(f"expected float64 arrays M, m and initial, missing {missing or 'none'}", where=where)
    return arrays


def _npz_bytes(fpsr: FloatPSR) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, M=fpsr.M, m=fpsr.m, initial=fpsr.initial)
    return buffer.getvalue()


def _q(x: Fraction) -> str:
    return str(x)  # "p/q", or "p" for an integer


def _uses_paper_notation(psr: LinearPSR) -> bool:
    return all(a.isalpha() for a in psr.actions) and all(is_paper_label(o) for o in psr.observations)


def psr_to_json(psr: LinearPSR, *, source: POMDP | None = None) -> str:
    """The saved form of an exact PSR (format ``psrverify-psr/2``), as JSON text.

    Keys: ``format``; ``name``; ``discovery`` ("complete" or "adl"); ``rank``;
    ``source`` {``fingerprint``: sha256 of the model, :meth:`POMDP.fingerprint`, or
    null}; ``actions``, ``observations`` (names, in order: they index M and m);
    ``core_tests``, ``core_histories`` (lists of [action, observation] name pairs)
    with ``core_tests_paper``/``core_histories_paper`` (the paper's notation, or
    ``a:o`` pairs when the names do not fit it); ``initial`` = P(Q|ε) (r exact
    numbers); ``M`` (``M[a][o]`` is r x r, column q is m_aoq, so P(aoQ|h) = P(Q|h) M_ao)
    and ``m`` (``m[a][o]`` is m_ao, r numbers).  Every number is an exact rational
    as a string, ``"p/q"`` or ``"p"``.
    """
    fingerprint = psr.source_fingerprint or (source.fingerprint() if source is not None else None)
    describe = format_paper if _uses_paper_notation(psr) else format_pairs

    def named(steps: Encoded) -> list[list[str]]:
        return [[psr.actions[a], psr.observations[o]] for a, o in steps]

    def text(steps: Encoded) -> str:
        return describe(tuple((psr.actions[a], psr.observations[o]) for a, o in steps)) if steps else "ε"

    document = {
        "format": PSR_FORMAT,
        "name": psr.name,
        "discovery": psr.discovery,
        "rank": psr.rank,
        "source": {"fingerprint": fingerprint},
        "actions": list(psr.actions),
        "observations": list(psr.observations),
        "core_tests": [named(t) for t in psr.core_tests],
        "core_tests_paper": [text(t) for t in psr.core_tests],
        "core_histories": [named(h) for h in psr.core_histories],
        "core_histories_paper": [text(h) for h in psr.core_histories],
        "initial": [_q(x) for x in psr.initial],
        "M": [[[[_q(x) for x in row] for row in mat] for mat in per_o] for per_o in psr.M],
        "m": [[[_q(x) for x in vec] for vec in per_o] for per_o in psr.m],
    }
    document["checksum"] = content_checksum(document)
    return json.dumps(document, ensure_ascii=False, indent=1) + "\n"


class _Reader:
    """Validation of a saved PSR: every error names the file and the key."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, key: str, what: str) -> ModelError:
        return ModelError(f"{key}: {what}", where=self.where)

    def get(self, doc: dict[str, object], key: str, kind: type) -> object:
        if key not in doc:
            raise self.fail(key, "missing")
        value = doc[key]
        if not (is_integer(value) if kind is int else isinstance(value, kind)):
            raise self.fail(key, f"expected {kind.__name__}, got {type(value).__name__}")
        return value

    def names(self, doc: dict[str, object], key: str) -> tuple[str, ...]:
        values = self.get(doc, key, list)
        assert isinstance(values, list)
        if not values or not all(isinstance(v, str) for v in values):
            raise self.fail(key, "expected a non-empty list of names")
        if len(set(values)) != len(values):
            raise self.fail(key, "a name is used twice")
        return tuple(values)

    def number(self, value: object, key: str) -> Fraction:
        if not isinstance(value, str):
            raise self.fail(key, f"expected an exact number as a string (\"p/q\"), got {value!r:.40}")
        try:
            return parse_exact(value, where=None, what="number", error=ModelError)
        except PsrVerifyError as err:
            raise self.fail(key, err.what) from None

    def vector(self, value: object, size: int, key: str) -> Vector:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"expected a list of {size} numbers")
        return tuple(self.number(x, f"{key}[{i}]") for i, x in enumerate(value))

    def steps(self, value: object, key: str, actions: Sequence[str], observations: Sequence[str]) -> Encoded:
        if not isinstance(value, list):
            raise self.fail(key, "expected a list of [action, observation] pairs")
        out = []
        for i, pair in enumerate(value):
            if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
                raise self.fail(f"{key}[{i}]", "expected an [action, observation] pair of names")
            if pair[0] not in actions:
                raise self.fail(f"{key}[{i}]", f"unknown action {pair[0]!r}")
            if pair[1] not in observations:
                raise self.fail(f"{key}[{i}]", f"unknown observation {pair[1]!r}")
            out.append((actions.index(pair[0]), observations.index(pair[1])))
        return tuple(out)

    def per_pair(self, value: object, key: str, n_a: int, n_o: int) -> list[list[object]]:
        if not isinstance(value, list) or len(value) != n_a or not all(isinstance(v, list) and len(v) == n_o for v in value):
            raise self.fail(key, f"expected {n_a} lists (one per action) of {n_o} entries (one per observation)")
        return value

    def matrices(self, per_pair: list[list[object]], rank: int) -> tuple[tuple[tuple[Vector, ...], ...], ...]:
        """``M[a][o]``, each a rank x rank matrix of exact numbers."""
        M = []
        for a, row_a in enumerate(per_pair):
            per_o = []
            for o, mat in enumerate(row_a):
                key = f"M[{a}][{o}]"
                if not isinstance(mat, list) or len(mat) != rank:
                    raise self.fail(key, f"expected a {rank} x {rank} matrix")
                per_o.append(tuple(self.vector(row, rank, f"{key}[{i}]") for i, row in enumerate(mat)))
            M.append(tuple(per_o))
        return tuple(M)


def psr_from_json(text: str, *, where: str = "<string>") -> LinearPSR:
    """A :class:`LinearPSR` from its saved form (:func:`psr_to_json`), fully validated."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ModelError(f"not JSON: {err}", where=where) from None
    except RecursionError:
        raise ModelError("JSON nested too deeply", where=where) from None
    return _psr_from_document(doc, where)


def _require_entries(rank: int, n_a: int, n_o: int, where: str) -> None:
    """``--max-entries`` on a saved PSR, from its header: r + |A||O| (r^2 + r) exact numbers."""
    entries = rank + n_a * n_o * (rank * rank + rank)
    require("max_entries", entries, f"the saved PSR's {entries} exact entries (rank {rank}, {n_a} actions, "
            f"{n_o} observations)", where=where)


def _check_checksum(reader: _Reader, doc: dict[str, object]) -> None:
    """Format 2's ``checksum``: present, and the sha256 of the content (else *edited*)."""
    stated, actual = doc.get("checksum"), content_checksum(doc)
    if not isinstance(stated, str):
        raise reader.fail("checksum", f"missing: format {PSR_FORMAT!r} carries the sha256 of its content")
    if stated != actual:
        raise reader.fail(
            "checksum",
            f"the file was edited after it was written: its content's sha256 is {actual[7:19]}..., the file says "
            f"{stated[7:19]:.12}... (save the PSR again with 'check --psr-out', or restore the file)",
        )


def _psr_from_document(doc: object, where: str) -> LinearPSR:
    """The PSR of a parsed document (a saved PSR), fully validated."""
    reader = _Reader(where)
    if not isinstance(doc, dict):
        raise ModelError("expected a JSON object", where=where)
    if doc.get("format") not in READ_FORMATS:
        raise reader.fail("format", f"expected {PSR_FORMAT!r} (or {READ_FORMATS[0]!r}), got {doc.get('format')!r:.60}")
    if doc["format"] == PSR_FORMAT:
        _check_checksum(reader, doc)
    name = reader.get(doc, "name", str)
    discovery = reader.get(doc, "discovery", str)
    if discovery not in ("complete", "adl"):
        raise reader.fail("discovery", f"expected 'complete' or 'adl', got {discovery!r:.40}")
    rank = reader.get(doc, "rank", int)
    assert isinstance(rank, int)
    if rank < 1:
        raise reader.fail("rank", f"expected a positive rank, got {rank}")
    source = reader.get(doc, "source", dict)
    assert isinstance(source, dict)
    fingerprint = source.get("fingerprint")
    if fingerprint is not None and not (
        isinstance(fingerprint, str) and len(fingerprint) == 64 and all(c in "0123456789abcdef" for c in fingerprint)
    ):
        raise reader.fail("source.fingerprint", "expected a sha256 as 64 hex digits, or null")
    actions, observations = reader.names(doc, "actions"), reader.names(doc, "observations")
    n_a, n_o = len(actions), len(observations)
    _require_entries(rank, n_a, n_o, where)
    found: dict[str, tuple[Encoded, ...]] = {}
    for key in ("core_tests", "core_histories"):
        value = reader.get(doc, key, list)
        assert isinstance(value, list)
        if len(value) != rank:
            raise reader.fail(key, f"expected {rank} entries (the rank), got {len(value)}")
        found[key] = tuple(reader.steps(x, f"{key}[{i}]", actions, observations) for i, x in enumerate(value))
    core_tests, core_histories = found["core_tests"], found["core_histories"]
    if any(not t for t in core_tests):
        raise reader.fail("core_tests", "a core test is empty")
    initial = reader.vector(doc.get("initial"), rank, "initial")
    M_rows = reader.per_pair(doc.get("M"), "M", n_a, n_o)
    m_rows = reader.per_pair(doc.get("m"), "m", n_a, n_o)
    M = reader.matrices(M_rows, rank)
    m = tuple(tuple(reader.vector(m_rows[a][o], rank, f"m[{a}][{o}]") for o in range(n_o)) for a in range(n_a))
    return LinearPSR(
        name=str(name),
        actions=actions,
        observations=observations,
        core_tests=core_tests,
        core_histories=core_histories,
        M=M,
        m=m,
        initial=initial,
        discovery=str(discovery),
        source_fingerprint=fingerprint,
    )
