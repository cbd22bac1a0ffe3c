"""Provenance: what a report needs to be regenerated and trusted (versions, command line, run size)."""

from __future__ import annotations

import platform
import sys

__all__ = ["DEPENDENCIES", "psrverify_version", "provenance"]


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
        "reduced": reduced,
        "partial": partial,
    }
    if partial:
        info["stopped"] = stopped
    return info


def _fallback_command() -> str:
    import shlex

    return shlex.join(["python", "-m", "psrverify", *sys.argv[1:]])
