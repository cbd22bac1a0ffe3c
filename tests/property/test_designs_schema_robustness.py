"""A mutated designs JSON is refused by the schema, or the whole design section is built and
rendered from it without an exception: the schema covers every value the section, the
console, ``report.md``, the claims table's "over designs" column and the future-work rates
read.  Mutations replace, drop or add one value anywhere in a real file (the shipped SET-1
sweep: listed designs, confirmed ones with methods, the confirmation)."""

import copy
import io
import json
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st
from rich.console import Console

from psrverify.experiments.design_section import design_section
from psrverify.experiments.designs_schema import DESIGNS, SchemaError, check
from psrverify.experiments.future_work import method_rates
from psrverify.report import design_markdown, render_design_section, representativeness
from conftest import robustness

ROOT = Path(__file__).resolve().parents[2]
BASE = json.loads((ROOT / "reports" / "set1-designs-2x3.json").read_text())
# Keep the example small (the mutation still reaches listed, confirmed and unconfirmed designs).
BASE["designs"] = [d for d in BASE["designs"] if d["confirmed"]][:2] + BASE["designs"][:2]

values = st.recursive(
    st.one_of(
        st.none(), st.booleans(), st.integers(-3, 10**6), st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8), st.sampled_from(["", "2x3", "S..", "source-1", "paper"]),
    ),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=6,
)


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, child in value.items():
            yield from _paths(child, (*prefix, key))
    elif isinstance(value, list):
        for i, child in enumerate(value):
            yield from _paths(child, (*prefix, i))


PATHS = [p for p in _paths(BASE) if p]


@st.composite
def mutated(draw: st.DrawFn) -> dict:
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for key in path[:-1]:
                parent = parent[key]
            last = path[-1]
            action = draw(st.sampled_from(["replace", "drop", "add"]))
            if action == "drop":
                del parent[last]
            elif action == "add" and isinstance(parent, dict):
                parent[draw(st.text(max_size=6))] = draw(values)
            else:
                parent[last] = draw(values)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed the path
    return data


def _render(section: dict) -> None:
    design_markdown(section)
    render_design_section(Console(file=io.StringIO(), width=120), section)
    for row in section["claims"]:
        representativeness(section, row["claim"], "", True)
    method_rates(section)
    json.dumps(section, allow_nan=False)


def test_the_base_file_fits_and_renders():
    check(DESIGNS, BASE)
    _render(design_section(BASE, source="test"))


@robustness()
@given(mutated())
def test_a_mutated_designs_json_is_refused_or_rendered(data):
    try:
        check(DESIGNS, data)
    except SchemaError:
        return
    _render(design_section(data, source="test"))
