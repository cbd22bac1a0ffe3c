"""Validating tests chosen automatically (psrverify.transfer.choice): the greedy against a
brute force over tests and subsets in plain Fractions, SET-2, the oracle's label, the spec key."""

import itertools
import textwrap
import time
from fractions import Fraction as F
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify.errors import InvalidArgument, SpecError
from psrverify.experiments.methods import TransferMethod, method_setup
from psrverify.experiments.setup import apply_choice, choose_tests, prepare
from psrverify.params import ChoiceParams
from psrverify.pomdp import from_arrays
from psrverify.spec import load_spec
from psrverify.strategies import pomdps
from psrverify.transfer.choice import ChoiceSource, choose_validating_tests

ROOT = Path(__file__).resolve().parents[2]
SET2 = ROOT / "specs" / "set2.yaml"


# ------------------------------------------------------------ brute force
def probability(pomdp, state, test):
    """P(test | state) by the POMDP's own exact filter (independent of the chooser's integers)."""
    corner = [F(int(i == state)) for i in range(pomdp.n_states)]
    return sum(pomdp.advance(corner, test), F(0))


def all_tests(pomdp, length):
    letters = pomdp.pairs
    return [t for k in range(1, length + 1) for t in itertools.product(letters, repeat=k)]


def brute(pomdp, optimal, length, criterion="separation"):
    """Candidates (positive somewhere, candidate order) and what each gives every pair:
    ``|P(t|s) - P(t|s')|`` (separation) or, for both orders, ``P(t|s) (P(t|s) - P(t|s'))`` (margin)."""
    pairs = [
        (i, j)
        for i in range(pomdp.n_states)
        for j in range(i + 1, pomdp.n_states)
        if optimal[i] and optimal[j] and not set(optimal[i]) & set(optimal[j])
    ]
    cands = []
    for t in all_tests(pomdp, length):
        p = [probability(pomdp, s, t) for s in range(pomdp.n_states)]
        if any(p) and criterion == "separation":
            cands.append((t, [abs(p[i] - p[j]) for i, j in pairs]))
        elif any(p):
            cands.append((t, [p[i] * (p[i] - p[j]) for i, j in pairs] + [p[j] * (p[j] - p[i]) for i, j in pairs]))
    cands.sort(key=lambda c: (len(c[0]), [pomdp.pairs.index(x) for x in c[0]]))
    return cands


def key(separations):
    return sorted(separations)


def set_separation(cands, subset, n_pairs, criterion="separation"):
    combine = max if criterion == "separation" else sum
    return [combine(cands[c][1][p] for c in subset) for p in range(n_pairs)]


def coin():
    """Two states, one action that keeps the state and shows it with probability 3/4."""
    return from_arrays(
        "coin", [[[1, 0], [0, 1]]], [[[F(3, 4), F(1, 4)], [F(1, 4), F(3, 4)]]], [F(1, 2), F(1, 2)],
        actions=["a"], observations=["x", "y"],
    )


@st.composite
def sources_with_policies(draw):
    pomdp = draw(pomdps(max_states=3, max_actions=2, max_observations=2, max_denominator=6))
    subsets = [s for k in range(0, pomdp.n_actions + 1) for s in itertools.combinations(pomdp.actions, k)]
    optimal = tuple(draw(st.sampled_from(subsets)) for _ in range(pomdp.n_states))
    return pomdp, optimal


@settings(max_examples=40, deadline=None)
@given(sources_with_policies(), st.integers(1, 2), st.sampled_from(["separation", "margin"]))
def test_greedy_against_brute_force(drawn, length, criterion):
    pomdp, optimal = drawn
    cands = brute(pomdp, optimal, length, criterion)
    n_pairs = len(cands[0][1]) if cands else 0
    count = min(2, len(cands))
    if not cands:
        with pytest.raises(Exception):
            choose_validating_tests([ChoiceSource("s", pomdp, optimal)], pomdp, max_length=length, count=1)
        return
    choice = choose_validating_tests(
        [ChoiceSource("s", pomdp, optimal)], pomdp, max_length=length, count=count, target_length=0, criterion=criterion
    )
    tests = [c[0] for c in cands]
    assert choice.candidates == len(cands)
    picked = [tests.index(pomdp.encode(t)) for t in choice.tests]
    separable = [p for p in range(n_pairs) if any(c[1][p] for c in cands)]
    assert choice.pairs == len(separable) and choice.unseparable == n_pairs - len(separable)
    # each greedy step is the best extension (leximin over the separable pairs)
    for step in range(count):
        before = picked[:step]
        best = max(key([set_separation(cands, [*before, c], n_pairs, criterion)[p] for p in separable])
                   for c in range(len(cands)) if c not in before)
        got = key([set_separation(cands, picked[: step + 1], n_pairs, criterion)[p] for p in separable])
        assert got == best
    final = [set_separation(cands, picked, n_pairs, criterion)[p] for p in separable]
    assert choice.objective == (min(final) if final else None)
    # the greedy never beats the best subset, and with one test it is the best subset
    optimum = max(min([set_separation(cands, list(sub), n_pairs, criterion)[p] for p in separable], default=F(0))
                  for sub in itertools.combinations(range(len(cands)), count))
    assert (choice.objective or F(0)) <= optimum
    if count == 1:
        assert (choice.objective or F(0)) == optimum
    for c in choice.chosen:
        encoded = pomdp.encode(c.test)
        assert c.bound == max(probability(pomdp, s, encoded) for s in range(pomdp.n_states))


def test_ties_go_to_the_first_candidate():
    """A model whose states all share an optimal action: no pair, the first candidate wins."""
    pomdp = coin()
    choice = choose_validating_tests([ChoiceSource("s", pomdp, (("a",), ("a",)))], pomdp, max_length=2, count=1, target_length=0)
    assert choice.pairs == 0 and choice.objective is None and choice.candidates == 6
    assert choice.tests == ((("a", "x"),),)
    # with disjoint actions the pair must be separated: (a x) and (a y) tie at 1/2, the first wins
    choice = choose_validating_tests([ChoiceSource("s", pomdp, (("a",), ()))], pomdp, max_length=2, count=1)
    assert choice.pairs == 0  # a state without optimal actions takes no part
    two = from_arrays(
        "coin", [[[1, 0], [0, 1]], [[1, 0], [0, 1]]], [[[F(3, 4), F(1, 4)], [F(1, 4), F(3, 4)]]] * 2, [F(1, 2), F(1, 2)],
        actions=["a", "b"], observations=["x", "y"],
    )
    choice = choose_validating_tests([ChoiceSource("s", two, (("a",), ("b",)))], two, max_length=2, count=1)
    assert choice.pairs == 1 and choice.objective == F(1, 2) and choice.tests == ((("a", "x"),),)
    assert choice.chosen[0].bound == F(3, 4) and choice.chosen[0].state == f"s:{two.states[0]}"


def test_arguments_are_checked():
    pomdp = coin()
    source = ChoiceSource("s", pomdp, tuple(() for _ in range(pomdp.n_states)))
    with pytest.raises(InvalidArgument, match="count"):
        choose_validating_tests([source], pomdp, count=0)
    with pytest.raises(InvalidArgument, match="criterion"):
        choose_validating_tests([source], pomdp, criterion="spread")
    with pytest.raises(InvalidArgument, match="target_optimal"):
        choose_validating_tests([source], pomdp, criterion="oracle")
    with pytest.raises(InvalidArgument, match="entries"):
        ChoiceSource("s", pomdp, ())


# ------------------------------------------------------------ SET-2
@pytest.fixture(scope="module")
def set2():
    return prepare(load_spec(SET2))


def test_set2_choice_is_fast_exact_and_deterministic(set2):
    start = time.perf_counter()
    chosen = apply_choice(set2, ChoiceParams(max_length=3, count=4))
    assert time.perf_counter() - start < 2.0
    choice = chosen.validating_choice
    assert choice is not None and not choice.is_oracle and len(choice.tests) == 4
    assert chosen.validating_tests == choice.tests and chosen.target_validating.shape == (8, 4)
    assert chosen.hand_coded_texts == set2.validating_texts  # the spec's tests are kept
    # the objective, recomputed from the sources' models in Fractions
    states = [(s.pomdp, i, s.optimal_actions[i]) for s in set2.sources for i in range(s.pomdp.n_states)]
    seps = []
    for (m1, i, a1), (m2, j, a2) in itertools.combinations(states, 2):
        if a1 and a2 and not set(a1) & set(a2):
            seps.append(max(abs(probability(m1, i, m1.encode(t)) - probability(m2, j, m2.encode(t))) for t in choice.tests))
    assert choice.objective == min(seps) and choice.pairs == len(seps)
    # the chosen tests can tell source states apart; the hand-coded ones cannot (<= 0.00215)
    assert min(c.bound for c in choice.chosen) > F(1, 2)
    for source in set2.sources:
        for t in set2.hand_coded_tests:
            assert max(probability(source.pomdp, s, source.pomdp.encode(t)) for s in range(source.pomdp.n_states)) <= F(
                215, 100000
            )
    # determinism: from the spec read again
    again = choose_tests(prepare(load_spec(SET2)), ChoiceParams(max_length=3, count=4))
    assert again == choice


def test_oracle_is_labelled_and_reads_the_target(set2):
    oracle = choose_tests(set2, ChoiceParams(), oracle=True)
    honest = choose_tests(set2, ChoiceParams())
    assert oracle.is_oracle and "oracle" in oracle.label and "target's optimal actions" in oracle.label
    assert not honest.is_oracle and honest.label == "separation"
    target = set2.target
    pairs = [
        (i, j)
        for i, j in itertools.combinations(range(target.pomdp.n_states), 2)
        if target.optimal_actions[i] and target.optimal_actions[j]
        and not set(target.optimal_actions[i]) & set(target.optimal_actions[j])
    ]
    assert oracle.pairs + oracle.unseparable == len(pairs)


def test_method_setup_chooses(set2):
    chosen = method_setup(set2, TransferMethod("chosen tests", validating="auto"))
    assert chosen.validating_choice is not None and chosen.validating_tests == chosen.validating_choice.tests
    assert method_setup(set2, TransferMethod("paper")) is set2


# ------------------------------------------------------------ the spec key
SPEC = (SET2.read_text(encoding="utf-8"))


def with_validating(tmp_path, block):
    text = SPEC.split("validating_tests:")[0] + block + "\nprobe_state:" + SPEC.split("\nprobe_state:")[1]
    path = tmp_path / "spec.yaml"
    path.write_text(text, encoding="utf-8")
    return path, text


def line(text, fragment):
    return next(i for i, row in enumerate(text.splitlines(), 1) if fragment in row)


def test_spec_auto_forms(tmp_path):
    path, _ = with_validating(tmp_path, "validating_tests: auto")
    spec = load_spec(path)
    assert spec.validating_auto == ChoiceParams() and spec.validating_tests == ()
    setup = prepare(spec)
    assert setup.validating_choice is not None and len(setup.validating_tests) == 4 and setup.hand_coded_tests == ()
    block = textwrap.dedent("""\
        validating_tests:
          auto: {max_length: 2, count: 3}
          tests:
            - (E1-1)^2
        """)
    path, _ = with_validating(tmp_path, block)
    spec = load_spec(path)
    assert spec.validating_auto == ChoiceParams(max_length=2, count=3)
    assert spec.validating_test_texts == ("(E1-1)^2",)


@pytest.mark.parametrize(
    ("block", "fragment", "key", "message"),
    [
        ("validating_tests: automatic", "automatic", "validating_tests", "did you mean 'auto'"),
        ("validating_tests:\n  auto: {max_length: 0}", "max_length", "validating_tests.auto.max_length", "max_length=0"),
        ("validating_tests:\n  auto: {criterion: oracle}", "criterion", "validating_tests.auto.criterion", "separation"),
        ("validating_tests:\n  auto: {count: many}", "count", "validating_tests.auto.count", "integer"),
        ("validating_tests:\n  auto: {lenght: 2}", "lenght", "validating_tests.auto.lenght", "unknown key"),
        ("validating_tests:\n  tests: [(E1-1)]", "tests: [(E1-1)]", "validating_tests", "missing key 'auto'"),
        ("validating_tests:\n  auto: {}\n  tests: [(Q1-1)]", "Q1-1", "validating_tests.tests[0]", "unknown action"),
    ],
)
def test_spec_auto_errors(tmp_path, block, fragment, key, message):
    path, text = with_validating(tmp_path, block)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert message in info.value.what
    assert info.value.where == f"{path}:{line(text, fragment)}: {key}"


# ------------------------------------------------------------ designs
def _small_set2_facts():
    """SET-2's facts with a 5-cell target (as tests/unit/test_designs.py), for a 3x2 box."""
    import yaml

    from psrverify.facts import parse_fact

    raw = yaml.safe_load((ROOT / "tests" / "data" / "set2-facts.yaml").read_text())
    facts = [parse_fact(f, f"facts[{i}]") for i, f in enumerate(raw["facts"])]
    replace = {"free_cells": 5, "psr_dimension": 5}
    for t in raw["tasks"]:
        for i, f in enumerate(t.get("facts", [])):
            if isinstance(f, dict) and t["name"] == "target" and next(iter(f)) in replace:
                f = {next(iter(f)): replace[next(iter(f))]}
            facts.append(parse_fact(f, f"{t['name']}.facts[{i}]", t["name"]))
    return facts


def test_designs_screen_with_the_tests_chosen_on_the_spec_design():
    import dataclasses

    from psrverify.experiments.designs import enumerate_designs
    from psrverify.experiments.setup import spec_with_chosen_tests
    from psrverify.report.json import designs_json

    spec = load_spec(SET2)
    auto = dataclasses.replace(spec, validating_auto=ChoiceParams())
    chosen = spec_with_chosen_tests(auto)
    assert chosen.validating_tests == choose_tests(prepare(spec), ChoiceParams()).tests
    facts = _small_set2_facts()
    one = designs_json(enumerate_designs(auto, box=(3, 2), facts=facts, workers=1))
    two = designs_json(enumerate_designs(auto, box=(3, 2), facts=facts, workers=2))
    explicit = designs_json(enumerate_designs(chosen, box=(3, 2), facts=facts, workers=1))
    hand = designs_json(enumerate_designs(spec, box=(3, 2), facts=facts, workers=1))
    for data in (one, two, explicit, hand):
        data.pop("seconds")
    assert one == two == explicit  # the same chosen tests whatever the worker count
    assert one["designs"] != hand["designs"]  # and they are not the hand-coded ones


def test_check_comparison_and_its_json(set2):
    from psrverify.experiments.chosen_tests import compare_choice
    from psrverify.report.json import validating_choice_json
    from psrverify.report.text import choice_rows

    comparison = compare_choice(set2)
    assert comparison is not None and comparison.in_use == "spec"  # the spec lists its tests
    assert [b.test for b in comparison.hand_coded] == list(set2.validating_texts)
    for b, test in zip(comparison.hand_coded, set2.validating_tests):
        models = [s.pomdp for s in set2.sources]
        assert b.bound == max(probability(m, i, m.encode(test)) for m in models for i in range(m.n_states))
    assert comparison.hand_coded_separation < F(1, 100000) < F(1, 2) < comparison.chosen_separation
    assert comparison.chosen_separation == comparison.chosen.objective  # no unseparable pair on SET-2
    data = validating_choice_json(comparison)
    assert data["in_use"] == "spec" and data["oracle"]["oracle"] is True and data["chosen"]["oracle"] is False
    assert [t["test"] for t in data["chosen"]["tests"]] == list(comparison.chosen.texts)
    rows = choice_rows(comparison)
    assert [r[0] for r in rows].count("oracle (yardstick)") == len(comparison.oracle.tests)
    assert compare_choice(apply_choice(set2)).in_use == "auto"


def test_tests_are_chosen_on_the_mapped_sources():
    """After a mapping the source's letters are the target's: its optimal actions are renamed by
    index, and the chosen tests are possible in the mapped source."""
    from psrverify.experiments.mapping import map_sources

    setup = prepare(load_spec(ROOT / "specs" / "rotated.yaml"))
    mapped = map_sources(setup, "auto")
    before, after = setup.sources[0], mapped.sources[0]
    assert after.pomdp.actions != before.pomdp.actions  # rotate 270: N E S W named W N E S
    for old, new in zip(before.optimal_actions, after.optimal_actions):
        assert [after.pomdp.actions[before.pomdp.actions.index(a)] for a in old] == list(new)
    method = TransferMethod("both", validating="auto", mapping="auto")
    chosen = method_setup(setup, method)
    assert chosen.validating_choice is not None and chosen.mappings and chosen.mappings[0] is not None
    expected = choose_tests(mapped)
    assert chosen.validating_tests == expected.tests
    bounds = [max(probability(after.pomdp, s, after.pomdp.encode(t)) for s in range(after.pomdp.n_states))
              for t in chosen.validating_tests]
    assert all(b > 0 for b in bounds) and bounds == [c.bound for c in chosen.validating_choice.chosen]


def test_a_spec_choice_is_made_again_after_the_mapping():
    import dataclasses

    from psrverify.experiments.mapping import map_sources

    spec = load_spec(ROOT / "specs" / "rotated.yaml")
    auto = prepare(dataclasses.replace(spec, validating_auto=ChoiceParams()))
    mapped = map_sources(auto, "spec")  # the spec says mapping: auto for its source
    assert mapped.mappings[0] is not None and mapped.validating_choice is not None
    assert mapped.validating_choice == choose_tests(map_sources(prepare(spec), "spec"))
    assert mapped.validating_tests == mapped.validating_choice.tests
