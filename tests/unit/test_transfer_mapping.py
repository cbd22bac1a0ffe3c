"""Mappings in transfer: the exact bounded distance (psr/distance) against brute force, the
choice of a mapping per source (transfer/mapping), the relabelled setup (experiments/mapping),
the exact coverage (experiments/coverage) on hand-checked mazes, the spec key, and the issue's
test: a source that is the target turned 90 degrees."""

from __future__ import annotations

import dataclasses
import itertools
import json
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import LimitExceeded, PsrVerifyError, SpecError
from psrverify.experiments.coverage import UncoveredState, coverage
from psrverify.experiments.mapping import map_sources
from psrverify.experiments.methods import TransferMethod, method_setup
from psrverify.experiments.setup import prepare, train_all
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.pomdp import from_arrays
from psrverify.psr.build import build_psr
from psrverify.psr.l2distance import l2_distance
from psrverify.psr.distance import psr_distance
from psrverify.psr.mapping import relabel
from psrverify.spec import load_model
from psrverify.transfer.mapping import choose_mapping

ROOT = Path(__file__).resolve().parents[2]
ROTATED_SPEC = ROOT / "specs" / "rotated.yaml"
SET2 = ROOT / "specs" / "set2.yaml"
TARGET = "S..#\n.###\n...P"  # SET-2's target
ROTATED = "..S\n.#.\n.#.\nP##"  # TARGET turned 90 degrees clockwise, by hand
ROTATED_INDENTED = "".join(f"      {row}\n" for row in ROTATED.splitlines())
TARGET_INDENTED = "".join(f"      {row}\n" for row in TARGET.splitlines())
# The source's letter -> the target's, by hand: the source's east is the target's north.
BY_HAND = {"E": "N", "S": "E", "W": "S", "N": "W"}


def pocman(maze: str, sensors: tuple[str, ...], name: str):
    return build_pomdp(Maze.parse(maze), PocmanParams(sensors=sensors), name=name)


# ------------------------------------------------------------------ distance
def _brute_distance(a, b, length: int) -> F:
    """max |P_A(t) - P_B(t)| over every test up to ``length``, from the POMDPs' beliefs."""
    letters = [(x, y) for x in b.actions for y in b.observations]
    best = F(0)
    for k in range(1, length + 1):
        for test in itertools.product(letters, repeat=k):
            pa, pb = a.probability(a.encode(test)), b.probability(b.encode(test))
            best = max(best, abs(pa - pb))
    return best


def _random_pomdp(rng: np.random.Generator, name: str, n: int = 2):
    def row(size: int) -> list[F]:
        raw = [int(x) + 1 for x in rng.integers(0, 4, size)]
        return [F(x, sum(raw)) for x in raw]

    transition = [[row(n) for _ in range(n)] for _ in range(2)]
    observation = [[row(2) for _ in range(n)] for _ in range(2)]
    return from_arrays(name, transition, observation, row(n), actions=["a", "b"], observations=["x", "y"])


@pytest.mark.parametrize("seed", range(6))
def test_the_distance_is_the_brute_force_maximum_over_tests(seed):
    rng = np.random.default_rng(seed)
    a, b = _random_pomdp(rng, "a"), _random_pomdp(rng, "b", 3)
    for length in (1, 2, 3):
        got = psr_distance(build_psr(a), build_psr(b), length=length)
        assert got.distance == _brute_distance(a, b, length)
        assert got.distance == psr_distance(build_psr(b), build_psr(a), length=length).distance  # symmetric
        if got.distance:
            assert abs(a.probability(a.encode(got.test)) - b.probability(b.encode(got.test))) == got.distance


def test_the_distance_of_a_pocman_pair_matches_brute_force_at_length_two():
    a, b = pocman("S.P", ("W", "E"), "a"), pocman("SP.", ("W", "E"), "b")
    assert psr_distance(build_psr(a), build_psr(b), length=2).distance == _brute_distance(a, b, 2) > 0


def test_the_distance_is_refused_over_its_bound_and_needs_the_same_names():
    a = build_psr(pocman("S.P", ("W", "E"), "a"))
    with pytest.raises(LimitExceeded, match="shorter length"):
        psr_distance(a, a, length=3, max_tests=100)
    other = build_psr(pocman("S.P", ("W",), "b"))  # 4 observations, not 8
    with pytest.raises(PsrVerifyError, match="relabel one model first"):
        psr_distance(a, other)


# ------------------------------------------------------------------- choice
def test_the_rotated_maze_is_chosen_under_the_rotation_and_proved_equivalent():
    source, target = build_psr(pocman(ROTATED, ("E", "N"), "rotated")), build_psr(pocman(TARGET, ("N", "W"), "target"))
    choice = choose_mapping(source, target, sensors=(("E", "N"), ("N", "W")))
    assert choice.equivalent and choice.squared == 0
    assert dict(choice.mapping.actions) == BY_HAND
    assert all(x == y for x, y in choice.mapping.observations)  # [E, N] reads as [N, W]: same bits
    labels = [m.label for m, _ in choice.candidates]
    assert labels[0] == "identity" and choice.candidates[0][1] > 0  # by name, the source points the wrong way
    by_hand = dict(choice.candidates)[choice.mapping]
    assert by_hand == 0
    assert psr_distance(relabel(source, choice.mapping), target).distance == 0  # type: ignore[arg-type]


def test_without_an_equivalent_mapping_the_closest_is_chosen_identity_first_on_ties():
    spec = load_model(str(SET2))
    psrs = {t.name: build_psr(t.pomdp) for t in spec.tasks}
    for name in ("source-1", "source-2"):
        choice = choose_mapping(psrs[name], psrs["target"], sensors=(("N", "W"), ("N", "W")))
        scores = [d for _, d in choice.candidates]
        assert [m.label for m, _ in choice.candidates] == ["identity", "transpose"]
        assert not choice.equivalent and choice.squared == min(scores) > 0
        # Independent: the chosen candidate's D^2 is the L2 distance of the relabelled source.
        chosen = relabel(psrs[name], choice.mapping)
        assert choice.squared == l2_distance(chosen, psrs["target"]).squared  # type: ignore[arg-type]
        if scores[0] == scores[1]:
            assert choice.mapping.label == "identity"  # a tie goes to the earlier candidate


# ------------------------------------------------------------ mapped setups
def test_map_sources_relabels_the_source_so_the_validating_tests_are_the_targets():
    setup = prepare(load_model(str(ROTATED_SPEC)))
    mapped = map_sources(setup)  # the spec says mapping: auto
    (choice,) = mapped.mappings
    assert choice is not None and choice.equivalent
    source, original = mapped.sources[0], setup.sources[0]
    assert source.psr is original.psr and source.pomdp.actions == tuple(BY_HAND[a] for a in original.pomdp.actions)
    for test in setup.validating_tests:
        # each validating test turned back into the source's letters by hand, from the original model
        back = tuple(({v: k for k, v in BY_HAND.items()}[x], y) for x, y in test)
        p_source = original.pomdp.probability(original.pomdp.encode(back))
        assert p_source == setup.target.pomdp.probability(setup.target.pomdp.encode(test))
    np.testing.assert_allclose(
        np.asarray(original.psr.initial) @ mapped.source_validating[0],
        np.asarray(setup.target.psr.initial) @ setup.target_validating,
        atol=1e-12,
    )
    assert map_sources(setup, "identity").mappings == (None,)
    again = map_sources(mapped, "auto")  # mapping twice is mapping once
    assert again.mappings == mapped.mappings and again.sources[0].pomdp.actions == source.pomdp.actions
    assert method_setup(setup, TransferMethod("m", mapping="auto")).mappings == mapped.mappings


# ----------------------------------------------------------------- coverage
def _spec(tmp_path: Path, target: str, source: str, sensors: str = "[W, E]", mapping: str = "identity") -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(
        f"name: cov\npocman: {{sensors: {sensors}}}\ntasks:\n"
        f"  - {{name: s, role: source, mapping: {mapping}, maze: '{source}'}}\n"
        f"  - {{name: t, role: target, maze: '{target}'}}\n"
        "validating_tests: ['(E0-1)']\n"
    )
    return path


def test_a_corridor_the_other_way_covers_nothing_by_name_and_everything_mirrored(tmp_path):
    # target S.P: East at r1c1 and r1c2; source P.S: West at both (by hand)
    setup = prepare(load_model(str(_spec(tmp_path, "S.P", "P.S", mapping="auto"))))
    cov = coverage(map_sources(setup))
    assert cov.identity == (UncoveredState("r1c1", ("E",)), UncoveredState("r1c2", ("E",)))
    assert cov.offered_identity == ("W",) and cov.offered_mapped == ("E",)
    assert cov.mapped == () and cov.uncovered == 0 and cov.states == 2
    choice = map_sources(setup).mappings[0]
    assert choice is not None and choice.equivalent
    # a corridor with walls north and south: rotate 180 (the first symmetry that fits) turns it too
    assert choice.mapping.label == "rotate 180" and dict(choice.mapping.actions)["W"] == "E"


def test_set2_leaves_the_top_corridor_uncovered_by_name_and_transposed_covers_it():
    # target r1c2, r1c3 (the dead-end top corridor): only West; source-1 offers S, S, E and
    # source-2 N, N, E (by hand): by name nobody offers West. Both sources are closest to the
    # target by L2 under the transpose (N<->W, E<->S): S, S, E -> E, E, S and N, N, E -> W, W, S,
    # so source-2 then offers West and every target state is covered.
    mapped = map_sources(prepare(load_model(str(SET2))), "auto")
    assert [c.label for c in mapped.mappings] == ["transpose", "transpose"]
    cov = coverage(mapped)
    want = (UncoveredState("r1c2", ("W",)), UncoveredState("r1c3", ("W",)))
    assert cov.identity == want and cov.mapped == () and cov.offered_mapped == ("E", "S", "W")


def test_the_rotated_source_covers_the_target_only_under_its_mapping():
    cov = coverage(map_sources(prepare(load_model(str(ROTATED_SPEC)))))
    assert cov.mapped == () and {u.state for u in cov.identity} == {"r3c1", "r3c2", "r3c3"}


# --------------------------------------------------------------------- spec
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("mapping: sideways", "unknown mapping 'sideways'"),
        ("mapping: 3", "unknown mapping"),
    ],
)
def test_a_bad_mapping_key_names_file_line_and_key(tmp_path, text, message):
    path = _spec(tmp_path, "S.P", "P.S", mapping=text.split(": ")[1])
    with pytest.raises(SpecError, match=message) as info:
        load_model(str(path))
    assert info.value.where is not None and info.value.where.startswith(f"{path}:4: tasks[0].mapping")


def test_mapping_applies_only_to_sources(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text("pocman: {sensors: [N]}\ntasks:\n  - {name: t, role: target, mapping: auto, maze: SP}\n")
    with pytest.raises(SpecError, match="only to source tasks"):
        load_model(str(path))


# ------------------------------------------------------- the test
def test_transfer_from_the_rotated_maze_works_only_under_the_mapping(tmp_path):
    """Algorithm 3 (belief offsets, the same seeds): by name the rotated source never reaches the
    pellet; under the chosen rotation it does, and returns exactly what a copy of the target
    would (measured: neither converges to target Q-learning's return, see the README, "The paper's future work")."""
    setup = prepare(load_model(str(ROTATED_SPEC)))
    q = train_all(setup, np.random.default_rng(0))
    target_q = setup.run(setup.target_controller(q), 50, np.random.default_rng(1))
    runs = {}
    for mode in ("identity", "auto"):
        mapped = method_setup(setup, TransferMethod(mode, mapping=mode, offsets="belief"))
        runs[mode] = mapped.run_validating(q, 50, np.random.default_rng(2), offsets="belief").result

    def overlaps(a, b) -> bool:  # the claims' convergence criterion (claim_validating_transfer)
        return a.ci95[1] >= b.ci95[0] and b.ci95[1] >= a.ci95[0]

    assert runs["identity"].mean == -100  # every episode runs out of steps
    assert not overlaps(runs["identity"], target_q)
    assert runs["auto"].ci95[0] > runs["identity"].ci95[1]
    # a copy of the target as the source, trained from the same seed
    text = ROTATED_SPEC.read_text().replace(ROTATED_INDENTED, TARGET_INDENTED).replace("sensors: [E, N]", "sensors: [N, W]")
    copy_path = tmp_path / "copy.yaml"
    copy_path.write_text(text)
    copy = prepare(load_model(str(copy_path)))
    q_copy = train_all(copy, np.random.default_rng(0))
    same = copy.run_validating(q_copy, 50, np.random.default_rng(2), offsets="belief").result
    assert runs["auto"].mean == same.mean


# ---------------------------------------------------------------------- CLI
def test_check_shows_each_sources_mapping_and_the_coverage(tmp_path, capsys):
    from psrverify.cli import main

    spec = _spec(tmp_path, "S.P", "P.S", mapping="auto")
    out = {mode: tmp_path / f"{mode}.json" for mode in ("spec", "identity")}
    assert main(["check", str(spec), "--quick", "--json", str(out["spec"]), "--out", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out
    assert "rotate 180" in printed and "proved" in printed and "under the mappings 0 [none]" in printed
    assert main(["check", str(spec), "--quick", "--mapping", "identity", "--json", str(out["identity"])]) == 0
    auto, by_name = (json.loads(out[m].read_text())["transfer"] for m in ("spec", "identity"))
    (mapping,) = auto["mappings"]
    assert mapping["source"] == "s" and mapping["chosen"] and mapping["equivalent"] and mapping["distance"] == 0.0 and mapping["squared"] == "0"
    assert mapping["actions"]["W"] == "E" and mapping["candidates"][0]["label"] == "identity"
    assert by_name["mappings"] == [{**by_name["mappings"][0], "chosen": False, "label": "identity"}]
    # the coverage does not depend on the run's mapping: by name two uncovered, mapped none
    for data in (auto, by_name):
        assert [u["state"] for u in data["coverage"]["identity"]["uncovered"]] == ["r1c1", "r1c2"]
    assert auto["coverage"]["mapped"]["uncovered"] == [] and auto["coverage"]["uncovered"] == 0
    assert by_name["coverage"]["uncovered"] == 2
    markdown = (tmp_path / "report" / "report.md").read_text()
    assert "## Sources' mappings into the target's letters" in markdown and "rotate 180" in markdown


def test_an_unknown_mapping_option_is_refused_with_exit_2(tmp_path, capsys):
    from psrverify.cli import main

    assert main(["check", str(_spec(tmp_path, "S.P", "P.S")), "--mapping", "rotated"]) == 2
    assert "--mapping: invalid choice: 'rotated'" in capsys.readouterr().err


def test_core_test_projection_from_the_rotated_maze_converges_only_under_the_mapping():
    """Algorithm 2 (the same seeds): under the rotation the source's core tests project exactly
    onto the target, and the transfer's return meets target Q-learning's (the claims' criterion:
    the intervals overlap); by name it does not (measured over 5 seeds: the README, "The paper's future work")."""
    setup = prepare(load_model(str(ROTATED_SPEC)))
    q = train_all(setup, np.random.default_rng(1))
    target_q = setup.run(setup.target_controller(q), 100, np.random.default_rng(101))
    runs = {}
    for mode in ("identity", "auto"):
        mapped = method_setup(setup, TransferMethod(mode, mapping=mode))
        runs[mode] = mapped.run(mapped.core_controller(q), 100, np.random.default_rng(401))

    def overlaps(a, b) -> bool:
        return a.ci95[1] >= b.ci95[0] and b.ci95[1] >= a.ci95[0]

    assert overlaps(runs["auto"], target_q) and not overlaps(runs["identity"], target_q)
    assert runs["identity"].ci95[1] < runs["auto"].ci95[0]


def test_reproduce_records_the_mappings_in_its_json_and_report(tmp_path):
    from psrverify.report.json import reproduction_json
    from psrverify.report.markdown import reproduce_markdown
    from psrverify.experiments import run_reproduce
    from psrverify.pipeline import quick_reproduce_spec

    spec = quick_reproduce_spec(load_model(str(_spec(tmp_path, "S.P", "P.S", mapping="auto"))))
    result = run_reproduce(spec, setup=map_sources(prepare(spec)), reduced=True)
    (entry,) = reproduction_json(result)["mappings"]  # type: ignore[misc]
    assert entry["source"] == "s" and entry["equivalent"] is True and entry["actions"]["E"] == "W"
    assert "## Sources' mappings into the target's letters" in reproduce_markdown(result)
    plain = dataclasses.replace(result, mappings=(("s", None),))  # by name
    assert reproduction_json(plain)["mappings"][0]["chosen"] is False  # type: ignore[index]
    assert "Sources' mappings" not in reproduce_markdown(plain)


def test_a_refused_search_names_the_transfer_options():
    # without the sensors the general search is bounded: 3 is too few for this pair
    all_four = ("N", "E", "S", "W")
    a, b = build_psr(pocman(ROTATED, all_four, "rotated")), build_psr(pocman(TARGET, all_four, "target"))
    with pytest.raises(LimitExceeded, match="mapping: identity, or --mapping identity"):
        choose_mapping(a, b, max_candidates=3)
