"""The experiments of sec. 5 on small specs: setup, Fig. 3 rows, sweeps, claims, the check run."""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from psrverify.errors import SpecError
from psrverify.experiments import (
    DISCRIMINABILITY_FLOOR,
    ExperimentParams,
    control_episodes,
    discriminability,
    TrialSummary,
    paper_claims,
    prepare,
    run_check_transfer,
    run_sweeps,
    similarity_at,
    similarity_by_state,
    train_all,
    validating_probabilities,
)
from psrverify.report.json import reproduction_json, transfer_json, trial_summary_json
from psrverify.spec import load_spec

L_MAZE = ("S.", "#.", "#P")


def _spec_text(name: str, sources: int, tests: tuple[str, ...], **extra: str) -> str:
    maze = "\n".join("      " + row for row in L_MAZE)
    tasks = "".join(
        f"  - name: source-{i + 1}\n    role: source\n    maze: |\n{maze}\n" for i in range(sources)
    )
    lines = [
        f"name: {name}",
        "pocman:",
        "  sensors: [W, E]",
        "tasks:",
        tasks.rstrip("\n"),
        "  - name: target",
        "    role: target",
        "    maze: |",
        maze,
        "validating_tests:",
        *(f"  - {t}" for t in tests),
        "probe_state: r2c2",
        "planning:",
        "  episode_steps: 30",
        "  episodes: 40",
        "genetic:",
        "  population: 20",
        "  generations: 6",
        "experiment:",
        "  trials: 2",
        "  episodes: 4",
        "  reference_episodes: 6",
        "  generations_sweep: [1, 3]",
        "  population_sweep: [4]",
        "  exhaustive_length: 2",
        "  check_episodes: 40",
        "  batch: 5",
    ]
    for key, value in extra.items():
        lines.append(f"{key}: {value}")
    return "\n".join(lines) + "\n"


TESTS = ("(E2-1)", "(S0-1)", "(S0+10)", "(W1-1)")

#: A paper: block with SET-2's figures (the claims read it; the spec's name plays no part).
PAPER = """
  core_tests: {sources: 4, target: 8}
  core_test_projection: does not work well (sec. 4.3.1)
  validating_test_projection: 1.9
  correlations: {start: [0.902, 0.001], tolerance: 0.1}
  offsets:
    start: ["(N0-1)", "(E2-1)"]
    probe: ["(S2-1)^2", "(N2-1)(W2-1)(N0-1)"]
  actions:
    start: {action: S, source: source-1}
    probe: {action: E, sources: [E, E]}
  similarities: {probe: [0.73, 0.42], tolerance: 0.05}
  return_bounds: {best: 2, worst: -100}"""


@pytest.fixture(scope="module")
def specs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("specs")
    out = {}
    for name, sources in (("copy", 1), ("pair", 2)):
        path = root / f"{name}.yaml"
        path.write_text(_spec_text(name, sources, TESTS, **({"paper": PAPER} if name == "pair" else {})))
        out[name] = path
    bare = root / "bare.yaml"
    bare.write_text(_spec_text("bare", 1, TESTS).replace("validating_tests:\n", "").replace(
        "".join(f"  - {t}\n" for t in TESTS), ""))
    out["bare"] = bare
    return out


@pytest.fixture(scope="module")
def copy(specs):
    setup = prepare(load_spec(specs["copy"]))
    return setup, train_all(setup, np.random.default_rng(0))


def test_prepare_builds_every_matrix(copy):
    setup, _ = copy
    r = setup.target.psr.rank
    assert setup.target_validating.shape == (r, len(TESTS))
    assert [m.shape for m in setup.source_validating] == [(r, len(TESTS))]
    np.testing.assert_allclose(setup.core_projections[0], np.eye(r), atol=1e-12)
    assert setup.validating_texts == TESTS


def test_prepare_needs_validating_tests(specs):
    with pytest.raises(SpecError, match="validating_tests"):
        prepare(load_spec(specs["bare"]))


def test_validating_probabilities_are_exact(copy):
    setup, _ = copy
    probs = {(p.task, p.test): p.probability for p in validating_probabilities(setup)}
    # From r1c1, East: 9/10 to r1c2 (reading W open, E wall = 2, right w.p. (19/20)^2),
    # 1/10 a slip into the north or south wall (stay at r1c1, true reading 1: 2 needs both wrong).
    expected = Fraction(9, 10) * Fraction(19, 20) ** 2 + Fraction(1, 10) * Fraction(1, 20) ** 2
    assert probs[("target", "(E2-1)")] == expected == probs[("source-1", "(E2-1)")]
    # The pellet is two cells away: one step cannot reach it.
    assert probs[("target", "(S0+10)")] == 0


def test_similarity_by_state_rows(copy):
    setup, q = copy
    result = similarity_by_state(setup, q, np.random.default_rng(1))
    pomdp = setup.target.pomdp
    assert [row.state for row in result.states] == list(pomdp.states)
    assert [row.label for row in result.states] == list(pomdp.state_labels)
    for row in result.states:
        assert row.psr_consistent  # corner beliefs lie in the reachable span here (rank = states)
        (match,) = row.matches
        assert match.gap <= 1e-12 or len(match.history) > match.exhaustive_length
        assert row.action == match.action and row.chosen == "source-1"
        s = pomdp.states.index(row.state)
        exact = [pomdp.outcome_vector(pomdp.encode(t))[s] for t in setup.validating_tests]
        np.testing.assert_allclose(row.chi_target, [float(x) for x in exact])


def test_similarity_at_the_start_of_a_copy_is_the_empty_offset(copy):
    setup, q = copy
    row = similarity_at(
        setup, q, setup.target.pomdp.start, np.random.default_rng(0),
        state="start", label="start", params=replace(setup.genetic, fitness="cosine"),
    )
    (match,) = row.matches
    assert match.offset == "ε" and match.similarity == pytest.approx(1.0)
    assert match.correlation == pytest.approx(1.0) and match.cosine == pytest.approx(1.0)
    assert row.action == "E"  # the source's Q at its own start


def test_trial_summary_by_hand():
    s = TrialSummary.from_trials([1.0, 2.0, 6.0], episodes=5)
    half = stats.t.ppf(0.975, 2) * np.std([1.0, 2.0, 6.0], ddof=1) / np.sqrt(3)
    assert s.mean == 3.0 and s.ci95 == pytest.approx((3.0 - half, 3.0 + half))
    assert trial_summary_json(s)["episodes"] == 15 and trial_summary_json(s)["trials"] == 3
    one = TrialSummary.from_trials([2.0], episodes=2, returns=[1.0, 3.0])
    assert one.ci95[0] < 2.0 < one.ci95[1]


def test_sweeps_do_not_depend_on_the_number_of_workers(specs):
    setup = prepare(load_spec(specs["copy"]))
    serial = run_sweeps(setup, seed=3, workers=1)
    parallel = run_sweeps(setup, seed=3, workers=2)
    for a, b in zip((*serial.generations, *serial.population), (*parallel.generations, *parallel.population)):
        assert (a.population, a.generations) == (b.population, b.generations)
        assert a.result.trial_means == b.result.trial_means
    assert serial.target_q_learning.trial_means == parallel.target_q_learning.trial_means
    assert serial.pbvi.trial_means == parallel.pbvi.trial_means
    assert [p.generations for p in serial.generations] == [1, 3]
    assert [p.population for p in serial.population] == [4]
    assert {v for v, _ in serial.variants} == {"paper", "product", "cosine", "distance"}
    # The fixed setting (population 20, 6 generations) is in neither sweep, but in the variants.
    assert serial.at(20, 6) is dict(serial.variants)["product"]
    assert serial.at(20, 3) is serial.generations[1].result and serial.at(7, 7) is None
    # Three moves to the pellet at best: the MDP bound cannot beat 10 - 2.
    assert serial.mdp_expected_return <= 8.0
    other = run_sweeps(setup, seed=4, workers=1)
    assert other.target_q_learning.trial_means != serial.target_q_learning.trial_means


def test_check_run_on_a_copy(specs):
    spec = load_spec(specs["copy"])
    result = run_check_transfer(spec, np.random.default_rng(0))
    shape = transfer_json(result)
    for key in ("target_q_learning", "core_test_projection", "validating_test_projection"):
        assert set(shape[key]) == {"mean", "ci95", "episodes"}
    assert shape["validating_test_projection"]["episodes"] == spec.experiment.check_episodes
    # On a copy both transfer algorithms act on the source's Q at (nearly) the target's own state.
    q = result.target_q_learning
    assert result.core_test_projection.mean > result.random.ci95[1]
    assert result.validating_test_projection.mean > result.random.ci95[1]
    assert result.decision_ms > 0 and sum(result.sources_chosen.values()) > 0
    assert q.episodes == spec.planning.episodes
    # The controls: QMDP on the source, the exhaustive optimum offsets, the optimal source belief.
    assert spec.genetic.fitness == "product"
    assert set(shape["controls"]) == {"qmdp_source", "exhaustive_offsets", "belief_offsets"}
    for control in result.controls.values():
        assert control.episodes == control_episodes(spec.experiment.check_episodes)
        assert control.mean > result.random.mean
    assert shape["indicative"] is False and shape["warnings"] == []


def test_discriminability_warns_when_a_source_cannot_tell_its_states_apart(tmp_path):
    # In the 2-wide L maze no cell has both W and E open: reading 3 needs a sensor error.
    path = tmp_path / "noise.yaml"
    path.write_text(_spec_text("noise", 1, ("(E3-1)", "(W3-1)(E2-1)")))
    setup = prepare(load_spec(path))
    bounds = {d.task: d for d in discriminability(setup)}
    assert set(bounds) == {"target", "source-1"}
    for d in bounds.values():
        pomdp = setup.target.pomdp
        for b, test in zip(d.bounds, setup.validating_tests):
            assert b.bound == max(pomdp.outcome_vector(pomdp.encode(test)))
        assert d.best < DISCRIMINABILITY_FLOOR
        assert d.warning is not None and "cannot tell its states apart" in d.warning
    # With a test it can produce without noise, the source can tell its states apart.
    assert all(d.warning is None for d in discriminability(prepare(load_spec(_write(tmp_path, TESTS)))))


def _write(root: Path, tests: tuple[str, ...]) -> Path:
    path = root / "clear.yaml"
    path.write_text(_spec_text("clear", 1, tests))
    return path


def test_claims_read_the_paper_block(specs):
    setup = prepare(load_spec(specs["pair"]))
    q = train_all(setup, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    pomdp = setup.target.pomdp
    start = similarity_at(setup, q, pomdp.start, rng, state="start", label="start")
    corner = tuple(Fraction(int(s == "r2c2")) for s in pomdp.states)
    probe = similarity_at(setup, q, corner, rng, state="r2c2", label="3")
    claims = {c.name: c for c in paper_claims(
        setup, start=start, probe=probe, probabilities=validating_probabilities(setup))}
    counts = claims["core tests (sources, target)"]
    assert counts.measured == "4, 4 and 4" and counts.holds is False  # 4-cell mazes, not 4 and 8
    assert counts.paper_value == "4 and 8" and counts.key == "paper.core_tests"
    action = claims["action at the start"]
    assert action.holds == (start.action == "S" and start.chosen == "source-1")
    assert start.action in action.measured
    bounds = claims["return bounds (best / worst)"]
    assert bounds.measured.startswith("+8 (3 moves) / -30") and bounds.holds is False
    assert claims["validating tests' probabilities from the target's start"].holds is None
    assert "history offsets at the probe state r2c2 (source-1 / source-2)" in claims
    offsets = claims["history offsets at the start (source-1 / source-2)"]
    assert offsets.paper_value == "(N0-1) / (E2-1)"
    assert offsets.holds == ([m.offset for m in start.matches] == ["(N0-1)", "(E2-1)"])
    correlation = claims["projection correlation at the start (source-1 / source-2)"]
    assert correlation.holds == all(
        abs(m.correlation - w) <= 0.1 for m, w in zip(start.matches, (0.902, 0.001))
    )
    # Without a paper: block only the informational claims remain, and none has a verdict.
    bare = replace(setup, paper={})
    plain = paper_claims(bare, start=start, probe=probe, probabilities=validating_probabilities(setup))
    assert {c.name for c in plain} == {
        "core tests (sources, target)", "return bounds (best / worst)",
        "validating tests' probabilities from the target's start",
    }
    assert all(c.holds is None for c in plain)
    # A reduced run marks every verdict indicative.
    reduced = paper_claims(setup, start=start, probe=probe, reduced=True)
    assert all(c.indicative == (c.holds is not None) for c in reduced)
    assert any(c.indicative for c in reduced)


def test_experiment_params_defaults_are_stated():
    params = ExperimentParams()
    assert params.trials == 10 and params.episodes == 20 and params.check_episodes == 50


def test_reproduce_on_a_small_spec_is_json_ready(specs):
    import json

    from psrverify.experiments import run_reproduce

    spec = load_spec(specs["pair"])
    seen = []
    result = run_reproduce(spec, 5, 1, lambda done, total: seen.append((done, total)))
    assert seen[-1][0] == seen[-1][1] == len(seen)
    assert [s.fitness for s in result.similarity] == ["product", "paper", "cosine", "distance"]  # spec's first
    assert [v for v, _, _ in result.by_variant] == ["product", "paper", "cosine", "distance"]
    assert result.probe is not None and result.probe.state == "r2c2"
    data = json.loads(json.dumps(reproduction_json(result)))
    assert data["sweeps"]["target_q_learning"]["trials"] == 2
    probs = {(p["task"], p["test"]): p["probability"] for p in data["probabilities"]}
    assert Fraction(probs[("target", "(E2-1)")]) == Fraction(9, 10) * Fraction(19, 20) ** 2 + Fraction(1, 10) * Fraction(1, 20) ** 2
    assert {c["name"] for c in data["claims"]} >= {"return bounds (best / worst)", "action at the start"}
    assert all("gap" in m for row in data["similarity"][0]["states"] for m in row["matches"])
    # Two trials: fewer than the paper's ten, so the verdicts are indicative.
    assert data["indicative"] is True and all(c["indicative"] for c in data["claims"] if c["holds"] is not None)
    assert {c for c, _ in data["sweeps"]["controls"]} == {"qmdp_source", "exhaustive_offsets"}
    bounds = {(d["task"], b["test"]): b["bound"] for d in data["discriminability"] for b in d["bounds"]}
    # The bound is the exact maximum over cells of P(v | s) (P(v | b) is linear in b).
    pomdp = load_spec(specs["pair"]).target.pomdp
    best = max(pomdp.outcome_vector(pomdp.encode(spec.validating_tests[0])))
    assert Fraction(bounds[("target", "(E2-1)")]) == best


def test_sweeps_on_a_dask_cluster_match_the_local_run(specs):
    distributed = pytest.importorskip("distributed")
    setup = prepare(load_spec(specs["copy"]))
    local = run_sweeps(setup, seed=3, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        remote = run_sweeps(setup, seed=3, scheduler=cluster.scheduler_address)
    assert remote.workers == 2 and remote.scheduler == cluster.scheduler_address

    def numbers(s):
        points = [(p.population, p.generations, p.result.trial_means) for p in (*s.generations, *s.population)]
        named = [(v, r.trial_means) for v, r in (*s.variants, *s.controls)]
        refs = [r.trial_means for r in (s.target_q_learning, s.core_test_projection, s.random, s.pbvi)]
        return points, named, refs, s.mdp_expected_return

    assert numbers(remote) == numbers(local)  # identical, timings aside


def test_quick_check_trains_the_same_q_and_marks_transfer_indicative(monkeypatch):
    import psrverify.planning.qlearning as qlearning
    from psrverify.pipeline import run_check

    trained: list[list[np.ndarray]] = []
    real = qlearning.train_q

    def recording(*args, **kwargs):
        q = real(*args, **kwargs)
        trained[-1].append(q.weights.copy())
        return q

    monkeypatch.setattr(qlearning, "train_q", recording)
    spec = load_spec(Path(__file__).resolve().parents[2] / "specs" / "examples" / "tiny-maze.yaml")
    runs = {}
    for quick in (False, True):
        trained.append([])
        runs[quick] = run_check(spec, seed=4, quick=quick)
    full, quick_weights = trained
    assert len(full) == len(quick_weights) == len(spec.tasks)
    for a, b in zip(full, quick_weights):
        np.testing.assert_array_equal(a, b)  # --quick samples fewer checks, trains the same
    assert runs[True].transfer.indicative and not runs[False].transfer.indicative
