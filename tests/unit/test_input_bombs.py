"""Resource bombs in specs (alias expansion, recursive aliases, depth) and in JSON are refused with one line, before anything is built."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from psrverify.errors import SpecError
from psrverify.yamlnodes import MAX_SPEC_DEPTH, MAX_SPEC_NODES, compose

ROOT = Path(__file__).resolve().parents[2]
TIGER = ROOT / "data" / "pomdp-files" / "tiger.aaai.POMDP"
HEAD = f"tasks:\n  - name: tiger\n    pomdp_file: {TIGER}\n"


def _laughs(levels: int, width: int = 10) -> str:
    """``levels`` anchors, each a list of ``width`` aliases of the one before: width**levels leaves."""
    lines = ["  a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    lines += [f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def _flat(copies: int) -> str:
    """One list of 1,000 scalars and a list of ``copies`` aliases of it."""
    return "a: &a [" + ", ".join(["1"] * 1000) + "]\nb: [" + ", ".join(["*a"] * copies) + "]\n"


def test_the_count_is_the_expanded_tree_counted_by_hand():
    # root 1 + key a 1 + list a 1001 + key b 1 + list b (1 + copies * 1001): 98 copies = 99,103 nodes
    assert 1005 + 1001 * 98 <= MAX_SPEC_NODES < 1005 + 1001 * 99
    assert compose("x.yaml", _flat(98)) is not None
    with pytest.raises(SpecError) as err:
        compose("x.yaml", _flat(99))
    # no single value exceeds the limit (b has 99,100 nodes): the whole file is blamed
    assert err.value.where == "x.yaml:1" and "the file expands to more than MAX_SPEC_NODES = 100,000" in err.value.what


def test_the_value_that_exceeds_is_blamed_at_its_line_and_key():
    with pytest.raises(SpecError) as err:
        compose("x.yaml", "paper:\n" + _laughs(7))
    # a_i is 1 + 10 * a_(i-1) nodes, a0 = 11: a3 = 11,111 and a4 = 111,111, the first over 100,000
    assert err.value.where == "x.yaml:6: paper.a4", err.value


def test_a_nine_level_bomb_is_refused_fast():
    started = time.perf_counter()
    with pytest.raises(SpecError, match="MAX_SPEC_NODES"):
        compose("x.yaml", "paper:\n" + _laughs(9, width=20))  # 20**9 = 5e11 leaves if expanded
    assert time.perf_counter() - started < 2


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("a: &a [1, *a]\n", "x.yaml:1: a[1]"),
        ("a: &a {b: [*a]}\n", "x.yaml:1: a.b[0]"),
        ("p:\n  q: 1\n  r: &r\n    s: &s [*r]\n", "x.yaml:4: p.r.s[0]"),
    ],
)
def test_a_recursive_alias_is_refused_where_it_is_used(text, where):
    with pytest.raises(SpecError, match="a recursive alias") as err:
        compose("x.yaml", text)
    assert err.value.where == where


def test_depth_counts_through_aliases():
    # c0 = [1] is 2 nodes deep, c_i a list holding c_(i-1): c_k is k + 2 deep, k + 3 under the root
    def chain(k: int) -> str:
        return "c0: &c0 [1]\n" + "".join(f"c{i}: &c{i} [*c{i - 1}]\n" for i in range(1, k + 1))

    assert compose("x.yaml", chain(MAX_SPEC_DEPTH - 3)) is not None
    with pytest.raises(SpecError, match=f"nested more than MAX_SPEC_DEPTH = {MAX_SPEC_DEPTH} levels") as err:
        compose("x.yaml", chain(MAX_SPEC_DEPTH - 2))
    assert err.value.where == f"x.yaml:{MAX_SPEC_DEPTH - 1}: c{MAX_SPEC_DEPTH - 2}[0]"


def test_plain_nesting_past_the_depth_is_refused_with_a_short_path():
    with pytest.raises(SpecError, match="MAX_SPEC_DEPTH") as err:
        compose("x.yaml", "deep: " + "[" * 200 + "]" * 200 + "\n")
    assert err.value.where.startswith("x.yaml:1: deep[0][0]") and len(err.value.where) < 120


def test_every_shipped_spec_is_far_inside_the_limits():
    for path in sorted((ROOT / "specs").rglob("*.yaml")) + sorted((ROOT / "tests" / "data").rglob("*.yaml")):
        assert compose(str(path), path.read_text()) is not None  # measured: at most 255 nodes, depth 8


def _cli(spec: Path) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "psrverify", "check", str(spec), "--quick"], capture_output=True, text=True, timeout=120, env=env
    )


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), result.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("paper:\n" + _laughs(7), ":9: paper.a4: expands to more than MAX_SPEC_NODES"),
        ("paper:\n  a: &a [1, *a]\n", ":5: paper.a[1]: a recursive alias"),
        # a3 is 11,111 nodes: ten of them in one fact argument are 111,111
        (
            "paper:\n" + _laughs(4) + "facts:\n  - sensors: [" + ", ".join(["*a3"] * 10) + "]\n",
            ":10: facts[0].sensors: expands",
        ),
        ("paper:\n  deep: " + "[" * 70 + "]" * 70 + "\n", ":5: paper.deep[0][0]"),
    ],
    ids=["paper-bomb", "recursive", "fact-argument", "deep"],
)
def test_the_cli_refuses_a_bomb_with_one_line(tmp_path, body, expected):
    spec = tmp_path / "bomb.yaml"
    spec.write_text(HEAD + body)
    started = time.perf_counter()
    line = _one_error_line(_cli(spec))
    assert time.perf_counter() - started < 30
    assert f"{spec}{expected}" in line, line


# The one JSON read from user input outside psr/io and the designs' files: a .POMDP file's
# '#!psrverify states: [...]' comment (cassandra/lexer.py).
@pytest.mark.parametrize(
    ("prefix", "expected"),
    [
        (b"#!psrverify states: " + b"[" * 5000 + b"]" * 5000 + b"\n", ":1: #!psrverify states: is not a JSON list of strings"),
        (b"# caf\xe9 \xff\n", ":1: the file is not UTF-8 text (byte 0xe9"),
    ],
    ids=["nested-5000", "not-utf8"],
)
def test_a_hostile_pomdp_comment_is_one_line(tmp_path, prefix, expected):
    model = tmp_path / "hostile.POMDP"
    model.write_bytes(prefix + TIGER.read_bytes())
    line = _one_error_line(_cli(model))
    assert f"{model}{expected}" in line, line


def test_a_large_fact_argument_inside_the_limits_gets_a_short_message(tmp_path):
    # 12,344 nodes of anchors and 7 copies of a3 (77,777 nodes) in one fact argument: accepted, then wrong
    spec = tmp_path / "large.yaml"
    spec.write_text(HEAD + "paper:\n" + _laughs(4) + "facts:\n  - sensors: [" + ", ".join(["*a3"] * 7) + "]\n")
    line = _one_error_line(_cli(spec))
    assert f"{spec}:10: facts[0]: sensors: each sensor must be one of N, E, S, W, got ((((" in line, line
    assert line.endswith("characters)") and len(line) < 300 + len(str(spec)), line
