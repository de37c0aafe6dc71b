"""Paths shared by tests (importable without conftest fixtures).

Repository files are found from this file's location, never from the package's: the console script
``pytest`` imports the *installed* ``mrm_codegen`` (site-packages), which has no ``tests/``, ``docs/``
or ``tools/`` beside it.
"""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
TOOLS = ROOT / "tools"


def load_tool(name: str) -> ModuleType:
    """The maintenance tool ``tools/<name>.py`` of this checkout, imported by path (tools/ is not a package,
    and a module called ``tools`` elsewhere on sys.path must not shadow it)."""
    module_name = f"mrm_tools_{name}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, TOOLS / f"{name}.py")
    if spec is None or spec.loader is None:
        raise ImportError(f"no maintenance tool {TOOLS / f'{name}.py'}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # dataclasses resolve their module through sys.modules
    spec.loader.exec_module(module)
    return module
