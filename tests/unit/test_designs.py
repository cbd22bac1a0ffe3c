"""Design enumeration (psrverify.experiments.designs) against an independent brute force, and the claims
screen on small designs where a claim holds and where it fails."""

import itertools
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from psrverify.experiments.designs import enumerate_designs, screen_design
from psrverify.errors import InvalidArgument, SpecError
from psrverify.facts import parse_fact
from psrverify.pocman import Maze, PocmanParams, connected_shapes, maze_rows
from psrverify.spec import load_spec
from psrverify.report.json import designs_json

ROOT = Path(__file__).resolve().parents[2]
NW = PocmanParams(sensors=("N", "W"))


# ------------------------------------------------------------ brute force
def _flood(free: set) -> bool:
    """Whether the free cells are 4-connected (iterative flood fill)."""
    if not free:
        return False
    todo = [next(iter(free))]
    reached = set(todo)
    while todo:
        r, c = todo.pop()
        for n in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if n in free and n not in reached:
                reached.add(n)
                todo.append(n)
    return reached == free


def _brute_shapes(rows: int, cols: int) -> set:
    """Every wall pattern of the box, connected, shifted to the top-left corner."""
    out = set()
    for pattern in itertools.product((True, False), repeat=rows * cols):
        free = {(i // cols, i % cols) for i, f in enumerate(pattern) if f}
        if _flood(free):
            r0 = min(r for r, _ in free)
            c0 = min(c for _, c in free)
            out.add(frozenset((r - r0, c - c0) for r, c in free))
    return out


def _walk_ok(free: frozenset, start, pellet, test) -> bool:
    """The test as a walk with every move as intended and readings correct (sensors N, W)."""
    move = {"N": (-1, 0), "S": (1, 0), "E": (0, 1), "W": (0, -1)}
    here = start
    for action, obs in test:
        if here == pellet:
            nxt = start
        else:
            d = move[action]
            cand = (here[0] + d[0], here[1] + d[1])
            nxt = cand if cand in free else here
        north = (nxt[0] - 1, nxt[1]) in free
        west = (nxt[0], nxt[1] - 1) in free
        label = f"{2 * north + west}{'+10' if nxt == pellet else '-1'}"
        if label != obs:
            return False
        here = nxt
    return True


def _moves_to(free: frozenset, start, pellet) -> int:
    frontier, seen, d = {start}, {start}, 0
    while pellet not in frontier:
        d += 1
        frontier = {
            n
            for r, c in frontier
            for n in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1))
            if n in free and n not in seen
        }
        seen |= frontier
    return d


def _duplicate(free: frozenset, start, pellet) -> bool:
    """A free cell neither visited (breadth-first from the start, stopping at the pellet)
    nor a neighbour of the pellet."""
    visited, layer = {start}, [start]
    while layer:
        nxt = []
        for r, c in layer:
            if (r, c) == pellet:
                continue
            for n in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if n in free and n not in visited:
                    visited.add(n)
                    nxt.append(n)
        layer = nxt
    r, c = pellet
    sensed = {(r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)}
    return bool(free - visited - sensed)


def _brute_count(rows, cols, *, cells=None, walk=None, moves=None):
    enumerated = consistent = 0
    for free in _brute_shapes(rows, cols):
        for start in free:
            for pellet in free:
                if start == pellet:
                    continue
                enumerated += 1
                if cells is None and _duplicate(free, start, pellet):
                    continue  # a duplicate unless the facts count cells
                if cells is not None and len(free) != cells:
                    continue
                if walk is not None and not _walk_ok(free, start, pellet, walk):
                    continue
                if moves is not None and _moves_to(free, start, pellet) != moves:
                    continue
                consistent += 1
    return enumerated, consistent


def _one_task_spec():
    task = SimpleNamespace(name="t", role=None, pocman=NW, maze=Maze.parse("SP"), facts=())
    return SimpleNamespace(name="tiny", tasks=(task,), facts=(), target=None, validating_tests=())


@pytest.mark.parametrize("box", [(2, 2), (2, 3), (3, 3)])
def test_connected_shapes_match_brute_force(box):
    mine = connected_shapes(box)
    assert len(mine) == len(set(mine))
    brute = _brute_shapes(*box)
    assert {frozenset((r - 1, c - 1) for r, c in s) for s in mine} == brute


@pytest.mark.parametrize(
    "box, facts, brute",
    [
        ((2, 2), [], {}),
        ((2, 3), [{"free_cells": 4}], {"cells": 4}),
        ((2, 3), [{"noise_free_walk": {"test": "(E1-1)(S3-1)"}}], {"walk": (("E", "1-1"), ("S", "3-1"))}),
        ((3, 3), [{"shortest_path": 3}], {"moves": 3}),
        (
            (3, 3),
            [{"free_cells": 6}, {"noise_free_walk": {"test": "(S2-1)(E3+10)"}}],
            {"cells": 6, "walk": (("S", "2-1"), ("E", "3+10"))},
        ),
        ((3, 3), [{"offset_leads_to": {"history": "(N0-1)(E1-1)"}}], {"walk": (("N", "0-1"), ("E", "1-1"))}),
    ],
)
def test_enumeration_counts_match_brute_force(box, facts, brute):
    spec = _one_task_spec()
    parsed = [parse_fact(f, "test", "t") for f in facts]
    sweep = enumerate_designs(spec, box=box, facts=parsed, screen=False)
    enumerated, consistent = _brute_count(*box, **brute)
    assert sweep.enumerated["t"] == enumerated
    assert sweep.consistent["t"] == consistent
    assert sum(sweep.eliminated_by["t"].values()) == enumerated - consistent
    # Every kept maze is valid and unique, drawn in its own bounding box.
    rows = [c.rows for c in sweep.candidates["t"]]
    assert len(rows) == len(set(rows))
    for r in rows:
        maze = Maze(r)
        assert any(ch != "#" for ch in r[0]) and any(row[0] != "#" for row in r)
        assert maze.height <= box[0] and maze.width <= box[1]


def test_maze_rows_draws_the_bounding_box():
    assert maze_rows(((1, 1), (2, 1), (2, 2)), (1, 1), (2, 2)) == ("S#", ".P")


def _set2_facts(**replace):
    raw = yaml.safe_load((ROOT / "tests" / "data" / "set2-facts.yaml").read_text())
    facts = [parse_fact(f, f"facts[{i}]") for i, f in enumerate(raw["facts"])]
    for t in raw["tasks"]:
        for i, f in enumerate(t.get("facts", [])):
            if isinstance(f, dict) and t["name"] == "target" and next(iter(f)) in replace:
                f = {next(iter(f)): replace[next(iter(f))]}
            facts.append(parse_fact(f, f"{t['name']}.facts[{i}]", t["name"]))
    return facts


@pytest.fixture(scope="module")
def small_set2():
    """SET-2's facts with a 5-cell target, in a 3x2 box (small enough for a unit test)."""
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    facts = _set2_facts(free_cells=5, psr_dimension=5)
    return spec, facts


def test_designs_combine_consistent_mazes_and_cross_facts(small_set2):
    spec, facts = small_set2
    sweep = enumerate_designs(spec, box=(3, 2), facts=facts)
    out = designs_json(sweep)
    assert out["box"] == "3x2"
    assert set(out["enumerated"]) == {"source-1", "source-2", "target"}
    assert out["designs"], "the small SET-2 space has designs"
    for design in out["designs"]:
        assert set(design["tasks"]) == {"source-1", "source-2", "target"}
        target = Maze(tuple(design["tasks"]["target"]))
        assert len(target.cells) == 5
        assert design["probe_state"] in target.state_names
        # The source's offset really resembles the target's start (checked independently).
        s1 = Maze(tuple(design["tasks"]["source-1"]))
        after = s1.neighbour(s1.starts[0], "N")  # (N0-1), noise-free
        assert NW.true_reading(s1, after) == 0 == NW.true_reading(target, target.starts[0])
    counts = len(out["designs"])
    assert out["total_designs"] == counts == out["listed_designs"]  # all listed here (< 100)
    for row in out["summary"]:
        # The vectorised count over the design grid agrees with the designs one by one.
        one_by_one = sum(c["holds"] for d in out["designs"] for c in d["claims"] if c["claim"] == row["claim"])
        assert row["of"] == counts and row["holds_in"] == one_by_one
    listed = designs_json(enumerate_designs(spec, box=(3, 2), facts=facts, max_listed=5))
    assert listed["listed_designs"] == 5 and listed["total_designs"] == counts
    assert listed["summary"] == out["summary"]
    assert "resembles" in " ".join(out["eliminated_by"]["source-1"])


def test_results_do_not_depend_on_the_number_of_workers(small_set2):
    spec, facts = small_set2
    one = designs_json(enumerate_designs(spec, box=(3, 2), facts=facts, workers=1))
    two = designs_json(enumerate_designs(spec, box=(3, 2), facts=facts, workers=2))
    one.pop("seconds")
    two.pop("seconds")
    assert one == two


def test_screened_claim_holds_in_one_design_and_fails_in_another():
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    claim = "screen: transferred action at the start is optimal in the target"
    holds = screen_design(
        spec, {"source-1": ["S.", ".P", "#."], "target": ["S.", "..", "#P"]}, probe_state="r1c1"
    )
    fails = screen_design(
        spec, {"source-1": ["S#", "..", "#P"], "target": ["S.", ".#", ".P"]}, probe_state="r3c1"
    )
    by_name = {c.claim: c for c in holds.claims}
    assert by_name[claim].holds is True and "target optimal E/S" in by_name[claim].measured
    by_name = {c.claim: c for c in fails.claims}
    assert by_name[claim].holds is False and "target optimal S" in by_name[claim].measured


def test_the_spec_design_is_screened_with_the_paper_numbers():
    spec = load_spec(ROOT / "specs" / "set2.yaml")
    design = screen_design(spec)
    claims = {c.claim: c for c in design.claims}
    assert claims["action at the start"].holds is True  # South, from source-1
    # The paper's red-dot action East is not reproduced by today's design (DESIGN gap 5).
    assert claims["action at the red dot (both sources after their offsets)"].holds is False
    assert claims["history offsets at the start (source-1 / source-2)"].measured == "ε / (N2-1)"


def test_bad_arguments():
    spec = _one_task_spec()
    with pytest.raises(InvalidArgument, match="box"):
        enumerate_designs(spec, box=(0, 3))
    with pytest.raises(InvalidArgument, match="more than 25 cells"):
        enumerate_designs(spec, box=(6, 6))
    with pytest.raises(InvalidArgument, match="workers"):
        enumerate_designs(spec, box=(2, 2), workers=0)
    with pytest.raises(SpecError, match="unknown task 'tt'.*did you mean 't'"):
        enumerate_designs(spec, box=(2, 2), facts=[parse_fact({"free_cells": 2}, "x", "tt")])


def test_screened_offsets_are_the_exhaustive_optimum():
    """The screen's pruned search finds what psrverify.transfer.genetic.exhaustive_offset finds."""
    import numpy as np

    from psrverify.experiments.designs import screen_source, target_view
    from psrverify.psr.build import build_psr
    from psrverify.transfer.exhaustive import exhaustive_offset
    from psrverify.transfer.offsets import OffsetProblem
    from psrverify.transfer.projection import correlation, validating_matrix

    spec = load_spec(ROOT / "specs" / "set2.yaml")
    tests = tuple(spec.validating_tests)
    view = target_view(spec.target.maze.rows, ("r3c1", "r1c3", "r3c2"), spec.target.pocman, tests)
    chis = np.array(view.chi)
    for source in spec.sources:
        screen = screen_source(source.maze.rows, chis, source.pocman, tests, spec.genetic, 3)
        psr = build_psr(source.pomdp)
        problem = OffsetProblem.create(psr.to_float(), validating_matrix(source.pomdp, psr, tests), spec.genetic)
        for k, chi in enumerate(chis):
            best = exhaustive_offset(problem, chi, length=3, variant="product").best
            text = source.pomdp.describe(best.history) if best.history else "ε"
            assert screen.offsets[k] == text
            assert screen.similarity[k] == pytest.approx(best.fitness, rel=1e-12)
            assert screen.correlation[k] == pytest.approx(correlation(best.projection, chi), rel=1e-9)


def test_each_design_counts_its_uncovered_target_states(small_set2):
    from psrverify.experiments.coverage import offered_actions, uncovered_states
    from psrverify.pocman.mdp import solve_mdp

    spec, facts = small_set2
    out = designs_json(enumerate_designs(spec, box=(3, 2), facts=facts))
    params = {t.name: t.pocman for t in spec.tasks}
    for design in out["designs"]:
        # one design at a time, with sets (the screen counts every pick at once with bit masks)
        mdps = {name: solve_mdp(Maze(tuple(rows)), params[name]) for name, rows in design["tasks"].items()}
        offered = set().union(*(offered_actions(mdps[name]) for name in ("source-1", "source-2")))
        assert design["uncovered"] == len(uncovered_states(mdps["target"], offered))
    with_any = sum(1 for d in out["designs"] if d["uncovered"])
    assert out["uncovered_designs"] == {"with_uncovered": with_any, "of": len(out["designs"])}
    assert 0 < with_any < len(out["designs"])  # the count can go either way in this space


def test_the_spec_design_leaves_the_top_corridor_uncovered():
    # SET-2 (by hand): the target's top corridor r1c2, r1c3 needs West; the sources offer N, E, S.
    assert screen_design(load_spec(ROOT / "specs" / "set2.yaml")).uncovered == 2
