"""Optional extras: without them, importing their module says which extra to install."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("module", "missing", "extra"),
    [("psrverify.strategies", "hypothesis", "psrverify[test]"), ("psrverify.gym", "gymnasium", "psrverify[gym]")],
)
def test_missing_extra_is_a_clear_import_error(module, missing, extra):
    code = (
        f"import sys; sys.modules[{missing!r}] = None\n"  # as if not installed
        f"try:\n    import {module}\nexcept ImportError as e:\n    print(e)\nelse:\n    print('imported')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}, check=True).stdout
    assert f'pip install "{extra}"' in out


def test_the_toolkit_imports_without_the_extras():
    code = (
        "import sys\n"
        "for m in ('hypothesis', 'gymnasium', 'sympy'): sys.modules[m] = None\n"
        "import psrverify.cli, psrverify.pipeline, psrverify.report, psrverify.io\n"
        "from psrverify.linalg import ExactMatrix\n"
        "from fractions import Fraction as F\n"
        "print(ExactMatrix.from_fractions([[F(1), F(2)], [F(2), F(4)]]).rank())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}, check=True).stdout
    assert out.strip() == "1"
