"""Shared by the Cortex-M tests: the committed C library, the tools they need and when to skip."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.backends.c import targets

CDIR = ROOT / "generated" / "c"
LIBRARIES = [("double", "mrm_aci"), ("single", "mrm_aci_f32")]
M4F = targets.TARGETS["cortex-m4f"]
M7 = targets.TARGETS["cortex-m7"]


def require(*tools: str) -> None:
    """Skip when a tool is missing, with its name. For the cross tools (arm-none-eabi-*, qemu-system-arm)
    on CI (.ci/run sets MRM_CODEGEN_REQUIRE_CROSS after installing their packages) fail instead, so that
    these tests cannot silently stop running there; make and cmake skip as in the other C tests."""
    missing = [t for t in tools if shutil.which(t) is None]
    if not missing:
        return
    msg = f"{', '.join(missing)} not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"
    cross = [t for t in missing if t.startswith(("arm-none-eabi-", "qemu-system-"))]
    if cross and os.environ.get("MRM_CODEGEN_REQUIRE_CROSS"):
        pytest.fail(msg)
    pytest.skip(msg)


def copy_library(dest: Path) -> Path:
    """The committed generated/c (headers and sources) in ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    for p in sorted(CDIR.iterdir()):
        if p.suffix in (".c", ".h") and p.name != "main.c":
            shutil.copy(p, dest / p.name)
    return dest


def manifest_budget(manifest: dict, fn: str, port: str, precision: str) -> np.ndarray:
    """Per signal of ``fn``'s output ``port``: the manifest's error budget for ``precision`` (bound, else sampled)."""
    f = next(f for f in manifest["functions"] if f["name"] == fn)
    p = next(p for p in f["outputs"] if p["name"] == port)
    return np.array([s["error_budget"].get(f"{precision}_bound", s["error_budget"].get(f"{precision}_sampled"))
                     for s in p["signals"]])


def violations(got: np.ndarray, want: np.ndarray, tol: np.ndarray, what: str) -> list[str]:
    """One line per signal whose largest |got - want| over the steps exceeds its tolerance."""
    err = np.max(np.abs(np.atleast_2d(got).astype(np.float64) - np.atleast_2d(want)), axis=0)
    bad = np.flatnonzero(~(err <= tol))  # NaN fails too
    return [f"{what}[{j}]: |diff| {err[j]:.3g} > {tol[j]:.3g}" for j in bad]
