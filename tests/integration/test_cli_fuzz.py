"""Fuzzing the command line: whatever a user types or feeds it, the outcome is a documented one.

Accepted: exit 0 or 1 (a verdict), or exit 2 with exactly one stderr line
``psrverify: error: ...``.  Never exit 3, never a traceback.  The targets run
``main([...])`` in-process on tiny models so that the ``ci`` profile's 2,000
examples per test stay within a minute or two; a few subprocess runs check that
the same holds for the real process.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import robustness
from hypothesis import example, given
from hypothesis import strategies as st

from psrverify.cli import main

ROOT = Path(__file__).resolve().parents[2]
TIGER = ROOT / "data" / "pomdp-files" / "tiger.aaai.POMDP"
TINY_MAZE = str(ROOT / "specs" / "examples" / "tiny-maze.yaml")
TINY_EXPLICIT = """\
tasks:
  - name: coin
    pomdp:
      states: [heads, tails]
      actions: [look, flip]
      observations: [h, t]
      start: {heads: 1/2, tails: 1/2}
      T:
        look: {heads: {heads: 1}, tails: {tails: 1}}
        flip: {heads: {heads: 0.5, tails: 0.5}, tails: {heads: 0.5, tails: 0.5}}
      O:
        look: {heads: {h: 0.9, t: 0.1}, tails: {h: 0.2, t: 0.8}}
        flip: {heads: {h: 1/2, t: 1/2}, tails: {h: 1/2, t: 1/2}}
"""

HOSTILE_NUMBERS = [
    "1e999", "1e-99999", "-1", "0", "2", "0.5.5", "0x1", "nan", "inf", "1/0", "3/-4", "", "1e", "--1",
    "9" * 5000, "1/" + "7" * 3000, "0.1e400", "+0.5", " 1", "1_000", "½",
]


def run_main(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


def assert_documented(status: int, stderr: str, argv: object) -> None:
    assert status in (0, 1, 2), f"exit {status} for {argv!r}:\n{stderr}"
    assert "Traceback" not in stderr, f"traceback for {argv!r}:\n{stderr}"
    if status == 2:
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), f"{argv!r}:\n{stderr}"


# ------------------------------------------------------------ CLI arguments
PATHS = [str(TIGER), str(ROOT / "specs/examples/tiger-explicit.yaml"), "no/such/file.yaml", "data", "/proc/version",
         "README.md", "", "-", "/dev/null", "x.POMDP"]
# Relative paths are resolved in a fresh temporary folder (the test changes into it), so a
# fuzzed `--out data` can never write into the checkout.
OUTPUTS = ["", "-", "/dev/null", "/dev/full", "/proc/x", "/sys/x", "data", "out", "README.md/x", "no/such/dir/f"]
FLAG_VALUES = st.sampled_from(["0", "1", "-1", "2", "-5", "abc", "", "1e3", str(2**63), str(2**63 - 1), "999999999999"])


@st.composite
def argv_lists(draw: st.DrawFn) -> list[str]:
    command = draw(st.sampled_from(["check", "predict", "export", "reproduce", "bogus", "--help", "--version", ""]))
    argv = [command] if command else []
    if draw(st.booleans()):
        argv.append(draw(st.sampled_from(PATHS)))
    for _ in range(draw(st.integers(0, 4))):
        flag = draw(st.sampled_from([
            "--seed", "--length", "--max-digits", "--max-length", "--max-predictions", "--max-entries",
            "--max-exponent", "--json", "-o", "--out", "--task", "--test", "--history", "--workers",
            "--quick", "--no-planning", "--renormalise", "--bogus",
        ]))
        argv.append(flag)
        if flag in ("--json", "-o", "--out"):
            argv.append(draw(st.sampled_from(OUTPUTS)))
        elif flag in ("--task", "--test", "--history"):
            argv.append(draw(st.sampled_from(["", "listen:tiger-left", "coin", "target", "(N0-1)", "x:y", "("])))
        elif flag not in ("--quick", "--no-planning", "--renormalise", "--bogus"):
            argv.append(draw(FLAG_VALUES))
    if command == "check":
        # A real check of tiger takes 0.2 s: keep the fuzz cheap by making it refuse or finish fast.
        argv += ["--no-planning", "--max-predictions", "2000"]
    if command == "reproduce" and argv[1:2] and argv[1].endswith(".yaml"):
        argv[1] = str(TIGER)  # reproduce of a real spec runs for seconds; a .POMDP is refused at once
    return argv


@robustness()
@given(argv_lists())
@example(["check", str(TIGER), "--seed", "-1"])
@example(["predict", str(TIGER), "--test", "listen:tiger-left", "--json", ""])
@example(["export", str(TIGER), "-o", "/dev/full"])
@example(["check", str(TIGER), "--json", "/proc/x", "--length", "1"])
def test_any_arguments_give_a_documented_outcome(tmp_path_factory, argv):
    folder = tmp_path_factory.mktemp("cwd")
    (folder / "data").mkdir()
    with contextlib.chdir(folder):
        status, _, stderr = run_main(argv)
    assert_documented(status, stderr, argv)


# ------------------------------------------------------------- option types
INTEGER_OPTIONS = [("POSITIVE", 1, 2**200, "a positive integer"), ("COUNT", 0, 2**200, "an integer >= 0"),
                   ("SEED", 0, 2**63 - 1, "a non-negative integer below 2**63")]


@robustness()
@given(text=st.one_of(st.integers(-(2**70), 2**70).map(str), st.text(max_size=8), FLAG_VALUES))
@example(text="2**63")
@example(text=" 7 ")
def test_integer_options_take_an_integer_in_range_or_refuse_it_in_one_line(text):
    import argparse

    from psrverify.cli import common

    for name, low, high, expected in INTEGER_OPTIONS:
        try:
            value = getattr(common, name)(text)
        except argparse.ArgumentTypeError as exc:
            assert str(exc).startswith(f"expected {expected}, got "), str(exc)
            with contextlib.suppress(ValueError):
                assert not low <= int(text) <= high, (name, text)
        else:
            assert type(value) is int and low <= value <= high and value == int(text), (name, text)


def test_other_option_types_refuse_in_one_line():
    import argparse

    from psrverify.cli.common import BOX, FOLDER, OUTPUT

    assert BOX(" 3x8") == (3, 8) and BOX("1x25") == (1, 25) and OUTPUT("-") == "-" and FOLDER("out") == "out"
    for option, text, message in [(BOX, "4by4", "expected ROWSxCOLUMNS such as 4x4, got '4by4'"),
                                  (BOX, "0x3", "expected ROWSxCOLUMNS such as 4x4, got '0x3'"),
                                  (BOX, " 3x12", "expected a box of at most 25 cells (rows x columns), got 3x12 (36 cells)"),
                                  (OUTPUT, "", "expected a file name or '-' for standard output, got ''"),
                                  (FOLDER, "", "expected a folder name, got ''")]:
        with pytest.raises(argparse.ArgumentTypeError) as info:
            option(text)
        assert str(info.value) == message


# ----------------------------------------------------------------- notation
NOTATION_ALPHABET = st.sampled_from(list("()NESWX0123456789+-^:, ") + ["ε", "listen", "tiger-left", "open-left", "^99999", "^0"])


@robustness()
@given(
    test=st.lists(NOTATION_ALPHABET, max_size=12).map("".join),
    history=st.lists(NOTATION_ALPHABET, max_size=8).map("".join),
    model=st.sampled_from([str(TIGER), TINY_MAZE]),
)
@example(test="(N0-1)^100000", history="", model=TINY_MAZE)
@example(test="(N0-1", history="", model=TINY_MAZE)
def test_any_notation_gives_a_documented_outcome(test, history, model):
    argv = ["predict", model, "--test", test, "--history", history]
    status, _, stderr = run_main(argv)
    assert_documented(status, stderr, argv)
    if status == 2 and "notation" not in stderr:
        assert "--test" in stderr or "--history" in stderr or "limit" in stderr, stderr


# ----------------------------------------------------------- file contents
def _mutations(text: str) -> st.SearchStrategy[str]:
    tokens = text.replace("{", " { ").replace("}", " } ").replace(",", " , ").split(" ")

    @st.composite
    def mutate(draw: st.DrawFn) -> str:
        words = list(tokens)
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(words) - 1))
            kind = draw(st.sampled_from(["number", "delete", "duplicate", "junk"]))
            if kind == "number":
                words[i] = draw(st.sampled_from(HOSTILE_NUMBERS))
            elif kind == "delete":
                del words[i]
            elif kind == "duplicate":
                words.insert(i, words[i])
            else:
                words[i] = draw(st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=6))
            if not words:
                words = [""]
        return " ".join(words)

    return mutate()


@robustness()
@given(text=_mutations(TINY_EXPLICIT))
def test_any_spec_text_gives_a_documented_outcome(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("spec") / "fuzz.yaml"
    path.write_text(text, encoding="utf-8")
    argv = ["export", str(path), "-o", "/dev/null"]
    status, _, stderr = run_main(argv)
    assert_documented(status, stderr, text)


@robustness()
@given(text=_mutations(TIGER.read_text()))
def test_any_pomdp_text_gives_a_documented_outcome(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("pomdp") / "fuzz.POMDP"
    path.write_text(text, encoding="utf-8")
    argv = ["export", str(path), "-o", "/dev/null"]  # the reader and the writer, 7 ms a run
    status, _, stderr = run_main(argv)
    assert_documented(status, stderr, text)


# ------------------------------------------------- the real process, a few
@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [
        ["check", str(TIGER), "--seed", "-1"],
        ["predict", str(TIGER), "--test", "lisen"],
        ["export", str(TIGER), "-o", "/dev/full"],
        ["predict", TINY_MAZE, "--test", "(N0-1)^100000"],
        ["check", TINY_MAZE, "--length", "9"],
        ["bogus"],
    ],
)
def test_subprocess_outcomes_are_documented(argv):
    result = subprocess.run(
        [sys.executable, "-m", "psrverify", *argv], cwd=ROOT, capture_output=True, text=True, timeout=120,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)},
    )
    assert_documented(result.returncode, result.stderr, argv)
    assert result.returncode == 2
