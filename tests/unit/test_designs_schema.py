"""The designs JSON's schema (psrverify/experiments/designs_schema.py): the validator's rules on
small values (hand-written expectations), and the shipped designs files fit it and name their
spec's content."""

import hashlib
import json
from pathlib import Path

import pytest

from psrverify.experiments.designs_schema import (
    COUNT,
    DESIGNS,
    Either,
    ListOf,
    MapOf,
    Null,
    Number,
    Record,
    SchemaError,
    Text,
    check,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value", [0, 1, 10**30])
def test_a_count_is_an_integer_at_least_zero(value):
    check(COUNT, value)


@pytest.mark.parametrize("value, shown", [(-1, "-1"), (True, "true"), (3.0, "3.0"), ("3", '"3"'), (None, "null")])
def test_a_count_refuses_negatives_bools_floats_strings_and_null(value, shown):
    with pytest.raises(SchemaError) as err:
        check(COUNT, value)
    assert str(err.value) == f"(the top level): expected an integer >= 0, got {shown}"


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), False])
def test_a_number_is_finite_and_not_a_bool(value):
    with pytest.raises(SchemaError, match="expected a finite number"):
        check(Number(), value)
    check(Number(), -2.5)


def test_paths_name_indices_keys_and_quoted_free_keys():
    schema = Record({"rows": ListOf(Record({"n": COUNT}))}, {"by": MapOf(COUNT)})
    with pytest.raises(SchemaError) as err:
        check(schema, {"rows": [{"n": 1}, {"n": -2}]})
    assert err.value.path == "rows[1].n"
    with pytest.raises(SchemaError) as err:
        check(schema, {"rows": [], "by": {"source-1": 1, "two words": "x"}})
    assert err.value.path == 'by["two words"]'


def test_either_says_every_option_and_checks_the_one_that_fits():
    schema = Either((ListOf(COUNT), Null()))
    check(schema, None)
    with pytest.raises(SchemaError, match=r"^\(the top level\): expected a list or null, got 4$"):
        check(schema, 4)
    with pytest.raises(SchemaError, match=r"^\[0\]: expected an integer >= 0"):
        check(schema, [-1])


def test_a_record_names_missing_keys_allows_unknown_ones_and_orders_counts():
    schema = Record({"k": COUNT, "n": COUNT}, {"note": Text()}, at_most=(("k", "n"),))
    check(schema, {"k": 2, "n": 2, "later": [1]})
    with pytest.raises(SchemaError, match="lacks k, n"):
        check(schema, {"note": "x"})
    with pytest.raises(SchemaError, match=r"^k: k 3 is more than n 2$"):
        check(schema, {"k": 3, "n": 2})
    with pytest.raises(SchemaError, match=r"^note: expected a string, got 1$"):
        check(schema, {"k": 1, "n": 2, "note": 1})


def test_long_values_are_quoted_short_and_containers_by_size():
    with pytest.raises(SchemaError) as err:
        check(COUNT, "x" * 10_000)
    assert len(str(err.value)) < 120 and "..." in str(err.value)
    with pytest.raises(SchemaError, match="got a list of 3$"):
        check(COUNT, [1, 2, 3])
    with pytest.raises(SchemaError, match="got an object of 1 keys$"):
        check(COUNT, {"a": 1})


@pytest.mark.parametrize("name, box", [("set1", "2x3"), ("set2", "4x4")])
def test_the_shipped_designs_files_fit_and_name_their_specs_content(name, box):
    data = json.loads((ROOT / "reports" / f"{name}-designs-{box}.json").read_text())
    check(DESIGNS, data)
    assert data["spec"] == name
    assert data["spec_sha256"] == hashlib.sha256((ROOT / "specs" / f"{name}.yaml").read_bytes()).hexdigest()
