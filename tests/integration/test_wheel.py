"""Installed, not checked out: the built wheel, installed into a fresh venv outside the checkout,
runs the README's Python example and the commands on the shipped models by name from another
folder, and registers every shipped model as a gymnasium id (issue 20)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(a fresh venv with only the built wheel installed in it, a working folder outside the
    checkout). The venv reaches the third-party dependencies through a ``.pth`` line naming this
    environment's site-packages (after its own, so its psrverify is the wheel's): installing
    numpy, scipy, numba ... again from the network would test pip, not psrverify."""
    import site as site_module
    import sysconfig

    base = tmp_path_factory.mktemp("wheel")
    wheels = base / "wheels"
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
                           capture_output=True, text=True, timeout=600)
    assert built.returncode == 0, built.stderr
    wheel = next(wheels.glob("psrverify-*.whl"))
    venv = base / "venv"
    made = subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], capture_output=True, text=True,
                          timeout=300)
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, timeout=60, env={"PATH": "/usr/bin:/bin"}).stdout.strip())
    outer = {*site_module.getsitepackages(), sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz-dependencies.pth").write_text("\n".join(sorted(p for p in outer if Path(p).is_dir())) + "\n")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    work = base / "elsewhere"
    work.mkdir()
    return python, site, work


def _run(installed, *args, code=None):
    python, _, work = installed
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "OPENBLAS_NUM_THREADS": "1",
           "COLUMNS": "200", "HOME": str(work), "NUMBA_CACHE_DIR": str(work / "numba")}
    command = [str(python), "-c", code] if code is not None else [str(python), "-m", "psrverify", *args]
    return subprocess.run(command, cwd=work, capture_output=True, text=True, timeout=600, env=env)


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    done = _run(installed, code="import psrverify, psrverify.data as d; print(psrverify.__file__); print(d.path('tiger.aaai'))")
    assert done.returncode == 0, done.stderr
    package, tiger = done.stdout.split()
    assert package.startswith(str(installed[1])) and not package.startswith(str(ROOT))  # the venv's own copy
    assert tiger.startswith(str(installed[1])) and Path(tiger).is_file()


def test_the_readme_python_example_runs_from_the_wheel(installed):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", readme[readme.index("## Python API"):], re.S).group(1)
    done = _run(installed, code=code)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "2 ['listen:tiger-left', 'listen:tiger-right']" and lines[1] == "149/200 149/200"


@pytest.mark.parametrize(
    "args, expected",
    [
        (("check", "set2", "--quick"), "all checks passed"),
        (("equivalent", "set2:target", "set2:target"), "equivalent"),
        (("distance", "tiger.aaai", "tiger.aaai"), "D(A, B) = 0"),
        (("predict", "tiger.aaai", "--test", "listen:tiger-left"), "1/2"),
        (("check", "tiger.aaai", "--quick"), "discounted returns"),  # a shipped .POMDP file plans
        (("learn", "tiger.aaai", "--curve", "100,1000", "--no-peer"), "Distance to the truth against N"),
    ],
)
def test_the_commands_take_shipped_models_by_name_from_any_folder(installed, args, expected):
    done = _run(installed, *args)
    assert done.returncode == 0, done.stdout + done.stderr
    assert expected in done.stdout


def test_every_shipped_model_is_a_gymnasium_id_from_the_wheel(installed):
    code = ("import gymnasium, psrverify.gym, psrverify.data as d\n"
            "ids = sorted(i for i in gymnasium.registry if i.startswith('psrverify/'))\n"
            "missing = [n for n in d.names() if n not in ('set1', 'set2') and f'psrverify/{n}-v0' not in ids]\n"
            "env = gymnasium.make('psrverify/hallway-v0', observation='belief'); env.reset(seed=0); env.step(0)\n"
            "env = gymnasium.make('psrverify/SET2-target-v0'); env.reset(seed=0); env.step(0)\n"
            "print(len(ids), missing)")
    done = _run(installed, code=code)
    assert done.returncode == 0, done.stderr
    count, missing = done.stdout.split(" ", 1)
    assert int(count) >= 6 + 13 and missing.strip() == "[]"


def test_the_json_schemas_ship_in_the_wheel_and_its_output_validates(installed):
    code = ("import psrverify.schemas as s; print(s.__file__); "
            "print(sorted(n for n in s.NAMES if s.schema(n)['$id'] == 'urn:psrverify:schema:' + n) == sorted(s.NAMES))")
    done = _run(installed, code=code)
    assert done.returncode == 0, done.stderr
    where, every = done.stdout.split()
    assert where.startswith(str(installed[1])) and every == "True"
    pytest.importorskip("jsonschema")
    import json

    from psrverify.schemas import validate

    done = _run(installed, "predict", "tiger.aaai", "--test", "listen:tiger-left", "--json", "-")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    validate("predict", data)
    assert data["command"] == ["predict", "tiger.aaai", "--test", "listen:tiger-left", "--json", "-"]
