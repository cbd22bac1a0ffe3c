"""Hypothesis profiles: ``dev`` (default, quick) and ``ci`` (more examples, no deadline).

Choose with ``HYPOTHESIS_PROFILE=ci``; ``.ci/run`` sets it.
"""

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("dev", max_examples=40, deadline=None)
settings.register_profile(
    "ci",
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

ROOT = Path(__file__).resolve().parent.parent
POMDP_FILES = ROOT / "data" / "pomdp-files"


@pytest.fixture(scope="session")
def pomdp_files() -> Path:
    """The third-party ``.POMDP`` files shipped beside the project (copied from ../shared/pomdp-files, MIT licence)."""
    if not POMDP_FILES.is_dir():
        pytest.fail(f"{POMDP_FILES} is missing: the tests read the shared .POMDP files")
    return POMDP_FILES
