"""The report folders of ``check --out`` and ``reproduce``, every file written atomically.

A temporary file in the same folder, then ``os.replace`` (:func:`psrverify.io.write_atomic`):
an interrupted run leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from psrverify.io import make_folder, write_atomic
from psrverify.report.dat import reproduce_dat_files
from psrverify.report.figures import FIGURE_STEMS, FORMATS, planned_figures, reproduce_figures
from psrverify.report.future_work import FIGURE_STEM as FUTURE_WORK_STEM
from psrverify.report.json import json_text, reproduction_json, stamped, write_json_atomic
from psrverify.report.markdown import check_markdown, reproduce_markdown
from psrverify.report.provenance import provenance

if TYPE_CHECKING:  # types only: reading a result must not load the code that computes one
    from psrverify.results import CheckRun, Reproduction

__all__ = ["write_check_folder", "REPRODUCE_FILES", "write_reproduce_folder"]


def write_check_folder(
    folder: Path, run: CheckRun, data: Mapping[str, object], *, command: str | None = None, reduced: bool = False
) -> None:
    """``check --out DIR``: results.json and a Markdown summary, each written atomically.

    ``DIR`` is created if missing; its parent must exist.
    """
    make_folder(folder, flag="--out")
    write_json_atomic(folder / "results.json", data)
    write_atomic(folder / "report.md", check_markdown(run, provenance(command=command, reduced=reduced)))


#: Every file ``write_reproduce_folder`` may write, as ``fnmatch`` patterns: an earlier
#: run's are removed before a run's files are written, so the folder never mixes two runs.
REPRODUCE_FILES = (
    "report.md", "results.json", "simi.dat", "simi_*.dat", "popcons.dat", "itercons.dat",
    *(f"{stem}.{fmt}" for stem in (*FIGURE_STEMS, FUTURE_WORK_STEM) for fmt in FORMATS),
)


def write_reproduce_folder(
    folder: Path,
    result: Reproduction,
    *,
    partial: bool | None = None,
    command: str | None = None,
    reduced: bool = False,
    arguments: Sequence[str] | None = None,
) -> list[Path]:
    """Write ``report.md``, ``results.json``, the ``.dat`` tables and the figures (PNG, PDF, SVG),
    which ``report.md`` embeds.

    A partial run (``result.stopped``, or ``partial=True``: an interrupted run, a failed
    sweep) is marked in ``report.md`` and ``results.json``, which name what finished,
    what did not and what stopped it; a table or figure whose sweep did not finish is
    not written.  ``command`` is the command line that made the run (``cli`` passes
    it), ``reduced`` whether it was ``--quick``; ``arguments`` the command line as a list
    (``results.json``'s ``command``, :func:`~psrverify.report.json.stamped`).

    Everything is rendered in memory first (a failure writes nothing), then the folder
    is created (its parent must exist), the report files of an earlier run are removed
    (a symlink is kept and written through), and each file is written atomically: the
    tables, ``report.md``, ``results.json``, then the figures.  So an interruption
    leaves whole files of this run only; one during the slow rendering of the figures
    (seconds) still writes the text files, which take milliseconds, then re-raises.
    """
    is_partial = bool(result.stopped is not None if partial is None else partial)
    stopped = result.stopped.message if result.stopped is not None else None
    info = provenance(command=command, reduced=reduced, partial=is_partial, stopped=stopped)
    data = stamped("reproduce", {**reproduction_json(result), "provenance": info}, command=arguments)
    data["partial"] = is_partial
    texts: list[tuple[str, str | bytes]] = [
        *reproduce_dat_files(result).items(),
        ("report.md", reproduce_markdown(result, info, planned_figures(result))),
        ("results.json", json_text(data)),
    ]
    try:
        pictures = reproduce_figures(result)
    except KeyboardInterrupt:  # the numbers, at least, with a report.md that links no figure
        texts[-2] = ("report.md", reproduce_markdown(result, info, {}))
        _replace_report_files(folder, texts)
        raise
    return _replace_report_files(folder, [*texts, *pictures.items()])


def _replace_report_files(folder: Path, files: Sequence[tuple[str, str | bytes]]) -> list[Path]:
    """Create ``folder``, remove an earlier run's report files, write ``files`` in order."""
    import fnmatch

    make_folder(folder, parents=True)
    for old in sorted(folder.iterdir()):  # an earlier run's files: none may stand beside this run's
        if any(fnmatch.fnmatchcase(old.name, p) for p in REPRODUCE_FILES) and old.is_file() and not old.is_symlink():
            old.unlink()
    written = []
    for name, payload in files:
        write_atomic(folder / name, payload)
        written.append(folder / name)
    return written
