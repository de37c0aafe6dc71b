"""spec/arm.py: the planar ``[plant.links]`` tables as the spatial plant's ArmGeometry (docs/plant.md §2).

A vertical joint axis is a horizontal arm (G = 0) and now simulates; a non-parallel ``robot.z_link`` without a
URDF has no geometry and is a one-line error naming the axis and ``robot.urdf``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_one_validation import run
from tests_paths import SPECS
from verify_cases import replace_spec

from mrm_codegen.backends.pyfunc import compile_python
from mrm_codegen.errors import SpecError
from mrm_codegen.plant import PlantStructure, build_gravity
from mrm_codegen.plant.parameters import plant_param_values
from mrm_codegen.spec import load_spec
from mrm_codegen.spec.arm import arm_geometry, planar_geometry


def _axes_spec(tmp_path: Path, axis: str) -> Path:
    text = (SPECS / "reference.toml").read_text(encoding="utf-8")
    for key in ("z_link", "z_motor"):
        old = f"{key} = [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]"
        assert text.count(old) == 1
        text = text.replace(old, f"{key} = [{axis}, {axis}]")
    path = tmp_path / "axes.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_shipped_geometry_is_the_planar_arm(reference_spec) -> None:
    """Axes y, links along −x (so that z × u = +z: a positive angle lifts the link), frames parallel at q = 0,
    gravity −z, rotor axes tilted by the misalignment, inertia I_i·1 (axial part I_i)."""
    g = arm_geometry(reference_spec)
    L = reference_spec.plant.links
    assert g.gravity == (0.0, 0.0, -L.gravity) and g.n == 2
    for i, f in enumerate(g.links):
        assert f.axis == (0.0, 1.0, 0.0) and f.rotation == ((1, 0, 0), (0, 1, 0), (0, 0, 1))
        assert f.com == pytest.approx((-L.com[i], 0.0, 0.0), abs=0.0)
        assert np.array(f.inertia) @ np.array(f.axis) @ np.array(f.axis) == L.inertia[i]
        assert np.dot(f.motor_axis, f.axis) == pytest.approx(np.cos(L.misalignment), rel=1e-15)
    assert g.links[1].translation == pytest.approx((-L.length[0], 0.0, 0.0), abs=0.0)


def test_vertical_axis_is_a_horizontal_arm_and_simulates(tmp_path: Path) -> None:
    """z_link vertical: G(q) = 0 at every q, and simulate (which used to refuse it) runs."""
    path = _axes_spec(tmp_path, "[0.0, 0.0, 1.0]")
    spec = load_spec(path)
    gravity = compile_python(build_gravity(PlantStructure(2, "P0")))
    for q in ([0.0, 0.0], [0.7, -1.2]):
        assert np.abs(gravity(np.array([q[0], 0.0, q[1], 0.0]), np.array(plant_param_values(spec)))[0]).max() == 0.0
    o = run("simulate", path, tmp_path / "sim")
    assert (o.rc, o.stderr) == (0, ""), o
    assert json.loads((tmp_path / "sim" / "metrics.json").read_text())["methods"]["proposed"]["joint1"]


def test_non_planar_arm_without_urdf_is_one_line_naming_robot_urdf(reference_spec) -> None:
    spec = replace_spec(reference_spec, robot__z_link=((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)))
    with pytest.raises(SpecError) as err:
        planar_geometry(spec)
    msg = str(err.value)
    assert "robot.z_link[1]" in msg and "robot.urdf" in msg and "\n" not in msg
