"""Hypothesis profiles, chosen with ``HYPOTHESIS_PROFILE`` (``.ci/run`` sets ``ci``).

- ``dev`` (default): random, quick; a new seed every run finds new inputs.
- ``ci``: derandomised (the same examples every run), no deadline.
- ``fuzz``: long local fuzzing runs, random, many examples, e.g.
  ``HYPOTHESIS_PROFILE=fuzz python -m pytest tests/property tests/integration/test_cli_fuzz.py -m "not slow"``
  (about an hour on two cores; failures are saved in ``.hypothesis/`` and replayed next run).

Robustness tests (hostile input must give exit 0/1/2, never a traceback) take
their example count from :data:`ROBUSTNESS_EXAMPLES` via :func:`robustness`:
at least 2,000 under ``ci``.
"""

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")

settings.register_profile("dev", max_examples=40, deadline=None)
settings.register_profile(
    "ci",
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "fuzz",
    max_examples=20_000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.load_profile(PROFILE)

#: Examples per robustness test, by profile.
ROBUSTNESS_EXAMPLES = {"dev": 200, "ci": 2_000, "fuzz": 200_000}


def robustness() -> settings:
    """Settings for a robustness test: the profile's, with :data:`ROBUSTNESS_EXAMPLES` examples."""
    return settings(settings.get_profile(PROFILE), max_examples=ROBUSTNESS_EXAMPLES.get(PROFILE, 200))


ROOT = Path(__file__).resolve().parent.parent
POMDP_FILES = ROOT / "data" / "pomdp-files"


@pytest.fixture(scope="session")
def pomdp_files() -> Path:
    """The third-party ``.POMDP`` files shipped beside the project (copied from ../shared/pomdp-files, MIT licence)."""
    if not POMDP_FILES.is_dir():
        pytest.fail(f"{POMDP_FILES} is missing: the tests read the shared .POMDP files")
    return POMDP_FILES
