"""The confirmation checkpoint (psrverify.experiments.designs.checkpoint): a sweep resumed from a
checkpoint gives the JSON of an uninterrupted one and reads, not recomputes, what it holds; an
interrupted sweep leaves a whole checkpoint of the designs finished; a checkpoint of another run
or a malformed one is refused with one message naming the file and the place."""

import json
import os

import pytest

from psrverify.errors import PsrVerifyError
from psrverify.executor import InProcessExecutor
from psrverify.experiments.designs import enumerate_designs
from psrverify.experiments.designs.checkpoint import FORMAT, checkpoint_key, open_checkpoint
from psrverify.facts import parse_fact
from psrverify.report.json import designs_json
from psrverify.spec import load_spec

FACTS = [{"free_cells": 3}, {"optimal_action": {"at": "start", "action": "E"}}]


@pytest.fixture(scope="module")
def spec(corridor_spec):
    return load_spec(corridor_spec)


def _key(corridor_spec, **changed):
    args = {"box": [2, 2], "seed": 2, "confirm": 3, "methods": ["paper"]}
    return checkpoint_key(corridor_spec, **{**args, **changed})


def _sweep(spec, checkpoint=None, progress=None):
    facts = [parse_fact({"sensors": ["W", "E"]}, "facts[0]")]
    facts += [parse_fact(f, f"target.facts[{i}]", "target") for i, f in enumerate(FACTS)]
    facts += [parse_fact({"free_cells": 3}, "source.facts[0]", "source")]
    return enumerate_designs(
        spec, box=(2, 2), facts=facts, executor=InProcessExecutor(), confirm=3, seed=2,
        checkpoint=checkpoint, confirm_progress=progress,
    )


def _comparable(data):
    data = dict(data)
    data.pop("seconds")
    data["confirmation"] = {k: v for k, v in data["confirmation"].items() if k != "resumed"}
    return data


@pytest.fixture(scope="module")
def full(spec, corridor_spec, tmp_path_factory):
    """An uninterrupted sweep, and the checkpoint it wrote."""
    path = tmp_path_factory.mktemp("checkpoint") / "full.json"
    data = designs_json(_sweep(spec, open_checkpoint(path, _key(corridor_spec))))
    return data, json.loads(path.read_text())


def test_the_checkpoint_holds_every_confirmed_design(full):
    data, saved = full
    assert saved["format"] == FORMAT and data["confirmation"]["resumed"] == 0
    confirmed = {d["index"]: d for d in data["designs"] if d["confirmed"] is not None}
    assert sorted(r["design"] for r in saved["designs"]) == sorted(confirmed) and len(confirmed) == 3
    for row in saved["designs"]:
        claims = confirmed[row["design"]]["confirmed"]
        assert [[c["claim"], c["holds"], c["measured"]] for c in claims] == row["claims"]


def test_a_resumed_sweep_reads_what_the_checkpoint_holds_and_writes_the_same_json(spec, corridor_spec, full, tmp_path):
    data, saved = full
    kept, *dropped = saved["designs"]
    # Plant a mark in the kept design's record: a resumed run must show it (read, not recomputed).
    planted = json.loads(json.dumps(kept))
    planted["claims"][0][2] = "PLANTED " + planted["claims"][0][2]
    path = tmp_path / "part.json"
    path.write_text(json.dumps({**saved, "designs": [planted]}))
    steps = []
    resumed = designs_json(_sweep(spec, open_checkpoint(path, _key(corridor_spec)), lambda done, total: steps.append(total)))
    assert resumed["confirmation"]["resumed"] == 1 and steps == [len(dropped)] * len(dropped)
    shown = next(d for d in resumed["designs"] if d["index"] == kept["design"])
    assert shown["confirmed"][0]["measured"].startswith("PLANTED ")
    shown["confirmed"][0]["measured"] = kept["claims"][0][2]
    assert _comparable(resumed) == _comparable(data)
    assert json.loads(path.read_text())["designs"] == sorted(
        [planted, *dropped], key=lambda r: r["design"]
    )  # the designs it confirmed were added, the planted one kept as read
    path.write_text(json.dumps({**saved}))
    again = designs_json(_sweep(spec, open_checkpoint(path, _key(corridor_spec)), lambda *a: pytest.fail("recomputed")))
    assert again["confirmation"]["resumed"] == 3 and _comparable(again) == _comparable(data)


def test_an_interrupted_sweep_leaves_a_whole_checkpoint_of_what_finished(spec, corridor_spec, full, tmp_path):
    path = tmp_path / "cut.json"

    def stop(done, total):
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _sweep(spec, open_checkpoint(path, _key(corridor_spec)), stop)
    left = json.loads(path.read_text())
    assert len(left["designs"]) == 1 and left["designs"][0] in full[1]["designs"]
    assert not [p for p in os.listdir(tmp_path) if p != "cut.json"]  # no temporary file left behind


@pytest.mark.parametrize("field, value", [("seed", 3), ("confirm", 4), ("methods", ["paper", "chosen tests"])])
def test_a_checkpoint_of_another_run_is_refused_naming_what_differs(corridor_spec, full, tmp_path, field, value):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(full[1]))
    with pytest.raises(PsrVerifyError, match=f"its {field} is .*this run's is") as err:
        open_checkpoint(path, _key(corridor_spec, **{field: value}))
    assert err.value.where == "--checkpoint"


def test_another_code_version_is_refused(corridor_spec, full, tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({**full[1], "key": {**full[1]["key"], "code_sha256": "0" * 64}}))
    with pytest.raises(PsrVerifyError, match="code_sha256"):
        open_checkpoint(path, _key(corridor_spec))


def _bad_designs(full, **record):
    row = {**full[1]["designs"][0], **record}
    return json.dumps({**full[1], "designs": [row]})


@pytest.mark.parametrize(
    "text, where, message",
    [
        (lambda f: "{", "--checkpoint", "not JSON"),
        (lambda f: "[1]", "--checkpoint", "not a confirmation checkpoint"),
        (lambda f: json.dumps({"format": "x"}), "--checkpoint", "format 'x'"),
        (lambda f: '{"format": "%s", "key": {}, "designs": [NaN]}' % FORMAT, "--checkpoint", "NaN"),
        (lambda f: "[" * 5000 + "]" * 5000, "--checkpoint", "nested too deeply|not a confirmation"),
        (lambda f: _bad_designs(f, design=-1), "designs[0].design", "integer >= 0"),
        (lambda f: _bad_designs(f, claims=[["c", "yes", "m"]]), "designs[0].claims[0]", "true|false|null"),
        (lambda f: _bad_designs(f, methods=[["paper", None, "x", [0, 1]]]), "designs[0].methods[0]", "mean"),
        (lambda f: _bad_designs(f, extra=1), "designs[0]", "keys design, claims, methods"),
    ],
)
def test_a_malformed_checkpoint_is_refused_with_its_place(corridor_spec, full, tmp_path, text, where, message):
    path = tmp_path / "bad.json"
    path.write_text(text(full))
    with pytest.raises(PsrVerifyError, match=message) as err:
        open_checkpoint(path, _key(corridor_spec))
    assert where in err.value.where


def test_unreadable_checkpoints_are_refused(corridor_spec, tmp_path):
    (tmp_path / "bytes.json").write_bytes(b"\xff\xfe{")
    os.mkfifo(tmp_path / "pipe.json")
    for name, message in (("bytes.json", "not UTF-8"), ("pipe.json", "regular file"), (".", "regular file")):
        with pytest.raises(PsrVerifyError, match=message):
            open_checkpoint(tmp_path / name, _key(corridor_spec))
    with pytest.raises(PsrVerifyError, match="does not exist"):
        open_checkpoint(tmp_path / "missing" / "c.json", _key(corridor_spec))


def test_records_outside_the_sample_are_refused(spec, corridor_spec, full, tmp_path):
    path = tmp_path / "c.json"
    path.write_text(_bad_designs(full, design=10**9))
    with pytest.raises(PsrVerifyError, match="not in this run's sample"):
        _sweep(spec, open_checkpoint(path, _key(corridor_spec)))
