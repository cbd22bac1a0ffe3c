"""Atomic writes: a failure leaves the old file (or none), never half of a new one."""

import json
import os

import pytest

from psrverify import io as io_module
from psrverify import report
from psrverify.errors import PsrVerifyError


def test_atomic_write_replaces_whole_file(tmp_path):
    path = tmp_path / "r.json"
    report.write_json_atomic(path, {"a": 1, "nan": float("nan"), "inf": float("inf")})
    assert json.loads(path.read_text()) == {"a": 1, "nan": None, "inf": "inf"}
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    from psrverify.io import current_umask

    return current_umask()


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "report.md"
    path.write_text("old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(io_module.os, "replace", broken_replace)
    with pytest.raises(PsrVerifyError, match="report.md: cannot write: disk full"):
        report.write_text_atomic(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.md"]


def test_reproduce_folder_writes_nothing_when_rendering_fails(tmp_path, monkeypatch):
    class Broken:
        def to_dict(self):
            return {}

    def boom(result):
        raise RuntimeError("matplotlib failed")

    monkeypatch.setattr(report, "reproduce_markdown", lambda result, info: "# x\n")
    monkeypatch.setattr(report, "reproduce_dat_files", lambda result: {"simi.dat": "S $A$\n"})
    monkeypatch.setattr(report, "reproduce_figures", boom)
    with pytest.raises(RuntimeError):
        report.write_reproduce_folder(tmp_path / "out", Broken())
    assert not (tmp_path / "out").exists()
