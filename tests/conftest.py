"""Shared fixtures: the shipped specs, their structures and parameter vectors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"


@pytest.fixture(scope="session")
def reference_spec():
    return load_spec(SPECS / "reference.toml")


@pytest.fixture(scope="session")
def paper_spec():
    return load_spec(SPECS / "paper.toml")


@pytest.fixture(scope="session")
def reference_structure(reference_spec):
    return Structure.from_spec(reference_spec)


@pytest.fixture(scope="session")
def reference_params(reference_spec):
    return np.array(param_values(reference_spec))
