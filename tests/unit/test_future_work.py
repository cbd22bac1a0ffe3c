"""The future-work section and the per-method rates (psrverify.experiments.future_work,
DesignSweep.method_rows): every method on the spec's design on one training, the rates over
confirmed designs recounted from the designs one by one, with their Wilson intervals."""

import numpy as np
import pytest
from rich.console import Console

from psrverify.experiments.design_section import design_section
from psrverify.experiments.designs import enumerate_designs
from psrverify.experiments.future_work import method_rates, run_future_work, with_design_rates
from psrverify.experiments.methods import METHODS, PAPER
from psrverify.experiments.setup import prepare
from psrverify.facts import parse_fact
from psrverify.report.figures import _save
from psrverify.report.future_work import (
    FIGURE_STEM,
    future_work_figure,
    future_work_has_figure,
    future_work_markdown,
    render_future_work,
)
from psrverify.report.json import designs_json
from psrverify.spec import load_spec
from psrverify.stats import wilson_interval

BELIEF = next(m for m in METHODS if m.name == "belief offsets")


@pytest.fixture(scope="module")
def spec(corridor_spec):
    return load_spec(corridor_spec)


@pytest.fixture(scope="module")
def sweep(spec):
    facts = [parse_fact({"free_cells": 3}, "f", "target"), parse_fact({"free_cells": 2}, "g", "source")]
    return enumerate_designs(spec, box=(1, 3), facts=facts, confirm=4, seed=2, methods=(PAPER, BELIEF))


def test_method_rows_recount_the_confirmed_designs(sweep):
    data = designs_json(sweep)
    rows = {r["method"]: r for r in data["methods"]}
    assert list(rows) == ["paper", "belief offsets"]
    confirmed = [d for d in data["designs"] if d["confirmed"] is not None]
    assert len(confirmed) == 4
    for name, row in rows.items():
        verdicts = [o["converged"] for d in confirmed for o in d["methods"] if o["method"] == name]
        judged = [v for v in verdicts if v is not None]
        assert (row["converged_in"], row["of"]) == (sum(judged), len(judged))
        assert row["interval95"] == list(wilson_interval(sum(judged), len(judged)))
    # the paper's method's verdict is the confirmed return claim of the same design
    for d in confirmed:
        claim = next(c["holds"] for c in d["confirmed"] if c["claim"].startswith("validating-test transfer converges"))
        assert d["methods"][0]["method"] == "paper" and d["methods"][0]["converged"] is claim
    assert rows["belief offsets"]["offsets"] == "belief" and rows["paper"]["offsets"] == "history"


def test_no_methods_without_confirmation(spec):
    facts = [parse_fact({"free_cells": 3}, "f", "target")]
    data = designs_json(enumerate_designs(spec, box=(1, 3), facts=facts, confirm=0, methods=(PAPER, BELIEF)))
    assert data["methods"] == []


def test_the_section_on_the_spec_design_and_over_designs(spec, sweep):
    setup = prepare(spec)
    fw = run_future_work(spec, setup, seed=np.random.SeedSequence(1), methods=(PAPER, BELIEF))
    assert [r.method.name for r in fw.methods] == ["paper", "belief offsets"]
    assert all(r.transfer is not None and r.transfer.trials == setup.experiment.trials for r in fw.methods)
    assert fw.q_learning is not None and all(r.designs is None for r in fw.methods)
    again = run_future_work(spec, setup, seed=np.random.SeedSequence(1), methods=(PAPER, BELIEF))
    assert [r.transfer for r in again.methods] == [r.transfer for r in fw.methods]  # same seed, same result
    section = design_section(designs_json(sweep), source="test")
    rated = with_design_rates(fw, section)
    rates = method_rates(section)
    assert rated is not None and rated.designs_total == sweep.total
    for r in rated.methods:
        assert r.designs == rates[r.method.name]
    lines = "\n".join(future_work_markdown(rated))
    assert "## The paper's future work" in lines and "95% CI" in lines and "validating tests: (E3-1), (W1-1)" in lines
    console = Console(record=True, width=200)
    render_future_work(console, rated)
    assert "belief offsets" in console.export_text()
    figures: dict[str, bytes] = {}
    future_work_figure(rated, figures, _save)
    assert set(figures) == {f"{FIGURE_STEM}.png", f"{FIGURE_STEM}.pdf", f"{FIGURE_STEM}.svg"}
    assert future_work_has_figure(rated) and not future_work_has_figure(fw) and not future_work_has_figure(None)
    assert future_work_markdown(None)[-1].startswith("Not run")
    unrated: dict[str, bytes] = {}
    future_work_figure(fw, unrated, _save)
    assert unrated == {}
