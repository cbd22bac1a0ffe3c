"""Provenance: what a report needs to be regenerated and trusted (versions, command line, run size)."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

__all__ = ["DEPENDENCIES", "psrverify_version", "git_state", "provenance"]


#: The distributions whose versions a report records.
DEPENDENCIES = ("numpy", "scipy", "python-flint", "rich", "PyYAML", "matplotlib", "sympy", "dask", "distributed")


def _distribution_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def psrverify_version() -> str:
    """The installed distribution's version, else the source tree's ``psrverify.__version__``."""
    from psrverify import __version__

    return _distribution_version("psrverify") or __version__


def provenance(
    *, command: str | None = None, reduced: bool = False, partial: bool = False, stopped: str | None = None
) -> dict[str, object]:
    """What a report needs to be regenerated and trusted: versions, command line, run size,
    and for a partial run (``partial``) what stopped it (``stopped``, one line)."""
    info: dict[str, object] = {
        "psrverify": psrverify_version(),
        "python": platform.python_version(),
        "dependencies": {name: _distribution_version(name) for name in DEPENDENCIES if _distribution_version(name)},
        "command": command if command is not None else _fallback_command(),
        "git": git_state(),
        "reduced": reduced,
        "partial": partial,
    }
    if partial:
        info["stopped"] = stopped
    return info


def git_state(root: Path | None = None) -> dict[str, object]:
    """The git commit of the psrverify source tree that ran (``git rev-parse HEAD``) and whether
    its tracked files differ from it (``dirty``), or ``commit`` None and ``reason`` when it is not
    a git checkout (an installed wheel, or no ``git`` program).

    ``root`` is the folder above the ``psrverify`` package; it counts as a checkout only when it is
    the top of its work tree, so a package installed inside another project's repository does not
    report that project's commit.
    """
    import subprocess

    if root is None:
        root = Path(__file__).resolve().parents[2]

    def git(*words: str) -> str:
        done = subprocess.run(
            ["git", "-C", str(root), *words], capture_output=True, text=True, timeout=20, check=True,
            stdin=subprocess.DEVNULL,
        )
        return done.stdout.strip()

    try:
        top = git("rev-parse", "--show-toplevel")
        if not top or Path(top).resolve() != root.resolve():
            return {"commit": None, "reason": "not a git checkout"}
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except FileNotFoundError:
        return {"commit": None, "reason": "not a git checkout (no git program found)"}
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError):
        return {"commit": None, "reason": "not a git checkout"}
    return {"commit": commit, "dirty": dirty}


def _fallback_command() -> str:
    import shlex

    return shlex.join(["python", "-m", "psrverify", *sys.argv[1:]])
