"""The exact PSR: building it, its float mirror on extreme models, saving and loading it."""

import json
from fractions import Fraction as F

import numpy as np
import pytest

from psrverify import cassandra
from psrverify.errors import InvalidArgument, ModelError, NumericalError
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.pomdp import from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.io import PSR_FORMAT, content_checksum, load_psr, psr_from_json, psr_to_json, save_psr
from psrverify.psr.model import LinearPSR

HALF = F(1, 2)


def _sensor(eps: F):
    """Two states that swap; the sensor reports the state correctly with probability eps."""
    return from_arrays(
        f"sensor-{eps}", [[[0, 1], [1, 0]]], [[[eps, 1 - eps], [1 - eps, eps]]], [1, 0]
    )


def _maze(accuracy: F):
    """A 3-cell corridor sensing W and E with the given sensor accuracy (a valid model for any 0 < accuracy < 1)."""
    maze = Maze.parse("#####\n#S.P#\n#####")
    return build_pomdp(maze, PocmanParams(sensors=("W", "E"), sensor_accuracy=accuracy), name="corridor")


def _fields(psr: LinearPSR) -> tuple:
    return (psr.name, psr.actions, psr.observations, psr.core_tests, psr.core_histories,
            psr.M, psr.m, psr.initial, psr.discovery, psr.rank, psr.source_fingerprint)


def test_to_float_is_a_method_and_rounds_each_parameter_once(pomdp_files):
    model = cassandra.load(pomdp_files / "tiger.aaai.POMDP")
    psr = build_psr(model)
    fpsr = psr.to_float()
    assert fpsr is psr.to_float()  # cached
    assert fpsr.M.shape == (3, 2, 2, 2) and fpsr.m.shape == (3, 2, 2)
    assert fpsr.M[0, 0].tolist() == [[float(x) for x in row] for row in psr.M[0][0]]
    assert fpsr.predict(((0, 0),)) == pytest.approx(float(psr.predict(((0, 0),))))
    assert model.to_float().start.tolist() == [0.5, 0.5]


@pytest.mark.parametrize("exponent", [300, 1000])
def test_extreme_valid_model_float_psr_is_refused_or_right(exponent):
    # sensors that are almost always wrong: M_ao entries near 10**exponent
    model = _maze(F(1, 10**exponent))
    psr = build_psr(model)
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    for test in [(p,) for p in pairs]:
        assert psr.predict(test) == model.probability(test)  # the exact PSR is right
    if exponent == 1000:
        with pytest.raises(NumericalError, match="cannot represent the model") as err:
            psr.to_float()
        assert "PSR parameter M[" in str(err.value) and len(str(err.value)) < 300
    else:
        fpsr = psr.to_float()
        assert np.isfinite(fpsr.M).all() and np.abs(fpsr.M).max() > 1e300
        assert fpsr.predict((pairs[0],)) == pytest.approx(float(psr.predict((pairs[0],))))


def test_build_psr_names_a_bad_discovery():
    with pytest.raises(InvalidArgument, match="discovery must be"):
        build_psr(_sensor(HALF / 2), discovery="fast")


def test_build_psr_matches_the_model_on_every_short_sequence(pomdp_files):
    model = cassandra.load(pomdp_files / "shuttle.95.POMDP")
    psr = build_psr(model)
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    for history in [(), ((0, 0),), ((1, 2),)]:
        if model.history_probability(history) == 0:
            continue
        for pair in pairs:
            for second in pairs[:4]:
                test = (pair, second)
                assert psr.predict(test, history) == model.probability(test, history)


@pytest.mark.parametrize("name", ["tiger.aaai.POMDP", "network.POMDP"])
def test_saved_psr_loads_equal_and_predicts_the_same_exact_numbers(tmp_path, pomdp_files, name):
    model = cassandra.load(pomdp_files / name)
    psr = build_psr(model)
    path = tmp_path / "model.psr.json"
    save_psr(psr, path)
    loaded = load_psr(path)
    assert _fields(loaded) == _fields(psr)
    assert loaded.source_fingerprint == model.fingerprint()
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    for test in [(p,) for p in pairs] + [(p, q) for p in pairs[:3] for q in pairs]:
        assert loaded.predict(test) == psr.predict(test) == model.probability(test)
    arrays = np.load(path.with_suffix(".npz"))
    assert np.array_equal(arrays["M"], psr.to_float().M) and np.array_equal(arrays["initial"], psr.to_float().initial)
    doc = json.loads(path.read_text())
    assert doc["format"] == PSR_FORMAT and doc["rank"] == psr.rank and doc["discovery"] == "complete"
    assert doc["source"]["fingerprint"] == model.fingerprint()
    assert all(isinstance(x, str) for x in doc["initial"])


def test_saved_psr_uses_names_and_the_papers_notation():
    model = from_arrays(
        "maze", [[[1, 0], [0, 1]], [[0, 1], [1, 0]]], [[[1, 0], [0, 1]], [[HALF, HALF], [HALF, HALF]]], [HALF, HALF],
        actions=["N", "S"], observations=["2-1", "3-1"],
    )
    doc = json.loads(psr_to_json(build_psr(model)))
    assert doc["core_tests"][0] == [["N", "2-1"]]
    assert doc["core_tests_paper"][0] == "(N2-1)"
    assert doc["core_histories_paper"][0] == "ε"


def test_extreme_psr_saves_exactly_without_arrays(tmp_path):
    psr = build_psr(_maze(F(1, 10**1000)))
    path = tmp_path / "x.json"
    with pytest.raises(NumericalError):
        save_psr(psr, path)
    assert not path.exists()  # nothing half-written
    save_psr(psr, path, arrays=False)
    assert not path.with_suffix(".npz").exists()
    from psrverify import limits

    with limits.using(limits.Limits(max_digits=5000, max_exponent=5000)):
        assert _fields(load_psr(path)) == _fields(psr)


def _document() -> dict:
    return json.loads(psr_to_json(build_psr(_sensor(F(1, 4)))))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="psrverify-psr/0"), "format: expected 'psrverify-psr/2'"),
        (lambda d: d.pop("M"), "M: expected 1 lists"),
        (lambda d: d.update(rank=3), "core_tests: expected 3 entries"),
        (lambda d: d["initial"].__setitem__(0, "1/0"), "initial\\[0\\]: the number '1/0' divides by zero"),
        (lambda d: d["initial"].__setitem__(0, 0.5), "initial\\[0\\]: expected an exact number as a string"),
        (lambda d: d["M"][0][0].__setitem__(1, ["1"]), "M\\[0\\]\\[0\\]\\[1\\]: expected a list of 2 numbers"),
        (lambda d: d["core_tests"][0].__setitem__(0, ["a0", "nope"]), "core_tests\\[0\\]\\[0\\]: unknown observation 'nope'"),
        (lambda d: d.update(discovery="magic"), "discovery: expected 'complete' or 'adl'"),
        (lambda d: d["source"].update(fingerprint="abc"), "source.fingerprint: expected a sha256"),
        (lambda d: d.update(observations=["o0", "o0"]), "observations: a name is used twice"),
    ],
)
def test_load_names_the_file_and_the_key(tmp_path, edit, message):
    doc = _document()
    edit(doc)
    doc["checksum"] = content_checksum(doc)  # a consistent file that is wrong: the validation speaks
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match=message) as err:
        load_psr(path)
    assert str(path) in str(err.value)


def test_an_entry_edited_by_hand_is_reported_as_edited_and_format_1_still_reads(tmp_path):
    doc = _document()
    doc["M"][0][0][0][0] = "1/3" if doc["M"][0][0][0][0] != "1/3" else "1/2"  # one entry changed, checksum kept
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match="checksum: the file was edited after it was written"):
        load_psr(path)
    legacy = _document()
    legacy.pop("checksum")
    legacy["format"] = "psrverify-psr/1"
    path.write_text(json.dumps(legacy))
    assert load_psr(path).rank == build_psr(_sensor(F(1, 4))).rank
    unsigned = _document()
    unsigned.pop("checksum")
    path.write_text(json.dumps(unsigned))
    with pytest.raises(ModelError, match="checksum: missing"):
        load_psr(path)


def test_load_refuses_what_is_not_a_saved_psr(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("[1, 2")
    with pytest.raises(ModelError, match="not JSON"):
        load_psr(path)
    with pytest.raises(ModelError, match="cannot read"):
        load_psr(tmp_path / "missing.json")
    assert psr_from_json(psr_to_json(build_psr(_sensor(F(1, 3))))).rank == 2
