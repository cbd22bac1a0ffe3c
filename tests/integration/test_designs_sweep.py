"""The design sweep end to end on a small spec file: load, enumerate with 2 workers, render."""

from pathlib import Path

import yaml
from rich.console import Console

from psrverify.experiments.designs import enumerate_designs
from psrverify.facts import check_facts, parse_fact
from psrverify.report import render_designs, render_facts
from psrverify.spec import load_spec
from psrverify.report.json import designs_json

ROOT = Path(__file__).resolve().parents[2]

SPEC = """\
name: corridors
pocman: {sensors: [N, W]}
tasks:
  - name: source-1
    role: source
    maze: |
      S.P
  - name: target
    role: target
    maze: |
      S.
      .P
validating_tests:
  - (E1-1)
  - (S2-1)
probe_state: r2c1
experiment: {exhaustive_length: 2}
"""

FACTS = """\
facts:
  - sensors: [N, W]
tasks:
  - name: source-1
    facts:
      - free_cells: 3
      - offset_leads_to: {history: "(E1-1)", then_optimal: E}
  - name: target
    facts:
      - free_cells: 4
      - optimal_action: {at: start, action: E}
      - optimal_action: {at: probe, action: E}
"""


def _facts():
    raw = yaml.safe_load(FACTS)
    out = [parse_fact(f, f"facts[{i}]") for i, f in enumerate(raw["facts"])]
    for t in raw["tasks"]:
        out += [parse_fact(f, f"{t['name']}.facts[{i}]", t["name"]) for i, f in enumerate(t["facts"])]
    return out


def test_sweep_of_a_spec_file(tmp_path):
    path = tmp_path / "corridors.yaml"
    path.write_text(SPEC)
    spec = load_spec(path)
    facts = _facts()
    # The spec's own design satisfies its facts.
    assert all(r.holds for r in check_facts(spec, facts))
    sweep = enumerate_designs(spec, box=(2, 3), facts=facts, workers=2)
    data = designs_json(sweep)
    rows = {"source-1": ["S.P"], "target": ["S.", ".P"]}
    assert any({k: d["tasks"][k] for k in rows} == rows for d in data["designs"])
    assert data["total_designs"] == len(data["designs"]) > 0
    console = Console(record=True, width=160)
    render_facts(console, check_facts(spec, facts))
    render_designs(console, sweep)
    text = console.export_text()
    assert "every maze in a 2x3 box" in text
    assert f"claims over {data['total_designs']} designs" in text
    assert "optimal_action {at: probe, action: E}" in text
