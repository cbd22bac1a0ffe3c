"""The only package that formats output: the result values of :mod:`psrverify.results` as
rich tables (:mod:`~psrverify.report.console`), JSON (:mod:`~psrverify.report.json`, the whole
contract), Markdown (:mod:`~psrverify.report.markdown`), pgfplots ``.dat`` tables
(:mod:`~psrverify.report.dat`), PNG/SVG figures (:mod:`~psrverify.report.figures`) and the
provenance of a report (:mod:`~psrverify.report.provenance`); :mod:`~psrverify.report.folders`
writes the report folders, every file atomically.
"""

from psrverify.report.console import (
    ProgressCallback,
    progress_bar,
    render_check_run,
    render_checks,
    render_design_section,
    render_designs,
    render_equivalence,
    render_facts,
    render_models,
    render_planning,
    render_prediction,
    render_reproduce,
    render_tasks,
    render_transfer,
)
from psrverify.report.dat import reproduce_dat_files
from psrverify.report.figures import reproduce_figures
from psrverify.report.folders import REPRODUCE_FILES, write_check_folder, write_reproduce_folder
from psrverify.report.json import (
    check_json,
    check_result_json,
    equivalence_json,
    json_text,
    planning_json,
    prediction_json,
    reproduction_json,
    return_json,
    task_json,
    transfer_json,
    trial_summary_json,
    write_json_atomic,
)
from psrverify.report.markdown import check_markdown, design_markdown, reproduce_markdown
from psrverify.report.provenance import provenance, psrverify_version
from psrverify.report.text import Summary, format_return, format_return_short, representativeness
from psrverify.results import Prediction

__all__ = [
    "ProgressCallback",
    "progress_bar",
    "render_models",
    "render_tasks",
    "render_checks",
    "render_planning",
    "render_transfer",
    "render_check_run",
    "render_prediction",
    "render_reproduce",
    "render_equivalence",
    "render_facts",
    "render_designs",
    "render_design_section",
    "Prediction",
    "Summary",
    "format_return",
    "format_return_short",
    "representativeness",
    "json_text",
    "write_json_atomic",
    "check_result_json",
    "return_json",
    "trial_summary_json",
    "task_json",
    "planning_json",
    "transfer_json",
    "check_json",
    "prediction_json",
    "equivalence_json",
    "reproduction_json",
    "check_markdown",
    "reproduce_markdown",
    "design_markdown",
    "provenance",
    "psrverify_version",
    "reproduce_dat_files",
    "reproduce_figures",
    "REPRODUCE_FILES",
    "write_check_folder",
    "write_reproduce_folder",
]
