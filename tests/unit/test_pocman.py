"""Pocman mazes against hand-derived fractions on a 2x2 maze.

    S.        r1c1 (start)  r1c2
    .P        r2c1          r2c2 (pellet)

With sensors N, W the true readings are r1c1: 00 = 0, r1c2: 01 = 1,
r2c1: 10 = 2 (the paper's example: no wall north, a wall west), r2c2: 11 = 3.
"""

from fractions import Fraction as F

import pytest

from psrverify.errors import SpecError
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, build_pomdp, render

SQUARE = "S.\n.P"
NW = PocmanParams(sensors=("N", "W"))
N, E, S, W = (DIRECTIONS.index(d) for d in "NESW")


@pytest.fixture
def square():
    return build_pomdp(Maze.parse(SQUARE), NW, name="square")


def test_names_order_and_labels(square):
    assert square.states == ("r1c1", "r1c2", "r2c1", "r2c2")
    assert square.state_labels == ("1", "2", "3", "4")
    assert square.actions == ("N", "E", "S", "W")
    assert square.observations == ("0-1", "1-1", "2-1", "3-1", "0+10", "1+10", "2+10", "3+10")
    assert square.start == (1, 0, 0, 0)


def test_every_row_sums_to_exactly_one(square):
    for a in range(4):
        for s in range(4):
            assert all(isinstance(p, F) for p in square.transition[a][s])
            assert sum(square.transition[a][s]) == 1
            assert sum(square.observation[a][s]) == 1


def test_intended_move_and_slips_to_each_perpendicular_cell(square):
    # East from r1c1: 9/10 east; slip north bumps (stays), slip south reaches r2c1.
    assert square.transition[E][0] == (F(1, 20), F(9, 10), F(1, 20), 0)
    # South from r1c2: 9/10 onto the pellet, slip east bumps, slip west to r1c1.
    assert square.transition[S][1] == (F(1, 20), F(1, 20), 0, F(9, 10))


def test_bump_into_a_wall_stays_also_when_slipping(square):
    # North from r1c1: the move and the west slip both bump; only the east slip moves.
    assert square.transition[N][0] == (F(19, 20), F(1, 20), 0, 0)
    # West from r2c1: bumps; north slip to r1c1, south slip bumps.
    assert square.transition[W][2] == (F(1, 20), 0, F(19, 20), 0)


def test_reading_encoding_first_sensor_is_high_bit(square):
    row = square.observation[N][2]  # r2c1: no wall north, a wall west -> 2
    assert row[square.observations.index("2-1")] == F(19, 20) ** 2
    assert row[square.observations.index("3-1")] == F(19, 20) * F(1, 20)  # west sensor wrong
    assert row[square.observations.index("0-1")] == F(1, 20) * F(19, 20)  # north sensor wrong
    assert row[square.observations.index("1-1")] == F(1, 20) ** 2
    # r1c2: a wall north, no wall west -> 1
    assert square.observation[N][1][square.observations.index("1-1")] == F(361, 400)


def test_sensor_order_decides_the_bits():
    swapped = build_pomdp(Maze.parse(SQUARE), PocmanParams(sensors=("W", "N")), name="swapped")
    # r2c1 with sensors W, N: west bit 0 (wall), north bit 1 (open) -> 01 = 1
    assert swapped.observation[N][2][swapped.observations.index("1-1")] == F(361, 400)
    assert PocmanParams(sensors=("W", "N")).true_reading(Maze.parse(SQUARE), (2, 1)) == 1
    assert NW.true_reading(Maze.parse(SQUARE), (2, 1)) == 2


def test_plus_ten_only_when_entering_the_pellet(square):
    plus = [i for i, o in enumerate(square.observations) if o.endswith("+10")]
    for a in range(4):
        for s in range(3):
            assert all(square.observation[a][s][o] == 0 for o in plus)
        assert sum(square.observation[a][3][o] for o in plus) == 1
    reward = square.encode((("S", "3+10"),))
    # from r1c2, South reaches the pellet w.p. 9/10, its reading is right w.p. (19/20)^2
    at_r1c2 = (0, 1, 0, 0)
    assert sum(square.advance(at_r1c2, reward)) == F(9, 10) * F(361, 400)
    # from r1c1 (the start) the pellet is two moves away
    assert square.probability(reward) == 0
    # North from r1c2 never reaches the pellet, so it never shows +10 ...
    assert all(sum(square.advance(at_r1c2, ((N, o),))) == 0 for o in plus)
    # ... while West slips south onto it w.p. 1/20 (reading 0: both sensors wrong)
    assert sum(square.advance(at_r1c2, square.encode((("W", "0+10"),)))) == F(1, 20) * F(1, 400)


def test_pellet_resets_to_the_start_distribution():
    maze = Maze.parse("S.S\n#P#")
    model = build_pomdp(maze, NW, name="two-starts")
    pellet = model.states.index("r2c2")
    assert model.start == (F(1, 2), 0, F(1, 2), 0)
    for a in range(4):
        assert model.transition[a][pellet] == model.start
    # after the reset: an ordinary observation of the start cell, with the step reward
    step = model.step_matrices[N][model.observations.index("0-1")][pellet]
    assert step[0] == F(1, 2) * F(361, 400)  # r1c1: walls N and W, read right
    assert step[pellet] == 0


def test_accuracy_one_gives_true_readings_only():
    model = build_pomdp(Maze.parse(SQUARE), PocmanParams(sensors=("N", "W"), sensor_accuracy=F(1)), name="exact")
    assert model.observation[E][2][model.observations.index("2-1")] == 1


def test_render_numbers_cells_and_marks_start_and_pellet():
    picture = render(Maze.parse("S..#\n.###\n...P"))
    lines = picture.splitlines()
    assert len(lines) == 5  # the implied border is drawn
    assert "1S" in lines[1] and "8P" in lines[3]
    assert lines[2].split()[1] == "4"
    custom = render(Maze.parse(SQUARE), {"r1c1": "E"})
    assert "ES" in custom
    with pytest.raises(SpecError, match="no free cell"):
        render(Maze.parse(SQUARE), {"r9c9": "x"})


def test_parse_strips_blank_lines_and_trailing_spaces():
    assert Maze.parse("\n  \nS.P   \n\n").rows == ("S.P",)


@pytest.mark.parametrize(
    ("text", "message", "row"),
    [
        ("S.P\n.x.", r"row 2, column 2: unknown character 'x'", 2),
        ("S.P\n..", "row 2 has 2 columns but row 1 has 3", 2),
        ("S..", "no pellet", 0),
        ("SPP", "2 pellet cells", 1),
        ("..P", "no start", 0),
        ("S#P", "pellet unreachable", 1),
        ("", "empty", 0),
    ],
)
def test_invalid_mazes(text, message, row):
    seen = []

    def locate(r):
        seen.append(r)
        return f"maze.yaml:{10 + r}"

    with pytest.raises(SpecError, match=message) as info:
        Maze.parse(text, locate=locate)
    assert seen == [row]
    assert info.value.where == f"maze.yaml:{10 + row}"
    with pytest.raises(SpecError, match=message):
        Maze(tuple(text.split("\n")) if text else ())


def test_unreachable_pellet_from_one_of_two_starts():
    with pytest.raises(SpecError, match="pellet unreachable.*r1c3"):
        Maze.parse("S.S\n.##\n.P#".replace("S.S", "S#S"))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sensors": ("N", "N")}, "twice"),
        ({"sensors": ("Q",)}, "unknown sensor"),
        ({"sensors": ()}, "1 to 4"),
        ({"sensors": "NW"}, "sequence"),
        ({"sensors": ("N",), "sensor_accuracy": 0.95}, "exact number"),
        ({"sensors": ("N",), "action_success": F(3, 2)}, r"\[0, 1\]"),
        ({"sensors": ("N",), "step_reward": 10}, "both 10"),
        ({"sensors": ("N",), "pellet_reward": F(1, 2)}, "integer"),
    ],
)
def test_invalid_params(kwargs, message):
    with pytest.raises(SpecError, match=message):
        PocmanParams(**kwargs)


def test_params_keep_fractions_exact():
    params = PocmanParams(sensors=["E"], sensor_accuracy=1, action_success=F("0.8"))
    assert params.sensors == ("E",)
    assert params.sensor_accuracy == 1 and isinstance(params.sensor_accuracy, F)
    model = build_pomdp(Maze.parse("S.P"), params, name="c")
    assert model.transition[E][0] == (F(1, 5), F(4, 5), 0)


def test_module_docstring_maze_parses_and_its_doctests_run():
    import doctest

    import psrverify.pocman as pocman

    picture = pocman.__doc__.split("one line per row::\n\n", 1)[1].split("\n\n", 1)[0]
    maze = Maze.parse("\n".join(line.strip() for line in picture.splitlines()))
    assert maze.rows == ("S..#", ".##.", "...P") and len(maze.cells) == 9
    result = doctest.testmod(pocman)
    assert result.attempted >= 6 and result.failed == 0


def test_observation_rewards_follow_the_observation_order():
    from psrverify.pocman import observation_rewards

    params = PocmanParams(sensors=("N", "W"), step_reward=-2, pellet_reward=7)
    rewards, terminal = observation_rewards(params)
    assert rewards == (-2.0,) * 4 + (7.0,) * 4 and terminal == (False,) * 4 + (True,) * 4
    model = build_pomdp(Maze.parse(SQUARE), params, name="m")
    assert rewards == tuple(float(model.observation_reward(o)) for o in range(model.n_observations))


def test_observation_rewards_too_large_for_a_float():
    from psrverify.errors import NumericalError
    from psrverify.pocman import observation_rewards

    with pytest.raises(NumericalError, match="step_reward"):
        observation_rewards(PocmanParams(sensors=("N",), step_reward=-(10**400)))


def test_build_pomdp_refuses_mazes_beyond_the_entry_limit():
    from psrverify import limits
    from psrverify.errors import LimitExceeded

    maze = Maze.parse("S" + "." * 58 + "P")  # 60 cells: 4 * 60 * 60 + 4 * 60 * 8 entries
    with limits.using(limits.Limits(max_entries=4 * 60 * 60 + 4 * 60 * 8 - 1)):
        with pytest.raises(LimitExceeded, match="60 free cells.*max_entries"):
            build_pomdp(maze, PocmanParams(sensors=("N", "W")), name="long")
    with limits.using(limits.Limits(max_entries=4 * 60 * 60 + 4 * 60 * 8)):
        assert build_pomdp(maze, PocmanParams(sensors=("N", "W")), name="long").n_states == 60
