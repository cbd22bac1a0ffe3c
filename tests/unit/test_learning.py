"""PSRs learned from data (psrverify.psr.learning) and their verification against the truth
(psrverify.psr.learning_checks): consistency as N grows on tiger (2 states), the estimates
against exact probabilities, an invalid learned PSR caught at its shortest bad test, a divergent
one refused, and the float PSR file format read back bit for bit and refused when malformed."""

import json
import subprocess
import sys
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import ModelError
from psrverify.psr.automaton import automaton_of_float
from psrverify.psr.build import build_psr
from psrverify.psr.float_io import float_psr_from_arrays, load_float_psr, save_float_psr
from psrverify.psr.l2distance import DivergentSeries, l2_distance
from psrverify.psr.learning import Learned, learn_psr, sample_trajectories
from psrverify.psr.learning_checks import check_learned
from psrverify.spec import load_model

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiger():
    return load_model(ROOT / "data/pomdp-files/tiger.aaai.POMDP").tasks[0].pomdp


SIZES = (1_000, 10_000, 100_000)
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def all_samples(tiger):
    return {(n, s): sample_trajectories(tiger, n, 6, np.random.default_rng([n, s])) for n in SIZES for s in SEEDS}


@pytest.fixture(scope="module")
def samples(all_samples):
    return {n: all_samples[n, 0] for n in SIZES}


@pytest.mark.parametrize("method", ["spectral", "tpsr"])
def test_the_distance_to_the_truth_falls_as_n_grows_and_is_small_at_the_largest(tiger, all_samples, method):
    # One draw per N is noisy (the error is ~1/sqrt(N) times a random factor): compare the mean
    # over three seeds, which falls by ~sqrt(10) per step; the bound at N = 100,000 is stated.
    means = []
    for n in SIZES:
        ds = [check_learned(tiger, learn_psr(tiger, all_samples[n, s], method=method, rank=2), true_rank=2).distance
              for s in SEEDS]
        assert all(d.exact for d in ds)
        means.append(sum(d.value for d in ds) / len(ds))
    assert means[2] < means[1] < means[0] and means[2] < 0.02, means


def test_the_rank_rule_recovers_tigers_rank_at_the_largest_n(tiger, samples):
    learned = learn_psr(tiger, samples[100_000])
    assert learned.rank == 2 == build_psr(tiger).rank
    assert learned.singular_values[1] > learned.noise > learned.singular_values[2]


def test_learned_predictions_match_exact_probabilities_within_sampling_error(tiger, samples):
    learned = learn_psr(tiger, samples[100_000], rank=2)
    psr = build_psr(tiger)
    rng = np.random.default_rng(5)
    for _ in range(20):  # random tests of 1-3 steps from the start
        test = tuple((int(rng.integers(3)), int(rng.integers(2))) for _ in range(int(rng.integers(1, 4))))
        state = learned.psr.initial
        for a, o in test[:-1]:
            state = state @ learned.psr.M[a, o]
        got = float(state @ learned.psr.m[test[-1]])
        assert abs(got - float(psr.predict(test))) < 0.02, test


def test_an_invalid_learned_psr_is_caught_at_its_shortest_bad_test(tiger):
    bad = float_psr_from_arrays(
        np.tile(np.eye(2) * 1.5, (3, 2, 1, 1)), np.full((3, 2, 2), 0.3), [1.0, 0.0], tiger.actions, tiger.observations
    )
    learned = Learned(bad, tiger.actions, tiger.observations, "spectral", "data", 2, "given", (), 0.0, 1, 1, 1, 1)
    # Independent: P(t) = b0 M^(k-1) m = 1.5^(k-1) * 0.3 for every test of k steps: 0.675 at k = 3
    # (valid), 1.0125 at k = 4, the first out of [0, 1].
    assert check_learned(tiger, learned, true_rank=2, max_length=3).valid
    check = check_learned(tiger, learned, true_rank=2, max_length=4)
    assert not check.valid
    assert check.first_invalid == (0, 0, 0, 0) and check.lengths[3].max_prediction == pytest.approx(1.5**3 * 0.3)
    # Its predictions grow: the distance's series diverges, and is said to.
    assert check.distance is None and "diverges" in check.divergent
    with pytest.raises(DivergentSeries):
        l2_distance(tiger, automaton_of_float(bad, tiger.actions, tiger.observations))


def test_the_float_psr_file_reads_back_bit_for_bit(tiger, samples, tmp_path):
    learned = learn_psr(tiger, samples[10_000], rank=2)
    path = tmp_path / "learned.json"
    save_float_psr(path, learned.psr, learned.actions, learned.observations, {"method": "spectral"})
    psr, actions, observations, provenance = load_float_psr(path)
    assert np.array_equal(psr.M, learned.psr.M) and np.array_equal(psr.m, learned.psr.m)
    assert np.array_equal(psr.initial, learned.psr.initial)
    assert (actions, observations, provenance) == (tiger.actions, tiger.observations, {"method": "spectral"})
    exact = automaton_of_float(psr, actions, observations)
    assert l2_distance(tiger, exact).squared == l2_distance(tiger, automaton_of_float(learned.psr, actions, observations)).squared


@pytest.mark.parametrize(
    "edit, where",
    [
        (lambda d: d.update(format="x"), "format"),
        (lambda d: d.update(rank=0), "rank"),
        (lambda d: d.update(initial=[1.0]), "initial"),
        (lambda d: d["M"][0][0][0].__setitem__(0, "1"), "M"),
        (lambda d: d["m"][0].__setitem__(0, [True, 0.5]), "m"),
        (lambda d: d.update(actions=["x", "x", "y"]), "actions"),
    ],
)
def test_a_malformed_float_psr_is_refused_naming_its_key(tiger, tmp_path, edit, where):
    psr = float_psr_from_arrays(np.zeros((3, 2, 2, 2)), np.zeros((3, 2, 2)), [1.0, 0.0], tiger.actions, tiger.observations)
    path = tmp_path / "p.json"
    save_float_psr(path, psr, tiger.actions, tiger.observations)
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(ModelError) as err:
        load_float_psr(path)
    assert err.value.where.endswith(where)


def test_the_learn_command_writes_a_psr_that_distance_reads(tmp_path):
    out, doc = tmp_path / "learned.json", tmp_path / "check.json"
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "psrverify", "learn", "data/pomdp-files/tiger.aaai.POMDP", "--episodes", "20000",
                           "--seed", "3", "-o", str(out), "--json", str(doc)], cwd=ROOT, capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(doc.read_text())
    assert set(data) == {"schema_version", "psrverify", "command", "learned", "true_rank", "distance", "divergent", "valid", "first_invalid", "lengths", "seconds"}
    assert data["true_rank"] == 2 and data["learned"]["episodes"] == 20000 and data["learned"]["seed"] == 3
    dist = subprocess.run([sys.executable, "-m", "psrverify", "distance", "data/pomdp-files/tiger.aaai.POMDP", str(out), "--json", "-"],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert dist.returncode == 0, dist.stderr
    assert json.loads(dist.stdout)["squared"] == data["distance"]["squared"]
    assert F(data["distance"]["squared"]) > 0
