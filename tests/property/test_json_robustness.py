"""Every JSON input psrverify reads, mutated: the reader returns a value or raises a
PsrVerifyError (exit 2 at the CLI), never another exception. The inputs: a saved exact PSR,
a float PSR (learned or imported), a confirmation checkpoint and a designs JSON. Mutations of
the tree (a value replaced by any JSON value, huge and non-finite numbers, deep nesting; a key
dropped or added) and of the text (cut, bytes inserted, non-UTF-8)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import robustness
from psrverify.errors import PsrVerifyError
from psrverify.experiments.designs.checkpoint import FORMAT, open_checkpoint
from psrverify.psr.build import build_psr
from psrverify.psr.float_io import float_psr_to_json, load_float_psr
from psrverify.psr.io import load_psr, psr_to_json
from psrverify.spec import load_model

ROOT = Path(__file__).resolve().parents[2]

_tiger = load_model(ROOT / "data/pomdp-files/tiger.aaai.POMDP").tasks[0].pomdp
_psr = build_psr(_tiger)
_KEY = {"spec_sha256": "0" * 64, "seed": 0, "confirm": 2, "methods": ["paper"], "code_sha256": "1" * 64}
BASES: dict[str, tuple[Any, Callable[[Path], object]]] = {
    "saved PSR": (json.loads(psr_to_json(_psr, source=_tiger)), load_psr),
    "float PSR": (json.loads(float_psr_to_json(_psr.to_float(), _tiger.actions, _tiger.observations, {"m": 1})),
                  load_float_psr),
    "checkpoint": ({"format": FORMAT, "key": _KEY, "designs": [
        {"design": 3, "claims": [["c", True, "measured"], ["d", None, "x"]], "methods": [["paper", False, -1.5, [-2.0, 1.0]]]}
    ]}, lambda path: open_checkpoint(path, _KEY)),
}
_designs = ROOT / "reports" / "set1-designs-2x3.json"
if _designs.is_file():
    from psrverify.experiments.design_section import design_section, read_designs
    from psrverify.experiments.designs.checkpoint import spec_sha256

    _SET1 = spec_sha256(ROOT / "specs" / "set1.yaml")

    def _read_designs(path: Path) -> object:
        return design_section(read_designs(str(path), "set1", _SET1), source=str(path))

    _full = json.loads(_designs.read_text())
    _small = {**_full, "designs": _full["designs"][:2]}  # small enough to parse thousands of times
    BASES["designs"] = (_small, _read_designs)

json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(10**30), 10**30), st.floats(allow_nan=False, allow_infinity=False),
              st.text(max_size=12), st.sampled_from([0, -1, 1, 2**63, 1e308, -0.0, "", "NaN", "1/2", "x" * 300])),
    lambda children: st.one_of(st.lists(children, max_size=4), st.dictionaries(st.text(max_size=8), children, max_size=4)),
    max_leaves=12,
)


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value[:6]):
            out += _paths(v, prefix + (i,))
    return out


def _replace(doc: Any, path: tuple[Any, ...], new: Any, drop: bool) -> Any:
    if not path:
        return new
    head, *rest = path
    copy = dict(doc) if isinstance(doc, dict) else list(doc)
    if not rest and drop and isinstance(copy, dict):
        copy.pop(head, None)
        return copy
    copy[head] = _replace(copy[head], tuple(rest), new, drop)
    return copy


@st.composite
def mutated_text(draw: st.DrawFn, base: Any) -> bytes:
    kind = draw(st.sampled_from(["tree", "tree", "tree", "add", "text", "nest", "constant"]))
    if kind in ("tree", "add"):
        paths = _paths(base)
        path = draw(st.sampled_from(paths))
        value = draw(json_values)
        doc = _replace(base, path, value, drop=draw(st.booleans())) if kind == "tree" else base
        if kind == "add" and isinstance(base, dict):
            doc = {**base, draw(st.text(max_size=6)): value}
        return json.dumps(doc).encode()
    text = json.dumps(base).encode()
    if kind == "nest":
        depth = draw(st.integers(50, 3000))
        return b"[" * depth + b"]" * depth
    if kind == "constant":
        return text.replace(b"0", draw(st.sampled_from([b"NaN", b"Infinity", b"-Infinity", b"1e999"])), 1)
    cut = draw(st.integers(0, len(text)))
    junk = draw(st.binary(max_size=6))
    return text[:cut] + junk + text[cut + draw(st.integers(0, 8)):]


@pytest.mark.parametrize("name", sorted(BASES))
def test_a_mutated_json_input_is_read_or_refused_with_one_error(name, tmp_path_factory):
    base, read = BASES[name]
    folder = tmp_path_factory.mktemp("json")

    @robustness()
    @given(mutated_text(base))
    def check(data: bytes) -> None:
        path = folder / "input.json"
        path.write_bytes(data)
        try:
            read(path)
        except PsrVerifyError as err:
            assert str(err) and len(str(err)) < 100_000
        except RecursionError:  # pragma: no cover - a reader that recursed without a guard
            pytest.fail("RecursionError")

    check()


def test_the_bases_themselves_are_read():
    for name, (base, read) in BASES.items():
        folder = Path(__import__("tempfile").mkdtemp())
        path = folder / "base.json"
        path.write_text(json.dumps(base))
        if name == "saved PSR":
            continue  # its .npz is not beside it: the JSON alone is valid, checked below
        read(path)
    saved = Path(__import__("tempfile").mkdtemp()) / "tiger.json"
    saved.write_text(json.dumps(BASES["saved PSR"][0]))
    assert load_psr(saved).rank == 2
