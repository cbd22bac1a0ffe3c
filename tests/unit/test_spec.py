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


# ------------------------------------------------------------ numbers of every size (issue 8, class 1)
HUGE = "9" * 5000


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("sensor_accuracy: 0.95", "sensor_accuracy: 1e999", "exceeds the limit max_exponent"),
        ("sensor_accuracy: 0.95", "sensor_accuracy: 1e-99999", "exceeds the limit max_exponent"),
        ("sensor_accuracy: 0.95", "sensor_accuracy: 1e-999", r"'1e-999' \(exponent\) exceeds the limit max_exponent = 400"),
        ("sensor_accuracy: 0.95", f"sensor_accuracy: {HUGE}/{HUGE}", "exceeds the limit max_digits"),
        ("sensor_accuracy: 0.95", f"sensor_accuracy: 0.{HUGE}", "exceeds the limit max_digits"),
        ("sensor_accuracy: 0.95", "sensor_accuracy: 1/0", "divides by zero"),
        ("sensor_accuracy: 0.95", "sensor_accuracy: 1e99999999999999999999", "exceeds the limit"),
        ("sensors: [N, W]", f"sensors: [N, W]\n  step_reward: {HUGE}", "exceeds the limit max_digits"),
        ("sensors: [N, W]", f"sensors: [N, W]\n  pellet_reward: -{HUGE}", "exceeds the limit max_digits"),
        ("sensors: [N, W]", f"sensors: [N, W]\n  step_reward: {'9' * 500}", "max_exponent"),
        ("sensors: [N, W]", f"sensors: [N, W]\n  step_reward: {'9' * 400}", "too large for a float"),
        ("(S2-1)(E1-1)", f"(S{HUGE}-1)", "exceeds the limit max_digits"),
        ("(S2-1)(E1-1)", f"(S2-{HUGE})", "exceeds the limit max_digits"),
        ("(S2-1)(E1-1)", f"(S2-1)^{HUGE}", "exceeds the limit max_length"),
        ("(S2-1)(E1-1)", "(S2-1)^100000", r"'\(S2-1\)\^100000' \(100000 steps\) exceeds the limit max_length"),
    ],
)
def test_numbers_beyond_the_limits_are_one_line_spec_errors(tmp_path, old, new, message):
    text = MAZE_SPEC.replace(old, new)
    err = error(tmp_path, text)
    assert re.search(message, err.what), err.what
    assert "\n" not in str(err) and len(str(err)) < 400
    key = new.split("\n")[-1].strip().split(":")[0]
    assert err.where.split(": ")[0].endswith(f":{line_of(text, new.split(chr(10))[-1].strip()[:20])}")
    assert key in err.where or "validating_tests[0]" in err.where


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ("alpha: 1e999", "too large"),
        ("alpha: 1e399", "too large for a float"),
        ("alpha: 1e300", "at most 1"),
        (f"alpha: {HUGE}", "max_digits"),
        (f"episode_steps: {HUGE}", "max_digits"),
        ("episode_steps: 1e3", "expected an integer"),
    ],
)
def test_huge_parameters_are_spec_errors_at_their_line(tmp_path, new, message):
    text = PARAMS.replace("alpha: 0.5", new)
    err = error(tmp_path, text)
    assert message in err.what
    assert err.where.endswith(f"{line_of(text, new[:15])}: planning.{new.split(':')[0]}")


def test_sweep_entries_are_blamed_at_their_own_line(tmp_path):
    text = PARAMS.replace("experiment: {trials: 10, generations_sweep: [1, 30], seed: 7}", "experiment:\n  generations_sweep:\n    - 1\n    - 0")
    err = error(tmp_path, text)
    assert err.where.endswith(f":{line_of(text, '- 0')}: experiment.generations_sweep[1]")
    assert "generations_sweep[1]=0 must be at least 1" in err.what


def test_explicit_models_are_refused_beyond_the_entry_limit(tmp_path):
    from psrverify import limits

    with limits.using(limits.Limits(max_entries=10)):
        with pytest.raises(SpecError, match="max_entries") as info:
            load_spec(SPECS / "examples" / "tiger-explicit.yaml")
    assert info.value.where.endswith("tasks[0].pomdp")
    with limits.using(limits.Limits(max_entries=10)):
        with pytest.raises(SpecError, match="max_entries"):
            load_spec(SPECS / "examples" / "tiny-maze.yaml")


# ------------------------------------------------------------ spec names (issue 8, class 10)
@pytest.mark.parametrize("name", ["../escape", "/etc", "a/b", ".hidden", "..", ".", "a b", "x" * 101, "'ü'"])
def test_spec_names_that_are_not_plain_names_are_refused(tmp_path, name):
    text = f"name: {name}\n" + MAZE_SPEC.removeprefix("name: small\n")
    err = error(tmp_path, text)
    assert "not a plain name" in err.what
    assert err.where == f"{tmp_path / 'spec.yaml'}:1: name"


@pytest.mark.parametrize("name", ["set2", "my_spec-1.v2", "_x", "A"])
def test_plain_spec_names_are_kept(tmp_path, name):
    assert load_spec(write(tmp_path, f"name: {name}\n" + MAZE_SPEC.removeprefix("name: small\n"))).name == name


def test_default_name_from_an_odd_file_name_is_plain(tmp_path):
    body = MAZE_SPEC.removeprefix("name: small\n")
    assert load_spec(write(tmp_path, body, "my spec.yaml")).name == "my_spec"
    assert load_spec(write(tmp_path, body, "...yaml")).name == "spec"


# ------------------------------------------------------------ renormalise (issue 8, class 10)
NEAR_ONE = """\
states: 2
actions: 1
observations: 1
start: 0.5 0.5
T: 0
0.333 0.667
0.5 0.5001
O: 0
1.0
1.0
"""


def test_renormalise_reaches_pomdp_file_tasks(tmp_path):
    (tmp_path / "near.POMDP").write_text(NEAR_ONE, encoding="utf-8")
    path = write(tmp_path, "tasks:\n  - name: near\n    pomdp_file: near.POMDP\n")
    with pytest.raises(SpecError, match="renormalise"):
        load_model(path)
    model = load_model(path, renormalise=True).tasks[0].pomdp
    assert model.transition[0][1] == (F(5000, 10001), F(5001, 10001))
    assert load_spec(path, renormalise=True).tasks[0].pomdp.transition == model.transition


def test_renormalise_must_be_a_bool(tmp_path):
    from psrverify.errors import InvalidArgument

    with pytest.raises(InvalidArgument, match="renormalise=1 must be True or False"):
        load_model(write(tmp_path, MAZE_SPEC), renormalise=1)  # type: ignore[arg-type]


def test_a_tasks_own_renormalise_wins(tmp_path):
    (tmp_path / "near.POMDP").write_text(NEAR_ONE, encoding="utf-8")
    own_false = write(tmp_path, "tasks:\n  - name: near\n    pomdp_file: near.POMDP\n    renormalise: false\n", "f.yaml")
    with pytest.raises(SpecError, match="renormalise"):
        load_model(own_false, renormalise=True)
    own_true = write(tmp_path, "tasks:\n  - name: near\n    pomdp_file: near.POMDP\n    renormalise: true\n", "t.yaml")
    assert sum(load_model(own_true).tasks[0].pomdp.transition[0][1]) == 1


# ------------------------------------------------------------ rewards and discount (issue 12, item 2)
def test_tiger_explicit_is_the_tiger_file_with_rewards_and_discount(pomdp_files):
    from psrverify import cassandra

    explicit = load_spec(SPECS / "examples" / "tiger-explicit.yaml").tasks[0].pomdp
    shipped = cassandra.load(pomdp_files / "tiger.aaai.POMDP")
    assert (explicit.states, explicit.actions, explicit.observations) == (shipped.states, shipped.actions, shipped.observations)
    assert explicit.transition == shipped.transition
    assert explicit.observation == shipped.observation
    assert explicit.start == shipped.start
    assert explicit.discount == shipped.discount == F(3, 4)
    shape = (explicit.n_actions, explicit.n_states, explicit.n_observations)
    rewards = explicit.rewards.entries(*shape)
    assert rewards == shipped.rewards.entries(*shape)
    assert len(rewards) == 24
    assert rewards[(0, 1, 0, 1)] == -1  # listen, whatever happens
    assert rewards[(1, 0, 1, 0)] == -100 and rewards[(1, 1, 0, 0)] == 10  # open-left: tiger left / right
    assert rewards[(2, 0, 0, 0)] == 10 and rewards[(2, 1, 1, 1)] == -100


REWARDS = """\
tasks:
  - name: m
    pomdp:
      states: [a, b]
      actions: [go, stay]
      observations: [x, y]
      start: uniform
      T: {"*": identity}
      O: {"*": uniform}
      discount: DISCOUNT
      R:
        - {value: 1/3}
        - {action: stay, next_state: b, observation: y, value: -2.5}
        - {action: go, state: a, value: 0}
"""


def test_reward_rules_wildcards_overrides_and_zeros(tmp_path):
    model = load_spec(write(tmp_path, REWARDS.replace("DISCOUNT", "1"))).tasks[0].pomdp
    rewards = model.rewards.entries(model.n_actions, model.n_states, model.n_observations)
    assert model.discount == 1
    assert (0, 0, 0, 0) not in rewards  # go from a: overridden by 0, and zeros are dropped
    assert rewards[(0, 1, 1, 1)] == F(1, 3)
    assert rewards[(1, 0, 1, 1)] == F(-5, 2) and rewards[(1, 0, 1, 0)] == F(1, 3)
    assert len(rewards) == 16 - 4


@pytest.mark.parametrize(
    ("old", "new", "message", "path"),
    [
        ("DISCOUNT", "0", r"discount must lie in \(0, 1\], got 0", "discount"),
        ("DISCOUNT", "1.5", r"discount must lie in \(0, 1\], got 3/2", "discount"),
        ("DISCOUNT", "1e999", "max_exponent", "discount"),
        ("action: stay, next", "action: sty, next", "unknown action 'sty'; did you mean 'stay'", "R[1].action"),
        ("next_state: b", "next_state: c", "unknown next state 'c'", "R[1].next_state"),
        ("observation: y", "observation: z", "unknown observation 'z'", "R[1].observation"),
        ("{value: 1/3}", "{vale: 1/3}", "did you mean 'value'", "R[0].vale"),
        ("{value: 1/3}", "{action: go}", "missing key 'value'", "R[0]"),
        ("{value: 1/3}", "{value: .inf}", "exact number", "R[0].value"),
    ],
)
def test_reward_and_discount_errors(tmp_path, old, new, message, path):
    text = REWARDS.replace("DISCOUNT", "0.9").replace(old, new) if old != "DISCOUNT" else REWARDS.replace(old, new)
    err = error(tmp_path, text)
    assert re.search(message, err.what), err.what
    assert err.where.endswith(f"tasks[0].pomdp.{path}")
    assert err.where.split(": ")[0].endswith(f":{line_of(text, new)}")


def test_reward_rules_are_stored_as_rules_not_expanded(tmp_path):
    """A wildcard rule costs one rule whatever the model's size (Tag's ``R: * : * : * : * -1``)."""
    from psrverify import limits

    text = REWARDS.replace("DISCOUNT", "0.9")
    with limits.using(limits.Limits(max_entries=17)):  # T and O need 16; the rules would expand to 18
        rewards = load_spec(write(tmp_path, text)).tasks[0].pomdp.rewards
    assert len(rewards.rules) == len(re.findall(r"value:", text))
    assert any(None in rule[:4] for rule in rewards.rules)


# ------------------------------------------------------------ the paper block (issue 9, item 2)
PAPER = MAZE_SPEC + """\
paper:
  fig4:
    mean: 5.25
    ratio: 19/20
    trials: 10
    holds: true
    missing: null
    curve: [1, 2.5, -3/4]
    label: "19/20"
    note: plain text
  'odd key': 1
"""


def test_paper_block_plain_exact_values(tmp_path):
    spec = load_spec(write(tmp_path, PAPER))
    fig = spec.paper["fig4"]
    assert fig["mean"] == F(21, 4) and isinstance(fig["mean"], F)
    assert fig["ratio"] == F(19, 20)
    assert fig["trials"] == 10 and type(fig["trials"]) is int
    assert fig["holds"] is True and fig["missing"] is None
    assert fig["curve"] == (1, F(5, 2), F(-3, 4))
    assert fig["label"] == "19/20" and fig["note"] == "plain text"
    assert spec.paper["odd key"] == 1
    with pytest.raises(TypeError):
        spec.paper["fig4"] = 1  # type: ignore[index]
    with pytest.raises(TypeError):
        fig["mean"] = 2  # type: ignore[index]


def test_paper_block_locations(tmp_path):
    path = write(tmp_path, PAPER)
    spec = load_spec(path)
    assert spec.where("paper.fig4.mean") == f"{path}:{line_of(PAPER, 'mean: 5.25')}: paper.fig4.mean"
    assert spec.where("paper.fig4.curve[2]") == f"{path}:{line_of(PAPER, 'curve:')}: paper.fig4.curve[2]"
    assert spec.where("paper.fig4.absent") == f"{path}:{line_of(PAPER, 'fig4:')}: paper.fig4.absent"
    maze_line = [i for i, line in enumerate(PAPER.splitlines(), 1) if line.strip() == "maze: |"][1]
    assert spec.where("tasks[1].maze") == f"{path}:{maze_line}: tasks[1].maze"
    assert spec.where("planning.tilings") == f"{path}: planning.tilings"
    assert spec.where("tasks[1].name") == f"{path}:{line_of(PAPER, '- name: target')}: tasks[1].name"
    assert spec.where("paper.'odd key'") == f"{path}:{line_of(PAPER, 'odd key')}: paper.'odd key'"


def test_specs_without_paper_block_have_an_empty_one():
    spec = load_spec(SPECS / "examples" / "tiny-maze.yaml")
    assert dict(spec.paper) == {}


@pytest.mark.parametrize(
    ("value", "message"),
    [("1e999", "max_exponent"), (".inf", "quote it"), ("0x10", "quote it"), ("[1, {a: .nan}]", "quote it")],
)
def test_paper_values_must_be_exact(tmp_path, value, message):
    text = MAZE_SPEC + f"paper:\n  x: {value}\n"
    err = error(tmp_path, text)
    assert message in err.what
    assert err.where.split(": ")[0].endswith(f":{line_of(text, '  x:')}") and ": paper.x" in err.where


def test_paper_block_must_be_a_mapping(tmp_path):
    err = error(tmp_path, MAZE_SPEC + "paper: [1, 2]\n")
    assert "expected a mapping" in err.what and err.where.endswith(": paper")


# ------------------------------------------------------------ structured facts (issue 10, item 1)
FACTS = MAZE_SPEC.replace(
    "validating_tests:",
    """\
facts:
  - "a prose note"
  - {free_cells: 6}
  - optimal_action: {at: start, action: S, ties: [S, E]}
  - psr_dimension: [4, 4, 8]
  - noise_free_walk:
  - probability: 19/20
validating_tests:""",
).replace(
    "    role: source\n",
    "    role: source\n    facts:\n      - free_cells: 4\n      - the source note\n",
)


def test_facts_prose_and_structured_with_their_places(tmp_path):
    from psrverify.spec import FactSpec

    path = write(tmp_path, FACTS)
    spec = load_spec(path)
    kinds = [f.kind for f in spec.facts]
    assert kinds == ["note", "free_cells", "optimal_action", "psr_dimension", "noise_free_walk", "probability"]
    note, cells, action, dims, walk, probability = spec.facts
    assert isinstance(note, FactSpec) and dict(note.args) == {"text": "a prose note"} and note.task is None
    assert dict(cells.args) == {"value": 6}
    assert dict(action.args) == {"at": "start", "action": "S", "ties": ("S", "E")}
    assert dict(dims.args) == {"value": (4, 4, 8)}
    assert dict(walk.args) == {}
    assert probability.args["value"] == F(19, 20)
    assert note.where == f"{path}:{line_of(FACTS, 'a prose note')}: facts[0]"
    assert action.where == f"{path}:{line_of(FACTS, 'optimal_action')}: facts[2]"
    assert spec.where("facts[2].optimal_action.ties[1]").startswith(f"{path}:{line_of(FACTS, 'ties')}:")
    assert spec.notes == ("a prose note",)
    source = spec.tasks[0]
    assert [f.kind for f in source.facts] == ["free_cells", "note"]
    assert all(f.task == "source" for f in source.facts)
    assert source.notes == ("the source note",)
    assert source.facts[0].where == f"{path}:{line_of(FACTS, 'free_cells: 4')}: tasks[0].facts[0]"
    with pytest.raises(TypeError):
        action.args["at"] = "elsewhere"  # type: ignore[index]


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("{a: 1, b: 2}", "one key"),
        ("{}", "one key"),
        ("[1, 2]", "a fact: a string or a mapping"),
        ("''", "empty string"),
        ("{x: .inf}", "quote it"),
    ],
)
def test_malformed_facts(tmp_path, entry, message):
    text = MAZE_SPEC + f"facts:\n  - {entry}\n"
    err = error(tmp_path, text)
    assert message in err.what
    assert ": facts[0]" in err.where and err.where.split(": ")[0].endswith(f":{line_of(text, '- ' + entry)}")


def test_shipped_specs_keep_their_prose_facts():
    # The prose stays as notes beside the structured facts (issue 10: "prose stays as notes").
    for name in ("set1.yaml", "set2.yaml"):
        spec = load_spec(SPECS / name)
        assert any(f.kind == "note" for f in spec.facts) and any(f.kind != "note" for f in spec.facts)
        assert spec.notes == tuple(f.args["text"] for f in spec.facts if f.kind == "note")
        assert all(f.where.startswith(f"{SPECS / name}:") for f in spec.facts)
        assert any(t.notes for t in spec.tasks)
