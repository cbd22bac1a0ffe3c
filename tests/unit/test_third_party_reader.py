"""The export read by a real third-party reader and solver: pomdp-toolkit 0.0.4 (MIT, pure Python).

For every shipped ``.POMDP`` file, every task of both SET specs and random rational models,
``export`` writes the file, ``pomdp_toolkit.POMDPParser.parse`` reads it, and its arrays
(T, O, R, start, and the discount its preamble reader returns) are compared with the model's:
equal as float64 (the nearest double of each exact value) when the export is exact, else within
the rounding the writer states.  One of its solvers (Perseus) then solves small exported models.

Where pomdp-toolkit departs from the grammar (pomdp-solve's documented format), the test keeps
the grammar's side and is marked ``xfail(strict=True)`` with the reason, so a fixed reader shows up.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from dataclasses import replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from psrverify.cassandra import export, load, loads, model_rewards
from psrverify.cassandra.expand import expand_overrides
from psrverify.cassandra.lexer import is_token
from psrverify.cassandra.numbers import default_places
from psrverify.pomdp import POMDP
from psrverify.rewards import Rewards
from psrverify.spec import load_model
from psrverify.strategies import pomdps

with contextlib.redirect_stdout(io.StringIO()):  # it prints a warning when cupy is missing
    toolkit = pytest.importorskip(
        "pomdp_toolkit", reason='pomdp-toolkit is not installed (pip install "psrverify[test]")'
    )
    solvers = pytest.importorskip(
        "pomdp_toolkit.solvers", reason="pomdp_toolkit.solvers needs tqdm (pip install tqdm), which it does not declare"
    )

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(p.name for p in (ROOT / "data" / "pomdp-files").iterdir() if p.suffix.lower() == ".pomdp")
NEEDS_RENORMALISE = {"1d.POMDP", "4x4.95.POMDP"}
SET_SPECS = ("specs/set1.yaml", "specs/set2.yaml")
VERSION = "0.0.4"


def test_the_reader_is_the_version_the_readme_names() -> None:
    from importlib.metadata import version

    assert version("pomdp-toolkit") == VERSION


# ------------------------------------------------------------------ reading
def toolkit_read(text: str) -> tuple[Any, float | None]:
    """``POMDPParser.parse`` of ``text`` and the discount its preamble reader returned (``parse``
    reads ``discount:`` but does not keep it in the model)."""
    parser = toolkit.POMDPParser
    seen: dict[str, Any] = {}
    original = parser._read_preamble

    def spy(lines: list[str]) -> tuple[list[str], dict[str, Any]]:
        rest, preamble = original(lines)
        seen.update(preamble)
        return rest, preamble

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.POMDP"
        path.write_text(text)
        parser._read_preamble = spy
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                model = parser.parse(str(path))
        finally:
            parser._read_preamble = original
    return model, seen.get("discount")


def written(model: POMDP) -> tuple[POMDP, Rewards]:
    """The process the standard export describes: Pocman rewards as R: rules, OO: expanded."""
    rewards = model_rewards(model)
    if model.observation_overrides:
        model, _ = expand_overrides(model, rewards)
        rewards = Rewards.coerce(model.rewards)
    return model, rewards


def as_float(rows: Any) -> np.ndarray:
    return np.array(rows, dtype=object).astype(np.float64)


def expected_arrays(model: POMDP, rewards: Rewards) -> dict[str, np.ndarray]:
    """T[s, a, s'], O[s', a, o], R[s, a, s', o], start: pomdp-toolkit's axis order, as float64."""
    n_a, n_s, n_o = model.n_actions, model.n_states, model.n_observations
    return {
        "T": np.transpose(as_float(model.transition), (1, 0, 2)),
        "O": np.transpose(as_float(model.observation), (1, 0, 2)),
        "R": np.transpose(rewards.to_array(n_a, n_s, n_o), (1, 0, 2, 3)),
        "start": as_float(model.start),
    }


def toolkit_arrays(read: Any) -> dict[str, np.ndarray]:
    return {
        "T": np.asarray(read.transition_table),
        "O": np.asarray(read.observation_table),
        "R": np.asarray(read.immediate_reward_table),
        "start": np.asarray(read.start_probabilities),
    }


def compare(model: POMDP, *, discount: Fraction | None = None) -> None:
    """Export ``model``, read it with pomdp-toolkit, compare every array and the discount."""
    result = export(model, discount=discount)
    read, read_discount = toolkit_read(result.text)
    process, rewards = written(model)
    for names, labels, prefix in (
        (process.states, read.state_labels, "s"),
        (process.actions, read.action_labels, "a"),
        (process.observations, read.observation_labels, "o"),
    ):
        by_count = names == tuple(map(str, range(len(names)))) or not all(is_token(n) for n in names)
        assert list(labels) == ([f"{prefix}_{i}" for i in range(len(names))] if by_count else list(names))
    want = expected_arrays(process, rewards)
    got = toolkit_arrays(read)
    if result.exact:
        for key in want:
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    else:
        # Rounded rows: within the writer's bound (fix_row: at most len(row) units of the last
        # place); and exactly what psrverify's own reader reads from the same text.
        places = default_places(max(process.n_states, process.n_observations))
        bound = max(process.n_states, process.n_observations) * 10.0**-places
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=0, atol=bound, err_msg=key)
        back = loads(result.text)
        for key, value in expected_arrays(back, Rewards.coerce(back.rewards)).items():
            np.testing.assert_array_equal(got[key], value, err_msg=f"{key} (psrverify's reading of the same file)")
    stated = discount if discount is not None else model.discount
    assert read_discount == float(stated if stated is not None else Fraction(95, 100))


@pytest.mark.parametrize("name", FILES)
def test_every_shipped_file_exported_reads_the_same_in_pomdp_toolkit(name: str, pomdp_files: Path) -> None:
    compare(load(pomdp_files / name, renormalise=name in NEEDS_RENORMALISE))


def set_tasks() -> list[tuple[str, POMDP]]:
    return [(f"{path}:{task.name}", task.pomdp) for path in SET_SPECS for task in load_model(ROOT / path).tasks]


@pytest.mark.parametrize(("label", "model"), set_tasks(), ids=[label for label, _ in set_tasks()])
def test_every_set_task_exported_reads_the_same_in_pomdp_toolkit(label: str, model: POMDP) -> None:
    compare(model)
    compare(model, discount=Fraction(9, 10))  # --discount


def test_pocman_rewards_reach_the_reader_as_rewards() -> None:
    target = next(t.pomdp for t in load_model(ROOT / "specs/set2.yaml").tasks if t.name == "target")
    read, _ = toolkit_read(export(target).text)
    R = np.asarray(read.immediate_reward_table)
    for o, label in enumerate(target.observations):  # "2-1": reward -1; "0+10": the pellet, +10
        assert (R[:, :, :, o] == (10 if label.endswith("+10") else -1)).all(), label
    assert {label[1:] for label in target.observations} == {"-1", "+10"}


@st.composite
def models_with_rewards(draw: st.DrawFn) -> POMDP:
    """Random rational models (rows such as 1/3 that have no decimal, uniform rows, OO: rules)
    with random reward rules."""
    model = draw(pomdps(max_states=4, max_actions=2, max_observations=3, max_denominator=7))
    sizes = (model.n_actions, model.n_states, model.n_states, model.n_observations)
    rules = draw(st.lists(
        st.tuples(*(st.one_of(st.none(), st.integers(0, n - 1)) for n in sizes), st.fractions(-9, 9, max_denominator=4)),
        max_size=3,
    ))
    model = replace(model, rewards=Rewards(tuple((*r[:4], Fraction(r[4])) for r in rules)))
    if draw(st.booleans()):
        uniform = tuple(Fraction(1, model.n_states) for _ in range(model.n_states))
        model = replace(model, transition=(tuple(uniform for _ in range(model.n_states)), *model.transition[1:]))
    return model


@given(models_with_rewards())
def test_random_models_exported_read_the_same_in_pomdp_toolkit(model: POMDP) -> None:
    compare(model)


# ------------------------------------------------------------ reader quirks
ONE_LINE_UNIFORM = """discount: 0.9
values: reward
states: a b c
actions: go
observations: x y z
T: go : a uniform
T: go : b
0 1 0
T: go : c
0 0 1
O: go uniform
R: * : * : * : * 1
"""


@pytest.mark.xfail(
    strict=True,
    raises=ValueError,
    reason="pomdp-toolkit 0.0.4 reads 'uniform' only on the line after 'T: a : s' (it parses "
    "'T: go : a uniform' as the number 'uniform'); the grammar is free-form: 'T: a : s uniform' is valid",
)
def test_reader_quirk_uniform_on_the_same_line() -> None:
    read, _ = toolkit_read(ONE_LINE_UNIFORM)
    np.testing.assert_array_equal(np.asarray(read.transition_table)[0, 0], [1 / 3, 1 / 3, 1 / 3])


def test_the_writer_puts_uniform_on_its_own_line_which_the_reader_reads() -> None:
    model = loads(ONE_LINE_UNIFORM)  # psrverify's reader takes the one-line form
    text = export(model).text
    assert "T: go : a\nuniform\n" in text and "O: go\nuniform\n" in text
    read, _ = toolkit_read(text)
    np.testing.assert_array_equal(np.asarray(read.transition_table)[0, 0], [1 / 3, 1 / 3, 1 / 3])
    np.testing.assert_array_equal(np.asarray(read.observation_table), np.full((3, 1, 3), 1 / 3))


# ------------------------------------------------------------------ solving
def solve(text: str, gamma: float) -> float:
    """Perseus (pomdp-toolkit's randomised point-based value iteration) from the start belief."""
    read, _ = toolkit_read(text)
    with contextlib.redirect_stdout(io.StringIO()):
        value_function, _ = solvers.Perseus.solve(
            read, expansions=4, gamma=gamma, rng=np.random.default_rng(0), print_progress=False, print_stats=False
        )
        value, _ = value_function.evaluate_at(toolkit.Belief(read, read.start_probabilities))
    return float(value)


def test_a_solver_solves_the_exported_tiger_as_it_solves_the_original(pomdp_files: Path) -> None:
    original = (pomdp_files / "tiger.aaai.POMDP").read_text()
    exported = export(load(pomdp_files / "tiger.aaai.POMDP")).text
    value = solve(exported, 0.75)
    assert np.isfinite(value) and value == solve(original, 0.75)
    # Listening costs 1 a step and opening the right door pays 10: never above 10 / (1 - 0.75).
    assert -1 / (1 - 0.75) <= value <= 10 / (1 - 0.75)


def test_a_solver_solves_the_exported_set2_target() -> None:
    target = next(t.pomdp for t in load_model(ROOT / "specs/set2.yaml").tasks if t.name == "target")
    value = solve(export(target, discount=Fraction(95, 100)).text, 0.95)
    # -1 a step, +10 at the pellet (then the start again): within [-1, 10] / (1 - 0.95).
    assert np.isfinite(value) and -20 <= value <= 200



def test_tiger_explicit_exports_the_tiger_problem_the_reader_knows(pomdp_files: Path) -> None:
    """Issue 12.2: the YAML tiger, exported, is read by pomdp-toolkit exactly as it reads the
    original tiger.aaai.POMDP (T, O, R, start and discount)."""
    spec = load_model(ROOT / "specs/examples/tiger-explicit.yaml").tasks[0].pomdp
    ours, ours_discount = toolkit_read(export(spec).text)
    theirs, theirs_discount = toolkit_read((pomdp_files / "tiger.aaai.POMDP").read_text())
    assert ours_discount == theirs_discount == 0.75
    assert (ours.state_labels, ours.action_labels, ours.observation_labels) == (
        theirs.state_labels, theirs.action_labels, theirs.observation_labels,
    )
    for key, value in toolkit_arrays(theirs).items():
        np.testing.assert_array_equal(toolkit_arrays(ours)[key], value, err_msg=key)
