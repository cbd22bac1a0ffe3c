import pytest

from psrverify.errors import NotationError
from psrverify.notation import (
    format_pairs,
    format_paper,
    observation_label,
    parse_pairs,
    parse_paper,
    parse_sequence,
    split_observation_label,
)

PAPER_TESTS = ["(S2-1)^2(E1-1)^2", "(N2-1)(N0-1)(E1-1)^2", "(E1-1)^2", "(N2-1)(N0-1)(E2-1)(E2+10)", "(N0-1)"]


@pytest.mark.parametrize("text", PAPER_TESTS)
def test_paper_round_trip(text):
    assert format_paper(parse_paper(text)) == text


def test_paper_parse_values():
    assert parse_paper("(S2-1)^2(E1-1)") == (("S", "2-1"), ("S", "2-1"), ("E", "1-1"))
    assert parse_paper("(E2+10)") == (("E", "2+10"),)
    assert parse_paper("") == () == parse_paper("ε")
    # spaces between steps are allowed, repeats are expanded
    assert parse_paper("(N0-1) (N0-1)^3") == (("N", "0-1"),) * 4


def test_format_compresses_repeats():
    assert format_paper((("E", "1-1"), ("E", "1-1"))) == "(E1-1)^2"
    assert format_paper(()) == "ε"


@pytest.mark.parametrize(
    ("text", "position", "expected"),
    [
        ("(S2-1(E1-1)", 6, "')'"),
        ("(S2)", 4, "a signed reward"),
        ("(2-1)", 2, "an action name"),
        ("S2-1)", 1, "'('"),
        ("(S2-1)^0", 8, "a repeat count"),
        ("(S-1)", 3, "a sensor reading"),
    ],
)
def test_paper_errors_point_at_the_character(text, position, expected):
    with pytest.raises(NotationError) as info:
        parse_paper(text)
    message = str(info.value)
    assert f"at character {position} of" in message
    assert expected in message


def test_labels():
    assert observation_label(2, -1) == "2-1"
    assert observation_label(0, 10) == "0+10"
    assert split_observation_label("2+10") == (2, 10)
    with pytest.raises(NotationError):
        split_observation_label("tiger-left")


def test_pairs():
    steps = parse_pairs("listen:tiger-left, open-left:tiger-right")
    assert steps == (("listen", "tiger-left"), ("open-left", "tiger-right"))
    assert parse_pairs(format_pairs(steps)) == steps
    assert parse_pairs("") == ()
    with pytest.raises(NotationError, match="at character 10"):
        parse_pairs("listen:x listen")


def test_parse_sequence_chooses_notation():
    assert parse_sequence("(N0-1)") == (("N", "0-1"),)
    assert parse_sequence("0:1 0:0") == (("0", "1"), ("0", "0"))
