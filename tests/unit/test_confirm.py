"""Confirmation of design claims with the real pipeline (psrverify.experiments.confirm): a design
where a claim holds and one where it fails, the same results on any executor, and the sweep's
JSON (summary counts, confirmed designs) against the designs one by one."""


import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.executor import DaskExecutor, InProcessExecutor, LocalExecutor
from psrverify.experiments.confirm import (
    ConfirmBase,
    confirm_designs,
    confirm_jobs,
    design_setup,
    sample_indices,
)
from psrverify.experiments.designs import CLAIM_START, enumerate_designs
from psrverify.experiments.methods import PAPER, TransferMethod
from psrverify.experiments.setup import prepare
from psrverify.facts import parse_fact
from psrverify.spec import load_spec
from psrverify.report.json import designs_json

RETURN = "validating-test transfer converges to the Q-learning return"


@pytest.fixture(scope="module")
def spec(corridor_spec):
    return load_spec(corridor_spec)


@pytest.fixture(scope="module")
def base(spec):
    return ConfirmBase.from_spec(spec, prepare(spec))


SAME = ((("source", ("S.P",)), ("target", ("S.P",))), "r1c2")  # pellet east in both
MIRRORED = ((("source", ("S.P",)), ("target", ("P.S",))), "r1c2")  # the target's pellet is west


def _confirm(base, designs, executor):
    optimal = [(("E",), ("E",)), (("W",), ("W",))][: len(designs)]
    return confirm_designs(
        base, designs, optimal, seed=np.random.SeedSequence(6), screened={"start": CLAIM_START, "probe": "probe"},
        executor=executor,
    )


def test_claim_holds_in_one_design_and_fails_in_another(base):
    same, mirrored = _confirm(base, [SAME, MIRRORED], InProcessExecutor())
    a = {c: (h, m) for c, h, m in same.claims}
    b = {c: (h, m) for c, h, m in mirrored.claims}
    # The source goes east; east is optimal in the first target and wrong in the mirrored one.
    assert a[CLAIM_START][0] is True and a[CLAIM_START][1].startswith("E from source")
    assert b[CLAIM_START][0] is False and "target optimal W" in b[CLAIM_START][1]
    # The return claim follows: transfer reaches the pellet in the first, never in the second
    # (it pushes east into the wall for all 20 steps).
    assert a[RETURN][0] is True
    assert b[RETURN][0] is False
    assert mirrored.returns["validating"].mean == -20.0
    assert mirrored.returns["target_q_learning"].mean > 0
    assert same.returns["validating"].trials == 2 and same.returns["validating"].episodes == 4


@pytest.fixture(scope="module")
def two_methods(spec):
    return ConfirmBase.from_spec(spec, prepare(spec), (PAPER, TransferMethod("belief offsets", offsets="belief")))


def test_one_and_two_workers_give_identical_confirmations(two_methods):
    one = _confirm(two_methods, [SAME, MIRRORED], InProcessExecutor())
    two = _confirm(two_methods, [SAME, MIRRORED], LocalExecutor(2))
    assert one == two
    for a, b in zip(one, two):
        assert [(o.trial, o.returns, o.methods) for o in a.trials] == [(o.trial, o.returns, o.methods) for o in b.trials]


def test_every_method_is_measured_on_the_same_training_and_judged(two_methods):
    same, mirrored = _confirm(two_methods, [SAME, MIRRORED], InProcessExecutor())
    for design in (same, mirrored):
        assert set(design.methods) == set(design.converged) == {"paper", "belief offsets"}
        # The paper's method is the "validating" return, trial by trial.
        assert design.methods["paper"] == design.returns["validating"]
        assert all(o.methods["paper"] == o.returns["validating"] for o in design.trials)
        assert [o.trial for o in design.trials] == [0, 1]
        assert design.methods["belief offsets"].trials == 2 and design.methods["belief offsets"].episodes == 4
        # The claims table's convergence verdict: the intervals of transfer and Q-learning overlap.
        claim = {c: h for c, h, _ in design.claims}[RETURN]
        assert design.converged["paper"] is claim
        for name, summary in design.methods.items():
            q = design.returns["target_q_learning"]
            overlap = summary.ci95[1] >= q.ci95[0] and q.ci95[1] >= summary.ci95[0]
            assert design.converged[name] is overlap
    # In the mirrored target every method pushes east (both sources' pellet is east): -20 a trial.
    assert mirrored.methods["belief offsets"].mean == -20.0


def test_methods_must_start_with_the_papers(spec):
    setup = prepare(spec)
    with pytest.raises(InvalidArgument, match="first method must be the paper's"):
        ConfirmBase.from_spec(spec, setup, (TransferMethod("belief", offsets="belief"),))
    with pytest.raises(InvalidArgument, match="distinct"):
        ConfirmBase.from_spec(spec, setup, (PAPER, PAPER))


def test_design_setup_replaces_mazes_and_checks_names(base):
    setup = design_setup(base, MIRRORED[0], "r1c2")
    assert setup.target.pomdp.n_states == 3 and setup.probe_state == "r1c2"
    assert setup.target.pomdp is not base.setup.target.pomdp
    assert setup.sources[0].pomdp.states == base.setup.sources[0].pomdp.states
    with pytest.raises(InvalidArgument, match="tasks the spec does not have: nope"):
        design_setup(base, (("nope", ("SP",)),), None)
    with pytest.raises(InvalidArgument, match="probe state 'r9c9'"):
        design_setup(base, MIRRORED[0], "r9c9")


def test_jobs_have_their_own_seeds_and_sampling_is_uniform_without_replacement():
    jobs = confirm_jobs([SAME, MIRRORED], 3, np.random.SeedSequence(1), methods=2)
    assert [(j.design, j.trials, len(j.methods)) for j in jobs] == [(0, 3, 2), (1, 3, 2)]
    seqs = [s for j in jobs for s in (*j.train, j.references, j.decisions, *j.methods)]
    assert len({tuple(s.generate_state(2)) for s in seqs}) == 14
    # Training seeds are the per-trial ones of the one-job-per-trial layout: the same Q-functions.
    design0 = np.random.SeedSequence(1).spawn(2)[0]
    assert [tuple(s.spawn_key) for s in jobs[0].train] == [tuple(t.spawn(2)[0].spawn_key) for t in design0.spawn(3)]
    drawn = sample_indices(100, 7, np.random.default_rng(0))
    assert len(set(drawn)) == 7 and list(drawn) == sorted(drawn) and all(0 <= i < 100 for i in drawn)
    assert sample_indices(3, 10, np.random.default_rng(0)) == (0, 1, 2)
    assert sample_indices(10, 0, np.random.default_rng(0)) == ()
    with pytest.raises(InvalidArgument, match=">= 0"):
        sample_indices(10, -1, np.random.default_rng(0))
    with pytest.raises(InvalidArgument, match="at least 1 trial"):
        confirm_jobs([SAME], 0, np.random.SeedSequence(1))


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as local:
        yield local


FACTS = [
    {"free_cells": 3},
    {"optimal_action": {"at": "start", "action": "E"}},
]


def _sweep(spec, executor, confirm=3, seed=2):
    facts = [parse_fact({"sensors": ["W", "E"]}, "facts[0]")]
    facts += [parse_fact(f, f"target.facts[{i}]", "target") for i, f in enumerate(FACTS)]
    facts += [parse_fact({"free_cells": 3}, "source.facts[0]", "source")]
    return enumerate_designs(spec, box=(2, 2), facts=facts, executor=executor, confirm=confirm, seed=seed)


def test_confirmation_is_the_same_locally_and_on_dask(spec, cluster):
    from distributed import Client

    local = designs_json(_sweep(spec, LocalExecutor(2)))
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        remote = designs_json(_sweep(spec, DaskExecutor(client=client)))
    local.pop("seconds")
    remote.pop("seconds")
    assert local == remote
    assert local["confirmation"]["sample"] == 3


def test_sweep_json_counts_the_confirmed_designs(spec):
    sweep = _sweep(spec, InProcessExecutor(), confirm=4)
    data = designs_json(sweep)
    confirmed = [d for d in data["designs"] if d["confirmed"] is not None]
    assert len(confirmed) == 4 == data["confirmation"]["sample"]
    assert data["total_designs"] >= 4
    assert len({d["index"] for d in data["designs"]}) == len(data["designs"])
    rows = {r["claim"]: r for r in data["summary"]}
    for claim, row in rows.items():
        verdicts = [c["holds"] for d in confirmed for c in d["confirmed"] if c["claim"] == claim]
        judged = [v for v in verdicts if v is not None]
        assert row["confirmed_of"] == len(judged)
        assert row["confirmed_holds_in"] == sum(judged)
    core = next(name for name in rows if name.startswith("core-test projection"))
    assert rows[core]["screened"] is False and rows[core]["holds_in"] is None and rows[core]["of"] is None
    # The return claim is screened by the proxy (the cells visible) on every design, and compared.
    for claim in (CLAIM_START, RETURN):
        assert rows[claim]["screened"] is True and rows[claim]["of"] == data["total_designs"]
        # The screen's verdict of each confirmed design is the one it has in the listed designs.
        agree = sum(
            next(c["holds"] for c in d["claims"] if c["claim"] == claim)
            == next(c["holds"] for c in d["confirmed"] if c["claim"] == claim)
            for d in confirmed
        )
        assert rows[claim]["agree"] == agree and rows[claim]["compared"] == 4
    assert data["spec_design"]["tasks"] == {"source": ["S.P"], "target": ["S.P"]}
    assert rows[CLAIM_START]["spec_design"] is True
    # The sample depends on the seed, and --confirm 0 confirms nothing.
    none = designs_json(_sweep(spec, InProcessExecutor(), confirm=0))
    assert none["confirmation"] is None and all(d["confirmed"] is None for d in none["designs"])
    assert any("--confirm 0" in line for line in none["not_done"])
    assert none["summary"][0]["confirmed_of"] is None


def test_sampled_designs_beyond_the_listed_ones_are_reported(spec):
    facts = [parse_fact({"free_cells": 3}, "f", "target"), parse_fact({"free_cells": 3}, "g", "source")]
    data = designs_json(enumerate_designs(
        spec, box=(2, 2), facts=facts, executor=InProcessExecutor(), confirm=2, seed=3, max_listed=1
    ))
    assert data["total_designs"] > 3
    assert data["designs"][0]["index"] == 0 and data["listed_designs"] in (2, 3)
    assert [d["index"] for d in data["designs"]] == sorted(d["index"] for d in data["designs"])
    assert sum(d["confirmed"] is not None for d in data["designs"]) == 2


def test_bad_confirm_argument(spec):
    with pytest.raises(InvalidArgument, match="confirm must be an integer >= 0"):
        enumerate_designs(spec, box=(1, 3), confirm=-1)
    with pytest.raises(InvalidArgument, match="seed"):
        enumerate_designs(spec, box=(1, 3), confirm=1, seed=-2)



def test_the_set2_setup_pickles_with_plain_pickle():
    """Local workers started with spawn (macOS, Windows) get the setup by plain pickle, not
    cloudpickle: the spec's read-only ``paper:`` block must not travel as a mappingproxy."""
    import pickle
    from pathlib import Path

    spec = load_spec(Path(__file__).resolve().parents[2] / "specs" / "set2.yaml")
    base = ConfirmBase.from_spec(spec, prepare(spec))
    again = pickle.loads(pickle.dumps(base))
    assert again.setup.paper == base.setup.paper and tuple(again.setup.paper["offsets"]["start"]) == ("(N0-1)", "(E2-1)")
