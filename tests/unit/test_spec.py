"""YAML specs: exact numbers, errors at file:line with key paths, the shipped specs."""

import re
import textwrap
from fractions import Fraction as F
from pathlib import Path

import pytest

from psrverify.errors import SpecError
from psrverify.notation import parse_paper
from psrverify.spec import load_model, load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"

MAZE_SPEC = """\
name: small
pocman:
  sensors: [N, W]
  sensor_accuracy: 0.95
tasks:
  - name: source
    role: source
    maze: |
      S.
      .P
  - name: target
    role: target
    maze: |
      S..
      ..P
validating_tests:
  - (S2-1)(E1-1)
"""


def write(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error(tmp_path: Path, text: str) -> SpecError:
    path = write(tmp_path, text)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    return info.value


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(textwrap.dedent(text).splitlines(), 1) if fragment in line)


# ------------------------------------------------------------ exact numbers
def test_decimal_text_is_read_exactly(tmp_path):
    spec = load_spec(write(tmp_path, MAZE_SPEC))
    params = spec.tasks[0].pocman
    assert params.sensor_accuracy == F(19, 20)
    assert isinstance(params.sensor_accuracy, F)
    assert spec.tasks[1].pomdp.observation[0][0][0] == F(19, 20) ** 2


def test_ratio_text_and_per_task_override(tmp_path):
    text = MAZE_SPEC.replace("role: source\n", "role: source\n    pocman: {action_success: 4/5, sensor_accuracy: 1}\n")
    spec = load_spec(write(tmp_path, text))
    assert spec.tasks[0].pocman.action_success == F(4, 5)
    assert spec.tasks[0].pocman.sensor_accuracy == 1
    assert spec.tasks[1].pocman.action_success == F(9, 10)
    assert spec.tasks[0].pocman.sensors == ("N", "W")


def test_explicit_rows_sum_exactly_where_floats_do_not(tmp_path):
    assert 0.6 + 0.3 + 0.1 != 1.0  # why numbers are read from their text
    spec = load_spec(
        write(
            tmp_path,
            """\
            tasks:
              - name: m
                pomdp:
                  states: [a, b, c]
                  actions: [go]
                  observations: [x]
                  start: [0.6, 0.3, 0.1]
                  T: {go: [[0.6, 0.3, 0.1], uniform, {c: 1}]}
                  O: {"*": uniform}
            """,
        )
    )
    model = spec.tasks[0].pomdp
    assert model.start == (F(3, 5), F(3, 10), F(1, 10))
    assert model.transition[0][1] == (F(1, 3),) * 3
    assert model.transition[0][2] == (0, 0, 1)
    assert spec.tasks[0].rewards is None and spec.tasks[0].terminal is None


def test_rewards_and_terminal_of_maze_tasks(tmp_path):
    task = load_spec(write(tmp_path, MAZE_SPEC)).tasks[1]
    assert task.rewards == (-1.0,) * 4 + (10.0,) * 4
    assert task.terminal == (False,) * 4 + (True,) * 4
    assert task.maze is not None and len(task.maze.cells) == 6


# ------------------------------------------------------------ error locations
def test_unknown_key_has_did_you_mean_and_line(tmp_path):
    text = MAZE_SPEC.replace("    maze: |\n      S..", "    mazee: |\n      S..")
    err = error(tmp_path, text)
    assert err.where == f"{tmp_path / 'spec.yaml'}:{line_of(text, 'mazee')}: tasks[1].mazee"
    assert "did you mean 'maze'?" in str(err)


def test_unknown_top_level_key(tmp_path):
    err = error(tmp_path, MAZE_SPEC + "validating_test: []\n")
    assert err.where.endswith(f":{MAZE_SPEC.count(chr(10)) + 1}: validating_test")
    assert "did you mean 'validating_tests'?" in err.what


def test_bad_row_sum_names_line_path_and_sum(tmp_path):
    text = """\
    tasks:
      - name: m
        pomdp:
          states: [a, b]
          actions: [go]
          observations: [x]
          start: uniform
          T:
            go:
              a: [0.5, 0.5]
              b: [0.3, 0.6]
          O: {go: uniform}
    """
    err = error(tmp_path, text)
    assert err.where.endswith(f":{line_of(text, '[0.3, 0.6]')}: tasks[0].pomdp.T.go.b")
    assert "sums to 9/10" in err.what


def test_negative_entry_and_wrong_length(tmp_path):
    base = """\
    tasks:
      - name: m
        pomdp:
          states: [a, b]
          actions: [go]
          observations: [x]
          start: ROW
          T: {go: identity}
          O: {go: uniform}
    """
    assert "negative" in error(tmp_path, base.replace("ROW", "[1.5, -0.5]")).what
    assert "expected 2" in error(tmp_path, base.replace("ROW", "[1]")).what
    assert "unknown name 'c'" in error(tmp_path, base.replace("ROW", "{c: 1}")).what


def test_unknown_names_in_validating_tests(tmp_path):
    err = error(tmp_path, MAZE_SPEC.replace("(S2-1)(E1-1)", "(S2-1)(E5-1)"))
    assert err.where.endswith(f":{line_of(MAZE_SPEC, '(S2-1)')}: validating_tests[0]")
    assert "unknown observation '5-1'" in err.what
    err = error(tmp_path, MAZE_SPEC.replace("(S2-1)(E1-1)", "(X2-1)"))
    assert "unknown action 'X'" in err.what
    err = error(tmp_path, MAZE_SPEC.replace("(S2-1)(E1-1)", "(S2-1"))
    assert err.where.endswith(": validating_tests[0]") and "')'" in err.what


def test_unreachable_pellet_points_at_the_start_row(tmp_path):
    text = MAZE_SPEC.replace("      S..\n      ..P", "      S#.\n      ##P")
    err = error(tmp_path, text)
    assert "pellet unreachable" in err.what
    assert err.where.endswith(f":{line_of(text, 'S#.')}: tasks[1].maze")


def test_maze_character_error_points_at_its_row(tmp_path):
    text = MAZE_SPEC.replace("      ..P", "      .xP")
    err = error(tmp_path, text)
    assert err.where.endswith(f":{line_of(text, '.xP')}: tasks[1].maze")
    assert "row 2, column 2" in err.what


def test_maze_as_a_list_of_rows(tmp_path):
    text = MAZE_SPEC.replace("    maze: |\n      S..\n      ..P", '    maze:\n      - "S.."\n      - ".?P"')
    err = error(tmp_path, text)
    assert err.where.endswith(f":{line_of(text, '.?P')}: tasks[1].maze")
    ok = load_spec(write(tmp_path, text.replace(".?P", "..P")))
    assert ok.tasks[1].maze.rows == ("S..", "..P")


def test_malformed_yaml_names_the_line(tmp_path):
    text = "name: x\ntasks:\n  - name: a\n   bad: [\n"
    err = error(tmp_path, text)
    assert err.where.startswith(f"{tmp_path / 'spec.yaml'}:")
    assert "YAML syntax error" in err.what
    assert int(err.where.rsplit(":", 1)[1]) in (4, 5)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("- a\n- b\n", "must be a mapping"),
        ("name: x\n", "missing key 'tasks'"),
        ("tasks: []\n", "at least one task"),
        ("tasks:\n  - name: a\n    maze: SP\n", "needs pocman.sensors"),
        ("tasks:\n  - name: a\n", "exactly one of maze, pomdp, pomdp_file"),
        ("pocman: {sensors: [N]}\ntasks:\n  - {name: a, maze: SP}\n  - {name: a, maze: SP}\n", "used twice"),
        ("pocman: {sensors: [N]}\ntasks:\n  - {name: a, maze: SP, role: target}\n  - {name: b, maze: SP, role: target}\n", "at most one target"),
        ("pocman: {sensors: [N]}\ntasks:\n  - {name: a, maze: SP, role: source}\n", "needs a target"),
        ("pocman: {sensors: [N]}\ntasks:\n  - {name: a, maze: SP, role: sauce}\n", "did you mean 'source'"),
        ("pocman: {sensors: [N]}\ntasks:\n  - {name: a, maze: SP}\nvalidating_tests: ['(N1-1)']\n", "need a target"),
        ("pocman: {sensors: [N, Q]}\ntasks:\n  - {name: a, maze: SP}\n", "unknown sensor direction 'Q'"),
        ("pocman: {sensors: [N], sensor_accuracy: 1.5}\ntasks:\n  - {name: a, maze: SP}\n", r"\[0, 1\]"),
        ("pocman: {sensors: [N], sensor_accuracy: .nan}\ntasks:\n  - {name: a, maze: SP}\n", "exact number"),
        ("pocman: {sensors: [N], step_reward: 10}\ntasks:\n  - {name: a, maze: SP}\n", "both 10"),
        ("name: a\nname: b\ntasks: []\n", "duplicate key 'name'"),
    ],
)
def test_invalid_specs(tmp_path, text, message):
    with pytest.raises(SpecError, match=message) as info:
        load_spec(write(tmp_path, text))
    assert info.value.where.startswith(str(tmp_path / "spec.yaml"))


def test_sources_must_share_the_targets_observations(tmp_path):
    text = MAZE_SPEC.replace("role: source\n", "role: source\n    pocman: {pellet_reward: 5}\n")
    err = error(tmp_path, text)
    assert "same observations" in err.what and "0+5" in err.what
    assert err.where.endswith(f":{line_of(text, '- name: source')}: tasks[0]")


def test_file_not_found_and_unknown_suffix(tmp_path):
    with pytest.raises(SpecError, match="file not found"):
        load_spec(tmp_path / "missing.yaml")
    with pytest.raises(SpecError, match="file not found"):
        load_model(tmp_path / "missing.POMDP")
    with pytest.raises(SpecError, match="suffix"):
        load_model(write(tmp_path, MAZE_SPEC, "spec.txt"))


# ------------------------------------------------------------ parameters
PARAMS = MAZE_SPEC + """\
planning: {tilings: 8, levels: null, alpha: 0.5, trajectories: 100}
genetic: {population: 50, crossover: 0.8, fitness: cosine}
experiment: {trials: 10, generations_sweep: [1, 30], seed: 7}
"""


def test_parameters_field_by_field(tmp_path):
    spec = load_spec(write(tmp_path, PARAMS))
    assert spec.planning.tilings == 8 and spec.planning.levels is None
    assert spec.planning.alpha == 0.5 and isinstance(spec.planning.alpha, float)
    assert spec.planning.trajectory_length == 50  # untouched default
    assert spec.genetic.fitness == "cosine" and spec.genetic.crossover == 0.8
    assert spec.experiment.generations_sweep == (1, 30) and spec.experiment.seed == 7


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("tilings: 8", "tilings: 8.5", "expected an integer"),
        ("tilings: 8", "tilings: 0", "at least 1"),
        ("crossover: 0.8", "crossover: 1.5", r"\[0, 1\]"),
        ("fitness: cosine", "fitness: prodcut", "did you mean 'product'"),
        ("seed: 7", "sead: 7", "did you mean 'seed'"),
        ("[1, 30]", "[1, x]", "expected an integer"),
        ("[1, 30]", "7", "expected a list"),
        ("alpha: 0.5", "alpha: 1e999", "too large"),
        ("trials: 10", "trials: 10, check_episodes: 1", "at least 2"),
        ("trajectories: 100", "trajectories: 100, episodes: 1", "at least 2"),
    ],
)
def test_invalid_parameters(tmp_path, old, new, message):
    text = PARAMS.replace(old, new)
    err = error(tmp_path, text)
    assert re.search(message, err.what)
    assert err.where.split(": ")[0].endswith(f":{line_of(text, new)}")


def test_probe_state(tmp_path):
    spec = load_spec(write(tmp_path, MAZE_SPEC + "probe_state: r2c1\n"))
    assert spec.probe_state == "r2c1"
    assert load_spec(write(tmp_path, MAZE_SPEC + "probe_state: '4'\n")).probe_state == "r2c1"
    err = error(tmp_path, MAZE_SPEC + "probe_state: r2c9\n")
    assert "no state 'r2c9'" in err.what and "did you mean" in err.what


# ------------------------------------------------------------ .POMDP files
def test_pomdp_file_task_relative_to_the_spec(pomdp_files):
    spec = load_spec(SPECS / "examples" / "tiger-file.yaml")
    model = spec.tasks[0].pomdp
    assert model.states == ("tiger-left", "tiger-right")
    assert model.observation[0][0] == (F(17, 20), F(3, 20))
    explicit = load_spec(SPECS / "examples" / "tiger-explicit.yaml").tasks[0].pomdp
    assert explicit.transition == model.transition
    assert explicit.observation == model.observation
    assert explicit.start == model.start


def test_pomdp_file_missing(tmp_path):
    err = error(tmp_path, "tasks:\n  - name: a\n    pomdp_file: nowhere.POMDP\n")
    assert "file not found" in err.what and err.where.endswith(":3: tasks[0].pomdp_file")


def test_load_model_on_a_pomdp_file(pomdp_files):
    spec = load_model(pomdp_files / "tiger.aaai.POMDP")
    assert [t.name for t in spec.tasks] == ["tiger.aaai"]
    assert spec.tasks[0].role is None and spec.tasks[0].rewards is None
    assert spec.tasks[0].pomdp.n_states == 2
    lower = load_model(pomdp_files / "floatreset.pomdp")
    assert lower.tasks[0].name == "floatreset"


def test_load_model_on_yaml():
    assert load_model(SPECS / "set2.yaml").name == "set2"


# ------------------------------------------------------------ shipped specs
def test_set1_sizes():
    spec = load_spec(SPECS / "set1.yaml")
    target = spec.target
    assert target is not None and len(target.maze.cells) == 6
    assert target.pocman.sensors == ("W", "E")
    assert len(spec.sources) == 2
    for task in spec.tasks:
        assert task.pomdp.n_observations == 8 and task.pomdp.actions == ("N", "E", "S", "W")
        assert task.pocman.sensors == ("W", "E")
    assert spec.genetic.population == 50 and spec.genetic.generations == 30


def test_set2_sizes_tests_and_paper_parameters():
    spec = load_spec(SPECS / "set2.yaml")
    target = spec.target
    assert len(target.maze.cells) == 8 and target.pocman.sensors == ("N", "W")
    assert [len(s.maze.cells) for s in spec.sources] == [4, 4]
    assert all(t.pomdp.observations == target.pomdp.observations for t in spec.tasks)
    assert target.pomdp.n_observations == 8
    assert spec.validating_test_texts == (
        "(S2-1)^2(E1-1)^2",
        "(N2-1)(N0-1)(E1-1)(E1-1)",
        "(E1-1)^2",
        "(N2-1)(N0-1)(E2-1)(E2+10)",
    )
    assert spec.validating_tests[0] == parse_paper("(S2-1)(S2-1)(E1-1)(E1-1)")
    assert spec.probe_state in target.pomdp.states
    assert target.pocman.sensor_accuracy == F(19, 20) and target.pocman.action_success == F(9, 10)
    p, g, e = spec.planning, spec.genetic, spec.experiment
    assert (p.trajectories, p.trajectory_length, p.tilings, p.episode_steps) == (100, 50, 8, 100)
    assert (g.population, g.generations, g.max_length) == (50, 30, 10)
    assert (g.crossover, g.mutation, g.rejection, g.indel) == (0.8, 0.15, 0.9, 0.5)
    assert e.trials == 10


def test_set2_first_three_tests_are_noise_free_walks():
    """With perfect sensors and moves, tests 1-3 stay possible and test 4 does not."""
    spec = load_spec(SPECS / "set2.yaml")
    from psrverify.pocman import PocmanParams, build_pomdp

    target = spec.target
    perfect = build_pomdp(target.maze, PocmanParams(sensors=("N", "W"), sensor_accuracy=F(1), action_success=F(1)), name="perfect")
    n = perfect.n_states
    def possible(steps):
        return any(sum(perfect.advance(tuple(F(int(i == s)) for i in range(n)), perfect.encode(steps))) > 0 for s in range(n))
    assert [possible(t) for t in spec.validating_tests] == [True, True, True, False]
    assert target.pomdp.probability(target.pomdp.encode(spec.validating_tests[0])) > F(1, 3)


@pytest.mark.parametrize("name", ["tiny-maze.yaml", "tiger-explicit.yaml", "tiger-file.yaml"])
def test_examples_load(name, pomdp_files):
    spec = load_spec(SPECS / "examples" / name)
    assert spec.tasks and spec.name == name.removesuffix(".yaml")
