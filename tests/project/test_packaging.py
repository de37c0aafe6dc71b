"""The wheel must contain every subpackage: CI installs with `pip install .` (not editable)."""

from __future__ import annotations

import ast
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


def test_every_spec_of_specs_folder_is_shipped():
    """mrm_codegen/specs/ holds one link per top-level spec, so a checkout and a wheel find the same files."""
    top = {p.name: p.read_bytes() for p in (ROOT / "specs").glob("*.toml")}
    shipped = {p.name: p.read_bytes() for p in (ROOT / "mrm_codegen" / "specs").glob("*.toml")}
    assert len(top) >= 2 and shipped == top


def test_package_never_locates_files_from_its_own_location():
    """Installed, the package sits in site-packages with no tests/, docs/ or specs/ beside it: code that walks
    up from ``__file__`` finds the wrong folder (or none), so the package reads its data with importlib.resources
    and the repository's tools (tools/, fuzz/) locate the checkout themselves."""
    offenders = []
    for path in sorted((ROOT / "mrm_codegen").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        offenders += [f"{path.relative_to(ROOT)}:{node.lineno}" for node in ast.walk(tree)
                      if isinstance(node, ast.Name) and node.id == "__file__"]
    assert offenders == [], f"__file__ used in the package: {offenders}"
