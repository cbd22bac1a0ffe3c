"""Action and observation mappings (psrverify.psr.mapping): relabelling, the Pocman symmetries
derived by hand, planted changes, the general search, and ``equivalent --map auto``."""

from __future__ import annotations

import json
from fractions import Fraction as F

import pytest

from psrverify.cli import main
from psrverify.errors import LimitExceeded, PsrVerifyError
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.psr.equivalence import equivalent
from psrverify.psr.mapping import LabelMapping, find_mapping, relabel

TARGET = "S..#\n.###\n...P"  # SET-2's target maze
# TARGET turned 90 degrees clockwise (by hand): the old north is the new east.
ROTATED = "..S\n.#.\n.#.\nP##"
# TARGET mirrored east-west (by hand): each row read backwards.
MIRRORED = "#..S\n###.\nP..."
# ROTATED with one wall moved (r3c3 walled, r3c1 opened... planted).
WALLED = "..S\n.#.\n##.\nP.."
NW, ALL = ("N", "W"), ("N", "E", "S", "W")
READINGS = ("0-1", "1-1", "2-1", "3-1", "0+10", "1+10", "2+10", "3+10")


def pocman(maze: str, sensors: tuple[str, ...], **params: object):
    return build_pomdp(Maze.parse(maze), PocmanParams(sensors=sensors, **params), name=maze.split()[0])  # type: ignore[arg-type]


def test_the_rotated_maze_is_the_target_under_the_rotation():
    # Sensors N, W of the target are E, N after the turn; listed as [E, N], reading bits keep their place.
    a, b = pocman(TARGET, NW), pocman(ROTATED, ("E", "N"))
    search = find_mapping(a, b, sensors=(NW, ("E", "N")))
    assert search.found and search.mapping is not None and search.mapping.label == "rotate 90"
    assert dict(search.mapping.actions) == {"N": "E", "E": "S", "S": "W", "W": "N"}
    assert dict(search.mapping.observations) == {x: x for x in READINGS}
    assert search.verdict is not None and search.verdict.equivalent and search.decided == 1
    assert equivalent(relabel(a, search.mapping), b).equivalent  # the proof, once more
    assert not equivalent(a, pocman(ROTATED, NW)).equivalent  # the identity does not do it


def test_the_mirrored_maze_with_sensors_listed_the_other_way_swaps_the_reading_bits():
    # A's N (high bit) is B's N, listed second (low bit); A's W (low bit) is B's E (high bit).
    a, b = pocman(TARGET, NW), pocman(MIRRORED, ("E", "N"))
    search = find_mapping(a, b, sensors=(NW, ("E", "N")))
    assert search.mapping is not None and search.mapping.label == "mirror east-west"
    assert dict(search.mapping.actions) == {"N": "N", "E": "W", "S": "S", "W": "E"}
    swapped = {"0": "0", "1": "2", "2": "1", "3": "3"}
    assert dict(search.mapping.observations) == {x: swapped[x[0]] + x[1:] for x in READINGS}


def test_four_sensors_rotate_with_the_directions():
    search = find_mapping(pocman(TARGET, ALL), pocman(ROTATED, ALL), sensors=(ALL, ALL))
    assert search.mapping is not None and search.mapping.label == "rotate 90"
    obs = dict(search.mapping.observations)
    # bits N E S W = 8 4 2 1; N->E, E->S, S->W, W->N: 1 (W open) -> 8, 8 -> 4, 12 (N, E) -> 6 (E, S)
    assert (obs["1-1"], obs["8-1"], obs["12-1"], obs["15+10"]) == ("8-1", "4-1", "6-1", "15+10")


def test_the_general_search_finds_the_rotation_without_the_sensors():
    a, b = pocman(TARGET, ALL), pocman(ROTATED, ALL)
    search = find_mapping(a, b)
    assert search.mapping is not None and search.mapping.label == "search" and search.symmetries == 0
    assert dict(search.mapping.actions) == {"N": "E", "E": "S", "S": "W", "W": "N"}
    assert equivalent(relabel(a, search.mapping), b).equivalent
    assert search.observation_candidates == 16 * 15 * 14 * 13 * 12 * 11 * 10 * 9 * 8 * 7 * 6 * 5 * 4 * 3 * 2
    assert search.decided < 100  # the distinguishing words, kept as nogoods, prune the pellet class


def test_the_target_psr_is_found_to_be_the_rotated_maze():
    # a PSR has no sensors: the general search alone, PSR on one side, POMDP on the other
    b = pocman(ROTATED, ("E", "N"))
    search = find_mapping(build_psr(pocman(TARGET, NW)), b)
    assert search.mapping is not None and dict(search.mapping.actions) == {"N": "E", "E": "S", "S": "W", "W": "N"}
    assert dict(search.mapping.observations) == {x: x for x in READINGS}


@pytest.mark.parametrize("planted", ["wall", "accuracy"])
def test_a_planted_change_leaves_no_mapping(planted):
    b = pocman(WALLED, ("E", "N")) if planted == "wall" else pocman(ROTATED, ("E", "N"), sensor_accuracy=F(9, 10))
    search = find_mapping(pocman(TARGET, NW), b, sensors=(NW, ("E", "N")))
    assert not search.found and search.mapping is None
    if planted == "wall":  # same invariants to length 2 under the rotation: decided, with a pair
        assert search.decided >= 1 and search.verdict is not None and search.verdict.counterexample is not None
        found = search.verdict.counterexample
        assert found.p_a != found.p_b
    else:  # P(o | a) changes at once: every bijection breaks an invariant
        assert search.action_candidates == 0 and search.decided == 0 and search.verdict is None


def test_a_model_against_itself_gets_the_identity(tiger_model):
    search = find_mapping(tiger_model, tiger_model)
    assert search.mapping is not None and search.mapping.label == "identity" and search.mapping.is_identity
    assert search.decided == 1


def test_relabel_a_psr_and_compare_it_with_its_relabelled_pomdp(tiger_model):
    psr = build_psr(tiger_model)
    swap = LabelMapping(
        actions=tuple(zip(tiger_model.actions, tiger_model.actions[::-1])),
        observations=tuple(zip(tiger_model.observations, tiger_model.observations[::-1])),
    )
    assert equivalent(relabel(psr, swap), relabel(tiger_model, swap)).equivalent
    assert not equivalent(relabel(psr, swap), tiger_model).equivalent
    search = find_mapping(relabel(psr, swap), tiger_model)
    assert search.mapping is not None  # the inverse of swap, or it composed with the tiger's left-right symmetry
    assert equivalent(relabel(relabel(psr, swap), search.mapping), tiger_model).equivalent
    assert dict(search.mapping.actions)[swap.actions[0][1]] == "listen"  # listening is told apart
    with pytest.raises(PsrVerifyError, match="bijection"):
        relabel(psr, LabelMapping(actions=((psr.actions[0], "x"),) * 2, observations=swap.observations))


def test_a_search_over_the_bound_is_refused_naming_the_option():
    with pytest.raises(LimitExceeded, match="--map"):
        find_mapping(pocman(TARGET, ALL), pocman(ROTATED, ALL), max_candidates=3)
    # the symmetries come before the bound: the rotation is still found
    assert find_mapping(pocman(TARGET, ALL), pocman(ROTATED, ALL), sensors=(ALL, ALL), max_candidates=1).found


@pytest.fixture
def tiger_model(pomdp_files):
    from psrverify import cassandra

    return cassandra.load(pomdp_files / "tiger.aaai.POMDP")


# ------------------------------------------------------------------ the CLI
SPEC = """\
name: rotated
pocman:
  sensors: [N, W]
tasks:
  - name: target
    maze: |
{target}
  - name: rotated
    pocman:
      sensors: [E, N]
    maze: |
{rotated}
  - name: walled
    pocman:
      sensors: [E, N]
    maze: |
{walled}
"""


@pytest.fixture
def spec(tmp_path):
    indent = lambda maze: "\n".join("      " + row for row in maze.splitlines())  # noqa: E731
    path = tmp_path / "rotated.yaml"
    path.write_text(SPEC.format(target=indent(TARGET), rotated=indent(ROTATED), walled=indent(WALLED)))
    return path


def _map_auto(spec, tmp_path, capsys, task_b: str) -> tuple[int, str, dict]:
    out = tmp_path / "verdict.json"
    code = main(["equivalent", f"{spec}:target", f"{spec}:{task_b}", "--map", "auto", "--json", str(out)])
    return code, capsys.readouterr().out, json.loads(out.read_text())


def test_cli_map_auto_prints_the_mapping_and_proves_it(spec, tmp_path, capsys):
    code, printed, verdict = _map_auto(spec, tmp_path, capsys, "rotated")
    assert code == 0 and "rotate 90" in printed and "equivalent under the mapping" in printed
    assert verdict["equivalent"] and verdict["mapping"]["actions"] == {"N": "E", "E": "S", "S": "W", "W": "N"}
    assert verdict["mapping_search"]["action_bijections"] == 24 and verdict["counterexample"] is None
    assert main(["equivalent", f"{spec}:target", f"{spec}:rotated"]) == 1  # identity: not equivalent


def test_cli_map_auto_says_there_is_no_mapping_with_exit_1(spec, tmp_path, capsys):
    code, printed, verdict = _map_auto(spec, tmp_path, capsys, "walled")
    assert code == 1 and "no mapping" in printed and "24 action bijections" in printed
    assert verdict["mapping"] is None and verdict["counterexample"]["mapping"]["label"] == "rotate 90"
    assert verdict["counterexample"]["p_a"] != verdict["counterexample"]["p_b"]


def test_cli_default_json_has_no_mapping_key(spec, tmp_path):
    out = tmp_path / "verdict.json"
    assert main(["equivalent", f"{spec}:target", f"{spec}:target", "--json", str(out)]) == 0
    assert "mapping" not in json.loads(out.read_text())
