"""The learning curve (psrverify.experiments.learning_curve) and the scikit-splearn peer
(psrverify.psr.peers): nested samples, every learner on the same data, the peer's automaton
converted into a PSR whose predictions match the truth, and the files ``learn --curve`` writes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import PsrVerifyError
from psrverify.experiments.learning_curve import learning_curve, parse_sizes
from psrverify.psr.build import build_psr
from psrverify.psr.learning import Samples, learn_psr, sample_trajectories
from psrverify.psr.learning_checks import check_learned
from psrverify.psr.peers import splearn_available, splearn_spectral
from psrverify.spec import load_model

ROOT = Path(__file__).resolve().parents[2]
needs_splearn = pytest.mark.skipif(not splearn_available(), reason="scikit-splearn (the peers extra) is not installed")


@pytest.fixture(scope="module")
def tiger():
    return load_model(ROOT / "data/pomdp-files/tiger.aaai.POMDP").tasks[0].pomdp


def test_sizes_are_parsed_and_bad_ones_refused():
    assert parse_sizes("100, 1_000,10000") == (100, 1000, 10000)
    for bad in ("", "10,5", "0,10", "x", "1," * 20 + "2", "100000000"):
        with pytest.raises(PsrVerifyError) as err:
            parse_sizes(bad)
        assert err.value.where == "--curve"


def test_every_size_uses_the_first_n_of_one_sample(tiger):
    curve = learning_curve(tiger, [100, 2000], true_rank=2, seed=4, peer=False)
    full = sample_trajectories(tiger, 2000, 6, np.random.default_rng(4))
    first = Samples(full.letters[:100], full.n_actions, full.n_observations)
    again = check_learned(tiger, learn_psr(tiger, first, method="tpsr", rank=2), true_rank=2, max_length=3)
    point = next(p for p in curve.points if p.episodes == 100 and p.learner == "tpsr")
    assert point.distance == again.distance.value and curve.learners == ("spectral", "tpsr")


@needs_splearn
def test_the_splearn_peer_predicts_the_truth_at_large_n(tiger):
    samples = sample_trajectories(tiger, 100_000, 6, np.random.default_rng(0))
    psr = splearn_spectral(samples, rank=2, basis_length=2)
    exact = build_psr(tiger)
    rng = np.random.default_rng(1)
    for _ in range(20):
        test = tuple((int(rng.integers(3)), int(rng.integers(2))) for _ in range(int(rng.integers(1, 4))))
        state = psr.initial
        for a, o in test[:-1]:
            state = state @ psr.M[a, o]
        assert abs(float(state @ psr.m[test[-1]]) - float(exact.predict(test))) < 0.03, test


@needs_splearn
def test_the_curve_command_writes_its_table_dat_figure_and_json(tmp_path):
    out = tmp_path / "curve"
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "psrverify", "learn", "data/pomdp-files/tiger.aaai.POMDP", "--curve",
                           "200,2000", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "splearn: D" in done.stdout
    dat = (out / "learning_curve.dat").read_text().splitlines()
    assert dat[0].split() == ["N", "spectral_distance", "spectral_max_error", "tpsr_distance", "tpsr_max_error",
                              "splearn_distance", "splearn_max_error"]
    assert [line.split()[0] for line in dat[1:]] == ["200", "2000"]
    data = json.loads((out / "learning_curve.json").read_text())
    assert data["learners"] == ["spectral", "tpsr", "splearn"] and len(data["points"]) == 6
    assert (out / "learning_curve.png").read_bytes()[:4] == b"\x89PNG" and (out / "learning_curve.svg").stat().st_size > 0
