"""Unit tests of the .POMDP reader and writer: real files, each format feature on a tiny
inline text with hand-derived fractions, every error with its line, renormalise, writing."""

from __future__ import annotations

import re
import time
from dataclasses import replace
from fractions import Fraction as F
from pathlib import Path

import pytest

from psrverify import cassandra
from psrverify.cassandra import dump, dumps, load, loads
from psrverify.errors import CassandraError, LimitExceeded, PsrVerifyError
from psrverify.pomdp import POMDP, from_arrays
from psrverify.rewards import Rewards

# Lines 1-5; what a test appends starts on line 6.
PRE = "discount: 0.9\nvalues: reward\nstates: a b\nactions: go stay\nobservations: x y\n"
VALID = "T: * identity\nO: * uniform\n"
NEEDS_RENORMALISE = {"1d.POMDP", "4x4.95.POMDP"}


def same_model(m1: POMDP, m2: POMDP) -> None:
    """Every part of a model the format carries is equal, exactly."""
    assert m1.states == m2.states
    assert m1.actions == m2.actions
    assert m1.observations == m2.observations
    assert m1.transition == m2.transition
    assert m1.observation == m2.observation
    assert m1.start == m2.start
    assert dict(m1.observation_overrides) == dict(m2.observation_overrides)
    assert entries(m1) == entries(m2)
    assert m1.discount == m2.discount
    assert m1.values == m2.values


def entries(model: POMDP) -> dict[tuple[int, int, int, int], F]:
    """Every nonzero reward of ``model``, expanded."""
    return Rewards.coerce(model.rewards).entries(model.n_actions, model.n_states, model.n_observations)


def sources_table(folder: Path) -> dict[str, tuple[int, int, int]]:
    rows = re.findall(r"^\| (\S+) \| (\d+) \| (\d+) \| (\d+) \|", (folder / "SOURCES.md").read_text(), re.M)
    return {name: (int(s), int(a), int(o)) for name, s, a, o in rows}


def load_real(folder: Path, name: str) -> POMDP:
    return load(folder / name, renormalise=name in NEEDS_RENORMALISE)


# ------------------------------------------------------------------ real files
def test_every_shipped_file_is_in_the_sources_table(pomdp_files: Path) -> None:
    shipped = {p.name for p in pomdp_files.iterdir() if p.suffix.lower() == ".pomdp"}
    assert shipped == set(sources_table(pomdp_files))
    assert len(shipped) == 11


@pytest.mark.parametrize(
    "name",
    [
        "tiger.aaai.POMDP", "paint.95.POMDP", "floatreset.pomdp", "network.POMDP", "shuttle.95.POMDP",
        "4x3.95.POMDP", "cheese.95.POMDP", "bridge-repair.POMDP", "1d.POMDP", "4x4.95.POMDP", "hallway.POMDP",
    ],
)
def test_real_file_sizes_match_sources(pomdp_files: Path, name: str) -> None:
    model = load_real(pomdp_files, name)
    assert (model.n_states, model.n_actions, model.n_observations) == sources_table(pomdp_files)[name]
    assert model.name == Path(name).stem
    assert all(isinstance(v, F) for row in model.transition[0] for v in row)


def test_real_file_details(pomdp_files: Path) -> None:
    bridge = load(pomdp_files / "bridge-repair.POMDP")
    assert (bridge.values, bridge.discount) == ("cost", F(1))
    assert bridge.actions[0] == "no-repair-and-no-inspect"
    assert bridge.transition[0][0] == (F("0.80"), F("0.13"), F("0.02"), F(0), F("0.05"))
    network = load(pomdp_files / "network.POMDP")  # no start line: uniform; values on the next line
    assert network.start == (F(1, 7),) * 7
    assert network.transition[0][0][:4] == (F(1, 2), F(3, 10), F(1, 10), F(1, 10))
    assert entries(network)[(0, 0, 0, 0)] == -20
    hallway = load(pomdp_files / "hallway.POMDP")
    assert hallway.start[0] == F("0.017865") and hallway.start[-1] == 0
    assert hallway.transition[3][59] == hallway.start  # 'T: * : 59' repeats the start vector
    assert len(entries(hallway)) == 4 * 5 * 60 * 21
    shuttle = load(pomdp_files / "shuttle.95.POMDP")  # the later R: GoForward : 6 : 6 line
    assert entries(shuttle)[(1, 6, 6, 0)] == -3 and (1, 7, 6, 0) not in entries(shuttle)


def test_tiger_probabilities_are_exact(pomdp_files: Path) -> None:
    tiger = load(pomdp_files / "tiger.aaai.POMDP")
    listen_left = tiger.encode((("listen", "tiger-left"),))
    assert tiger.probability(listen_left) == F(1, 2)
    expected = (F("0.85") ** 2 / 2 + F("0.15") ** 2 / 2) / F(1, 2)
    assert tiger.probability(listen_left, listen_left) == expected == F(149, 200)
    assert tiger.transition[0] == ((1, 0), (0, 1))  # identity
    assert tiger.transition[1] == ((F(1, 2), F(1, 2)),) * 2  # uniform
    rewards = entries(tiger)
    assert rewards[(0, 1, 0, 1)] == -1 and rewards[(1, 0, 1, 0)] == -100 and rewards[(2, 0, 0, 0)] == 10
    assert len(rewards) == 24
    assert tiger.discount == F(3, 4)


def test_floatreset_oo_rule_makes_observations_depend_on_the_previous_state(pomdp_files: Path) -> None:
    fr = load(pomdp_files / "floatreset.pomdp")
    assert fr.start == (1, 0, 0, 0, 0)  # 'start: 0' is a state index
    assert fr.observation_overrides == (((1, 0, 0), (F(0), F(1))),)
    assert fr.probability(fr.encode((("r", "1"),))) == 1  # reset from state 0 shows 1
    # f from 0 stays at 0 with probability 1/2; only then does r show 1.
    assert fr.probability(fr.encode((("f", "0"), ("r", "1")))) == F(1, 2)
    assert fr.probability(fr.encode((("f", "0"), ("f", "0"), ("r", "1")))) == F(1, 2)
    assert entries(fr)[(1, 4, 0, 1)] == 4 and (1, 0, 0, 0) not in entries(fr)


def test_hallway_loads_well_under_a_second(pomdp_files: Path) -> None:
    text = (pomdp_files / "hallway.POMDP").read_text()
    best = float("inf")
    for _ in range(3):
        began = time.perf_counter()
        loads(text)
        best = min(best, time.perf_counter() - began)
    assert best < 1.0, f"hallway.POMDP took {best:.2f} s"


# ------------------------------------------------------------------ renormalise
@pytest.mark.parametrize(
    ("name", "line", "row", "total"),
    [
        ("1d.POMDP", 13, "T: w0 : goal", "999999/1000000 (0.999999)"),
        ("4x4.95.POMDP", 8, "the start vector (start:)", "200001/200000 (1.000005)"),
    ],
)
def test_rows_off_by_rounding_fail_with_a_clear_message(
    pomdp_files: Path, name: str, line: int, row: str, total: str
) -> None:
    with pytest.raises(CassandraError) as info:
        load(pomdp_files / name)
    assert info.value.where == f"{pomdp_files / name}:{line}"
    assert f"{row} sums to {total}, not exactly 1" in info.value.what
    assert "renormalise=True" in info.value.what and "--renormalise" in info.value.what


def test_renormalise_divides_rows_by_their_exact_sum(pomdp_files: Path) -> None:
    one_d = load(pomdp_files / "1d.POMDP", renormalise=True)
    third = F(1, 3)
    assert one_d.transition[0][3] == one_d.transition[1][3] == (third, third, third, 0)
    assert one_d.transition[0][0] == (1, 0, 0, 0)
    assert "renormalised 2 row(s)" in one_d.origin
    grid = load(pomdp_files / "4x4.95.POMDP", renormalise=True)
    assert grid.start == (F(1, 15),) * 15 + (F(0),)
    assert grid.transition[0][15] == grid.start
    assert "renormalised 5 row(s)" in grid.origin


def test_renormalise_leaves_exact_rows_alone_and_cannot_fix_zero_rows(pomdp_files: Path) -> None:
    same_model(load(pomdp_files / "tiger.aaai.POMDP", renormalise=True), load(pomdp_files / "tiger.aaai.POMDP"))
    with pytest.raises(CassandraError, match="never set"):
        loads(PRE + "T: go identity\nO: * uniform\n", renormalise=True)
    fixed = loads(PRE + "T: * identity\nO: go : a 0.2 0.2\nO: * : b uniform\nO: stay uniform\n", renormalise=True)
    assert fixed.observation[0][0] == (F(1, 2), F(1, 2))


# ------------------------------------------------------------------ format features
def test_wildcards_in_every_position() -> None:
    m = loads(PRE + "T: * : * : b 1\nO: go : * uniform\nO: stay : * : x 1\nR: * : a : * : y 2\n")
    assert m.transition == (((0, 1), (0, 1)),) * 2
    assert m.observation[0] == ((F(1, 2), F(1, 2)),) * 2
    assert m.observation[1] == ((1, 0), (1, 0))
    assert entries(m) == {(a, 0, s2, 1): 2 for a in range(2) for s2 in range(2)}


def test_uniform_is_exact_and_identity_reset_keywords() -> None:
    text = (
        "discount: 0.5 values: reward states: 3 actions: 2 observations: 3\n"
        "start: 0.25 0.25 0.5\n"
        "T: 0 uniform\nT: 1 identity\nT: 1 : 2 reset\n"
        "O: 0 uniform\nO: 1 identity\n"
    )
    m = loads(text)
    assert m.transition[0] == ((F(1, 3),) * 3,) * 3
    assert m.transition[1] == ((1, 0, 0), (0, 1, 0), (F(1, 4), F(1, 4), F(1, 2)))
    assert m.observation[1] == ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    assert m.states == ("0", "1", "2") and m.actions == ("0", "1")


S4 = "states: s0 s1 s2 s3\nactions: a\nobservations: o\n"


@pytest.mark.parametrize(
    ("start", "expected"),
    [
        ("", (F(1, 4),) * 4),
        ("start: uniform", (F(1, 4),) * 4),
        ("start: s2", (0, 0, 1, 0)),
        ("start: 2", (0, 0, 1, 0)),
        ("start include: s0 s2", (F(1, 2), 0, F(1, 2), 0)),
        ("start include: 0 3 0", (F(1, 2), 0, 0, F(1, 2))),
        ("start exclude: s1", (F(1, 3), 0, F(1, 3), F(1, 3))),
        ("start: 0.1 0.2 0.3 0.4", (F(1, 10), F(1, 5), F(3, 10), F(2, 5))),
        ("start:\n1/8 .125 25e-2 5E-1", (F(1, 8), F(1, 8), F(1, 4), F(1, 2))),
    ],
)
def test_start_forms(start: str, expected: tuple) -> None:
    assert loads(S4 + start + "\nT: a identity\nO: a uniform\n").start == tuple(F(v) for v in expected)


def test_single_state_start_is_a_vector_or_an_index() -> None:
    one = "states: 1 actions: 1 observations: 1 {} T: 0 identity O: 0 uniform"
    assert loads(one.format("start: 1")).start == (1,)
    assert loads(one.format("start: 0")).start == (1,)
    assert loads(one.format("start: 1.0")).start == (1,)


def test_last_line_wins_entry_by_entry() -> None:
    m = loads(
        PRE
        + "T: * uniform\nT: go : a : a 1\nT: go : a : b 0\n"
        + "O: * uniform\nO: stay\n1 0\n0 1\nO: stay : b : x 0.25\nO: stay : b : y 0.75\n"
        + "R: * : * : * : * 5\nR: go : a : * : * 0\nR: stay : b : a : y -1.5\n"
    )
    assert m.transition[0] == ((1, 0), (F(1, 2), F(1, 2)))
    assert m.transition[1] == ((F(1, 2), F(1, 2)),) * 2
    assert m.observation[1] == ((1, 0), (F(1, 4), F(3, 4)))
    rewards = entries(m)
    assert len(rewards) == 16 - 4  # the zeros of 'go : a' are dropped
    assert rewards[(1, 1, 0, 1)] == F(-3, 2) and rewards[(1, 1, 0, 0)] == 5
    whole = loads(PRE + "T: go : a : a 1\nT: go : a : b 0\nT: * uniform\nO: * uniform\n")
    assert whole.transition[0][0] == (F(1, 2), F(1, 2))  # a later matrix replaces the entries


def test_reward_forms_row_and_matrix() -> None:
    m = loads(PRE + VALID + "R: go : a : b 1 2\nR: stay : b\n1 2\n3 4\n")
    assert entries(m) == {
        (0, 0, 1, 0): 1, (0, 0, 1, 1): 2,
        (1, 1, 0, 0): 1, (1, 1, 0, 1): 2, (1, 1, 1, 0): 3, (1, 1, 1, 1): 4,
    }
    cost = loads(PRE.replace("values: reward", "values: cost") + VALID + "R: go : * : * : * 10")
    assert cost.values == "cost" and set(entries(cost).values()) == {10}


def test_oo_rows_and_entries() -> None:
    m = loads(PRE + VALID + "OO: go : a : * : y 1\nOO: go : a : * : x 0\nOO: stay : b : b\n0.25 0.75\n")
    assert dict(m.observation_overrides) == {
        (0, 0, 0): (0, 1), (0, 0, 1): (0, 1), (1, 1, 1): (F(1, 4), F(3, 4)),
    }
    # From a (probability 1/2) go stays at a and the override shows y surely; from b,
    # O: go : b is uniform.
    assert m.probability(m.encode((("go", "y"),))) == F(1, 2) * 1 + F(1, 2) * F(1, 2)
    assert m.observation_row(0, 0, 0) == (0, 1) and m.observation_row(0, 1, 1) == (F(1, 2), F(1, 2))
    with pytest.raises(CassandraError) as info:
        loads(PRE + VALID + "OO: go : a : b : x 0.5\n")
    assert info.value.where == "<string>:8" and "OO: go : a : b sums to 1/2" in info.value.what


def test_names_or_indices_comments_and_layout() -> None:
    m = loads(
        PRE
        + "T:go:a:a 1 # tight colons, a comment\nT: 0 : 1 : 0\n  1.0\n"
        + "T: stay # a comment between tokens\n identity\nO: * uniform\n"
    )
    assert m.transition[0] == ((1, 0), (1, 0))
    text = "\ufeff" + PRE.replace("\n", "\r\n") + VALID
    assert loads(text).transition[1] == ((1, 0), (0, 1))


def test_psrverify_comment_names_sets_declared_by_count() -> None:
    text = 'states: 2\n#!psrverify states: ["2-1", "x y"]\nactions: 1 observations: 1\nT: 0 identity O: 0 uniform'
    assert loads(text).states == ("2-1", "x y")


# ------------------------------------------------------------------ errors
ERRORS = [
    ("negative", PRE + "T: go\n0.5 0.5\n-0.5 1.5\nT: stay identity\nO: * uniform\n", 8,
     "T: go (row b): negative probability -0.5"),
    ("above one", PRE + "T: go : a : a 1.5\n" + VALID, 6, "probability 1.5 is greater than 1"),
    ("short row", PRE + "T: go : a\n0.5\n" + VALID, 7, "T: go : a: expected 2 probabilities (one per next state), found 1"),
    ("long matrix", PRE + "T: go\n1 0\n0 1\n0.5\nO: * uniform\n", 9, "expected a 2x2 matrix (4 probabilities), found 5"),
    ("two values", PRE + "T: go : a : a 0.5 0.5\n" + VALID, 6, "expected one probability, found 2"),
    ("unknown state", PRE + "T: go : aa : b 1\n" + VALID, 6, "T: go: unknown state 'aa' (the file names 2: a, b); did you mean 'a'?"),
    ("unknown action", PRE + VALID + "R: goo : a : a : x 1\n", 8, "unknown action 'goo'"),
    ("unknown obs", PRE + VALID + "O: go : a : z 1\n", 8, "unknown observation 'z'"),
    ("index range", PRE + "T: go : 5 : 0 1\n" + VALID, 6, "state index 5 is out of range (the file declares 2 states: 0..1)"),
    ("fraction index", PRE + "T: go : 0.5 : 0 1\n" + VALID, 6, "expected a state name, index or '*', found '0.5'"),
    ("missing obs", "discount: 0.9\nstates: 2\nactions: 1\n\nT: 0 identity\n", 5, "missing preamble: observations:"),
    ("empty", "# only a comment\n", 1, "missing preamble: states:, actions:, observations:"),
    ("garbage char", PRE + VALID + "R: go : a : b : x 1 @\n", 8, "unexpected character '@'"),
    ("garbage word", PRE + "T: go identity foo\n" + VALID, 6, "unexpected 'foo' after T: go (line 6)"),
    ("section typo", PRE + VALID + "Rr: * : * : * : * 1\n", 8, "unknown section 'Rr:'; did you mean 'R'?"),
    ("typo after list", PRE + "Tt: * identity\n", 6, "unknown section 'Tt:'; did you mean 'T'?"),
    ("missing colon", PRE + "T go identity\n" + VALID, 6, "'T' is a keyword of the format and cannot be an observation name"),
    ("declared twice", PRE + "states: 3\n" + VALID, 6, "states: is declared twice (first on line 3)"),
    ("start late", PRE + VALID + "start: uniform\n", 8, "start: must come before the first T:"),
    ("preamble late", PRE + VALID + "discount: 0.5\n", 8, "discount: must come before the first T:"),
    ("discount range", "discount: 1.5\n" + PRE[14:] + VALID, 1, "discount: 1.5 is not in [0, 1]"),
    ("values", "values: rewards\n" + PRE[:14] + PRE[29:] + VALID, 1, "did you mean 'reward'?"),
    ("never set", PRE + "T: go identity\nO: * uniform\n", 7, "T: stay : a is never set (all its entries are 0)"),
    ("sum", PRE + "T: * identity\nO: * uniform\nO: go : b\n0.3 0.3\n", 9,
     "O: go : b sums to 3/5 (0.6), not exactly 1 (row last set on line 9)"),
    ("reset in O", PRE + VALID + "O: go : a reset\n", 8, "'reset' cannot be used here"),
    ("identity in T row", PRE + VALID + "T: go : a identity\n", 8, "'identity' cannot be used here"),
    ("identity non-square O", "states: 2 actions: 1 observations: 3\nT: 0 identity\nO: 0 identity\n", 3,
     "'identity' needs as many observations as states"),
    ("divide by zero", PRE + "T: go : a : a 1/0\n" + VALID, 6, "'1/0' divides by zero"),
    ("huge count", "states: " + "9" * 5000 + "\n", 1, "(5000 characters) is too large"),
    ("zero states", "states: 0\n", 1, "needs at least one state"),
    ("number in names", "states: a 1\n", 1, "expected state names (starting with a letter) or a count, found '1'"),
    ("duplicate name", "states: a a\n", 1, "the state name 'a' is listed twice"),
    ("start short", PRE + "start: 0.5\n" + VALID, 6, "start: expected 2 probabilities (one per state), found 1"),
    ("start name", PRE + "start: c\n" + VALID, 6, "start: unknown state 'c'"),
    ("start star", PRE + "start: *\n" + VALID, 6, "start: expected a vector, 'uniform' or a state"),
    ("exclude all", PRE + "start exclude: a b\n" + VALID, 6, "start exclude: excludes every state"),
    ("R without state", PRE + VALID + "R: go 1 2\n", 8, "expected at least 'R: action : state'"),
    ("OO short", PRE + VALID + "OO: go : a 0.5 0.5\n", 8, "expected 'OO: action : state : next-state' and a row"),
    ("cut off", PRE + "T: go : a :", 6, "T: go : a: expected a state (a name, an index or '*'), found the end of the file"),
    ("next section early", PRE + "T: go :\nO: * uniform\n", 7, "found the next section 'O:'"),
    ("pragma count", '#!psrverify states: ["x"]\n' + PRE.replace("states: a b", "states: 2") + VALID, 1,
     "#!psrverify states: lists 1 names for 2 states"),
    ("pragma json", "#!psrverify states: [x\n" + PRE + VALID, 1, "is not a JSON list of strings"),
    ("pragma on names", '#!psrverify states: ["x", "y"]\n' + PRE + VALID, 1, "names a set the file already lists"),
    ("pragma unknown", "#!psrverify colours: []\n" + PRE + VALID, 1, "a '#!psrverify' comment must read"),
]


@pytest.mark.parametrize(("text", "line", "message"), [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS])
def test_errors_name_the_line_and_the_problem(text: str, line: int, message: str) -> None:
    with pytest.raises(CassandraError) as info:
        loads(text, source="bad.POMDP")
    assert info.value.where == f"bad.POMDP:{line}", info.value
    assert message in info.value.what


# Valid requests beyond a limit: refused naming the limit and the flag that raises it.
LIMITS = [
    ("huge exponent", PRE + VALID + "R: * : * : * : * 1e99999\n", 8, "max_exponent", "--max-exponent"),
    ("huge number", PRE + VALID + "R: * : * : * : * " + "1" * 5000 + "\n", 8, "max_digits", "--max-digits"),
    # T and O need one nonzero a row: 2 * 60 * 200000 = 24M stored entries at least.
    ("too many states", "states: 200000 actions: 60 observations: 1\n", 1, "max_entries", "--max-entries"),
    # uniform rows over 5000 states: 25M nonzero entries, refused at the T: line.
    ("too large tables", "states: 5000 actions: 1 observations: 2\nT: * uniform", 2, "max_entries", "--max-entries"),
]


@pytest.mark.parametrize(("text", "line", "limit", "flag"), [e[1:] for e in LIMITS], ids=[e[0] for e in LIMITS])
def test_limits_name_the_line_the_limit_and_its_flag(text: str, line: int, limit: str, flag: str) -> None:
    with pytest.raises(LimitExceeded) as info:
        loads(text, source="bad.POMDP")
    assert info.value.where == f"bad.POMDP:{line}", info.value
    assert f"exceeds the limit {limit} = " in info.value.what and flag in info.value.what


def test_load_errors_are_cassandra_errors(tmp_path: Path) -> None:
    with pytest.raises(CassandraError, match="cannot read the file") as info:
        load(tmp_path / "missing.POMDP")
    assert info.value.where == str(tmp_path / "missing.POMDP")
    with pytest.raises(CassandraError, match="cannot read the file"):
        load(tmp_path)
    latin = tmp_path / "latin.POMDP"
    latin.write_bytes(PRE.encode() + b"# caf\xe9\n" + VALID.encode())
    with pytest.raises(CassandraError, match="not UTF-8") as info:
        load(latin)
    assert info.value.where == f"{latin}:6"
    with pytest.raises(CassandraError, match="must be a str"):
        loads(PRE.encode())  # type: ignore[arg-type]
    assert issubclass(CassandraError, PsrVerifyError)


# ------------------------------------------------------------------ writer
@pytest.mark.parametrize(
    "name",
    [
        "tiger.aaai.POMDP", "paint.95.POMDP", "floatreset.pomdp", "network.POMDP", "shuttle.95.POMDP",
        "4x3.95.POMDP", "cheese.95.POMDP", "bridge-repair.POMDP", "1d.POMDP", "4x4.95.POMDP", "hallway.POMDP",
    ],
)
def test_real_files_round_trip_exactly(pomdp_files: Path, name: str) -> None:
    model = load_real(pomdp_files, name)
    same_model(loads(dumps(model, keep_extensions=True)), model)


# pomdp-solve's lexer: what its parser accepts as tokens.
_SOLVE_TOKEN = re.compile(r"[A-Za-z][A-Za-z0-9_-]*|-?(?:[0-9]+\.[0-9]+|[0-9]+)|:|\*")


def solve_tokens_ok(text: str) -> bool:
    """Whether every line outside comments is made of pomdp-solve tokens only."""
    return all(
        _SOLVE_TOKEN.fullmatch(tok)
        for line in text.splitlines()
        for tok in line.partition("#")[0].replace(":", " : ").split()
    )


def test_decimal_models_are_written_in_plain_pomdp_solve_syntax(pomdp_files: Path) -> None:
    for name in ("tiger.aaai.POMDP", "bridge-repair.POMDP", "hallway.POMDP", "shuttle.95.POMDP"):
        text = dumps(load(pomdp_files / name))
        assert solve_tokens_ok(text), name
        assert "#!psrverify" not in text and "OO:" not in text
    assert not solve_tokens_ok(dumps(load(pomdp_files / "1d.POMDP", renormalise=True), keep_extensions=True))  # 1/3


def test_tiger_is_written_compactly(pomdp_files: Path) -> None:
    text = dumps(load(pomdp_files / "tiger.aaai.POMDP"))
    assert "states: tiger-left tiger-right\n" in text
    assert "O: listen\n0.85 0.15\n0.15 0.85\n" in text
    assert [line for line in text.splitlines() if line.startswith("R:")] == [
        "R: listen : * : * : * -1",
        "R: open-left : tiger-left : * : * -100",
        "R: open-left : tiger-right : * : * 10",
        "R: open-right : tiger-left : * : * 10",
        "R: open-right : tiger-right : * : * -100",
    ]
    hallway = dumps(load(pomdp_files / "hallway.POMDP"))
    assert [line for line in hallway.splitlines() if line.startswith("R:")] == [
        f"R: * : * : {s} : * 1" for s in (56, 57, 58, 59)
    ]


def pocman_like() -> POMDP:
    """Paper-style names that are not Cassandra tokens, and a 1/3 that is no finite decimal."""
    third, two_thirds = F(1, 3), F(2, 3)
    return from_arrays(
        "pocman-like",
        transition=[[[third, two_thirds], [0, 1]], [[1, 0], [F("0.95"), F("0.05")]]],
        observation=[[[1, 0, 0], [0, F(1, 2), F(1, 2)]]] * 2,
        start=[1, 0],
        states=["cell (1, 1)", "cell (2, 1)"],
        actions=["N", "E"],
        observations=["2-1", "2+10", "0-1"],
        discount=F("0.95"),
    )


def test_names_that_are_not_tokens_go_to_a_psrverify_comment() -> None:
    model = pocman_like()
    text = dumps(model, keep_extensions=True)
    assert "observations: 3\n" in text and '#!psrverify observations: ["2-1", "2+10", "0-1"]' in text
    assert "states: 2\n" in text and "actions: N E\n" in text
    assert "1/3 2/3" in text and "which only psrverify reads" in text
    back = loads(text)
    same_model(back, model)
    assert back.probability(back.encode((("N", "2+10"),))) == F(2, 3) * F(1, 2)
    keywords = replace(model, actions=("T", "uniform"))
    assert '#!psrverify actions: ["T", "uniform"]' in dumps(keywords)
    same_model(loads(dumps(keywords, keep_extensions=True)), keywords)


def test_decimals_option_rounds_for_other_solvers(pomdp_files: Path) -> None:
    assert "\n0.333333 0.666667\n" in dumps(pocman_like(), decimals=6)
    one_d = load(pomdp_files / "1d.POMDP", renormalise=True)
    text = dumps(one_d, decimals=6)
    # The largest entry takes the rounding excess, so the printed row sums to exactly 1.
    assert "\n0.333334 0.333333 0.333333 0\n" in text and "NOT exact" in text
    assert solve_tokens_ok(text)
    back = loads(text)
    assert back.transition[0][3] == (F("0.333334"), F("0.333333"), F("0.333333"), 0)
    assert all(abs(x - y) <= F(1, 10**6) for m, n in zip(back.transition, one_d.transition)
               for r, q in zip(m, n) for x, y in zip(r, q))
    with pytest.raises(CassandraError, match="decimals must be None or an integer >= 1"):
        dumps(one_d, decimals=0)


def test_a_model_without_discount_and_with_overrides_round_trips() -> None:
    model = replace(
        pocman_like(),
        discount=None,
        values="cost",
        observation_overrides=(((1, 1, 0), (F(1, 7), 0, F(6, 7))),),
        rewards=Rewards.from_entries((((0, 0, 1, 2), F(-1, 3)), ((1, 1, 1, 0), F(10)))),
    )
    text = dumps(model, keep_extensions=True)
    assert not any(line.startswith("discount:") for line in text.splitlines())
    assert "\nvalues: cost\n" in text and "\nOO: E : 1 : 0\n1/7 0 6/7\n" in text
    same_model(loads(text), model)


def test_large_models_are_written_as_sparse_entries() -> None:
    n = cassandra.DENSE_LIMIT + 8
    shift = [[F(int(j == (i + 1) % n)) for j in range(n)] for i in range(n)]
    half = [[F(1, 2) if j in (i, (i + 1) % n) else F(0) for j in range(n)] for i in range(n)]
    model = from_arrays(
        "ring", transition=[shift, half], observation=[[[F(1, 3), F(2, 3)]] * n] * 2, start=[1] + [0] * (n - 1)
    )
    text = dumps(model, keep_extensions=True)
    assert "T: a0 : s0 : s1 1\n" in text and "T: a1 : s3 : s4 0.5\n" in text
    assert "O: * : s0 : o0 1/3\n" in text  # both actions share O, so '*'
    assert text.count("\nT: ") == n + 2 * n
    same_model(loads(text), model)


def test_dump_writes_atomically(tmp_path: Path, pomdp_files: Path) -> None:
    target = tmp_path / "tiger.POMDP"
    target.write_text("old contents")
    tiger = load(pomdp_files / "tiger.aaai.POMDP")
    dump(tiger, target)
    assert [p.name for p in tmp_path.iterdir()] == ["tiger.POMDP"]
    back = load(target)
    same_model(back, tiger)
    assert back.name == "tiger"
    with pytest.raises(CassandraError, match="cannot write the file"):
        dump(tiger, tmp_path / "no" / "such" / "dir.POMDP")
    with pytest.raises(CassandraError, match="must be a psrverify.pomdp.POMDP"):
        dumps("tiger")  # type: ignore[arg-type]


# ------------------------------------------- max_entries counts what is stored
def _stored(model: POMDP) -> int:
    """Nonzero entries of T and O, row by row (what ``max_entries`` counts)."""
    return sum(
        sum(1 for v in row if v)
        for table in (model.transition, model.observation)
        for per_action in table
        for row in per_action
    )


def test_a_large_sparse_model_loads_under_the_default_entry_limit() -> None:
    from psrverify import limits

    n_s, n_a, n_o = 3000, 3, 3000
    dense = n_a * n_s * n_s + n_a * n_s * n_o
    assert dense > limits.Limits().max_entries  # the old dense count refused this file
    model = loads(f"states: {n_s} actions: {n_a} observations: {n_o}\nT: * identity\nO: * identity\n")
    assert (model.n_states, model.n_actions, model.n_observations) == (n_s, n_a, n_o)
    assert model.transition[2].nnz == n_s and model.observation[0].nnz == n_s


def test_the_entry_limit_counts_net_nonzero_entries_exactly() -> None:
    from psrverify import limits

    # 2 actions x 2 states: T identity (4 entries), then rows of 2 (8); O uniform over 2 (8):
    # 16 at line 8; the zero entry line then removes one T entry: 15 stored in the end.
    text = PRE + "T: * identity\nO: * uniform\nT: * : * uniform\nT: go : a : b 0\nT: go : a : a 1\n"
    with limits.using(limits.Limits(max_entries=16)):
        model = loads(text)  # overwritten rows are not counted twice
    assert sum(t.nnz for t in model.transition) + sum(t.nnz for t in model.observation) == 15
    with limits.using(limits.Limits(max_entries=15)):
        with pytest.raises(LimitExceeded, match="max_entries = 15") as info:
            loads(text)
    assert info.value.where == "<string>:8"  # where the count first passes the limit


def test_a_wildcard_line_over_the_entry_limit_is_refused_at_its_line() -> None:
    from psrverify import limits

    n = 3000  # T: * : * : * 1/3000 would store 9 million entries
    text = f"states: {n} actions: 1 observations: 1\nO: * uniform\nT: * : * : * 1/{n}\n"
    with limits.using(limits.Limits(max_entries=100_000)):
        with pytest.raises(LimitExceeded, match="--max-entries") as info:
            loads(text, source="wide.POMDP")
    assert info.value.where == "wide.POMDP:3"
    assert "nonzero exact entries" in info.value.what


def test_oo_rows_count_against_the_entry_limit() -> None:
    from psrverify import limits

    # T identity 4, O uniform 8; then 2 x 2 x 2 OO rows, each 2 observations stored dense: 16.
    text = PRE + VALID + "OO: * : * : * uniform\n"
    with limits.using(limits.Limits(max_entries=4 + 8 + 16)):
        assert len(loads(text).observation_overrides) == 8
    with limits.using(limits.Limits(max_entries=4 + 8 + 15)):
        with pytest.raises(LimitExceeded, match="max_entries") as info:
            loads(text)
    assert info.value.where == "<string>:8"


def test_sizes_that_cannot_fit_are_refused_after_the_preamble() -> None:
    # One nonzero a row at least: 2 * 2001 * 5000 > 20 million, whatever the tables say.
    with pytest.raises(LimitExceeded, match="at least one nonzero entry each") as info:
        loads("states: 5000 actions: 2001 observations: 1\nT: * identity\nO: * uniform\n", source="s.POMDP")
    assert info.value.where == "s.POMDP:1"
