"""Checkable facts (psrverify.facts): each kind where it holds and where it fails, on small
hand-built mazes with hand-derived numbers.

The corridor ``S.P`` with sensors W, E (first sensor = high bit, 1 = no wall):
r1c1 reads 01 = 1, r1c2 reads 11 = 3, the pellet r1c3 reads 10 = 2.  With the state
visible, East from r1c2 reaches the pellet w.p. 9/10 (a slip bumps and stays), so
E[T | r1c2] = 1 + E[T | r1c2] / 10 = 10/9 and E[T | r1c1] = 1 + (9/10)(10/9) + E[T | r1c1] / 10 = 20/9.
"""

from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
import yaml

from psrverify.errors import SpecError
from psrverify.facts import (
    KINDS,
    FactSpec,
    MazeFacts,
    check_fact,
    check_facts,
    compile_fact,
    parse_fact,
    rank_bounds,
    solve_mdp,
)
from psrverify.pocman import DIRECTIONS, Maze, PocmanParams, build_pomdp
from psrverify.psr.discovery.closure import discover
from psrverify.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
WE = PocmanParams(sensors=("W", "E"))
NW = PocmanParams(sensors=("N", "W"))


def verdict(maze: str, params: PocmanParams, fact: object, *, probe: str | None = None) -> tuple[bool, str]:
    m = Maze.parse(maze)
    ctx = MazeFacts(m, params, name="t", probe=m.cell_of(probe) if probe else None)
    return check_fact(compile_fact(parse_fact(fact, "here")), ctx)


def test_free_cells_and_sensors():
    assert verdict("S.P", WE, {"free_cells": 3}) == (True, "3 free cells")
    assert not verdict("S.P", WE, {"free_cells": 4})[0]
    assert verdict("S.P", WE, {"sensors": ["W", "E"]})[0]
    assert not verdict("S.P", WE, {"sensors": ["E", "W"]})[0]  # bit order matters


def test_psr_dimension_holds_and_fails():
    # SET-2's source-1: exact discovery gives 4.
    assert discover(build_pomdp(Maze.parse("S#\n.#\n.P"), NW, name="s")).rank == 4
    holds, detail = verdict("S#\n.#\n.P", NW, {"psr_dimension": 4})
    assert holds and "4" in detail
    assert not verdict("S#\n.#\n.P", NW, {"psr_dimension": 3})[0]


def test_optimal_action_exact_values_of_the_corridor():
    mdp = solve_mdp(Maze.parse("S.P"), WE)
    e = DIRECTIONS.index("E")
    assert mdp.values[(1, 2)] == F(10, 9)
    assert mdp.values[(1, 1)] == F(20, 9)
    assert mdp.q[(1, 1)][e] == F(20, 9)
    assert mdp.optimal((1, 1)) == ("E",)
    holds, detail = verdict("S.P", WE, {"optimal_action": {"at": "start", "action": "E"}})
    assert holds and "20/9" in detail
    assert not verdict("S.P", WE, {"optimal_action": {"at": "start", "action": "W"}})[0]
    assert verdict("S.P", WE, {"optimal_action": {"at": "r1c2", "action": "E", "unique": True}})[0]


def test_optimal_action_ties_are_stated():
    # 2x2 square, start NW, pellet SE: East and South are mirror images.
    holds, detail = verdict("S.\n.P", NW, {"optimal_action": {"at": "start", "action": "S"}})
    assert holds and "tie: E, S" in detail
    assert not verdict("S.\n.P", NW, {"optimal_action": {"at": "start", "action": "S", "unique": True}})[0]


def test_optimal_action_at_probe():
    fact = {"optimal_action": {"at": "probe", "action": "E"}}
    assert verdict("S..#\n.###\n...P", NW, fact, probe="r3c1")[0]
    assert not verdict("S..#\n.###\n...P", NW, fact, probe="r1c1")[0]
    with pytest.raises(SpecError, match="no probe_state"):
        verdict("S..#\n.###\n...P", NW, fact)


def _value_iteration(maze: Maze, params: PocmanParams) -> dict:
    """Independent float check: value iteration on expected steps to the pellet."""
    cells = maze.cells
    success = float(params.action_success)
    slip = (1 - success) / 2
    side = {"N": "EW", "S": "EW", "E": "NS", "W": "NS"}
    v = {c: 0.0 for c in cells}
    for _ in range(3000):
        new = {}
        for c in cells:
            if c == maze.pellet:
                new[c] = 0.0
                continue
            qs = []
            for a in "NESW":
                total = 1.0
                for d, p in ((a, success), (side[a][0], slip), (side[a][1], slip)):
                    total += p * v[maze.neighbour(c, d)]
                qs.append(total)
            new[c] = min(qs)
        v = new
    return v


@pytest.mark.parametrize("text", ["S..#\n.###\n...P", "S#\n.#\n.P", "S..\n##.\n#P.", ".S.\n#..\nP.."])
def test_policy_iteration_agrees_with_float_value_iteration(text):
    maze = Maze.parse(text)
    exact = solve_mdp(maze, NW)
    approx = _value_iteration(maze, NW)
    for cell, value in exact.values.items():
        assert float(value) == pytest.approx(approx[cell], rel=1e-9)


def test_noise_free_walk():
    # East to r1c2 (reads 3), east onto the pellet (reads 2, reward +10).
    holds, detail = verdict("S.P", WE, {"noise_free_walk": {"test": "(E3-1)(E2+10)"}})
    assert holds and "r1c1 -> r1c2 -> r1c3" in detail
    assert not verdict("S.P", WE, {"noise_free_walk": {"test": "(E3-1)(E3-1)"}})[0]
    assert not verdict("S.P", WE, {"noise_free_walk": {"test": "(E2+10)"}})[0]
    assert verdict("S.P", WE, {"noise_free_walk": {"test": "(E2+10)", "from": "some"}})[0]
    assert verdict("S.P", WE, {"noise_free_walk": {"test": "(E2+10)", "from": "r1c2"}})[0]
    # After the pellet every action resets to the start: (E..)(E2+10) then (N1-1) at r1c1.
    assert verdict("S.P", WE, {"noise_free_walk": {"test": "(E3-1)(E2+10)(N1-1)"}})[0]


def test_offset_leads_to():
    source = "S#\n.#\n.P"
    assert verdict(source, NW, {"offset_leads_to": {"history": "(N0-1)", "state": "r1c1", "then_optimal": "S"}})[0]
    assert not verdict(source, NW, {"offset_leads_to": {"history": "(N0-1)", "state": "r2c1"}})[0]
    assert not verdict(source, NW, {"offset_leads_to": {"history": "(N0-1)", "then_optimal": "E"}})[0]
    holds, detail = verdict(source, NW, {"offset_leads_to": {"history": "(S2-1)(S2-1)", "then_optimal": "E"}})
    assert holds and "leads to r3c1" in detail
    assert not verdict(source, NW, {"offset_leads_to": {"history": "(E2-1)"}})[0]  # a bump shows walls N, W: 0


def test_offset_resembles_target_start():
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    fact = parse_fact({"offset_leads_to": {"history": "(N0-1)", "resembles": "target_start"}}, "here", "source-1")
    (result,) = check_facts(spec, [fact])
    assert result.holds and result.task == "source-1"
    # source-2 after (E2-1) stands at r3c1, reading 2, optimal North: unlike the target's start.
    other = parse_fact({"offset_leads_to": {"history": "(E2-1)", "resembles": "target_start"}}, "here", "source-2")
    (result,) = check_facts(spec, [other])
    assert not result.holds and "optimal at r3c1: N;" in result.detail


def test_shortest_path_and_best_return():
    assert verdict("S.P", WE, {"shortest_path": 2})[0]
    assert not verdict("S.P", WE, {"shortest_path": 3})[0]
    assert verdict("S.P", WE, {"best_return": 9})[0]  # 10 + (2 - 1)(-1)
    assert verdict("S.P", WE, {"best_return": "9/1"})[0]
    assert not verdict("S.P", WE, {"best_return": 2})[0]


def test_test_probability_hand_derived():
    # East from r1c1: 9/10 to r1c2 (reads 3 w.p. 361/400), 1/10 stays (reads 3 w.p. 19/400).
    p = "817/1000"
    holds, detail = verdict("S.P", WE, {"test_probability": {"test": "(E3-1)", "op": "=", "value": p}})
    assert holds and "817/1000" in detail
    assert not verdict("S.P", WE, {"test_probability": {"test": "(E3-1)", "op": "<", "value": "0.8"}})[0]
    assert verdict("S.P", WE, {"test_probability": {"test": "(E2+10)", "from": "r1c2", "op": ">", "value": "1/2"}})[0]


def test_unknown_kind_and_bad_arguments_name_the_place():
    with pytest.raises(SpecError, match=r"spec.yaml:7: unknown fact kind 'optimal_actoin'.*did you mean 'optimal_action'"):
        parse_fact({"optimal_actoin": {"at": "start", "action": "S"}}, "spec.yaml:7")
    bad = [
        ({"optimal_action": {"at": "start", "actoin": "S"}}, "did you mean 'action'"),
        ({"optimal_action": {"at": "start", "action": "X"}}, "action must be one of N, E, S, W"),
        ({"optimal_action": {"at": "begin", "action": "S"}}, "at must be start"),
        ({"free_cells": "eight"}, "expected an integer"),
        ({"best_return": 2.5}, "exact number"),
        ({"noise_free_walk": {"test": "(Q1-1)"}}, "unknown action 'Q'"),
        ({"noise_free_walk": {"test": "(S2-1"}}, "noise_free_walk: test"),
        ({"offset_leads_to": {"history": "(N0-1)", "resembles": "target"}}, "did you mean 'target_start'"),
        ({"test_probability": {"test": "(E1-1)", "op": "~", "value": 1}}, "op must be one of"),
        (["a", "list"], "a mapping with one key"),
    ]
    for obj, message in bad:
        with pytest.raises(SpecError, match=message) as info:
            compile_fact(parse_fact(obj, "spec.yaml:9"))
        assert info.value.where == "spec.yaml:9"


def test_unknown_cell_and_observation_are_spec_errors_in_a_spec():
    with pytest.raises(SpecError, match="no free cell 'r1c4'.*did you mean"):
        verdict("S.P", WE, {"optimal_action": {"at": "r1c4", "action": "E"}})
    with pytest.raises(SpecError, match="unknown observation '9-1'"):
        verdict("S.P", WE, {"noise_free_walk": {"test": "(E9-1)"}})


def test_notes_are_not_checked():
    fact = parse_fact("SET-2 senses north and west", "x")
    assert fact == FactSpec("note", {"text": "SET-2 senses north and west"}, "x", None)
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    assert check_facts(spec, [fact]) == ()
    assert set(KINDS) >= {"free_cells", "sensors", "psr_dimension", "optimal_action", "noise_free_walk"}


def _structured(path: Path) -> list[FactSpec]:
    raw = yaml.safe_load(path.read_text())
    out = [parse_fact(f, f"{path.name}: facts[{i}]") for i, f in enumerate(raw.get("facts", []))]
    for t in raw["tasks"]:
        out += [parse_fact(f, f"{path.name}: {t['name']}.facts[{i}]", t["name"]) for i, f in enumerate(t.get("facts", []))]
    return out


@pytest.mark.parametrize("name", ["set1", "set2"])
def test_the_paper_facts_hold_on_todays_mazes(name):
    data = ROOT / "tests" / "data" / f"{name}-facts.yaml"
    spec = load_spec(ROOT / "specs" / f"{name}.yaml")
    raw = yaml.safe_load(data.read_text())
    # The copy carries today's mazes.
    for task, loaded in zip(raw["tasks"], spec.tasks):
        assert Maze.parse(task["maze"]).rows == loaded.maze.rows
    facts = _structured(data)
    results = check_facts(spec, facts)
    checked = [f for f in facts if f.kind != "note"]
    assert len(results) >= len(checked)
    assert all(r.holds for r in results), [r for r in results if not r.holds]


def _placements(box_text: str):
    """Every maze on the free cells of ``box_text`` with one start and one pellet."""
    rows = box_text.split("\n")
    free = [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch == "."]
    for s in free:
        for p in free:
            if s != p:
                grid = [list(row) for row in rows]
                grid[s[0]][s[1]] = "S"
                grid[p[0]][p[1]] = "P"
                yield Maze(tuple("".join(row) for row in grid))


@pytest.mark.parametrize("box", ["...\n...", "..\n.#\n..", "...\n.#."])
def test_rank_bounds_bracket_exact_discovery(box):
    for maze in _placements(box):
        low, high = rank_bounds(maze, NW)
        rank = discover(build_pomdp(maze, NW, name="m")).rank
        assert low <= rank <= high
        if low == high:
            assert rank == low
        ctx = MazeFacts(maze, NW)
        assert ctx.dimension_is(rank)[0] and not ctx.dimension_is(rank + 1)[0]
        assert np.isfinite(low)
