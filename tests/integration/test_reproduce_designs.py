"""``reproduce``'s design-sensitivity section: it appears (``--quick``), its counts are the sweep's,
its examples really hold / fail where it says, and a bad ``--designs`` file is refused up front."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console

from psrverify.experiments.design_section import design_section, read_designs
from psrverify.experiments.designs import enumerate_designs
from psrverify.errors import PsrVerifyError
from psrverify.pipeline import quick_reproduce_spec
from psrverify.report import design_markdown, render_design_section, representativeness
from psrverify.spec import load_spec
from psrverify.report.json import designs_json
from psrverify.schemas import validate

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "specs" / "examples" / "tiny-maze.yaml"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psrverify", *args], cwd=ROOT, capture_output=True, text=True, timeout=600
    )


def _verdict(design, claim, key):
    return next((c["holds"] for c in design[key] or () if c["claim"] == claim), None)


@pytest.mark.slow
def test_quick_reproduce_with_a_design_sweep_writes_the_section(tmp_path):
    out = tmp_path / "tiny"
    result = _run("reproduce", str(TINY), "--quick", "--design-box", "1x3", "--out", str(out), "--workers", "1", "--seed", "3")
    assert result.returncode == 0, result.stderr
    report = (out / "report.md").read_text()
    assert "## Design sensitivity: each claim over every design the spec's facts allow" in report
    assert "Which fact eliminated how many candidates" in report
    results = json.loads((out / "results.json").read_text())
    validate("reproduce", results)
    section = results["designs"]
    # The same sweep in this process (reproduce --quick uses the quick spec): the same section.
    spec = quick_reproduce_spec(load_spec(TINY))
    sweep = designs_json(enumerate_designs(spec, box=(1, 3), confirm=1, seed=3))
    assert section == json.loads(json.dumps(design_section(sweep, source="`--design-box 1x3`")))
    assert section["total_designs"] == sweep["total_designs"] > 0
    assert section["confirmation"]["sample"] == 1
    assert f"each claim over {sweep['total_designs']} designs in a 1x3 box" in result.stdout


@pytest.mark.slow
def test_reproduce_refuses_a_designs_file_of_another_spec_before_running(tmp_path):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({k: {} for k in ("enumerated", "consistent", "eliminated_by")} | {
        "spec": "set2", "box": "2x2", "total_designs": 0, "designs": [], "summary": []}))
    result = _run("reproduce", str(TINY), "--designs", str(other), "--out", str(tmp_path / "x"))
    assert result.returncode == 2
    assert "written for spec 'set2', not 'tiny-maze'" in result.stderr
    assert not (tmp_path / "x").exists()


def test_read_designs_checks_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(PsrVerifyError, match="holds a list"):
        read_designs(str(bad), "x", "0" * 64)
    bad.write_text("{not json")
    with pytest.raises(PsrVerifyError, match="is not JSON"):
        read_designs(str(bad), "x", "0" * 64)
    bad.write_text(json.dumps({"spec": "x", "box": "1x1"}))
    with pytest.raises(PsrVerifyError, match="lacks enumerated, consistent"):
        read_designs(str(bad), "x", "0" * 64)


def test_section_examples_counts_and_representativeness(corridor_spec):
    spec = load_spec(corridor_spec)
    data = designs_json(enumerate_designs(spec, box=(1, 3), confirm=4, seed=1))
    section = design_section(data, source="test")
    by_index = {d["index"]: d for d in data["designs"]}
    # Every example is a design where the claim really holds / fails, by what it says.
    assert section["examples"]
    for e in section["examples"]:
        for side, wanted in (("holds", True), ("fails", False)):
            if e[side] is not None:
                key = "confirmed" if e[f"{side}_judged_by"] == "confirmation" else "claims"
                assert _verdict(by_index[e[side]], e["claim"], key) is wanted
    drawn = {d["index"] for d in section["drawn"]}
    assert drawn <= {e[s] for e in section["examples"] for s in ("holds", "fails")}
    assert section["eliminated_by"] == data["eliminated_by"]
    rows = {r["claim"]: r for r in section["claims"]}
    ret = rows["validating-test transfer converges to the Q-learning return"]
    # screened by the return proxy (cells visible) on every design, and confirmed on the sample
    assert ret["screened"] is True and ret["of"] == data["total_designs"] and ret["confirmed_of"] == 4
    text = "\n".join(design_markdown(section))
    for n in drawn:
        assert f"Design {n} (" in text
        for rows_ in by_index[n]["tasks"].values():
            assert all(r in text for r in rows_)
    start = rows["screen: transferred action at the start is optimal in the target"]
    line = representativeness(section, "validating-test transfer converges to the Q-learning return",
                              "paper.validating_test_projection", False)
    assert line.startswith(f"fails in the spec's design; screen: holds in {ret['holds_in']} of {ret['of']}")
    assert "; confirmed: holds in " in line
    assert f"{ret['confirmed_holds_in']} of 4" in line
    screened = representativeness(section, start["claim"], "", True)
    assert f"screen: holds in {start['holds_in']} of {start['of']}" in screened
    assert representativeness(section, "no such claim") == ""
    console = Console(record=True, width=200)
    render_design_section(console, section)
    assert f"each claim over {data['total_designs']} designs in a 1x3 box" in console.export_text()
    assert design_markdown(None)[-1].startswith("Not run: give `reproduce --designs FILE`")
