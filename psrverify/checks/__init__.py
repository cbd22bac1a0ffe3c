"""Named checks of a PSR against its POMDP; each returns a :class:`CheckResult`.

One module per concern: :mod:`~psrverify.checks.result` (:class:`CheckResult`),
:mod:`~psrverify.checks.proof` (the proof), :mod:`~psrverify.checks.budget` (how long a
table or a sample fits ``max_predictions``), :mod:`~psrverify.checks.table` (the bounded
table and the sampled pairs) and :mod:`~psrverify.checks.rank` (ADL's and the float
discovery's rank against the exact one).

- ``psr_equals_pomdp``: a *proof* that the PSR (Eq. 1 updates, Eq. 2 m_t) and the
  POMDP give every sequence of every length the same probability, hence the same
  P(t|h) for every test and every possible history (:mod:`psrverify.psr.equivalence`):
  first from the belief basis complete discovery certified closed (a few exact
  integer identities per letter, no search: ``method`` "belief_basis"), else by
  Schützenberger / Tzeng's equivalence test, certified exactly (``method``
  "forward_space"), which also gives, on a mismatch, the shortest distinguishing
  (history, test) with both exact probabilities;
- ``psr_equals_pomdp_table``: a second, independent check by enumeration: every
  test after every possible history up to bounded lengths, plus sampled longer
  pairs, exactly (flint matrices batched over histories and tests);
- ``adl_complete``: the paper's ADL found the true dimension;
- ``float_matches_exact``: the float discovery's rank equals the exact rank; the
  float PSR's prediction error by test length and the condition number of
  P(Q|H) are reported beside it.

``rank(D) <= |S|`` is an invariant, not a check: the core histories' beliefs are
``rank`` vectors of R^|S| that complete discovery certifies independent, so no
run can violate it (``tests/property/test_psr_properties.py`` tests it).

The table's size is budgeted in *exact work*, not only predictions
(:func:`table_cost`): a prediction counts once per 64-bit word of the numbers it
involves, so a model whose probabilities have thousands of digits gets a
shorter table, and an explicit length beyond ``limits.max_predictions`` is
refused with the flag that raises it.
"""

from psrverify.checks.budget import DEFAULT_BUDGET as DEFAULT_BUDGET
from psrverify.checks.budget import choose_lengths as choose_lengths
from psrverify.checks.budget import fit_samples as fit_samples
from psrverify.checks.budget import possible_histories as possible_histories
from psrverify.checks.budget import sample_cost as sample_cost
from psrverify.checks.budget import table_cost as table_cost
from psrverify.checks.proof import check_psr_equals_pomdp as check_psr_equals_pomdp
from psrverify.checks.rank import check_adl_complete as check_adl_complete
from psrverify.checks.rank import check_float_matches_exact as check_float_matches_exact
from psrverify.checks.result import CheckResult as CheckResult
from psrverify.checks.table import PredictionTable as PredictionTable
from psrverify.checks.table import check_psr_equals_pomdp_table as check_psr_equals_pomdp_table
from psrverify.checks.table import prediction_table as prediction_table

__all__ = [
    "CheckResult",
    "PredictionTable",
    "prediction_table",
    "table_cost",
    "possible_histories",
    "choose_lengths",
    "sample_cost",
    "fit_samples",
    "check_psr_equals_pomdp",
    "check_psr_equals_pomdp_table",
    "check_adl_complete",
    "check_float_matches_exact",
    "DEFAULT_BUDGET",
]
