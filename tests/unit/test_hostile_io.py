"""The bounded reader, saved PSRs under limits, error lines and report escaping (issue 22)."""

import json
import os
import re
import threading
from fractions import Fraction as F

import numpy as np
import pytest

from psrverify import cassandra
from psrverify.cli.common import MAX_ERROR_LINE, error_line
from psrverify.errors import CassandraError, LimitExceeded, ModelError, PsrVerifyError
from psrverify.io import check_output, read_bounded, read_json
from psrverify.limits import Limits, using
from psrverify.pomdp import from_arrays
from psrverify.psr import io as psr_io
from psrverify.psr.build import build_psr
from psrverify.psr.io import load_psr, load_psr_arrays, save_psr
from psrverify.report.markdown import design_markdown, md_code, md_code_block, md_table, md_text

HOSTILE = '<img src=x onerror=alert(1)> | [link](javascript:alert(1)) `code` &amp;\n# heading'


def _sensor():
    return from_arrays("sensor", [[[0, 1], [1, 0]]], [[[F(1, 3), F(2, 3)], [F(2, 3), F(1, 3)]]], [1, 0])


def _in_thread(fn, timeout=10.0):
    """``fn()``'s exception (or None), failing the test if it blocks."""
    outcome: list[BaseException | None] = []

    def target():
        try:
            fn()
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            outcome.append(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout)
    assert outcome, "blocked"
    return outcome[0]


# ---------------------------------------------------------------- read_bounded
def test_read_bounded_reads_a_regular_file_and_follows_symlinks(tmp_path):
    (tmp_path / "a.json").write_bytes(b"12345")
    (tmp_path / "link.json").symlink_to(tmp_path / "a.json")
    assert read_bounded(tmp_path / "link.json", limit=5) == b"12345"


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: "/dev/zero", "is a character device; expected a regular file"),
        (lambda tmp: os.symlink("/dev/zero", tmp / "z.json") or tmp / "z.json", "is a character device"),
        (lambda tmp: os.mkfifo(tmp / "p.json") or tmp / "p.json", "is a FIFO (named pipe); expected a regular file"),
        (lambda tmp: tmp, "is a directory"),
        (lambda tmp: tmp / "missing.json", "cannot read: no such file"),
        (lambda tmp: (tmp / "big").write_bytes(b"x" * 11) and tmp / "big", "has 11 bytes, more than the 10 bytes"),
    ],
)
def test_read_bounded_refuses_at_once_naming_the_flag(tmp_path, make, needle):
    path = make(tmp_path)
    error = _in_thread(lambda: read_bounded(path, limit=10, flag="--psr"))
    assert isinstance(error, PsrVerifyError) and needle in str(error)
    assert str(error).startswith(f"--psr {path}: ")


def test_read_bounded_stops_a_file_that_is_longer_than_its_stat_says():
    # /proc files are regular with st_size 0: the cap is kept while reading, not only by stat
    with pytest.raises(PsrVerifyError, match="grew past the 10 bytes"):
        read_bounded("/proc/self/status", limit=10)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b'{"a": "\xff"}', "is not UTF-8 text (invalid start byte at byte 7); expected JSON"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"a": NaN}', "is not JSON (NaN is not a JSON number)"),
        (b'{"a": ', "is not JSON ("),
    ],
)
def test_read_json_turns_every_bad_file_into_one_error(tmp_path, data, needle):
    path = tmp_path / "x.json"
    path.write_bytes(data)
    with pytest.raises(ModelError) as err:
        read_json(path, flag="--psr", error=ModelError)
    assert needle in str(err.value) and len(str(err.value)) < 400


def test_check_output_refuses_a_fifo_but_not_a_device_or_stdout(tmp_path):
    os.mkfifo(tmp_path / "out.json")
    error = _in_thread(lambda: check_output(tmp_path / "out.json", flag="--json"))
    assert isinstance(error, PsrVerifyError) and "is a FIFO (named pipe), which blocks" in str(error)
    check_output("/dev/null", flag="--json")
    check_output("-", flag="--json")


# ------------------------------------------------------------------ saved PSRs
def test_max_entries_is_checked_from_the_header_before_any_number(tmp_path):
    path = tmp_path / "p.json"
    save_psr(build_psr(_sensor()), path)
    doc = json.loads(path.read_text())
    doc["M"][0][0][0][0] = "not a number"  # would be refused if the numbers were read first
    path.write_text(json.dumps(doc))
    entries = 2 + 1 * 2 * (2 * 2 + 2)
    with using(Limits(max_entries=entries - 1)), pytest.raises(LimitExceeded) as err:
        load_psr(path, flag="--psr")
    assert f"the saved PSR's {entries} exact entries" in str(err.value) and "--max-entries" in str(err.value)
    with using(Limits(max_entries=entries)), pytest.raises(ModelError, match=r"M\[0\]\[0\]\[0\]\[0\]"):
        load_psr(path, flag="--psr")


def test_saved_arrays_read_back_bounded_and_without_pickles(tmp_path, monkeypatch):
    psr = build_psr(_sensor())
    save_psr(psr, tmp_path / "p.json")
    arrays = load_psr_arrays(tmp_path / "p.npz")
    assert np.array_equal(arrays["M"], psr.to_float().M) and np.array_equal(arrays["initial"], psr.to_float().initial)
    monkeypatch.setattr(psr_io, "MAX_NPZ_BYTES", 100)
    with pytest.raises(ModelError, match="more than the 100 bytes"):
        load_psr_arrays(tmp_path / "p.npz")
    os.mkfifo(tmp_path / "fifo.npz")
    error = _in_thread(lambda: load_psr_arrays(tmp_path / "fifo.npz"))
    assert isinstance(error, ModelError) and "FIFO" in str(error)
    (tmp_path / "fake.npz").write_bytes(b"PK not a zip")
    monkeypatch.undo()
    with pytest.raises(ModelError, match="not the .npz a saved PSR writes"):
        load_psr_arrays(tmp_path / "fake.npz")


def test_save_psr_never_writes_the_arrays_over_the_json(tmp_path):
    with pytest.raises(PsrVerifyError, match="cannot be named .npz"):
        save_psr(build_psr(_sensor()), tmp_path / "p.npz")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------- what errors say
def test_error_line_keeps_the_place_and_the_end_in_300_characters():
    line = error_line("value " + "xy " * 50_000 + "expected a name", "spec.yaml:3: paper.claims[0].note")
    assert len(line) == MAX_ERROR_LINE
    assert line.startswith("psrverify: error: spec.yaml:3: paper.claims[0].note: value xy xy")
    assert "..." in line and line.endswith("xy expected a name")


def test_error_line_cuts_long_paths_and_hashes_first_keeping_the_words_between():
    digest, path = "ab" * 32, "/tmp/" + "deep/" * 30 + "run.json"
    line = error_line(f"{path!r} was written by another run: its spec_sha256 is {digest}, this run's is {digest}", "--checkpoint")
    assert len(line) <= MAX_ERROR_LINE and "was written by another run: its spec_sha256 is abab" in line
    assert "this run's is " + digest[:14] + "..." in line and line.endswith(digest[-20:])


def test_error_line_cuts_a_huge_place_and_escapes_control_characters():
    line = error_line("bad\n\x1b[31mred", "/" + "d" * 5000 + "/spec.yaml")
    assert len(line) <= MAX_ERROR_LINE and "\n" not in line and "\x1b" not in line
    assert line.endswith("/spec.yaml: bad\\n\\x1b[31mred")
    assert error_line("short", "here") == "psrverify: error: here: short"


def test_a_file_that_is_no_pomdp_is_named_so_without_its_content():
    secret = "ghp_" + "S3cr3t" * 10
    with pytest.raises(CassandraError) as err:
        cassandra.loads(f"\n# a comment\n{secret}\nmore words\n", source="key.txt")
    message = str(err.value)
    assert message.startswith("key.txt:3: not a .POMDP file") and "ghp_" not in message and "S3cr" not in message
    with pytest.raises(CassandraError, match="unknown section 'discont:'; did you mean 'discount'"):
        cassandra.loads("discont: 0.9\n", source="typo.POMDP")  # a typo is still named


# ---------------------------------------------------------------- report.md
def test_md_text_leaves_no_tag_link_code_cell_or_block_from_input():
    text = md_text(HOSTILE)
    assert "<" not in text and ">" not in text and "\n" not in text
    assert "&lt;img src=x onerror=alert(1)&gt;" in text and "&amp;amp;" in text
    assert not re.search(r"(?<!\\)\]\(", text) and "[link\\](" in text  # no link
    assert "\\`code\\`" in text and " \\| " in text


def test_md_table_keeps_one_cell_per_value_whatever_it_holds():
    table = md_table(["name", "value"], [[HOSTILE, "a|b"]])
    row = table.splitlines()[2]
    assert row.count(" | ") == 1 and "<img" not in row and row.endswith("a\\|b |")


def test_code_spans_and_blocks_cannot_be_closed_by_their_content():
    assert md_code("a ``` b") == "````a ``` b````"
    block = md_code_block(["#.#", "``` <script>"])
    assert block[0] == block[-1] == "````" and block[1:-1] == ["#.#", "``` <script>"]


def test_design_section_escapes_every_string_from_the_designs_json():
    row = {"claim": HOSTILE, "spec_design": True, "screened": True, "holds_in": 1, "of": 2,
           "confirmed_holds_in": None, "confirmed_of": None, "agree": None, "compared": None}
    section = {
        "claims": [row], "total_designs": "<b>9</b>", "box": "3x3", "source": "`<x>.json`",
        "screen": {"offsets": "<i>exhaustive</i>", "source_policy": "QMDP"}, "confirmation": None,
        "consistent": {"<t>": 1}, "eliminated_by": {"<t>": {"<fact>": 2}}, "enumerated": {"<t>": 3},
        "drawn": [{"index": 0, "probe_state": "<p>", "tasks": {"target": ["#S.P#", "```<img>"]}}],
        "examples": [{"claim": HOSTILE, "holds": 0, "holds_judged_by": "<screen>", "fails": None}],
        "not_done": ["<u>later</u>"],
    }
    lines = design_markdown(section)
    outside_code = [line.replace("`<x>.json`", "") for line in lines if not line.startswith(("`", "#S", "target"))]
    assert not any("<" in line or ">" in line for line in outside_code), [x for x in outside_code if "<" in x]
    assert "(from `<x>.json`)" in "\n".join(lines)  # the source stays a code span: literal there
    fences = [line for line in lines if line.startswith("````")]
    assert len(fences) == 2


def test_specs_and_pomdp_files_are_read_bounded(tmp_path, monkeypatch, pomdp_files):
    import psrverify.cassandra as cassandra_module
    import psrverify.yamlnodes as yamlnodes
    from psrverify.spec import load_model

    tiger = pomdp_files / "tiger.aaai.POMDP"
    monkeypatch.setattr(cassandra_module, "MAX_POMDP_BYTES", 100)
    with pytest.raises(CassandraError, match=r"cannot read the file: has \d+ bytes, more than the 100 bytes"):
        cassandra.load(tiger)
    spec = tmp_path / "s.yaml"
    spec.write_text(f"tasks:\n  - name: t\n    pomdp_file: {tiger}\n")
    monkeypatch.setattr(yamlnodes, "MAX_SPEC_BYTES", 10)
    with pytest.raises(PsrVerifyError, match=r"has \d+ bytes, more than the 10 bytes") as err:
        load_model(spec)
    assert err.value.where == str(spec)


def test_a_huge_header_is_refused_before_the_arrays_are_parsed(tmp_path):
    path = tmp_path / "p.json"
    save_psr(build_psr(_sensor()), path)
    text = path.read_text().replace('"rank": 2', '"rank": 100000')
    path.write_text(text[: text.index('"M"') + 10])  # the arrays cut off: the full parse would say "not JSON"
    with pytest.raises(LimitExceeded, match="the saved PSR's 20000300000 exact entries"):
        load_psr(path, flag="--psr")
    path.write_text(text[: text.index('"M"') + 10].replace('"rank": 100000', '"rank": 2'))
    with pytest.raises(ModelError, match="is not JSON"):
        load_psr(path, flag="--psr")


def test_an_internal_error_summary_is_bounded_too(capsys):
    from psrverify.cli.common import internal_error

    assert internal_error(ValueError("v" * 10_000 + " the end")) == 3
    first = capsys.readouterr().err.splitlines()[0]
    assert len(first) <= MAX_ERROR_LINE and first.startswith("psrverify: internal error (a bug, please report it): ValueError")


def test_a_compressed_npz_that_would_unpack_past_the_cap_is_refused_unread(tmp_path):
    import io as bytes_io
    import zipfile

    buffer = bytes_io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        with archive.open("M.npy", "w", force_zip64=True) as member:
            for _ in range(300):
                member.write(bytes(1 << 20))  # 300 MiB of zeros, a few hundred KB packed
    (tmp_path / "bomb.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ModelError, match=r"unpacks to 314572800 bytes, more than the 268435456 bytes"):
        load_psr_arrays(tmp_path / "bomb.npz")
