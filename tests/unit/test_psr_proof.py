"""The fast exact paths give what the old ones gave, and stay proofs.

- ``build_psr`` (shared basis images, one reduced integer form) returns the PSR the
  old per-letter rational solve returned: equal M_ao, m_ao and P(Q|ε), on every shipped file;
- the belief-basis proof (:func:`psr_matches_pomdp`) proves every shipped file's PSR,
  agrees with the forward-space search, and never proves a planted difference: the
  check then falls back to the search and reports a shortest pair whose exact
  probabilities really differ;
- the float PSR from the integer form is the Fraction one, value for value;
- every phase's bar reports its own progress, the proof's letters included.
"""

from __future__ import annotations

import dataclasses
import itertools
from fractions import Fraction
from math import lcm

import numpy as np
import pytest

from psrverify import cassandra, linalg
from psrverify.checks import check_psr_equals_pomdp
from psrverify.pipeline import verify_task
from psrverify.pomdp import POMDP, from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.discovery.closure import exact_basis
from psrverify.psr.equivalence import equivalent, psr_matches_pomdp
from psrverify.psr.io import psr_from_json, psr_to_json
from psrverify.psr.model import LinearPSR

F = Fraction
SHIPPED = [
    "1d.POMDP", "4x3.95.POMDP", "4x4.95.POMDP", "bridge-repair.POMDP", "cheese.95.POMDP", "floatreset.pomdp",
    "hallway.POMDP", "network.POMDP", "paint.95.POMDP", "shuttle.95.POMDP", "tiger.aaai.POMDP",
]


def _old_build(model: POMDP) -> tuple:
    """The release's build_psr: per letter, the core histories' adjugate times B_H S_ao [U' | L 1]."""
    basis = exact_basis(model)
    r, n = basis.discovery.rank, model.n_states
    common = lcm(*basis.outcome_denominators)
    scaled = linalg.ExactMatrix(basis.outcome_rows).scaled_rows([common // d for d in basis.outcome_denominators])
    outcomes = scaled.transpose()
    extended = linalg.ExactMatrix.hstack([outcomes, linalg.ExactMatrix.from_rows([[common]] * n).rep]).rep
    adjugate, determinant = linalg.ExactMatrix(basis.belief_rows * outcomes).inv_den()
    M, m = {}, {}
    for a, o in model.pairs:
        sparse_step, step_den = linalg.SparseInteger.from_fractions(n, n, model.step_entries(a, o))
        step = sparse_step.dense()
        solved = linalg.ExactMatrix(adjugate * (basis.belief_rows * (step * extended))).to_fractions(determinant * step_den)
        M[a, o] = tuple(row[:r] for row in solved)
        m[a, o] = tuple(row[r] for row in solved)
    start = linalg.ExactMatrix.from_fractions([model.start]).rep
    initial = linalg.ExactMatrix(start * linalg.ExactMatrix(outcomes).divided_columns([common] * r)).to_fractions()[0]
    return M, m, initial


def _perturbed(psr: LinearPSR, a: int, o: int, i: int, j: int, epsilon: Fraction) -> LinearPSR:
    M = [[list(map(list, mat)) for mat in per_o] for per_o in psr.M]
    M[a][o][i][j] += epsilon
    return dataclasses.replace(psr, M=tuple(tuple(tuple(map(tuple, mat)) for mat in per_o) for per_o in M))


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request, pomdp_files) -> tuple[POMDP, LinearPSR]:
    model = cassandra.load(pomdp_files / request.param, renormalise=request.param in ("1d.POMDP", "4x4.95.POMDP"))
    return model, build_psr(model)


def test_build_psr_gives_the_old_paths_psr_exactly(shipped):
    model, psr = shipped
    M, m, initial = _old_build(model)
    assert psr.initial == initial
    for a, o in model.pairs:
        assert psr.M[a][o] == M[a, o] and psr.m[a][o] == m[a, o]
    # The kept integer form is the automaton's step [[M, m], [0, 0]] exactly (numerators
    # over one denominator), as a PSR that is not built here derives it.
    derived = dataclasses.replace(psr).integer_letters
    for (a, o), (numerators, den), again in zip(model.pairs, psr.integer_letters, derived):
        rows = linalg.ExactMatrix(numerators).to_list()
        assert den > 0 and len(rows) == psr.rank + 1 and not any(rows[-1])
        assert all(F(int(x), den) == y for row, mrow, mv in zip(rows, psr.M[a][o], psr.m[a][o]) for x, y in zip(row, mrow + (mv,)))
        assert linalg.ExactMatrix(numerators).divided(den) == linalg.ExactMatrix(again[0]).divided(again[1])


def test_the_float_psr_rounds_each_fraction_once(shipped):
    _, psr = shipped
    fpsr = psr.to_float()
    # A loaded PSR derives its float form from its Fractions, not from build_psr's integer form.
    again = psr_from_json(psr_to_json(psr)).to_float() if psr.rank <= 20 else fpsr
    expected_M = np.array([[[[float(x) for x in row] for row in mat] for mat in per_o] for per_o in psr.M])
    expected_m = np.array([[[float(x) for x in vec] for vec in per_o] for per_o in psr.m])
    for candidate in (fpsr, again):
        assert np.array_equal(candidate.M, expected_M) and np.array_equal(candidate.m, expected_m)
        assert candidate.initial.tolist() == [float(x) for x in psr.initial]


def test_the_belief_basis_proof_proves_every_shipped_psr_and_agrees_with_the_search(shipped):
    model, psr = shipped
    fast = psr_matches_pomdp(model, psr)
    assert fast is not None and fast.equivalent and fast.proof and fast.method == "belief_basis"
    assert fast.dimension == exact_basis(model).discovery.belief_dimension
    assert fast.letters == len(model.pairs)
    if model.n_states <= 20:  # the search is the slow, independent way
        search = equivalent(model, psr)
        assert search.equivalent and search.method == "forward_space"
        assert search.dimension == fast.dimension  # the PSR's side is a function of the POMDP's
    check = check_psr_equals_pomdp(model, psr)
    assert check.passed and check.figures["method"] == "belief_basis" and "certified closed" in check.detail


@pytest.fixture(scope="module")
def tiger(pomdp_files) -> POMDP:
    return cassandra.load(pomdp_files / "tiger.aaai.POMDP")


def _parse(model: POMDP, text: str):
    return () if text == "ε" else model.encode([tuple(s.split(":")) for s in text.split()])


def _words(model: POMDP, length: int):
    for k in range(length + 1):
        yield from itertools.product(model.pairs, repeat=k)


@pytest.mark.parametrize("where", ["M", "m", "initial"])
@pytest.mark.parametrize("epsilon", [F(1, 10**12), F(-3, 7)])
def test_a_planted_difference_is_never_proven_and_the_check_gives_a_shortest_pair(tiger, where, epsilon):
    psr = build_psr(tiger)
    if where == "M":
        wrong = _perturbed(psr, 0, 1, 1, 0, epsilon)
    elif where == "m":
        m = [list(per_o) for per_o in psr.m]
        m[1][0] = (m[1][0][0] + epsilon,) + m[1][0][1:]
        wrong = dataclasses.replace(psr, m=tuple(tuple(per_o) for per_o in m))
    else:
        wrong = dataclasses.replace(psr, initial=(psr.initial[0] + epsilon,) + psr.initial[1:])
    assert psr_matches_pomdp(tiger, wrong) is None
    check = check_psr_equals_pomdp(tiger, wrong)
    assert not check.passed and check.figures["proof"] is True
    history, test = (_parse(tiger, check.figures[key]) for key in ("history", "test"))
    assert F(check.figures["p_pomdp"]) == tiger.probability(test, history)
    assert F(check.figures["p_psr"]) == wrong.predict(test, history)
    assert F(check.figures["p_pomdp"]) != F(check.figures["p_psr"])
    for word in _words(tiger, len(history) + len(test) - 1):  # every shorter word agrees
        assert tiger.history_probability(word) == wrong.predict(word)


def test_a_planted_difference_in_a_large_psr_is_caught(pomdp_files):
    hallway = cassandra.load(pomdp_files / "hallway.POMDP")
    assert psr_matches_pomdp(hallway, _perturbed(build_psr(hallway), 2, 3, 5, 7, F(1, 10**30))) is None
    model = cassandra.load(pomdp_files / "cheese.95.POMDP")
    wrong = _perturbed(build_psr(model), 2, 3, 5, 7, F(1, 10**30))
    assert psr_matches_pomdp(model, wrong) is None
    found = equivalent(model, wrong).counterexample
    assert found is not None and found.p_a == model.probability(found.test, found.history) != found.p_b
    assert found.p_b == wrong.predict(found.test, found.history)


def test_an_equivalent_psr_in_other_coordinates_is_proven_by_the_search():
    # A coin as a 2-dimensional PSR whose state is not P(Q|h): the identities fail, the
    # search proves it.  Core test (0,0) predicts 1/2; the second coordinate is idle.
    coin = from_arrays("coin", [[[1]]], [[[F(1, 2), F(1, 2)]]], [1])
    psr = build_psr(coin)
    assert psr.rank == 1
    odd = dataclasses.replace(
        psr,
        core_tests=psr.core_tests + (((0, 0), (0, 0)),),
        core_histories=psr.core_histories + (((0, 0),),),
        M=((((F(1, 2), F(0)), (F(0), F(0))), ((F(1, 2), F(0)), (F(0), F(0)))),),
        m=(((F(1, 2), F(5)), (F(1, 2), F(-5))),),
        initial=(F(1), F(0)),
    )
    assert psr_matches_pomdp(coin, odd) is None
    check = check_psr_equals_pomdp(coin, odd)
    assert check.passed and check.figures["method"] == "forward_space"


def test_every_phase_reports_its_own_progress_the_proofs_letters_included(tiger):
    calls: list[tuple[str, int, int]] = []
    verify_task(tiger, role=None, rng=np.random.default_rng(0), progress=lambda *c: calls.append(c))
    letters = len(tiger.pairs)
    proof = [c for c in calls if c[0] == f"{tiger.name}: proof"]
    assert proof[0] == (proof[0][0], 0, 1) and proof[-1] == (proof[0][0], 1, 1)
    assert [c[1:] for c in proof[1:-1]] == [(k, letters) for k in range(1, letters + 1)]
    build = [c[1:] for c in calls if c[0] == f"{tiger.name}: build psr"]
    assert (letters, letters) in build
    assert any(total == tiger.n_states for _, _, total in (c for c in calls if c[0] == f"{tiger.name}: adl"))


@pytest.mark.parametrize("name", ["4x3.95.POMDP", "4x4.95.POMDP", "cheese.95.POMDP", "floatreset.pomdp", "network.POMDP"])
def test_adl_rounds_are_the_same_whether_complete_discovery_ran_first(pomdp_files, name):
    # With complete discovery cached, a round whose modular rank reaches the certified
    # true rank needs no span certificate; the rounds and cores must not change.
    from psrverify.psr.discovery.adl import adl

    load = lambda: cassandra.load(pomdp_files / name, renormalise=name in ("1d.POMDP", "4x4.95.POMDP"))  # noqa: E731
    alone = adl(load())
    model = load()
    exact_basis(model)
    after = adl(model)
    assert after.rounds == alone.rounds and after.discovery == alone.discovery


def test_impossible_letters_are_proven_and_a_possible_letter_zeroed_is_not(pomdp_files):
    """network.POMDP has one letter of probability 0 after every history: its [M | m] is zero
    and the proof skips its products.  A nonzero entry planted there fails the proof, and so
    does a PSR that zeroes a letter the POMDP can emit."""
    model = cassandra.load(pomdp_files / "network.POMDP")
    psr = build_psr(model)
    zero = [i for i, (numerators, _) in enumerate(psr.integer_letters) if numerators.is_zero()]
    assert zero, "the file has an impossible letter"
    assert psr_matches_pomdp(model, psr) is not None
    a, o = model.pairs[zero[0]]
    assert psr_matches_pomdp(model, _perturbed(psr, a, o, 0, 0, F(1, 10**9))) is None
    # (not of action 0: its m_ao sum to m_ε, which the proof checks on its own)
    b, q = next(pair for i, pair in enumerate(model.pairs) if i not in zero and pair[0] != 0)
    M = [list(per_o) for per_o in psr.M]
    m = [list(per_o) for per_o in psr.m]
    M[b][q] = tuple((F(0),) * psr.rank for _ in range(psr.rank))
    m[b][q] = (F(0),) * psr.rank
    silenced = dataclasses.replace(psr, M=tuple(map(tuple, M)), m=tuple(map(tuple, m)))
    assert psr_matches_pomdp(model, silenced) is None
