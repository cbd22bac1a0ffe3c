"""The saved form of a float64 PSR (format ``psrverify-float-psr/1``): a PSR learned from data
(:mod:`psrverify.psr.learning`) or made by another tool, as one JSON file.

Keys: ``format``; ``name``; ``actions``, ``observations`` (names, in order: they index M and
m); ``rank`` r; ``initial`` (r floats: the state at the empty history); ``M`` (``M[a][o]`` an
r x r list of rows); ``m`` (``m[a][o]`` r floats); ``learned`` (how it was made: an object, free
form, kept for provenance; ``null`` when unknown). ``P(a o | h) = b_h · m_ao`` and
``b_hao = b_h M_ao / P(a o | h)`` as for every PSR here. Floats are written with ``repr`` so
they read back bit for bit. The reader checks every key, shape and number (finite), and reads
at most :data:`MAX_BYTES` bytes of a regular file; an error names the file and the key.

From numpy arrays (another tool's PSR): :func:`float_psr_from_arrays`.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.io import write_atomic
from psrverify.psr.model import FloatPSR

__all__ = ["FLOAT_PSR_FORMAT", "MAX_BYTES", "float_psr_from_arrays", "float_psr_to_json", "save_float_psr", "load_float_psr", "float_psr_from_document"]

FLOAT_PSR_FORMAT = "psrverify-float-psr/1"
MAX_BYTES = 64 << 20


def float_psr_from_arrays(
    M: Any, m: Any, initial: Any, actions: Sequence[str], observations: Sequence[str], *, name: str = "imported"
) -> FloatPSR:
    """A float PSR from numpy arrays ``M [A, O, r, r]``, ``m [A, O, r]``, ``initial [r]``,
    checked (shapes against the names, finite entries)."""
    M, m, b = (np.asarray(x, dtype=np.float64) for x in (M, m, initial))
    n_a, n_o = len(actions), len(observations)
    if b.ndim != 1 or M.shape != (n_a, n_o, b.size, b.size) or m.shape != (n_a, n_o, b.size):
        raise InvalidArgument(
            f"expected M [{n_a}, {n_o}, r, r], m [{n_a}, {n_o}, r], initial [r]; got {M.shape}, {m.shape}, {b.shape}"
        )
    if not (np.isfinite(M).all() and np.isfinite(m).all() and np.isfinite(b).all()):
        raise InvalidArgument("a float PSR's parameters must be finite")
    if len(set(actions)) != n_a or len(set(observations)) != n_o or not all(isinstance(x, str) for x in (*actions, *observations)):
        raise InvalidArgument("actions and observations must be distinct strings")
    return FloatPSR(name=str(name), M=M, m=m, initial=b)


def float_psr_to_json(psr: FloatPSR, actions: Sequence[str], observations: Sequence[str], learned: Mapping[str, object] | None = None) -> str:
    data = {
        "format": FLOAT_PSR_FORMAT,
        "name": psr.name,
        "actions": list(actions),
        "observations": list(observations),
        "rank": psr.rank,
        "initial": [float(x) for x in psr.initial],
        "M": [[[[float(x) for x in row] for row in psr.M[a, o]] for o in range(psr.n_observations)] for a in range(psr.n_actions)],
        "m": [[[float(x) for x in psr.m[a, o]] for o in range(psr.n_observations)] for a in range(psr.n_actions)],
        "learned": dict(learned) if learned is not None else None,
    }
    return json.dumps(data, allow_nan=False) + "\n"


def save_float_psr(path: str | os.PathLike[str], psr: FloatPSR, actions: Sequence[str], observations: Sequence[str],
                   learned: Mapping[str, object] | None = None, *, flag: str | None = None) -> None:
    write_atomic(path, float_psr_to_json(psr, actions, observations, learned), flag=flag)


def _floats(value: object, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        numbers = _all_numbers(value)
    except RecursionError:
        numbers = False
    if not numbers:
        raise ModelError(f"expected numbers (not strings or true/false) of shape {list(shape)}", where=where)
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"expected numbers of shape {list(shape)}", where=where) from None
    if array.shape != shape:
        raise ModelError(f"expected shape {list(shape)}, got {list(array.shape)}", where=where)
    if not np.isfinite(array).all():
        raise ModelError("every number must be finite", where=where)
    return array


def _all_numbers(value: object) -> bool:
    """Nested lists whose leaves are all JSON numbers."""
    if isinstance(value, list):
        return all(_all_numbers(x) for x in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


FloatNamed = tuple[FloatPSR, tuple[str, ...], tuple[str, ...], dict[str, Any] | None]


def load_float_psr(path: str | os.PathLike[str]) -> FloatNamed:
    """The float PSR saved at ``path``, its action and observation names, and its provenance."""
    from psrverify.io import read_json

    where = os.fspath(path)
    return float_psr_from_document(read_json(where, limit=MAX_BYTES, error=ModelError), where)


def float_psr_from_document(data: object, where: str) -> FloatNamed:
    """:func:`load_float_psr` of an already parsed document (every key checked)."""
    if not isinstance(data, dict) or data.get("format") != FLOAT_PSR_FORMAT:
        raise ModelError(f"not a float PSR (expected format {FLOAT_PSR_FORMAT!r})", where=f"{where}: format")
    names = {}
    for key in ("actions", "observations"):
        value = data.get(key)
        if not isinstance(value, list) or not value or not all(isinstance(x, str) for x in value) or len(set(value)) != len(value):
            raise ModelError("expected a non-empty list of distinct names", where=f"{where}: {key}")
        names[key] = tuple(value)
    rank = data.get("rank")
    if not isinstance(rank, int) or isinstance(rank, bool) or not 1 <= rank <= 4096:
        raise ModelError("expected an integer 1..4096", where=f"{where}: rank")
    n_a, n_o = len(names["actions"]), len(names["observations"])
    if n_a * n_o * rank * rank > 50_000_000:
        raise ModelError(f"{n_a} x {n_o} x {rank}^2 parameters is more than 50,000,000", where=f"{where}: M")
    initial = _floats(data.get("initial"), (rank,), f"{where}: initial")
    M = _floats(data.get("M"), (n_a, n_o, rank, rank), f"{where}: M")
    m = _floats(data.get("m"), (n_a, n_o, rank), f"{where}: m")
    learned = data.get("learned")
    name = data.get("name")
    if not isinstance(name, str):
        raise ModelError("expected a string", where=f"{where}: name")
    return FloatPSR(name=name[:200], M=M, m=m, initial=initial), names["actions"], names["observations"], (
        learned if isinstance(learned, dict) else None
    )
