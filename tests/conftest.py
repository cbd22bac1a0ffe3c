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


#: A 3-cell corridor ``S.P`` as both source and target, sensing W and E: the smallest spec
#: with a transfer to confirm (pellet east in both), small enough for a unit test.
CORRIDOR_SPEC = """\
name: corridor
pocman: {sensors: [W, E]}
tasks:
  - name: source
    role: source
    maze: |
      S.P
  - name: target
    role: target
    maze: |
      S.P
validating_tests: ["(E3-1)", "(W1-1)"]
probe_state: r1c2
planning: {trajectories: 40, trajectory_length: 20, episodes: 10, episode_steps: 20}
genetic: {population: 6, generations: 3, max_length: 3}
experiment: {trials: 2, episodes: 4, reference_episodes: 10, exhaustive_length: 2, seed: 0}
paper:
  validating_test_projection: 1.9
  core_test_projection: does not work well
"""


@pytest.fixture(scope="session")
def corridor_spec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`CORRIDOR_SPEC` written to a file (read it with ``load_spec``)."""
    path = tmp_path_factory.mktemp("corridor") / "corridor.yaml"
    path.write_text(CORRIDOR_SPEC)
    return path
