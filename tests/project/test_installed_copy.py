"""The repository's tests pass whichever copy of mrm_codegen is imported. The README's `pytest` (the console
script) imports the installed copy from site-packages; `python -m pytest` in a checkout imports the source.
Here the tests that read repository files (docs/, tests/malformed_specs/, specs/, via tools/) run against a
copy of the package outside the checkout, as a non-editable install would place it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from tests_paths import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.cli]

#: test files (and -k selections) that read repository files; none of them is this file (no recursion)
SELECTION = (["tests/project/test_traceability.py", "tests/project/test_packaging.py",
              "tests/spec/test_spec_validation.py"],
             "not mutation and not round_trip")


def _env(site: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST_", "COV_"))}
    env["PYTHONPATH"] = str(site)  # ahead of the environment's own copy (installed or editable)
    return env


def test_tests_pass_against_a_copy_of_the_package_outside_the_checkout(tmp_path: Path) -> None:
    site = tmp_path / "site-packages"
    # symlinks=False copies the linked specs' content, as building the wheel does
    shutil.copytree(ROOT / "mrm_codegen", site / "mrm_codegen", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__"))
    work = tmp_path / "cwd"
    work.mkdir()
    env = _env(site)
    where = subprocess.run([sys.executable, "-c", "import mrm_codegen; print(mrm_codegen.__file__)"], env=env,
                           cwd=work, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where).is_relative_to(site), f"the copy was not the one imported: {where}"
    files, keyword = SELECTION
    # -n 0: one process (the checkout's addopts would start a worker per core for three small files)
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", "-p", "no:cacheprovider",
                          "-k", keyword, *(str(ROOT / f) for f in files)], env=env, cwd=work, capture_output=True,
                         text=True, timeout=900)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
