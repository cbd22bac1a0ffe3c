"""Exact discovery: hand-derived dimensions, every shared .POMDP file, ADL's early stop."""

import json
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from psrverify import cassandra
from psrverify.checks import check_adl_complete
from psrverify.errors import DiscoveryError
from psrverify.linalg import ExactMatrix
from psrverify.pipeline import verify_task
from psrverify.pomdp import from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.discovery.adl import adl, adl_float
from psrverify.psr.discovery.closure import discover, discover_float
from psrverify.strategies import pomdps

# (file, |S|, |A|, |O|, dimension) from data/pomdp-files/SOURCES.md
DIMENSIONS = [
    ("tiger.aaai.POMDP", 2, 3, 2, 2),
    ("paint.95.POMDP", 4, 4, 2, 2),
    ("floatreset.pomdp", 5, 2, 2, 5),
    ("network.POMDP", 7, 4, 2, 7),
    ("shuttle.95.POMDP", 8, 3, 5, 7),
    ("4x3.95.POMDP", 11, 4, 6, 10),
    ("cheese.95.POMDP", 11, 4, 7, 11),
    ("bridge-repair.POMDP", 5, 12, 5, 5),
    ("1d.POMDP", 4, 2, 2, 4),
    ("4x4.95.POMDP", 16, 4, 2, 16),
    ("hallway.POMDP", 60, 5, 21, 57),
]


def counter(n: int):
    """A deterministic counter: observation 1 only on reaching state n-1.

    For n >= 5 the paper's ADL sees rank 1 in its first two rounds and stops.
    """
    transition = [[[1 if j == (i + 1) % n else 0 for j in range(n)] for i in range(n)]]
    observation = [[[1, 0] if i != n - 1 else [0, 1] for i in range(n)]]
    return from_arrays(f"counter{n}", transition, observation, [1] + [0] * (n - 1))


@pytest.mark.parametrize(("name", "states", "actions", "observations", "dimension"), DIMENSIONS)
def test_dimension_of_every_shared_file(pomdp_files, name, states, actions, observations, dimension):
    model = cassandra.load(pomdp_files / name, renormalise=name in ("1d.POMDP", "4x4.95.POMDP"))
    assert (model.n_states, model.n_actions, model.n_observations) == (states, actions, observations)
    found = discover(model)
    assert found.rank == dimension
    assert found.method == "exact"
    assert len(found.core_tests) == len(found.core_histories) == dimension
    assert found.rank <= min(found.belief_dimension, found.test_dimension)


def test_floatreset_longest_core_test_has_length_4(pomdp_files):
    found = discover(cassandra.load(pomdp_files / "floatreset.pomdp"))
    assert found.longest_core_test == 4


def test_hallway_float_rank_is_wrong(pomdp_files):
    model = cassandra.load(pomdp_files / "hallway.POMDP")
    assert discover(model).rank == 57
    assert discover_float(model).rank < 57  # numpy's default tolerance loses dimensions


def test_tiger_core_tests_are_the_two_listen_outcomes(pomdp_files):
    model = cassandra.load(pomdp_files / "tiger.aaai.POMDP")
    found = discover(model)
    assert [model.describe(t) for t in found.core_tests] == ["listen:tiger-left", "listen:tiger-right"]
    assert found.core_histories[0] == ()


@pytest.mark.parametrize("n", [5, 6, 8])
def test_adl_stops_early_on_a_counter(n):
    model = counter(n)
    assert discover(model).rank == n
    result = adl(model)
    assert result.discovery.rank == 1
    assert [r.rank for r in result.rounds] == [1, 1]
    assert adl_float(model).discovery.rank == 1
    check = check_adl_complete(n, result.discovery.rank, len(result.rounds))
    assert not check.passed and f"true dimension is {n}" in check.detail


def test_check_reports_the_early_stop_and_adl_psr_is_wrong():
    model = counter(6)
    verification = verify_task(model, role=None, rng=np.random.default_rng(0))
    by_name = {c.name: c for c in verification.checks}
    assert by_name["psr_equals_pomdp"].passed  # the complete PSR is right...
    assert not by_name["adl_complete"].passed  # ...the paper's ADL is not
    wrong = build_psr(model, discovery="adl")
    test = ((0, 0),) * 4 + ((0, 1),)
    assert model.probability(test) == 1
    assert wrong.predict(test) != 1


def test_duplicate_state_does_not_change_rank():
    half = F(1, 2)
    base = from_arrays("two", [[[half, half], [0, 1]]], [[[1, 0], [0, 1]]], [1, 0])
    dup = from_arrays(
        "three",
        [[[half, F(1, 4), F(1, 4)], [0, 1, 0], [0, 1, 0]]],
        [[[1, 0], [0, 1], [0, 1]]],
        [1, 0, 0],
    )
    assert discover(base).rank == discover(dup).rank == 2


PINNED = json.loads((Path(__file__).parent / "data" / "adl_pinned.json").read_text())["models"]


def _pinned_model(pomdp_files, name):
    if name.startswith("counter"):
        return counter(int(name[len("counter"):]))
    return cassandra.load(pomdp_files / name, renormalise=name in ("1d.POMDP", "4x4.95.POMDP"))


@pytest.mark.parametrize("name", sorted(PINNED))
def test_adl_results_are_pinned(pomdp_files, name):
    """Algorithm 1 as written: rank, rounds and core tests/histories recorded before the
    rank computations became modular must not change (every shipped file, the counterexample)."""
    expected = PINNED[name]
    result = adl(_pinned_model(pomdp_files, name))
    found = result.discovery
    assert found.rank == expected["rank"]
    assert [[r.histories, r.tests, r.rank] for r in result.rounds] == expected["rounds"]
    assert [[list(pair) for pair in t] for t in found.core_tests] == expected["core_tests"]
    assert [[list(pair) for pair in h] for h in found.core_histories] == expected["core_histories"]
    assert found.rounds == len(expected["rounds"])


def _all_sequences(pairs, length):
    out = [()]
    frontier = [()]
    for _ in range(length):
        frontier = [s + (p,) for s in frontier for p in pairs]
        out.extend(frontier)
    return out


@settings(max_examples=25)
@given(pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=6))
def test_rank_oracle_explicit_system_dynamics_matrix(model):
    """Independent of the closure: the explicit D = P(t | h) over every test and every
    possible history up to length |S|, from the belief filter, in pure Fractions."""
    pairs = [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]
    sequences = _all_sequences(pairs, model.n_states)
    tests = [t for t in sequences if t]
    rows = []
    for history in sequences:
        if model.history_probability(history) == 0:
            continue
        belief = model.belief_after(history)
        rows.append([sum(model.advance(belief, t), F(0)) for t in tests])
    assert discover(model).rank == ExactMatrix.from_fractions(rows, backend="fraction").rank()


def test_adl_retries_with_another_prime(monkeypatch, pomdp_files):
    import psrverify.psr.certify.adl_rounds as adl_module

    model = cassandra.load(pomdp_files / "network.POMDP")
    expected = PINNED["network.POMDP"]
    original = adl_module.ExactADL._round
    used: list[int] = []

    def unlucky_first(self, mod, *args):
        used.append(mod.p)
        return None if mod.p == self.primes[0] else original(self, mod, *args)

    monkeypatch.setattr(adl_module.ExactADL, "_round", unlucky_first)
    result = adl(model)
    assert result.discovery.rank == expected["rank"]
    assert [[list(pair) for pair in t] for t in result.discovery.core_tests] == expected["core_tests"]
    assert len(set(used)) == 2  # the first prime failed every round, the second certified them

    monkeypatch.setattr(adl_module.ExactADL, "_round", lambda self, mod, *args: None)
    with pytest.raises(DiscoveryError, match="could not certify an ADL round"):
        adl(cassandra.load(pomdp_files / "network.POMDP"))


def test_adl_reports_no_span_dimensions():
    found = adl(counter(5)).discovery
    assert found.belief_dimension is None and found.test_dimension is None
