"""ADL's incremental machinery: every shortcut gives what the plain computation gives,
and every certificate rejects what is false (the Chinese-remainder bound, spans)."""

import json
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import psrverify.psr.discovery.adl as adl_module
from psrverify.psr.certify import adl_rounds, adl_vectors
from psrverify.psr.certify import spans as span_module
from psrverify import cassandra
from psrverify.linalg import (
    PRIME,
    SMALL_PRIMES,
    BlockEchelonMod,
    EchelonMod,
    ExactMatrix,
    matmul_mod_p,
    primes_below,
)
from psrverify.pomdp import from_arrays
from psrverify.psr.discovery.adl import adl
from psrverify.strategies import pomdps

P = SMALL_PRIMES[0]
PINNED = json.loads((Path(__file__).parent / "data" / "adl_pinned.json").read_text())["models"]


def _low_rank(rng, rows, cols, rank_, *, zeros=0.0):
    """Residues of a rows x cols matrix of rank <= rank_ with small combinations (repeats, zero rows)."""
    if rank_ == 0 or rows == 0:
        return np.zeros((rows, cols), dtype=np.int64)
    base = rng.integers(0, P, (rank_, cols))
    coefficients = rng.integers(0, 3, (rows, rank_)) * (rng.random((rows, rank_)) < 0.5)
    block = matmul_mod_p(coefficients, base, P)
    block[rng.random(rows) < zeros] = 0
    return block


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(0, 90), st.integers(1, 4))
def test_block_echelon_chooses_the_rows_echelon_chooses(seed, cols, rows, blocks):
    rng = np.random.default_rng(seed)
    block = _low_rank(rng, rows, cols, int(rng.integers(0, cols + 1)), zeros=0.2)
    plain, fast = EchelonMod(cols, P), BlockEchelonMod(cols, P)
    for part in np.array_split(block, blocks):
        assert fast.absorb(part) == plain.absorb(part)
    if fast.pivots:  # reduced echelon form of the same span
        assert (fast.rows[:, fast.pivots] == np.eye(fast.size, dtype=np.int64)).all()
        both = np.vstack([fast.rows, plain.rows])
        assert len(EchelonMod(cols, P).absorb(both)) == fast.size


def test_block_echelon_on_a_nearly_full_basis_by_hand():
    echelon = BlockEchelonMod(3, P)
    assert echelon.absorb(np.array([[0, 1, 0], [0, 2, 0], [1, 0, 0]])) == [0, 2]
    assert echelon.absorb(np.array([[5, 7, 0], [1, 1, 1], [0, 0, 1]])) == [1]  # the first is in the span
    assert echelon.absorb(np.array([[1, 2, 3]])) == []  # full


def test_primitive_kernel_spans_the_kernel_with_primitive_columns():
    rng = np.random.default_rng(3)
    matrix = ExactMatrix.from_rows(rng.integers(-50, 50, (4, 9)).tolist()).rep
    kernel, nullity = ExactMatrix(matrix).kernel(primitive=True)
    assert nullity == ExactMatrix(matrix).kernel().nullity == 5
    assert ExactMatrix(matrix * kernel).is_zero() and ExactMatrix(kernel).rank(modulo=PRIME) == nullity
    for column in kernel.transpose().tolist():
        g = 0
        for x in column:
            g = np.gcd(g, int(x))
        assert g == 1


def test_primes_below_are_distinct_primes_largest_first():
    primes = primes_below(1 << 20, 30)
    assert primes == sorted(set(primes), reverse=True) and primes[0] < 1 << 20
    assert all(all(p % d for d in range(2, int(p**0.5) + 1)) for p in primes)


@given(st.integers(-4095, 4095), st.integers(1, 4095), st.integers(0, P - 1))
def test_rational_reconstruction(a, b, v):
    """Small fractions come back in lowest terms (they are unique); any answer is congruent."""
    g = int(np.gcd(a, b))
    assert span_module._rational(a * pow(b, -1, P) % P, P) == (a // g, b // g)
    found = span_module._rational(v, P)
    if found is not None:
        x, y = found
        assert (x - v * y) % P == 0 and abs(x) < 4096 and 0 < y < 4096


def _rows(exact, side, n):
    return span_module._Rows(exact, side, n)


def _tiger_like():
    # 3 states, 1 action, 2 observations: small exact numbers
    half, third = F(1, 2), F(1, 3)
    return from_arrays(
        "three",
        [[[half, half, 0], [0, third, 2 * third], [1, 0, 0]]],
        [[[1, 0], [third, 2 * third], [0, 1]]],
        [1, 0, 0],
    )


def test_vanishes_needs_enough_primes_for_its_bound():
    """A nonzero product divisible by the first primes is not zero: the count of primes
    comes from the bound on the entries, so a later prime sees it."""
    model = _tiger_like()
    exact = adl_vectors.ExactSteps(model, {pair: model.step_entries(*pair) for pair in model.pairs})
    rows = _rows(exact, "b", 3)
    q1, q2 = primes_below(1 << 26, 2)
    planted, zero = ((9, 9),), ((9, 8),)  # labels of no real history
    exact._beliefs[planted] = ExactMatrix.from_rows([[q1 * q2, 0, 0]]).rep  # v N = q1 q2 != 0, 0 modulo q1 and q2
    exact._beliefs[zero] = ExactMatrix.from_rows([[0, 5, 0]]).rep
    unit = span_module._Kernel(np.array([0]), np.array([0]), np.array([1], dtype=object), 3, 1)  # N = e_0
    assert not span_module._vanishes(unit, [], [planted], rows, exact.forward)
    assert span_module._vanishes(unit, [], [zero], rows, exact.forward)
    monkey = span_module._MAX_CRT_PRIMES
    try:  # the exact fallback agrees
        span_module._MAX_CRT_PRIMES = 0
        assert not span_module._vanishes(unit, [], [planted], rows, exact.forward)
        assert span_module._vanishes(unit, [], [zero], rows, exact.forward)
    finally:
        span_module._MAX_CRT_PRIMES = monkey


def test_vanishes_checks_every_step_of_a_generator():
    model = _tiger_like()
    exact = adl_vectors.ExactSteps(model, {pair: model.step_entries(*pair) for pair in model.pairs})
    rows = _rows(exact, "b", 3)
    # b0 = e_0: b0 M_(0,0) = (1/2, 1/6, 0) and b0 M_(0,1) = (0, 1/3, 0)
    kills = span_module._Kernel(np.array([2]), np.array([0]), np.array([1], dtype=object), 3, 1)  # e_2
    first_only = span_module._Kernel(np.array([0, 1]), np.array([0, 0]), np.array([1, -3], dtype=object), 3, 1)
    assert span_module._vanishes(kills, [()], [], rows, exact.forward)
    assert not span_module._vanishes(first_only, [()], [], rows, exact.forward)  # (1, -3, 0) misses the second


@pytest.mark.parametrize("name", ["hallway.POMDP", "4x4.95.POMDP", "shuttle.95.POMDP"])
def test_carried_choice_equals_a_fresh_elimination(monkeypatch, pomdp_files, name):
    """_Choice reuses the previous round's echelon form: on ADL's own rounds and on
    reordered or shortened lists it must choose what a fresh elimination chooses."""
    model = cassandra.load(pomdp_files / name, renormalise=name == "4x4.95.POMDP")
    run = adl_rounds.ExactADL(model)
    mod = adl_rounds._ModularRound(model, run.exact, P)
    lists = []
    original = adl_rounds.ExactADL._round

    def record(self, m, histories, tests, core_h, core_t):
        lists.append(histories)
        return original(self, m, histories, tests, core_h, core_t)

    monkeypatch.setattr(adl_rounds.ExactADL, "_round", record)
    adl_module._run_adl(model, run.rank_round, run.possible)
    assert len(lists) >= 2
    rng = np.random.default_rng(0)
    variants = []
    for labels in lists:
        variants.append(labels)
        shuffled = list(labels)
        rng.shuffle(shuffled)
        variants += [shuffled, labels[: len(labels) // 2], labels[::-1], labels]
    choice = adl_rounds._Choice(mod.beliefs, model.n_states, P)
    for labels in variants:
        chosen, residues = choice.basis(labels)
        expected = EchelonMod(model.n_states, P).absorb(mod.beliefs.rows(labels))
        assert chosen == expected
        assert (residues == mod.beliefs.rows([labels[i] for i in expected])).all()


@pytest.mark.parametrize("name", ["network.POMDP", "4x4.95.POMDP"])  # 4x4: a small basis, proven by coefficients
@pytest.mark.parametrize("lift", [True, False], ids=["lifted-kernel", "coefficients-or-flint-kernel"])
def test_span_certificate_rejects_a_basis_that_misses_a_row(monkeypatch, pomdp_files, lift, name):
    """Drop one basis row (and its echelon row): some row of the round is then outside the
    span, and the exact certificate must say so, fresh and with a proven earlier round,
    by every route of proof."""
    if not lift:
        monkeypatch.setattr(span_module, "_lifted_kernel", lambda echelon: None)
    model = cassandra.load(pomdp_files / name, renormalise=name == "4x4.95.POMDP")
    run = adl_rounds.ExactADL(model)
    mod = adl_rounds._ModularRound(model, run.exact, P)
    pairs = model.pairs
    first = run.possible([(), *((pr,) for pr in pairs)])
    rank1, core1, _ = run.rank_round(first, [(pr,) for pr in pairs], None, None)
    second = run.possible(adl_module._extend(core1, [], pairs)[0])
    for labels, generators in ((first, [()]), (second, core1)):
        chosen, _ = mod.histories.basis(labels)
        basis = [labels[i] for i in chosen]
        spans = span_module.Spans(run.exact, "b", model.n_states)
        if labels is second:  # prove round 1 first: round 2 is then proven incrementally
            round1 = [first[i] for i in EchelonMod(model.n_states, P).absorb(mod.beliefs.rows(first))]
            echelon1 = BlockEchelonMod(model.n_states, P)
            echelon1.absorb(mod.beliefs.rows(round1))
            assert spans.certify(first, round1, [()], echelon1)
        short = BlockEchelonMod(model.n_states, P)
        short.absorb(mod.beliefs.rows(basis[:-1]))
        fresh = span_module.Spans(run.exact, "b", model.n_states)
        assert not fresh.certify(labels, basis[:-1], generators, short)
        if labels is second:
            assert not spans.certify(labels, basis[:-1], generators, short)
        full = BlockEchelonMod(model.n_states, P)
        full.absorb(mod.beliefs.rows(basis))
        assert span_module.Spans(run.exact, "b", model.n_states).certify(labels, basis, generators, full)


@pytest.mark.parametrize("lift", [True, False], ids=["lifted-kernel", "coefficients"])
def test_test_span_certificate_rejects_a_small_basis_that_misses_a_row(monkeypatch, pomdp_files, lift):
    """The same for the one-step tests of 4x4.95 (3 of 16 dimensions: without a lifted
    kernel, a basis this small is proven by exact coefficients)."""
    if not lift:
        monkeypatch.setattr(span_module, "_lifted_kernel", lambda echelon: None)
    model = cassandra.load(pomdp_files / "4x4.95.POMDP", renormalise=True)
    run = adl_rounds.ExactADL(model)
    mod = adl_rounds._ModularRound(model, run.exact, P)
    tests = [(pr,) for pr in model.pairs]
    chosen, _ = mod.tests.basis(tests)
    basis = [tests[i] for i in chosen]
    assert 4 * len(basis) <= model.n_states - len(basis)
    for kept, expected in ((basis[:-1], False), (basis, True)):
        echelon = BlockEchelonMod(model.n_states, P)
        echelon.absorb(mod.outcomes.rows(kept))
        assert span_module.Spans(run.exact, "u", model.n_states).certify(tests, kept, [()], echelon) is expected


@pytest.mark.parametrize("name", ["network.POMDP", "shuttle.95.POMDP", "hallway.POMDP"])
def test_adl_is_the_same_through_every_fallback(monkeypatch, pomdp_files, name):
    """Exact products instead of Chinese remainders, flint kernels instead of lifted
    ones, fresh eliminations instead of carried ones: the same pinned results."""
    expected = PINNED[name]
    monkeypatch.setattr(span_module, "_MAX_CRT_PRIMES", 0)
    monkeypatch.setattr(span_module, "_lifted_kernel", lambda echelon: None)
    monkeypatch.setattr(adl_rounds._Choice, "_known", lambda self, labels, where: (set(), False))
    result = adl(cassandra.load(pomdp_files / name))
    assert [[r.histories, r.tests, r.rank] for r in result.rounds] == expected["rounds"]
    assert [[list(pair) for pair in t] for t in result.discovery.core_tests] == expected["core_tests"]
    assert [[list(pair) for pair in h] for h in result.discovery.core_histories] == expected["core_histories"]


def _algorithm_1_in_fractions(model):
    """The paper's Algorithm 1 with D = P(t | h) in Fractions and ranks by exact
    elimination: (rounds, rank, core histories, core tests) as :func:`adl` reports them."""
    pairs = model.pairs

    def greedy(rows):
        chosen = []
        for i in range(len(rows)):
            if ExactMatrix.from_fractions([rows[j] for j in chosen + [i]]).rank() > len(chosen):
                chosen.append(i)
        return chosen

    def possible(histories):
        return [h for h in histories if model.history_probability(h) > 0]

    def one_round(histories, tests):
        d = [[model.probability(t, h) for t in tests] for h in histories]
        rows, cols = greedy(d), greedy([list(c) for c in zip(*d)])
        return len(rows), [histories[i] for i in rows], [tests[j] for j in cols]

    histories, tests = possible([(), *((pr,) for pr in pairs)]), [(pr,) for pr in pairs]
    r, core_h, core_t = one_round(histories, tests)
    rounds = [(len(histories), len(tests), r)]
    while len(rounds) < model.n_states + 1:
        histories = possible(list(dict.fromkeys([*core_h, *(h + (pr,) for h in core_h for pr in pairs)])))
        tests = list(dict.fromkeys([*core_t, *((pr,) + t for t in core_t for pr in pairs)]))
        new_r, new_h, new_t = one_round(histories, tests)
        rounds.append((len(histories), len(tests), new_r))
        if new_r <= r:
            break
        r, core_h, core_t = new_r, new_h, new_t
    return rounds, r, core_h, core_t


@settings(max_examples=20, deadline=None)
@given(pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=6))
def test_adl_is_algorithm_1_computed_in_fractions(model):
    """An independent oracle: no residue, no certificate, no carried state."""
    result = adl(model)
    rounds, r, core_h, core_t = _algorithm_1_in_fractions(model)
    assert [(x.histories, x.tests, x.rank) for x in result.rounds] == rounds
    assert result.discovery.rank == r
    assert list(result.discovery.core_histories) == core_h
    assert list(result.discovery.core_tests) == core_t


def test_adl_is_the_same_with_generator_images_formed_one_at_a_time(monkeypatch, pomdp_files):
    expected = PINNED["hallway.POMDP"]
    monkeypatch.setattr(span_module, "_IMAGES", 1)
    result = adl(cassandra.load(pomdp_files / "hallway.POMDP"))
    assert [[r.histories, r.tests, r.rank] for r in result.rounds] == expected["rounds"]
    assert [[list(pair) for pair in t] for t in result.discovery.core_tests] == expected["core_tests"]
