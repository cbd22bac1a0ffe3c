"""Mutated specs load as a Spec or fail with a PsrVerifyError, never with another exception.

Two kinds of mutation: edits of the text (delete, duplicate or swap lines,
change numbers, keys or maze characters, insert garbage, re-indent,
truncate), and edits of the YAML tree (replace or drop a value) dumped back
to YAML, which reach the deeper checks that text edits mostly stop before.
"""

import re
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from psrverify import limits
from psrverify.errors import PsrVerifyError
from psrverify.notation import parse_sequence
from psrverify.spec import Spec, load_spec

ROOT = Path(__file__).resolve().parents[2]
BASES = {
    path.relative_to(ROOT / "specs").as_posix(): path.read_text(encoding="utf-8")
    for path in sorted((ROOT / "specs").rglob("*.yaml"))
}
# Not shipped (the fact vocabulary belongs to psrverify.facts): the tiny maze with a paper
# block and structured facts, so that mutations reach those readers too.
BASES["examples/annotated.yaml"] = BASES["examples/tiny-maze.yaml"].replace(
    "facts:\n",
    "paper:\n  fig4: {mean: 5.25, ratio: 19/20, curve: [1, 2.5], label: text}\n  holds: true\n"
    "facts:\n  - {free_cells: 3}\n  - optimal_action: {at: start, action: E}\n",
)
KEYS = sorted(set(re.findall(r"^\s*-?\s*([A-Za-z_*]+):", "\n".join(BASES.values()), re.M)))
NUMBER = re.compile(r"-?[0-9]+(?:\.[0-9]+)?(?:/[0-9]+)?")

numbers = st.one_of(
    st.integers(-3, 120).map(str),
    st.fractions(min_value=-2, max_value=2, max_denominator=40).map(str),
    st.decimals(min_value=-2, max_value=2, places=3, allow_nan=False).map(str),
    st.sampled_from(["1/0", "1e999", "-0", ".5", "0x10", "1_0", ".inf", "nan", "~", "true"]),
    st.integers(4000, 5000).map(lambda n: "9" * n),  # past int()'s digit limit
)
garbage = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)
scalars = st.one_of(numbers, garbage, st.sampled_from(["null", "uniform", "identity", "(S2-1)", "[N, W]", "S.P", "r1c1"]))


@st.composite
def text_mutations(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(BASES)))
    text = BASES[name]
    for _ in range(draw(st.integers(1, 3))):
        lines = text.split("\n")
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "key", "maze", "garbage", "indent", "truncate"]))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "number":
            found = list(NUMBER.finditer(text))
            if found:
                m = draw(st.sampled_from(found))
                text = text[: m.start()] + draw(numbers) + text[m.end() :]
                continue
        elif kind == "key":
            m = re.match(r"(\s*-?\s*)([A-Za-z_*]+):", lines[i])
            if m:
                key = draw(st.one_of(st.sampled_from(KEYS), garbage))
                lines[i] = m.group(1) + key + lines[i][m.end(2) :]
        elif kind == "maze":
            cells = [j for j, ch in enumerate(lines[i]) if ch in "#.SP"]
            if cells:
                j = draw(st.sampled_from(cells))
                lines[i] = lines[i][:j] + draw(st.sampled_from("#.SPx \t")) + lines[i][j + 1 :]
        elif kind == "garbage":
            j = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:j] + draw(garbage) + lines[i][j:]
        elif kind == "indent":
            lines[i] = "  " + lines[i] if draw(st.booleans()) else lines[i][2:]
        else:
            text = text[: draw(st.integers(0, len(text)))]
            continue
        text = "\n".join(lines)
    return name, text


def _paths(tree: object, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(tree, dict):
        for key, value in tree.items():
            out += _paths(value, prefix + (key,))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            out += _paths(value, prefix + (i,))
    return out


values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(KEYS), inner, max_size=3)),
    max_leaves=6,
)


@st.composite
def tree_mutations(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(BASES)))
    tree = yaml.safe_load(BASES[name])
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_paths(tree)[1:]))
        parent = tree
        for step in path[:-1]:
            parent = parent[step]
        if draw(st.booleans()) or not isinstance(parent, dict):
            parent[path[-1]] = draw(values)
        else:
            del parent[path[-1]]
    return name, yaml.safe_dump(tree, allow_unicode=True, sort_keys=False)


@pytest.fixture(scope="module")
def place(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the specs folder layout (psrverify/data: specs/ beside pomdp-files/), with a link
    to the real .POMDP files, so relative paths resolve."""
    root = tmp_path_factory.mktemp("mutated")
    (root / "pomdp-files").symlink_to(ROOT / "psrverify" / "data" / "pomdp-files", target_is_directory=True)
    return root / "specs"


def load_or_error(place: Path, name: str, text: str) -> None:
    path = place / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    try:
        spec = load_spec(path)
    except PsrVerifyError as err:
        assert str(err), "an error must say something"
        assert err.where and err.where.startswith(str(path)), err
    else:
        assert isinstance(spec, Spec) and spec.tasks


@given(text_mutations())
def test_text_mutations_give_a_spec_or_a_psrverify_error(place, case):
    load_or_error(place, *case)


@given(tree_mutations())
def test_tree_mutations_give_a_spec_or_a_psrverify_error(place, case):
    load_or_error(place, *case)


def test_unmutated_specs_load(place):
    for name, text in BASES.items():
        path = place / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        assert load_spec(path).tasks


notation_texts = st.one_of(
    st.text(alphabet="()NESW0123456789+-^ :,abε", max_size=40),
    st.builds(
        lambda step, power: f"({step})^{power}",
        st.sampled_from(["N0-1", "E2+10", "S1-1"]),
        st.one_of(st.integers(0, 10**6).map(str), st.integers(1, 6000).map(lambda n: "9" * n)),
    ),
    st.builds(lambda n, sign: f"(N{'1' * n}{sign}1)", st.integers(1, 6000), st.sampled_from("+-")),
)


@given(notation_texts, st.sampled_from(["--test", "--history"]))
def test_notation_gives_bounded_steps_or_a_psrverify_error_naming_the_option(text, where):
    try:
        steps = parse_sequence(text, where=where)
    except PsrVerifyError as err:
        assert str(err).startswith(f"{where}: ") and "\n" not in str(err)
        assert len(str(err)) < 400
    else:
        assert len(steps) <= limits.current().max_length
        assert all(isinstance(a, str) and isinstance(o, str) for a, o in steps)
