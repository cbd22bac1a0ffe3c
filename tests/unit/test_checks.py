"""The checks of ``check``: the proof verdict, the bounded table's exact-work budget, the
separate random streams and the per-phase progress of the pipeline."""

from __future__ import annotations

import dataclasses
import time
from fractions import Fraction

import numpy as np
import pytest

from psrverify import cassandra, limits
from psrverify.checks import (
    check_float_matches_exact,
    check_psr_equals_pomdp,
    check_psr_equals_pomdp_table,
    choose_lengths,
    fit_samples,
    prediction_table,
    sample_cost,
    table_cost,
)
from psrverify.errors import LimitExceeded
from psrverify.pipeline import PHASES, load_equivalence_side, run_check, run_equivalent, split_model_argument, verify_task
from psrverify.report.json import check_result_json
from psrverify.pomdp import from_arrays
from psrverify.psr.build import build_psr
from psrverify.spec import load_spec

F = Fraction
ROOT_SPECS = __import__("pathlib").Path(__file__).resolve().parents[2] / "specs"


def _counter(n: int):
    """A deterministic counter that reports 1 only every n steps (ADL stops early for n >= 5)."""
    transition = [[[1 if j == (i + 1) % n else 0 for j in range(n)] for i in range(n)]]
    observation = [[[1, 0] if i != n - 1 else [0, 1] for i in range(n)]]
    return from_arrays("counter", transition, observation, [1] + [0] * (n - 1))


def _extreme(digits: int = 999):
    """A valid 2-state model whose probabilities are within 10^-digits of 0 and 1."""
    eps = F(1, 10**digits)
    return from_arrays(
        "extreme",
        [[[1 - eps, eps], [eps, 1 - eps]], [[F(1, 2), F(1, 2)], [F(1, 3), F(2, 3)]]],
        [[[eps, 1 - eps], [1 - eps, eps]], [[F(1, 2), F(1, 2)], [1 - eps, eps]]],
        [F(1, 2), F(1, 2)],
    )


@pytest.fixture(scope="module")
def tiger(pomdp_files):
    return cassandra.load(pomdp_files / "tiger.aaai.POMDP")


def test_the_proof_check_passes_with_its_figures(tiger):
    check = check_psr_equals_pomdp(tiger, build_psr(tiger))
    assert check.passed and check.name == "psr_equals_pomdp"
    assert check.figures["proof"] is True
    assert check.figures["letters"] == tiger.n_actions * tiger.n_observations
    assert check.figures["dimension"] >= 1
    assert "proven" in check.detail


def test_the_proof_check_fails_on_the_paper_adl_psr_of_a_counter_with_the_pair():
    model = _counter(6)
    wrong = build_psr(model, discovery="adl")
    check = check_psr_equals_pomdp(model, wrong)
    assert not check.passed
    figures = check.figures
    history = model.encode([tuple(s.split(":")) for s in figures["history"].split()]) if figures["history"] != "ε" else ()
    test = model.encode([tuple(s.split(":")) for s in figures["test"].split()])
    assert F(figures["p_pomdp"]) == model.probability(test, history)
    assert F(figures["p_psr"]) == wrong.predict(test, history)
    assert F(figures["p_pomdp"]) != F(figures["p_psr"])


def test_the_table_is_an_independent_check_that_also_catches_a_wrong_psr():
    model = _counter(6)
    wrong = build_psr(model, discovery="adl")
    assert check_psr_equals_pomdp_table(
        model, wrong, prediction_table(model, wrong, history_length=1, test_length=1), rng=np.random.default_rng(0), samples=0
    ).passed  # too short to see it
    table = prediction_table(model, wrong, history_length=0, test_length=6)
    check = check_psr_equals_pomdp_table(model, wrong, table, rng=np.random.default_rng(0), samples=0)
    assert check.name == "psr_equals_pomdp_table" and not check.passed
    assert "differ" in check.detail


def test_the_table_budget_counts_the_size_of_the_exact_numbers(tiger):
    small = _extreme(3)
    large = _extreme(999)
    psr_small, psr_large = build_psr(small), build_psr(large)
    # Same shape, same number of predictions: only the numbers' size differs.
    assert table_cost(large, psr_large, 2, 2) > 40 * table_cost(small, psr_small, 2, 2)
    assert choose_lengths(large, psr_large) < choose_lengths(small, psr_small)
    with pytest.raises(LimitExceeded, match="max_predictions.*--max-predictions"):
        prediction_table(large, psr_large, history_length=4, test_length=4)
    with limits.using(limits.Limits(max_predictions=10**9)):
        assert prediction_table(small, psr_small, history_length=2, test_length=2).cost == table_cost(small, psr_small, 2, 2)


def test_sampled_pairs_are_cut_down_for_huge_numbers():
    large = _extreme(999)
    psr = build_psr(large)
    samples, h, t = fit_samples(large, psr, 30, 10, 4)
    assert (samples, h, t) != (30, 10, 4)
    assert sample_cost(large, psr, samples, h, t) <= limits.current().max_predictions


def test_a_valid_model_with_extreme_numbers_is_verified_in_bounded_time():
    model = _extreme(999)
    t0 = time.perf_counter()
    result = verify_task(model, role=None, rng=np.random.default_rng(0))
    elapsed = time.perf_counter() - t0
    assert result.passed, [c.detail for c in result.checks]
    assert elapsed < 30  # minutes and gigabytes before the budget counted bits
    table_check = {c.name: c for c in result.checks}["psr_equals_pomdp_table"]
    assert "cut down" in table_check.detail


def test_float_check_uses_the_exact_core_matrix(tiger):
    psr = build_psr(tiger)
    table = prediction_table(tiger, psr, history_length=1, test_length=1)
    check = check_float_matches_exact(tiger, psr, table, psr.rank, 1e-10)
    core = np.array([[float(tiger.probability(q, h)) for q in psr.core_tests] for h in psr.core_histories])
    assert check.figures["condition_number"] == pytest.approx(float(np.linalg.cond(core)), rel=1e-12)
    assert check.figures["max_error_by_test_length"][1] < 1e-12


def test_every_phase_reports_progress_and_its_time(tiger):
    calls = []
    result = verify_task(tiger, role=None, rng=np.random.default_rng(0), progress=lambda *c: calls.append(c))
    assert set(result.seconds) == set(PHASES)
    for phase in PHASES:
        label = f"{tiger.name}: {phase.replace('_', ' ')}"
        assert (label, 0, 1) in calls and (label, 1, 1) in calls
    assert {c.name for c in result.checks} == {"psr_equals_pomdp", "psr_equals_pomdp_table", "adl_complete", "float_matches_exact"}


def test_quick_does_not_change_the_trained_weights():
    spec = load_spec(ROOT_SPECS / "examples" / "tiny-maze.yaml")
    full = run_check(spec, seed=5)
    quick = run_check(spec, seed=5, quick=True)
    assert full.q_functions.keys() == quick.q_functions.keys() and full.q_functions
    for name in full.q_functions:
        assert np.array_equal(full.q_functions[name].weights, quick.q_functions[name].weights)
    # ...while the sampled checks did run with different sample counts.
    table = lambda run: {c.name: c for c in run.tasks[0].checks}["psr_equals_pomdp_table"]  # noqa: E731
    assert table(full).figures["sampled_pairs"] == 30 and table(quick).figures["sampled_pairs"] == 10


def test_model_arguments_name_a_task_after_a_yaml_colon():
    assert split_model_argument("a/b.yaml:target") == ("a/b.yaml", "target")
    assert split_model_argument("a/b.YML:x") == ("a/b.YML", "x")
    assert split_model_argument("a/b.yaml:x:y") == ("a/b.yaml:x:y", None)  # a task with a colon: use --task-a
    assert split_model_argument("C:/models/x.POMDP") == ("C:/models/x.POMDP", None)
    assert split_model_argument("b.yaml:") == ("b.yaml:", None)


def test_run_equivalent_on_files_specs_and_tasks(tmp_path, pomdp_files):
    source = pomdp_files / "tiger.aaai.POMDP"
    copy = tmp_path / "copy.POMDP"
    copy.write_text(cassandra.dumps(cassandra.load(source)))
    run = run_equivalent(str(source), str(copy))
    assert run.passed and run.result.proof and run.a.kind == run.b.kind == "POMDP"
    assert set(run.seconds) == {"reading A", "reading B", "proof"}
    set2 = ROOT_SPECS / "set2.yaml"
    target = load_equivalence_side(f"{set2}:target")
    assert target.task == "target"
    same = run_equivalent(f"{set2}:target", str(set2))  # the default task is the target
    assert same.passed
    differ = run_equivalent(str(set2), str(set2), task_a="source-1", task_b="target")
    assert not differ.passed
    found = differ.result.counterexample
    model_a, model_b = differ.a.model, differ.b.model
    assert found.p_a == model_a.probability(found.test, found.history)
    assert found.p_b == model_b.probability(model_b.encode(model_a.names(found.test)), model_b.encode(model_a.names(found.history)))
    assert found.p_a != found.p_b


def test_run_equivalent_refuses_unclear_arguments(pomdp_files):
    from psrverify.errors import PsrVerifyError

    set2 = ROOT_SPECS / "set2.yaml"
    with pytest.raises(PsrVerifyError, match="no task 'nope'"):
        run_equivalent(f"{set2}:nope", str(set2))
    with pytest.raises(PsrVerifyError, match="give one"):
        run_equivalent(f"{set2}:target", str(set2), task_a="source-1")
    with pytest.raises(PsrVerifyError, match="differ"):
        run_equivalent(str(pomdp_files / "tiger.aaai.POMDP"), str(set2))


def test_check_result_keeps_a_copy_of_its_figures():
    figures = {"proof": True}
    check = dataclasses.replace(check_psr_equals_pomdp(_counter(2), build_psr(_counter(2))), figures=figures)
    figures["proof"] = False
    assert check_result_json(check)["figures"]["proof"] is True


def test_a_spec_length_is_cut_down_to_the_budget_while_a_typed_length_is_refused():
    spec = load_spec(ROOT_SPECS / "examples" / "tiny-maze.yaml")
    model = spec.tasks[0].pomdp
    psr = build_psr(model)
    assert table_cost(model, psr, 2, 2) > limits.current().max_predictions
    table = prediction_table(model, psr, history_length=2, test_length=2, strict=False)
    assert table.requested == (2, 2) and table_cost(model, psr, table.history_length, table.test_length) <= limits.current().max_predictions
    check = check_psr_equals_pomdp_table(model, psr, table, rng=np.random.default_rng(0))
    assert check.passed and "cut down from 2/2" in check.detail
    with pytest.raises(LimitExceeded, match="--max-predictions"):
        prediction_table(model, psr, history_length=2, test_length=2)


def test_a_psr_beyond_float_range_gives_an_infinite_float_error_not_a_crash(tiger, monkeypatch):
    from psrverify.errors import NumericalError
    from psrverify.psr.model import LinearPSR

    psr = build_psr(tiger)

    def overflow(self):
        raise NumericalError("a PSR parameter does not fit a float")

    monkeypatch.setattr(LinearPSR, "to_float", property(overflow))
    table = prediction_table(tiger, psr)
    assert np.isnan(table.float_psr).all()
    check = check_float_matches_exact(tiger, psr, table, psr.rank, 1e-10)
    assert check.figures["max_error_by_test_length"][1] == float("inf")
    assert check_psr_equals_pomdp_table(tiger, psr, table, rng=np.random.default_rng(0)).passed


# ------------------------------------------------- the sampled pairs, exactly
def test_sampled_predictions_are_the_models_own(tiger):
    from psrverify.checks import table as checks
    from psrverify.pomdp import simulate

    psr = build_psr(tiger)
    word = simulate(tiger, 25, np.random.default_rng(5)).steps
    history, test = word[:20], word[20:]
    assert checks._psr_prediction(psr, test, history) == psr.predict(test, history)
    assert checks._pomdp_prediction(tiger, test, history) == psr.predict(test, history)


def test_a_sampled_history_the_psr_gives_probability_zero_has_no_prediction():
    from psrverify.checks import table as checks

    model = _counter(3)  # states 0 -> 1 -> 2 -> 0; observation 1 only on entering state 2
    psr = build_psr(model)
    assert checks._psr_prediction(psr, ((0, 0),), ((0, 1),)) is None  # the first step cannot see 1
    assert checks._psr_prediction(psr, ((0, 1),), ((0, 0),)) == 1
    assert checks._pomdp_prediction(model, ((0, 1),), ((0, 0),)) == 1
    assert checks._psr_prediction(psr, ((0, 1),), ((0, 0), (0, 1))) == 0
