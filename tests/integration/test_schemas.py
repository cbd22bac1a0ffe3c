"""Every JSON document psrverify writes validates against its shipped JSON Schema (issue 20,
item 3), carries its ``schema_version``, the psrverify version and the command line, and the
schemas refuse planted bad documents.  The documents come from the CLI run as a subprocess on
small real inputs."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

jsonschema = pytest.importorskip("jsonschema")

from psrverify import schemas  # noqa: E402
from psrverify.errors import InvalidArgument  # noqa: E402
from psrverify.schemas import SchemaViolation, validate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TIGER = "data/pomdp-files/tiger.aaai.POMDP"
MAZE = "specs/examples/tiny-maze.yaml"
SET2 = "specs/set2.yaml"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args], cwd=ROOT, capture_output=True, text=True, timeout=900,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)},
    )


def _source_version() -> str:
    """The version psrverify reports, read here independently of psrverify.report."""
    try:
        return version("psrverify")
    except Exception:  # noqa: BLE001 - not installed: the source tree's
        import psrverify

        return psrverify.__version__


def _document(path: Path, name: str, args: tuple[str, ...]) -> dict:
    """``path``'s JSON, validated against schema ``name``, with the stamp of the command ``args``."""
    data = json.loads(path.read_text(encoding="utf-8"))
    validate(name, data)
    assert list(data)[:3] == ["schema_version", "psrverify", "command"]
    assert data["schema_version"] == f"psrverify-{name}/1"
    assert data["psrverify"] == _source_version()
    assert data["command"] == list(args)
    return data


# ------------------------------------------------------------------ the schemas themselves
@pytest.mark.parametrize("name", schemas.NAMES)
def test_every_schema_is_a_valid_draft_2020_12_schema_with_its_version(name):
    document = schemas.schema(name)
    jsonschema.Draft202012Validator.check_schema(document)
    assert document["$schema"] == "https://json-schema.org/draft/2020-12/schema" and document["$id"] == f"urn:psrverify:schema:{name}"
    assert document["additionalProperties"] is False and document["type"] == "object"
    key = "format" if name in ("psr", "float-psr") else "schema_version"
    assert document["properties"][key]["const"] == schemas.VERSIONS[name] and key in document["required"]


def test_the_package_ships_exactly_the_named_schemas():
    shipped = sorted(p.name for p in (ROOT / "psrverify" / "schemas").glob("*.schema.json"))
    assert shipped == sorted(f"{n}.schema.json" for n in schemas.NAMES)
    assert '"psrverify.schemas" = ["*.schema.json"]' in (ROOT / "pyproject.toml").read_text(encoding="utf-8")


def test_an_unknown_schema_name_is_an_api_misuse():
    with pytest.raises(InvalidArgument, match="expected one of check"):
        schemas.schema("chek")


# ------------------------------------------------------------------ real outputs, small inputs
@pytest.mark.slow
def test_predict_equivalent_and_distance_json_validate(tmp_path):
    cases = [
        ("predict", ("predict", TIGER, "--history", "listen:tiger-left", "--test", "listen:tiger-left")),
        ("equivalent", ("equivalent", TIGER, TIGER)),
        ("equivalent", ("equivalent", f"{SET2}:source-1", f"{SET2}:source-2")),  # a counterexample
        ("equivalent", ("equivalent", f"{SET2}:source-1", f"{SET2}:source-2", "--map", "auto")),
        ("distance", ("distance", f"{SET2}:source-1", f"{SET2}:source-2", "--discount", "9/10")),
        ("distance", ("distance", TIGER, TIGER, "--method", "float")),
    ]
    seen = []
    for i, (name, args) in enumerate(cases):
        out = tmp_path / f"{i}.json"
        full = (*args, "--json", str(out))
        done = run(*full)
        assert done.returncode in (0, 1), done.stderr
        seen.append(_document(out, name, full))
    assert seen[0]["psr"]["exact"] == "149/200"  # the README's tiger prediction
    assert seen[2]["counterexample"]["p_a"] == "361/400" and seen[3]["mapping_search"]["action_bijections"] == 24
    assert seen[4]["squared"] is not None and seen[5]["squared"] is None  # exact, then float64


@pytest.mark.slow
def test_check_json_and_its_saved_psr_validate(tmp_path):
    out, psr = tmp_path / "tiger.json", tmp_path / "tiger-psr.json"
    args = ("check", TIGER, "--quick", "--json", str(out), "--psr-out", str(psr))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    data = _document(out, "check", args)
    assert data["tasks"][0]["rank"] == 2 and data["provenance"]["command"].startswith("python -m psrverify check")
    saved = json.loads(psr.read_text(encoding="utf-8"))
    validate("psr", saved)
    assert saved["format"] == "psrverify-psr/2" and saved["rank"] == 2 and saved["checksum"].startswith("sha256:")


@pytest.mark.slow
def test_check_with_planning_and_transfer_validates_in_json_and_results_json(tmp_path):
    """tiny-maze plans and transfers (the ``planning`` and ``transfer`` objects), --json and --out alike."""
    out, folder = tmp_path / "maze.json", tmp_path / "report"
    args = ("check", MAZE, "--quick", "--json", str(out), "--out", str(folder))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    data = _document(out, "check", args)
    assert "transfer" in data and all("planning" in t for t in data["tasks"])
    assert _document(folder / "results.json", "check", args) == data


@pytest.mark.slow
def test_learn_json_its_float_psr_and_the_learning_curve_validate(tmp_path):
    out, psr = tmp_path / "learn.json", tmp_path / "learned.json"
    args = ("learn", TIGER, "--episodes", "2000", "--seed", "1", "-o", str(psr), "--json", str(out))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    assert _document(out, "learn", args)["learned"]["episodes"] == 2000
    validate("float-psr", json.loads(psr.read_text(encoding="utf-8")))
    curve, folder = tmp_path / "curve.json", tmp_path / "curve"
    args = ("learn", TIGER, "--curve", "300,600", "--no-peer", "--out", str(folder), "--json", str(curve))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    data = _document(curve, "learning-curve", args)
    assert [p["episodes"] for p in data["points"]] == [300, 300, 600, 600]
    assert _document(folder / "learning_curve.json", "learning-curve", args) == data


@pytest.mark.slow
def test_designs_json_validates_and_reproduce_reads_it(tmp_path):
    out = tmp_path / "designs.json"
    args = ("designs", SET2, "--box", "2x2", "--confirm", "0", "--json", str(out))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    data = _document(out, "designs", args)
    assert data["box"] == "2x2" and set(data["enumerated"]) == {"source-1", "source-2", "target"}
    import hashlib

    from psrverify.experiments.design_section import read_designs

    sha = hashlib.sha256((ROOT / SET2).read_bytes()).hexdigest()
    assert data["spec_sha256"] == sha
    assert read_designs(str(out), "set2", sha)["spec"] == "set2"  # the stamp keeps the file readable by reproduce --designs


@pytest.mark.slow
def test_reproduce_results_json_validates(tmp_path):
    folder = tmp_path / "report"
    args = ("reproduce", MAZE, "--quick", "--workers", "1", "--out", str(folder))
    done = run(*args)
    assert done.returncode == 0, done.stderr
    data = _document(folder / "results.json", "reproduce", args)
    assert data["partial"] is False and data["provenance"]["reduced"] is True and data["claims"]


# ------------------------------------------------------------------ planted bad documents
@pytest.fixture(scope="module")
def prediction():
    done = run("predict", TIGER, "--history", "listen:tiger-left", "--test", "listen:tiger-left", "--json", "-")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    validate("predict", data)
    return data


def _planted(data: dict, change) -> dict:
    bad = copy.deepcopy(data)
    change(bad)
    return bad


@pytest.mark.slow
@pytest.mark.parametrize(
    "change, where, needle",
    [
        (lambda d: d.pop("equal"), "(top level)", "'equal' is a required property"),
        (lambda d: d.pop("schema_version"), "(top level)", "'schema_version' is a required property"),
        (lambda d: d.pop("command"), "(top level)", "'command' is a required property"),
        (lambda d: d.__setitem__("equal", "yes"), ".equal", "not of type 'boolean'"),
        (lambda d: d.__setitem__("command", "predict tiger"), ".command", "not of type 'array'"),
        (lambda d: d["psr"].__setitem__("rank", 0), ".psr.rank", "less than the minimum"),
        (lambda d: d["pomdp"].__setitem__("exact", 0.745), ".pomdp.exact", "not of type 'string'"),
        (lambda d: d["pomdp"].__setitem__("exact", "0.745"), ".pomdp.exact", "does not match"),
        (lambda d: d.__setitem__("schema_version", "psrverify-predict/2"), ".schema_version", "was expected"),
        (lambda d: d.__setitem__("extra", 1), "(top level)", "Additional properties"),
    ],
)
def test_the_schema_refuses_a_planted_bad_document(prediction, change, where, needle):
    with pytest.raises(SchemaViolation) as err:
        validate("predict", _planted(prediction, change))
    assert err.value.where == f"psrverify-predict/1 {where}" and needle in err.value.what, str(err.value)


def test_the_check_schema_refuses_a_task_without_its_rank_and_a_return_without_episodes():
    """A hand-made check document (independent of the code): valid, then broken in two places."""
    ret = {"mean": 1.0, "ci95": [0.5, 1.5], "episodes": 10}
    task = {"name": "t", "role": "target", "states": 2, "actions": 3, "observations": 2, "rank": 2, "adl_rank": 2,
            "float_rank": 2, "core_tests": ["listen:tiger-left"], "core_histories": ["ε"], "longest_core_test": 1,
            "belief_dimension": 2, "test_dimension": 2, "checks": [], "seconds": {}, "facts": [],
            "planning": {p: dict(ret) for p in ("random", "cmac_q", "qmdp", "pbvi", "mdp")}
            | {"mdp_expected": 1.0, "pbvi_bound": 1.0, "training_seconds": 0.1, "updates": 5, "max_steps": 20}}
    provenance = {"psrverify": "0", "python": "3.11", "dependencies": {}, "command": "c", "reduced": False, "partial": False}
    good = {"schema_version": "psrverify-check/1", "psrverify": "0", "command": ["check", "x"], "source": "x",
            "passed": True, "seed": 0, "tasks": [task], "facts": [], "provenance": provenance}
    validate("check", good)
    with pytest.raises(SchemaViolation) as err:
        validate("check", _planted(good, lambda d: d["tasks"][0].pop("rank")))
    assert err.value.where == "psrverify-check/1 .tasks[0]" and "'rank' is a required property" in err.value.what
    with pytest.raises(SchemaViolation) as err:
        validate("check", _planted(good, lambda d: d["tasks"][0]["planning"]["qmdp"].pop("episodes")))
    assert err.value.where == "psrverify-check/1 .tasks[0].planning.qmdp"


def test_the_saved_psr_schema_refuses_a_float_where_an_exact_number_belongs():
    doc = {"format": "psrverify-psr/2", "name": "t", "discovery": "complete", "rank": 1, "source": {"fingerprint": None},
           "actions": ["a"], "observations": ["o"], "core_tests": [[["a", "o"]]], "core_histories": [[]],
           "initial": ["1"], "M": [[[["1"]]]], "m": [[["1"]]], "checksum": "sha256:" + "0" * 64}
    validate("psr", doc)
    with pytest.raises(SchemaViolation) as err:
        validate("psr", _planted(doc, lambda d: d["M"][0][0][0].__setitem__(0, 1.0)))
    assert err.value.where == "psrverify-psr/2 .M[0][0][0][0]"
    with pytest.raises(SchemaViolation):
        validate("psr", _planted(doc, lambda d: d.__setitem__("format", "psrverify-float-psr/1")))


def test_the_check_schema_enums_are_the_codes_names():
    """The schema's closed vocabularies follow the code's (a new role or fitness variant must reach the schema)."""
    from psrverify.params import FITNESS_VARIANTS
    from psrverify.spec import ROLES

    defs = schemas.schema("check")["$defs"]
    assert defs["task"]["properties"]["role"]["enum"] == list(ROLES)
    assert defs["transfer"]["properties"]["fitness"]["enum"] == list(FITNESS_VARIANTS)
