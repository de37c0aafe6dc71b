"""The wheel must contain every subpackage: CI installs with `pip install .` (not editable)."""

from __future__ import annotations

import tomllib

from tests_paths import ROOT


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "mrm_codegen").rglob("__init__.py")}
    missing = found - listed
    assert not missing, f"add to [tool.setuptools] packages: {sorted(missing)}"


def test_shipped_specs_are_package_data():
    from mrm_codegen.spec import shipped_spec_path

    for name in ("reference.toml", "paper.toml"):
        assert shipped_spec_path(name).read_bytes() == (ROOT / "specs" / name).read_bytes()
