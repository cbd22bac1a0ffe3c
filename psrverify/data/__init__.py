"""The models shipped with psrverify, as package data: the paper's specs (``set1``, ``set2``,
``rotated``), the examples (``tiny-maze``, ``tiger-explicit``, ``tiger-file``,
``set2-corridor-sources``) and the third-party ``.POMDP`` files (``tiger.aaai``, ``hallway``,
``network``, ... with their LICENSE and SOURCES.md).

Every command that reads a model takes a shipped model by its name where no such file exists,
from any folder after ``pip install``: ``psrverify check set2``, ``psrverify check
tiger.aaai``, ``psrverify equivalent set2:target set2:source-1``. In Python,
:func:`path` gives the file (``psrverify.data.path("tiger.aaai")``) and :func:`names` lists them.
A source checkout keeps ``specs/`` and ``data/pomdp-files/`` as links to these folders.
"""

from __future__ import annotations

import os
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

from psrverify.errors import PsrVerifyError, did_you_mean

__all__ = ["root", "names", "path", "resolve"]

_FOLDERS = ("specs", "specs/examples", "pomdp-files")
_SUFFIXES = (".yaml", ".yml", ".pomdp")


def root() -> Path:
    """The folder of the shipped files (a regular install keeps them on disk)."""
    return Path(str(files(__name__)))


@lru_cache(maxsize=1)
def _index() -> dict[str, Path]:
    """Shipped name -> file: each file by its stem (``set2``, ``tiger.aaai``) and its file name."""
    out: dict[str, Path] = {}
    for folder in _FOLDERS:
        base = root() / folder
        if not base.is_dir():
            continue
        for entry in sorted(base.iterdir()):
            if entry.is_file() and entry.suffix.lower() in _SUFFIXES:
                out.setdefault(entry.stem, entry)
                out.setdefault(entry.name, entry)
    return out


def names() -> list[str]:
    """The shipped models' names (file stems), sorted."""
    return sorted({p.stem for p in _index().values()})


def path(name: str) -> Path:
    """The shipped file called ``name`` (its stem or file name), else an error with suggestions."""
    found = _index().get(str(name))
    if found is None:
        raise PsrVerifyError(f"no shipped model is called {str(name)[:60]!r}" + did_you_mean(str(name), names()),
                             where="psrverify.data")
    return found


def resolve(argument: str | os.PathLike[str]) -> Path:
    """``argument`` as a path; a bare name (no folder) that is no file here but names a shipped
    model becomes that model's file."""
    given = Path(argument)
    text = os.fspath(argument)
    if os.sep in text or "/" in text or given.exists():
        return given
    return _index().get(text, given)
