"""Whatever text it is given, the reader returns a POMDP or raises a PsrVerifyError whose
``where`` is ``source:line`` with a line of that text: never any other exception."""

from __future__ import annotations

import re
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from psrverify.cassandra import loads
from psrverify.errors import PsrVerifyError
from psrverify.pomdp import POMDP

FILES = Path(__file__).resolve().parents[2] / "data" / "pomdp-files"
# Small and varied: OO:, start index, names, counts, entry/row/matrix forms, reset-free keywords.
REAL = [
    (FILES / name).read_text()
    for name in ("tiger.aaai.POMDP", "paint.95.POMDP", "floatreset.pomdp", "shuttle.95.POMDP", "1d.POMDP", "network.POMDP")
]
SMALL = [
    "discount: 0.5 values: cost states: a b c actions: go observations: x y\n"
    "start include: a c\nT: go : * reset\nT: go : a uniform\nO: go : * : x 1/3\nO: go : * : y 2/3\n"
    "OO: go : a : b\n0.5 0.5\nOO: go : c : * : x 1\nR: go : a\n1 2\n3 4\n5 6\nR: * : * : * : y -1e1\n",
    'states: 2\n#!psrverify states: ["2-1", "2+10"]\nactions: 2 observations: 2\nstart exclude: 0\n'
    "T: 0 identity\nT: 1\n0.25 0.75\n1.0 0.0\nO: * uniform\nR: 1 : 0 : 1 4 5\n",
]
TEXTS = REAL + SMALL

NUMBERS = ["-1", "0", "1", "2", "0.5", "1e999", "1e-3", "1/0", "3/7", "007", "+0.25", "1.", ".5", "99", "4000"]
WORDS = [
    "T:", "O:", "R:", "OO:", "start:", "start", "include:", "exclude", "uniform", "identity", "reset",
    "states:", "actions:", "observations:", "discount:", "values:", "reward", "cost", "*", ":", "#", "#!psrverify",
    "@", "é", "\x00", "tiger-left", "listen", "0", "1",
]
piece = re.compile(r"\S+")


def check(text: str) -> None:
    try:
        model = loads(text, source="fuzz")
    except PsrVerifyError as exc:
        match = re.fullmatch(r"fuzz:(\d+)", exc.where or "")
        assert match, f"where={exc.where!r}: {exc}"
        assert 1 <= int(match.group(1)) <= max(1, text.count("\n") + 1)
    else:
        assert isinstance(model, POMDP)


@st.composite
def mutated(draw: st.DrawFn) -> str:
    text = draw(st.sampled_from(TEXTS))
    for _ in range(draw(st.integers(1, 3))):
        tokens = [m.span() for m in piece.finditer(text)]
        lines = text.split("\n")
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "word", "garbage", "line"]))
        if op == "line":
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            how = draw(st.sampled_from(["delete", "duplicate", "swap"]))
            if how == "delete":
                del lines[i]
            elif how == "duplicate":
                lines.insert(j, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
            continue
        if not tokens:
            text += draw(st.sampled_from(WORDS))
            continue
        a, b = tokens[draw(st.integers(0, len(tokens) - 1))]
        if op == "delete":
            text = text[:a] + text[b:]
        elif op == "duplicate":
            text = text[:b] + " " + text[a:b] + text[b:]
        elif op == "swap":
            c, d = tokens[draw(st.integers(0, len(tokens) - 1))]
            (a, b), (c, d) = sorted([(a, b), (c, d)])
            if b <= c:
                text = text[:a] + text[c:d] + text[b:c] + text[a:b] + text[d:]
        elif op == "number":
            text = text[:a] + draw(st.sampled_from(NUMBERS)) + text[b:]
        elif op == "word":
            text = text[:a] + draw(st.sampled_from(WORDS)) + text[b:]
        else:
            garbage = draw(st.text(alphabet=":*#-+./0123456789eE abTOR\n\t\x00é!", max_size=6))
            at = draw(st.integers(0, len(text)))
            text = text[:at] + garbage + text[at:]
    return text


@given(mutated())
def test_mutated_files_never_raise_anything_else(text: str) -> None:
    check(text)


@given(st.lists(st.sampled_from(WORDS + NUMBERS + ["\n", "a", "b", "x"]), max_size=40).map(" ".join))
def test_token_soup_never_raises_anything_else(text: str) -> None:
    check("states: a b actions: x observations: 1\n" + text)


@given(st.text(max_size=80))
def test_arbitrary_text_never_raises_anything_else(text: str) -> None:
    check(text)


def test_the_unmutated_texts_load() -> None:
    for text in TEXTS:
        try:
            loads(text)
        except PsrVerifyError as exc:  # 1d.POMDP needs renormalise
            assert "renormalise=True" in exc.what
            loads(text, renormalise=True)
