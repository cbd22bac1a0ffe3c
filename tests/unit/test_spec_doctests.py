"""The docstring examples of the spec-reading modules run and hold."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    "module", ["psrverify.notation", "psrverify.validation", "psrverify.params", "psrverify.yamlnodes", "psrverify.pocman"]
)
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0
