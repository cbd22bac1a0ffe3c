"""The only package that formats output: the result values of :mod:`psrverify.results` as
rich tables (:mod:`~psrverify.report.console`), JSON (:mod:`~psrverify.report.json`, the whole
contract), Markdown (:mod:`~psrverify.report.markdown`), pgfplots ``.dat`` tables
(:mod:`~psrverify.report.dat`), PNG/SVG figures (:mod:`~psrverify.report.figures`) and the
provenance of a report (:mod:`~psrverify.report.provenance`); :mod:`~psrverify.report.folders`
writes the report folders, every file atomically.
"""

from psrverify.report.console import (
    ProgressCallback as ProgressCallback,
    progress_bar as progress_bar,
    render_check_run as render_check_run,
    render_checks as render_checks,
    render_design_section as render_design_section,
    render_designs as render_designs,
    render_distance as render_distance,
    render_learn as render_learn,
    render_psr_prediction as render_psr_prediction,
    render_standalone as render_standalone,
    render_equivalence as render_equivalence,
    render_facts as render_facts,
    render_models as render_models,
    render_planning as render_planning,
    render_prediction as render_prediction,
    render_reproduce as render_reproduce,
    render_tasks as render_tasks,
    render_transfer as render_transfer,
)
from psrverify.report.dat import reproduce_dat_files as reproduce_dat_files
from psrverify.report.figures import reproduce_figures as reproduce_figures
from psrverify.report.folders import (
    REPRODUCE_FILES as REPRODUCE_FILES,
    write_check_folder as write_check_folder,
    write_reproduce_folder as write_reproduce_folder,
)
from psrverify.report.json import (
    check_json as check_json,
    check_result_json as check_result_json,
    designs_json as designs_json,
    distance_json as distance_json,
    psr_prediction_json as psr_prediction_json,
    standalone_json as standalone_json,
    equivalence_json as equivalence_json,
    fact_json as fact_json,
    json_text as json_text,
    planning_json as planning_json,
    prediction_json as prediction_json,
    reproduction_json as reproduction_json,
    return_json as return_json,
    stamped as stamped,
    STAMP_KEYS as STAMP_KEYS,
    task_json as task_json,
    transfer_json as transfer_json,
    trial_summary_json as trial_summary_json,
    write_json_atomic as write_json_atomic,
)
from psrverify.report.learning import (
    curve_dat as curve_dat,
    curve_figure as curve_figure,
    curve_json as curve_json,
    learn_json as learn_json,
    learned_provenance as learned_provenance,
    render_curve as render_curve,
)
from psrverify.report.markdown import (
    check_markdown as check_markdown,
    design_markdown as design_markdown,
    reproduce_markdown as reproduce_markdown,
)
from psrverify.report.provenance import (
    provenance as provenance,
    psrverify_version as psrverify_version,
)
from psrverify.report.text import (
    Summary as Summary,
    format_return as format_return,
    format_return_short as format_return_short,
    representativeness as representativeness,
)
from psrverify.results import Prediction as Prediction
