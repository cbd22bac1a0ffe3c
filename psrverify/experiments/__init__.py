"""The paper's experiments (sec. 5, Figs. 3-5), as functions returning values.

* :mod:`~psrverify.experiments.setup`: :func:`prepare` (a spec -> :class:`TransferSetup`:
  task models, M^K_V, M^T_{Q^S}) and :func:`train_all` (CMAC Q-learning per task);
* :mod:`~psrverify.experiments.check_run`: :func:`run_check_transfer`, the transfer run of
  ``check`` (with controls and the discriminability bounds);
* :mod:`~psrverify.experiments.similarity`: Fig. 3 (:func:`similarity_by_state`) and the
  exact diagnostics of the validating tests;
* :mod:`~psrverify.experiments.sweeps`: Figs. 4-5 (:func:`run_sweeps`) as jobs on
  :mod:`psrverify.executor`;
* :mod:`~psrverify.experiments.claims`: the paper's claims, one small function each,
  reading the spec's ``paper:`` block;
* :mod:`~psrverify.experiments.reproduce`: :func:`run_reproduce`, all of it.
"""

from psrverify.experiments.check_run import control_episodes, run_check_transfer
from psrverify.experiments.claims import CLAIMS, ClaimInputs, paper_claims
from psrverify.experiments.reproduce import run_reproduce
from psrverify.experiments.setup import (
    PAPER_TRIALS,
    SOURCE_POLICIES,
    ExperimentParams,
    TaskModel,
    TransferSetup,
    prepare,
    train_all,
    trial_seeds,
)
from psrverify.experiments.similarity import (
    DISCRIMINABILITY_FLOOR,
    SimilarityByState,
    SourceMatch,
    StateSimilarity,
    TaskDiscriminability,
    ValidatingBound,
    ValidatingProbability,
    discriminability,
    similarity_at,
    similarity_by_state,
    validating_probabilities,
)
from psrverify.experiments.sweeps import CONTROLS, SweepJob, SweepPoint, Sweeps, TrialSummary, run_sweep_job, run_sweeps

__all__ = [
    "ExperimentParams",
    "PAPER_TRIALS",
    "SOURCE_POLICIES",
    "TaskModel",
    "TransferSetup",
    "prepare",
    "train_all",
    "trial_seeds",
    "control_episodes",
    "run_check_transfer",
    "SourceMatch",
    "StateSimilarity",
    "SimilarityByState",
    "similarity_at",
    "similarity_by_state",
    "ValidatingProbability",
    "validating_probabilities",
    "DISCRIMINABILITY_FLOOR",
    "ValidatingBound",
    "TaskDiscriminability",
    "discriminability",
    "TrialSummary",
    "SweepPoint",
    "Sweeps",
    "SweepJob",
    "CONTROLS",
    "run_sweep_job",
    "run_sweeps",
    "ClaimInputs",
    "CLAIMS",
    "paper_claims",
    "run_reproduce",
]
