"""The solver-readable export: a strict checker of the standard Cassandra grammar (written here
from the format's description, independent of psrverify's reader), round trips, rounding,
OO: expansion checked by brute force, and the reader's number and size classes."""

from __future__ import annotations

import itertools
import os
import re
import subprocess
import sys
import time
from dataclasses import replace
from fractions import Fraction as F
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psrverify import limits
from psrverify.cassandra import export, load, loads, model_rewards
from psrverify.cassandra.expand import expand_overrides
from psrverify.cassandra.numbers import fix_row
from psrverify.errors import CassandraError, LimitExceeded
from psrverify.pomdp import POMDP, from_arrays
from psrverify.rewards import Rewards
from psrverify.spec import load_model
from psrverify.strategies import distributions, pomdps

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(p.name for p in (ROOT / "data" / "pomdp-files").iterdir() if p.suffix.lower() == ".pomdp")
NEEDS_RENORMALISE = {"1d.POMDP", "4x4.95.POMDP"}
SPECS = ["specs/set1.yaml", "specs/set2.yaml", *sorted(f"specs/examples/{p.name}" for p in (ROOT / "specs" / "examples").glob("*.yaml"))]
#: pomdp-solve's parser.y: "#define EPSILON 0.00001 /* tolerance for sum of probs == 1 */".
TOLERANCE = 1e-5

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")
_NUMBER = re.compile(r"-?[0-9]+(\.[0-9]+)?\Z")
_KEYWORDS = {"discount", "values", "states", "actions", "observations", "start", "T", "O", "R",
             "uniform", "identity", "reset", "reward", "cost", "include", "exclude"}
_HEADS = {"discount", "values", "states", "actions", "observations", "start", "T", "O", "R"}


def strict_check(text: str) -> None:
    """Fail unless ``text`` is a standard .POMDP file every T/O row and start of which sums to 1."""
    toks = [t for line in text.splitlines() for t in line.partition("#")[0].replace(":", " : ").split()]
    assert not any("/" in t for t in toks), "a fraction p/q"
    assert "OO" not in toks
    stmts: list[tuple[str, list[str]]] = []
    for i, t in enumerate(toks):
        if t in _HEADS and i + 1 < len(toks) and toks[i + 1] == ":":
            stmts.append((t, []))
        elif t != ":" or not (stmts and stmts[-1][1] == [] and toks[i - 1] == stmts[-1][0]):
            assert stmts, f"text before the first statement: {t!r}"
            stmts[-1][1].append(t)
    heads = [h for h, _ in stmts]
    for key in ("discount", "values", "states", "actions", "observations"):
        assert heads.count(key) == 1, f"{key}: must appear once"
        assert heads.index(key) < min((heads.index(h) for h in ("T", "O", "R") if h in heads), default=99)
    assert "R" in heads, "no R: line"
    pre = dict(stmts)
    assert _NUMBER.match(pre["discount"][0]) and 0 <= float(pre["discount"][0]) <= 1
    assert pre["values"] in (["reward"], ["cost"])
    sets = {}
    for key in ("states", "actions", "observations"):
        body = pre[key]
        if len(body) == 1 and body[0].isdigit():
            sets[key] = [str(i) for i in range(int(body[0]))]
        else:
            assert all(_NAME.match(n) and n not in _KEYWORDS for n in body), body
            sets[key] = body
    n_s, n_a, n_o = (len(sets[k]) for k in ("states", "actions", "observations"))

    def index(word: str, tok: str) -> list[int]:
        names = sets[word]
        if tok == "*":
            return list(range(len(names)))
        if tok.isdigit():
            assert int(tok) < len(names)
            return [int(tok)]
        return [names.index(tok)]

    def numbers(body: list[str], count: int) -> list[float]:
        assert len(body) == count and all(_NUMBER.match(t) for t in body), body
        return [float(t) for t in body]

    start = [1.0 / n_s] * n_s
    tables = {"T": [[[0.0] * n_s for _ in range(n_s)] for _ in range(n_a)],
              "O": [[[0.0] * n_o for _ in range(n_s)] for _ in range(n_a)]}
    for head, body in stmts:
        if head == "start":
            start = start if body == ["uniform"] else numbers(body, n_s)
        if head not in tables:
            if head == "R":
                parts = " ".join(body).split(" : ")
                assert len(parts) == 4 and _NUMBER.match(parts[3].split()[-1]), body
            continue
        n_c = n_s if head == "T" else n_o
        col_word = "states" if head == "T" else "observations"
        parts = " ".join(body).split(" : ")
        *refs, rest = parts
        tail = rest.split()
        refs.append(tail[0])
        values = tail[1:]
        acts = index("actions", refs[0])
        for a in acts:
            table = tables[head][a]
            if len(refs) == 1:
                rows = [[1.0 / n_c] * n_c] * n_s if values == ["uniform"] else [
                    numbers(values, n_s * n_c)[r * n_c:(r + 1) * n_c] for r in range(n_s)]
                for s in range(n_s):
                    table[s] = list(rows[s])
            elif len(refs) == 2:
                row = [1.0 / n_c] * n_c if values == ["uniform"] else numbers(values, n_c)
                for s in index("states", refs[1]):
                    table[s] = list(row)
            else:
                (p,) = numbers(values, 1)
                for s in index("states", refs[1]):
                    for c in index(col_word, refs[2]):
                        table[s][c] = p
    for what, row in [("start", start)] + [
        (f"{h}[{a}][{s}]", tables[h][a][s]) for h in tables for a in range(n_a) for s in range(n_s)
    ]:
        assert all(0 <= v <= 1 for v in row), what
        assert abs(sum(row) - 1) <= TOLERANCE, f"{what} sums to {sum(row)}"


def shipped(name: str) -> POMDP:
    return load(ROOT / "data" / "pomdp-files" / name, renormalise=name in NEEDS_RENORMALISE)


def spec_models() -> list[tuple[str, POMDP]]:
    return [(f"{path}:{task.name}", task.pomdp) for path in SPECS for task in load_model(ROOT / path).tasks]


def entries(model: POMDP, rewards: Rewards) -> dict:
    return rewards.entries(model.n_actions, model.n_states, model.n_observations)


def same_process(m1: POMDP, m2: POMDP, length: int = 3) -> None:
    """Every (action, observation) sequence up to ``length`` has the same probability."""
    steps = [(a, o) for a in range(m1.n_actions) for o in range(m1.n_observations)]
    for k in range(length + 1):
        for seq in itertools.product(steps, repeat=k):
            assert m1.history_probability(seq) == m2.history_probability(seq), seq


# ------------------------------------------------------------------ strict checker
def test_the_checker_rejects_what_solvers_reject(pomdp_files: Path) -> None:
    good = export(shipped("tiger.aaai.POMDP")).text
    strict_check(good)
    for bad in (
        good.replace("discount: 0.75\n", ""),                   # missing discount
        "\n".join(line for line in good.splitlines() if not line.startswith("R:")),  # no R:
        good.replace("0.85 0.15\n0.15 0.85", "0.85 0.15\n0.15 0.8"),  # a row misses 1
        good.replace("start: uniform", "start:\n1/2 1/2"),      # a fraction
        good + "OO: listen : tiger-left : tiger-left\n1 0\n",  # the extension
    ):
        with pytest.raises(AssertionError):
            strict_check(bad)


@pytest.mark.parametrize("name", FILES)
def test_every_shipped_file_exports_to_the_standard_grammar(name: str) -> None:
    strict_check(export(shipped(name)).text)


@pytest.mark.parametrize(("label", "model"), spec_models(), ids=[label for label, _ in spec_models()])
def test_every_spec_task_exports_to_the_standard_grammar(label: str, model: POMDP) -> None:
    result = export(model)
    strict_check(result.text)
    if model.discount is None:
        assert "discount: 0.95" in result.text and any("default 'discount: 0.95'" in w for w in result.warnings)


# ------------------------------------------------------------------ round trips
def check_round_trip(model: POMDP) -> None:
    result = export(model)
    back = loads(result.text)
    if not result.exact:
        return
    assert (back.states, back.actions, back.observations) == (model.states, model.actions, model.observations)
    assert back.transition == model.transition and back.observation == model.observation
    assert back.start == model.start
    assert entries(back, back.rewards) == entries(model, model_rewards(model))
    if model.discount is not None:
        assert back.discount == model.discount
    exact = loads(export(model, keep_extensions=True).text)
    assert exact.observation_overrides == model.observation_overrides and exact.discount == model.discount


@pytest.mark.parametrize("name", FILES)
def test_shipped_files_round_trip_exactly_where_exact(name: str) -> None:
    model = shipped(name)
    check_round_trip(model)
    if name in ("1d.POMDP", "4x4.95.POMDP", "floatreset.pomdp"):  # renormalised to 1/3, 1/15; an OO: rule
        assert not export(model).exact
    else:
        assert export(model).exact


@pytest.mark.parametrize(("label", "model"), spec_models(), ids=[label for label, _ in spec_models()])
def test_spec_tasks_round_trip_exactly(label: str, model: POMDP) -> None:
    assert export(model).exact
    check_round_trip(model)


def test_pocman_rewards_become_r_lines() -> None:
    target = next(t.pomdp for t in load_model(ROOT / "specs/set2.yaml").tasks if t.name == "target")
    text = export(target).text
    rewards = [line for line in text.splitlines() if line.startswith("R:")]
    labels = target.observations
    assert len(rewards) == len(labels)
    for line in rewards:
        o = int(line.split(":")[4].split()[0])
        assert F(line.split()[-1]) == F(labels[o][1:])  # "2-1" -> -1, "0+10" -> 10
    back = loads(text)
    assert back.rewards.reward(0, 0, 0, labels.index("0+10")) == 10


def test_explicit_discount_and_defaults() -> None:
    model = shipped("tiger.aaai.POMDP")
    assert "discount: 0.5\n" in export(model, discount=F(1, 2)).text
    assert any("instead of the model's 3/4" in w for w in export(model, discount=F(1, 2)).warnings)
    with pytest.raises(Exception, match="discount must be"):
        export(model, discount=F(3, 2))
    zero = replace(model, rewards=Rewards(), discount=None)
    result = export(zero)
    assert "R: * : * : * : * 0" in result.text and any("no rewards" in w for w in result.warnings)


def test_non_terminating_rows_are_rounded_to_valid_rows_with_a_warning() -> None:
    model = shipped("1d.POMDP")  # renormalised: rows of thirds
    result = export(model)
    assert not result.exact and any("NOT exact" in w for w in result.warnings)
    strict_check(result.text)
    back = loads(result.text)  # reads without renormalise: every printed row sums to exactly 1
    places = 6 + len(str(model.n_states))
    for m1, m2 in zip(back.transition, model.transition):
        for r1, r2 in zip(m1, m2):
            assert all(abs(x - y) <= F(model.n_states, 10**places) for x, y in zip(r1, r2))
    network = shipped("network.POMDP")  # start 1/7 each: exact as 'uniform'
    assert "start: uniform" in export(network).text and export(network).exact


def test_uniform_rows_without_a_decimal_are_written_exactly_as_uniform() -> None:
    third = F(1, 3)
    model = from_arrays("thirds", transition=[[[third] * 3, [1, 0, 0], [0, 1, 0]]],
                        observation=[[[third] * 3] * 3], start=[third] * 3)
    result = export(model)
    assert result.exact and not any("NOT exact" in w for w in result.warnings)
    assert "T: a0 : s0\nuniform\n" in result.text and "O: a0\nuniform\n" in result.text and "start: uniform" in result.text
    strict_check(result.text)
    back = loads(result.text)
    assert back.transition == model.transition and back.observation == model.observation


def test_decimals_forces_places() -> None:
    tiger = shipped("tiger.aaai.POMDP")
    text = export(tiger, decimals=1).text
    assert "\n0.8 0.2\n0.2 0.8\n" in text  # 0.85 -> 0.8, 0.15 -> 0.2 (half-even)
    strict_check(text)
    assert not export(tiger, decimals=1).exact and export(tiger, decimals=2).exact


@given(st.integers(1, 12).flatmap(lambda n: distributions(n, max_denominator=30)), st.integers(1, 8))
def test_fix_row_gives_a_distribution_close_to_the_row(row: tuple[F, ...], places: int) -> None:
    fixed = fix_row(row, places)
    assert sum(fixed) == 1 and all(v >= 0 for v in fixed)
    assert all((v * 10**places).denominator == 1 for v in fixed)
    assert all(abs(v - w) <= len(row) * F(1, 10**places) for v, w in zip(fixed, row))


# ------------------------------------------------------------------ OO: expansion
def test_floatreset_expansion_is_the_same_process() -> None:
    model = shipped("floatreset.pomdp")
    result = export(model)
    assert any("OO: overrides expanded into 1 extra state" in w for w in result.warnings)
    strict_check(result.text)
    back = loads(result.text)
    assert back.n_states == model.n_states + 1 and not back.observation_overrides
    same_process(model, back)
    # the copy of state 0 carries state 0's rewards
    assert all(back.rewards.reward(1, 5, s2, o) == model.rewards.reward(1, 0, s2, o)
               for s2 in range(6) for o in range(2))


@st.composite
def models_with_overrides(draw: st.DrawFn) -> POMDP:
    model = draw(pomdps(max_states=3, max_actions=2, max_observations=2))
    n_s, n_a, n_o = model.n_states, model.n_actions, model.n_observations
    keys = st.tuples(st.integers(0, n_a - 1), st.integers(0, n_s - 1), st.integers(0, n_s - 1))
    overrides = draw(st.dictionaries(keys, distributions(n_o, max_denominator=8), min_size=1, max_size=4))
    rules = draw(st.lists(st.tuples(*(st.one_of(st.none(), st.integers(0, n - 1)) for n in (n_a, n_s, n_s, n_o)),
                                    st.fractions(-5, 5, max_denominator=4)), max_size=4))
    return replace(model, observation_overrides=tuple(sorted(overrides.items())),
                   rewards=Rewards(tuple((*r[:4], F(r[4])) for r in rules)))


@given(models_with_overrides())
def test_expanding_overrides_keeps_every_sequence_probability(model: POMDP) -> None:
    expanded, added = expand_overrides(model, model.rewards)
    assert added == len(model.observation_overrides) and not expanded.observation_overrides
    same_process(model, expanded)
    base = list(range(model.n_states)) + [k[2] for k, _ in model.observation_overrides]
    for a, u, v, o in itertools.product(*(range(n) for n in (model.n_actions, len(base), len(base), model.n_observations))):
        assert expanded.rewards.reward(a, u, v, o) == model.rewards.reward(a, base[u], base[v], o)
    back = loads(export(model).text)  # the written file, rounded where 1/3 has no decimal
    steps = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    for seq in itertools.product(steps, repeat=2):
        assert abs(back.history_probability(seq) - model.history_probability(seq)) < F(1, 10**5)


# ------------------------------------------------------------------ reader: numbers and sizes
PRE = "discount: 0.9\nvalues: reward\nstates: a b\nactions: go stay\nobservations: x y\n"
VALID = "T: * identity\nO: * uniform\n"


@pytest.mark.parametrize("bad", ["0.5.5", "0x1", "1.2e", "3/4/5", "1e5x", "0..5"])
@pytest.mark.parametrize("where", ["row", "entry", "start", "reward", "discount"])
def test_malformed_numbers_are_bad_numbers_at_their_line(bad: str, where: str) -> None:
    texts = {
        "row": PRE + f"T: go : a\n{bad} 0.5\nT: * identity\nO: * uniform\n",
        "entry": PRE + f"T: * identity\nO: * uniform\nO: go : a : x\n{bad}\n",
        "start": PRE + f"start:\n{bad} 0.5\n" + VALID,
        "reward": PRE + VALID + f"R: * : * : * : *\n{bad}\n",
        "discount": f"discount:\n{bad}\n" + PRE[14:] + VALID,
    }
    line = {"row": 7, "entry": 9, "start": 7, "reward": 9, "discount": 2}[where]
    with pytest.raises(CassandraError) as info:
        loads(texts[where], source="f.POMDP")
    assert info.value.where == f"f.POMDP:{line}"
    assert f"{bad!r} is not a valid number" in info.value.what
    assert "expected" in info.value.what and "found" not in info.value.what.split("valid number")[0]


@pytest.mark.parametrize(
    ("number", "limit"),
    [("1e999", "max_exponent"), ("1e-99999", "max_exponent"), ("0." + "0" * 500 + "1", "max_exponent"),
     ("1" * 5000 + "/" + "3" * 5000, "max_digits"), ("1" * 1001, "max_digits")],
)
def test_extreme_numbers_are_refused_naming_the_limit_and_flag(number: str, limit: str) -> None:
    with pytest.raises(LimitExceeded) as info:
        loads(PRE + VALID + f"R: * : * : * : * {number}\n", source="f.POMDP")
    assert info.value.where == "f.POMDP:8"
    assert limit in info.value.what and limits.FLAGS[limit] in info.value.what
    assert len(str(info.value)) < 300  # the number is shown short


def test_long_but_allowed_numbers_are_shown_short() -> None:
    huge = "2" + "0" * 300
    with pytest.raises(CassandraError) as info:
        loads(PRE + f"T: go : a : a {huge}\n" + VALID)
    assert "greater than 1" in info.value.what and len(info.value.what) < 200


@pytest.mark.parametrize(
    ("sizes", "line"),
    [("states: 3000 actions: 4000 observations: 2", 1), ("states: 300 actions: 1\nobservations: 99000", 1),
     ("actions: 10\nobservations: 7000\nstates: 300", 3), ("states: 2 actions: 1 observations: 20000001", 1)],
)
def test_huge_declared_sizes_are_refused_at_once(sizes: str, line: int) -> None:
    began = time.perf_counter()
    with pytest.raises(LimitExceeded) as info:
        loads(f"discount: 0.9 values: reward\n{sizes}\nT: * identity\nO: * uniform\n", source="big.POMDP")
    assert time.perf_counter() - began < 5
    assert info.value.where.startswith("big.POMDP:") and "--max-entries" in info.value.what
    with limits.using(limits.Limits(max_entries=10)):
        with pytest.raises(LimitExceeded, match="max_entries = 10"):
            loads(PRE + VALID)


def test_sizes_within_the_limit_are_read_in_linear_time() -> None:
    # A shared 'uniform' row is summed once, not once per (action, state).
    text = "discount: 0.9 values: reward states: 30 actions: 10 observations: 3000\nT: * identity\nO: * uniform\n"
    model = loads(text)
    assert model.observation[9][29][0] == F(1, 3000)


def test_zero_rewards_need_no_rules() -> None:
    m = loads(PRE + VALID + "R: * : * : * : * 0\nR: go : a : a : x 0\n")
    assert m.rewards.rules == () and not m.rewards
    m = loads(PRE + VALID + "R: * : * : * : * 5\nR: go : a : * : * 0\nR: go : a : a : x 0\n")
    assert len(m.rewards.rules) == 2 and m.rewards.reward(0, 0, 0, 0) == 0 and m.rewards.reward(1, 0, 0, 0) == 5


def test_rewards_expected_and_arrays() -> None:
    tiger = shipped("tiger.aaai.POMDP")
    assert tiger.rewards.expected(tiger, 0, 0) == -1
    assert tiger.rewards.expected(tiger, 1, 0) == -100 and tiger.rewards.expected(tiger, 1, 1) == 10
    arr = tiger.rewards.to_array(tiger.n_actions, tiger.n_states, tiger.n_observations)
    assert arr.shape == (3, 2, 2, 2) and arr[1, 0, 1, 1] == -100 and arr[0, 1, 0, 0] == -1
    assert tiger.rewards.expected_array(tiger).tolist() == [[-1, -1], [-100, 10], [10, -100]]


# ------------------------------------------------------------------ CLI (subprocess)
def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "psrverify", *args], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.slow
def test_cli_export_of_set2_is_solver_readable(tmp_path: Path) -> None:
    out = tmp_path / "t.POMDP"
    done = run_cli("export", str(ROOT / "specs/set2.yaml"), "-o", str(out), "--task", "target")
    assert done.returncode == 0, done.stderr
    strict_check(out.read_text())
