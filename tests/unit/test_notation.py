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


# ------------------------------------------------------------ limits and places (issue 8, classes 1 and 12)
from psrverify import limits  # noqa: E402
from psrverify.errors import LimitExceeded  # noqa: E402

HUGE = "9" * 5000


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("(N0-1)^100000", r"the test or history '\(N0-1\)\^100000' \(100000 steps\) exceeds the limit max_length = 200"),
        (f"(N0-1)^{HUGE}", r"a repeat count of 5000 digits\) exceeds the limit max_length"),
        ("(N0-1)^150(E1-1)^51", r"\(201 steps\) exceeds the limit max_length"),
        (f"(N{HUGE}-1)", r"the sensor reading 9999.* \(5000 digits\) in '\(N9999.*' exceeds the limit max_digits = 1000"),
        (f"(N0-{HUGE})", r"the reward 9999.* \(5000 digits\) .* exceeds the limit max_digits"),
        (f"(N0+{HUGE})", r"the reward .* exceeds the limit max_digits"),
        (" ".join(["a:o"] * 201), r"\(201 steps\) exceeds the limit max_length"),
    ],
)
def test_oversized_notation_is_refused_before_expanding_and_names_the_option(text, message):
    with pytest.raises(LimitExceeded, match=message) as info:
        parse_sequence(text, where="--test")
    assert str(info.value).startswith("--test: ")
    assert "raise it with --max-" in str(info.value)
    assert len(str(info.value)) < 300  # the notation text is shown clipped


def test_the_length_limit_is_the_one_in_force():
    with limits.using(limits.Limits(max_length=100_000)):
        assert len(parse_paper("(N0-1)^100000")) == 100_000
    assert len(parse_paper("(N0-1)^200")) == 200


@pytest.mark.parametrize("where", ["--test", "--history"])
def test_notation_errors_say_which_option_was_wrong(where):
    with pytest.raises(NotationError) as info:
        parse_sequence("(S2-1", where=where)
    assert info.value.where == where and str(info.value).startswith(f"{where}: at character 6 of '(S2-1'")
    with pytest.raises(NotationError) as info:
        parse_sequence("listen", where=where)
    assert str(info.value).startswith(f"{where}: at character 1")


def test_huge_observation_labels_are_refused_not_crashed():
    with pytest.raises(LimitExceeded, match="max_digits"):
        split_observation_label("1-" + HUGE)
    assert split_observation_label("1-" + "9" * 900) == (1, -int("9" * 900))


def test_long_text_errors_are_clipped():
    text = "(N0-1)" * 100 + "(N0-1"
    with pytest.raises(NotationError) as info:
        parse_paper(text, where="--history")
    assert len(str(info.value)) < 250 and "at character 606" in str(info.value)
