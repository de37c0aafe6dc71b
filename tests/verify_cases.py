"""Helpers for the verification tests: spec variants (in memory and as files) and synthetic logs."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import numpy as np
from tests_paths import SPECS

from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.spec.schema import Spec


def replace_spec(spec: Spec, **changes: Any) -> Spec:
    """``replace_spec(spec, gains__gamma_p=(2.0, 2.0))``: nested dataclasses.replace (no validation)."""
    for key, value in changes.items():
        spec = _replace_path(spec, key.split("__"), value)
    return spec


def _replace_path(obj: Any, path: list[str], value: Any) -> Any:
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(obj, **{path[0]: _replace_path(getattr(obj, path[0]), path[1:], value)})


def spec_text(base: str = "reference", **changes: str) -> str:
    """The shipped spec's TOML with ``section__key = literal`` lines replaced (``plant_links__mass`` for
    ``[plant.links] mass``)."""
    text = (SPECS / f"{base}.toml").read_text()
    for key, literal in changes.items():
        section, name = key.rsplit("__", 1)
        header = "[" + section.replace("_", ".", 1) + "]" if section.startswith("plant_") else f"[{section}]"
        start = re.search(rf"(?m)^{re.escape(header)}", text).start()
        end = text.find("\n[", start + 1)
        end = len(text) if end < 0 else end
        block = text[start:end]
        new, count = re.subn(rf"(?m)^{re.escape(name)}\s*=.*$", f"{name} = {literal}", block)
        if count != 1:
            raise KeyError(f"{header} {name}")
        text = text[:start] + new + text[end:]
    return text


def write_spec(tmp_path: Path, name: str = "case.toml", base: str = "reference", **changes: str) -> Path:
    p = tmp_path / name
    p.write_text(spec_text(base, **changes))
    return p


def synthetic_log(model: Any, t: np.ndarray, **series: np.ndarray) -> SimulationLog:
    """A SimulationLog with every channel zero except ``series``: ``diag_<name>_<joint>`` (0-based joint),
    ``state_<name>_<joint>``, and the plant arrays ``u, q, qd, qdd, tau_J, d_c, tau_ext, q_d, qd_d``."""
    n = model.spec.n
    diag_names = [s.name for s in model.port("diag").signals]
    state_names = [s.name for s in model.port("state").signals]
    K = len(t)
    diag = np.zeros((K, len(diag_names)))
    state = np.zeros((K, len(state_names)))
    arrays = {k: np.zeros((K, n)) for k in ("u", "q", "qd", "qdd", "tau_J", "d_c", "tau_ext", "q_d", "qd_d")}
    for key, values in series.items():
        if key in arrays:
            arrays[key] = np.asarray(values, dtype=float)
            continue
        kind, rest = key.split("_", 1)
        name, joint = rest.rsplit("_", 1)
        col = f"j{int(joint) + 1}_{name}"
        if kind == "diag":
            diag[:, diag_names.index(col)] = values
        else:
            state[:, state_names.index(col)] = values
    settings = {"method": "synthetic", "duration_s": float(t[-1]), "plant_level": "P0", "collision_mode": "none",
                "seed": 0, "n_collisions": 0, "controller_impl": "test", "controller_period_s": float(t[1] - t[0]),
                "quantised_sensors": False}
    return SimulationLog(t=t, diag=diag, diag_names=diag_names, state=state, state_names=state_names,
                         collisions=[], settings=settings, **arrays)
