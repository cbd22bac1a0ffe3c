"""Inputs that reach the code as the wrong type, as a user meets them: the CLI as a subprocess,
one error line naming the flag or the spec's file:line: key, exit 2, nothing written.

- ``reproduce --designs FILE``: a designs JSON of the wrong shape, with NaN, Infinity or
  negative counts, a claim name that is an object; a file that is not a regular file, too big,
  not UTF-8 or nested too deep; a file of another spec's content (``spec_sha256``).
- spec parameters that ask for the impossible (memory or time), refused at their key's line.
- a task name that is not a plain name (it becomes part of ``check --psr-out``'s file names).
"""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every test here runs the CLI as a subprocess (deselect: -m "not slow")

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "specs" / "examples" / "tiny-maze.yaml"
ENV = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}


def run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=ENV
    )


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("psrverify: error: "), result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def designs_file(tmp_path_factory) -> Path:
    """A real ``designs --json`` of the tiny spec, with one design confirmed (so it has
    ``confirmation``, ``methods`` and a design with ``confirmed`` claims and methods)."""
    out = tmp_path_factory.mktemp("designs") / "tiny-designs.json"
    result = run("designs", str(TINY), "--box", "1x3", "--confirm", "1", "--methods", "all", "--max-listed", "3",
                 "--workers", "1", "--seed", "0", "--json", str(out))
    assert result.returncode == 0, result.stderr
    return out


def _reproduce(tmp_path: Path, designs: Path, spec: Path = TINY) -> subprocess.CompletedProcess:
    return run("reproduce", str(spec), "--quick", "--workers", "1", "--designs", str(designs), "--out", str(tmp_path / "out"))


def _refused(tmp_path: Path, designs: Path, spec: Path = TINY) -> str:
    line = _one_error_line(_reproduce(tmp_path, designs, spec))
    assert line.startswith("psrverify: error: --designs: "), line
    assert not (tmp_path / "out").exists(), "refused before any work: no report folder"
    return line


def test_the_designs_file_designs_writes_names_its_spec_by_content(designs_file):
    data = json.loads(designs_file.read_text())
    assert data["spec_sha256"] == hashlib.sha256(TINY.read_bytes()).hexdigest()


def test_a_designs_file_of_this_spec_is_used(tmp_path, designs_file):
    result = _reproduce(tmp_path, designs_file)
    assert result.returncode == 0, result.stderr
    section = json.loads((tmp_path / "out" / "results.json").read_text())["designs"]
    data = json.loads(designs_file.read_text())
    assert section["total_designs"] == data["total_designs"] and section["spec_sha256"] == data["spec_sha256"]
    assert f"{data['total_designs']} designs in a 1x3 box" in (tmp_path / "out" / "report.md").read_text()


def _set(path, value):
    """A mutation: the value at ``path`` (keys and indices) set to ``value``."""
    def mutate(data):
        *parents, last = path
        for key in parents:
            data = data[key]
        data[last] = value
    return mutate


def _drop(path):
    def mutate(data):
        *parents, last = path
        for key in parents:
            data = data[key]
        del data[last]
    return mutate


def _first_confirmed(data):
    return next(i for i, d in enumerate(data["designs"]) if d["confirmed"])


# (mutation, the JSON path the error must name, what it must say was expected)
SHAPES = [
    (_set(["summary"], {"claim": "x"}), "summary", "expected a list, got an object"),
    (_set(["summary", 0], "a claim"), "summary[0]", 'expected an object, got "a claim"'),
    (_drop(["designs", 0, "tasks"]), "designs[0]", "lacks tasks"),
    (_set(["enumerated"], [1, 2]), "enumerated", "expected an object, got a list"),
    (_set(["eliminated_by", "target"], [3]), 'eliminated_by.target', "expected an object, got a list"),
    (_set(["designs", 0, "claims"], "holds"), "designs[0].claims", 'expected a list or null, got "holds"'),
    (_drop(["methods", 0, "converged_in"]), "methods[0]", "lacks converged_in"),
    (_set(["confirmation"], [1]), "confirmation", "expected an object or null, got a list"),
    (_drop(["confirmation", "sample"]), "confirmation", "lacks sample"),
    (_set(["summary", 0, "claim"], {"text": "x"}), "summary[0].claim", "expected a string, got an object"),
    (_set(["summary", 1, "holds_in"], -1), "summary[1].holds_in", "expected an integer >= 0 or null, got -1"),
    (_set(["total_designs"], -5), "total_designs", "expected an integer >= 0, got -5"),
    (_set(["total_designs"], 2.5), "total_designs", "expected an integer >= 0, got 2.5"),
    (_set(["total_designs"], True), "total_designs", "expected an integer >= 0, got true"),
    (_set(["box"], 7), "box", 'expected a box such as "4x4", got 7'),
    (_set(["designs", 0, "tasks"], {}), "designs[0].tasks", "expected a non-empty object"),
    (_set(["designs", 0, "tasks", "target"], [1]), 'designs[0].tasks.target[0]', "expected a string, got 1"),
    (_set(["summary", 0, "holds_in"], 10**6), "summary[0].holds_in", "holds_in 1000000 is more than of 512"),
    (_set(["methods", 0, "converged_in"], 7), "methods[0].converged_in", "converged_in 7 is more than of 1"),
    (_set(["enumerated", "source-east"], -1), 'enumerated["source-east"]', "expected an integer >= 0, got -1"),
]


@pytest.mark.parametrize("mutate, path, expected", SHAPES, ids=[f"{p}:{e[:24]}" for _, p, e in SHAPES])
def test_a_designs_file_of_the_wrong_shape_is_refused_naming_the_value(tmp_path, designs_file, mutate, path, expected):
    data = json.loads(designs_file.read_text())
    mutate(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    line = _refused(tmp_path, bad)
    assert f"--designs: {bad}: {path}: {expected}" in line, line


def test_a_claim_of_a_confirmed_design_that_is_an_object_is_refused(tmp_path, designs_file):
    data = json.loads(designs_file.read_text())
    i = _first_confirmed(data)
    data["designs"][i]["confirmed"][0]["claim"] = {"a": 1}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert f"designs[{i}].confirmed[0].claim: expected a string, got an object" in _refused(tmp_path, bad)


@pytest.mark.parametrize("text, word", [("NaN", "NaN"), ("Infinity", "Infinity"), ("-Infinity", "-Infinity")])
def test_nan_and_infinity_are_refused(tmp_path, designs_file, text, word):
    source = designs_file.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(source.replace('"total_designs": 512', f'"total_designs": {text}', 1))
    assert f'"total_designs": {text}' in bad.read_text()
    assert f"holds {word}, which 'designs --json' never writes" in _refused(tmp_path, bad)


def test_a_number_too_large_for_a_float_is_refused_as_not_finite(tmp_path, designs_file):
    bad = tmp_path / "bad.json"
    bad.write_text(designs_file.read_text().replace('"total_designs": 512', '"total_designs": 1e400', 1))
    assert "total_designs: expected an integer >= 0, got Infinity" in _refused(tmp_path, bad)


def test_a_file_of_an_edited_spec_is_refused(tmp_path, designs_file):
    edited = tmp_path / "tiny-maze.yaml"
    edited.write_text(TINY.read_text() + "# edited: the same name, other content\n")
    line = _refused(tmp_path, designs_file, edited)
    assert "was written for another version of spec 'tiny-maze' (its spec_sha256 is" in line


def test_a_file_without_spec_sha256_is_refused_saying_why(tmp_path, designs_file):
    data = json.loads(designs_file.read_text())
    del data["spec_sha256"]
    bad = tmp_path / "old.json"
    bad.write_text(json.dumps(data))
    assert "has no spec_sha256" in _refused(tmp_path, bad)


def test_a_malformed_spec_sha256_is_refused(tmp_path, designs_file):
    data = json.loads(designs_file.read_text())
    data["spec_sha256"] = "abc"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert 'spec_sha256: expected a sha256 as 64 lower-case hex digits or null, got "abc"' in _refused(tmp_path, bad)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "designs.json"
    os.mkfifo(fifo)  # no writer: a blocking open would wait for ever (the timeout fails the test)
    line = _one_error_line(run("reproduce", str(TINY), "--designs", str(fifo), "--out", str(tmp_path / "out"), timeout=60))
    assert "is not a regular file" in line


@pytest.mark.parametrize("make", ["device", "symlink to a device"])
def test_a_device_is_refused(tmp_path, make):
    path = Path("/dev/zero")
    if make == "symlink to a device":
        path = tmp_path / "designs.json"
        path.symlink_to("/dev/zero")
    line = _one_error_line(run("reproduce", str(TINY), "--designs", str(path), "--out", str(tmp_path / "out"), timeout=60))
    assert line.startswith("psrverify: error: --designs: ") and "is not a regular file" in line


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate((64 << 20) + 1)  # sparse: no disk used
    line = _one_error_line(run("reproduce", str(TINY), "--designs", str(big), "--out", str(tmp_path / "out"), timeout=60))
    assert f"has {(64 << 20) + 1} bytes, more than {64 << 20}" in line


def test_non_utf8_and_deep_nesting_are_refused(tmp_path):
    bad = tmp_path / "latin1.json"
    bad.write_bytes('{"spec": "tiny-maze-é"}'.encode("latin-1"))
    assert "is not UTF-8" in _one_error_line(run("reproduce", str(TINY), "--designs", str(bad), "--out", str(tmp_path / "o")))
    deep = tmp_path / "deep.json"
    deep.write_text('{"spec": ' + "[" * 100_000 + "]" * 100_000 + "}")
    line = _one_error_line(run("reproduce", str(TINY), "--designs", str(deep), "--out", str(tmp_path / "o")))
    assert "nested too deeply" in line


# -- spec parameters that ask for the impossible

def _spec_with(tmp_path: Path, section: str, key: str, value: str) -> tuple[Path, int]:
    """The tiny spec with ``section.key: value`` (replaced or added); the value's line number."""
    lines = TINY.read_text().split("\n")
    start = lines.index(f"{section}:")
    j = start + 1
    while j < len(lines) and lines[j].startswith("  ") and not lines[j].strip().startswith(f"{key}:"):
        j += 1
    entry = f"  {key}: {value}"
    if j < len(lines) and lines[j].strip().startswith(f"{key}:"):
        lines[j] = entry
    else:
        j = start + 1
        lines.insert(j, entry)
    spec = tmp_path / "spec.yaml"
    spec.write_text("\n".join(lines))
    return spec, j + 1


IMPOSSIBLE = [
    ("genetic", "population", "100000000", "asks for too much"),  # 97 GiB
    ("planning", "tilings", "1000000", "must be at most 64"),  # 7 TiB
    ("planning", "memory", str(10**40), "must be at most 16777216"),
    ("experiment", "trials", "100000000", "must be at most 1000"),
    ("planning", "episodes", "1000000000", "asks for too much: episodes x episode_steps"),
    ("planning", "trajectory_length", "1000000000", "asks for too much: trajectories x (trajectory_length + 1) x tilings"),
    ("planning", "epochs", "100000", "asks for too much: epochs x trajectories x trajectory_length"),
    ("genetic", "generations", "1000000", "asks for too much"),
    ("experiment", "population_sweep", "[4, 1000000]", "the sweep's offset search with population 1000000"),
]


@pytest.mark.parametrize("section, key, value, says", IMPOSSIBLE, ids=[f"{s}.{k}" for s, k, _, _ in IMPOSSIBLE])
def test_parameters_that_ask_for_the_impossible_are_refused_at_their_line(tmp_path, section, key, value, says):
    spec, line_number = _spec_with(tmp_path, section, key, value)
    line = _one_error_line(run("check", str(spec), "--no-planning", timeout=120))
    blamed = f"{section}.{key}" + ("[1]" if key.endswith("_sweep") else "")
    assert f"{spec}:{line_number}: {blamed}: " in line, line
    assert says in line, line


def test_the_papers_parameters_pass():
    for name in ("set1", "set2"):
        result = subprocess.run(
            [sys.executable, "-c", f"from psrverify.spec import load_spec; load_spec('specs/{name}.yaml')"],
            cwd=ROOT, capture_output=True, text=True, timeout=120, env=ENV,
        )
        assert result.returncode == 0, result.stderr


# -- names

def test_a_task_name_that_is_a_path_is_refused_at_its_line(tmp_path):
    text = TINY.read_text()
    assert "  - name: target\n" in text
    spec = tmp_path / "sub" / "spec.yaml"
    spec.parent.mkdir()
    spec.write_text(text.replace("  - name: target\n", "  - name: ../../escape\n"))
    number = spec.read_text().split("\n").index("  - name: ../../escape") + 1
    out = spec.parent / "psr.json"
    line = _one_error_line(run("check", str(spec), "--no-planning", "--psr-out", str(out), timeout=120))
    assert f"{spec}:{number}: tasks[2].name: the task name '../../escape' is not a plain name" in line, line
    assert not list(tmp_path.rglob("*escape*")) and not out.exists()
