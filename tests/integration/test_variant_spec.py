"""The SET-2 variant with corridor sources (specs/examples/set2-corridor-sources.yaml).

The variant exists to test one diagnosis of SET-2's transfer result: in specs/set2.yaml
the validating tests have probability <= 0.002 in the 4-cell sources, so the similarity
is driven by sensor noise.  Its sources are designed so that the first three validating
tests are noise-free walks.  This checks that fact from the exact POMDPs, without the
(slow) whole check.
"""

from fractions import Fraction
from pathlib import Path

from psrverify.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
VARIANT = ROOT / "specs" / "examples" / "set2-corridor-sources.yaml"
SET2 = ROOT / "specs" / "set2.yaml"


def _best_from_a_cell(task, test) -> Fraction:
    """max over cells s of P(test | belief concentrated on s), exactly."""
    pomdp = task.pomdp
    encoded = pomdp.encode(test)
    best = Fraction(0)
    for s in range(pomdp.n_states):
        one_hot = [Fraction(0)] * pomdp.n_states
        one_hot[s] = Fraction(1)
        best = max(best, sum(pomdp.advance(one_hot, encoded), Fraction(0)))
    return best


def test_variant_sources_make_the_first_three_validating_tests_noise_free_walks():
    variant, set2 = load_spec(VARIANT), load_spec(SET2)
    # the variant changes only the sources
    assert variant.target.maze.rows == set2.target.maze.rows
    assert variant.validating_tests == set2.validating_tests
    assert variant.probe_state == set2.probe_state
    assert (variant.planning, variant.genetic, variant.experiment) == (set2.planning, set2.genetic, set2.experiment)
    assert variant.target.pocman == set2.target.pocman
    assert [s.name for s in variant.sources] == ["source-1", "source-2"]
    for source in variant.sources:
        assert source.pomdp.observations == variant.target.pomdp.observations
        assert source.pomdp.n_states < variant.target.pomdp.n_states  # smaller than the target

    # a k-step noise-free walk happens with probability at least 0.9^k * 0.95^(2k)
    # (every move as intended, both sensors right): 0.43 for k = 4, 0.74 for k = 2
    for test in variant.validating_tests[:3]:
        k = len(test)
        walk = Fraction(9, 10) ** k * Fraction(19, 20) ** (2 * k)
        best = max(_best_from_a_cell(source, test) for source in variant.sources)
        assert best >= walk, (test, float(best))
        # in the paper-sized 4-cell sources of set2.yaml the same tests need noise or slips
        assert max(_best_from_a_cell(source, test) for source in set2.sources) < Fraction(1, 20)
