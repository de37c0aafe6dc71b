"""URDF input (spec/urdf.py, spec/arm.py): the loaded arm against Pinocchio's own URDF parser, the shipped copies.

The independent check: yourdfpy reads the file for the tool, Pinocchio's ``buildModelFromUrdf`` reads the original
of example-robot-data for the test; the tool's ArmGeometry, turned into plant/spatial.py's dynamics, must give
Pinocchio's M(q), bias C(q, q̇)q̇ + G(q) and G(q). Tolerance as in tests/test_plant_spatial.py:
|ours − Pinocchio|_max ≤ 1e-12 · max(|Pinocchio|_max, 1): both sides compute the same float64 quantity by different
operation orders (a few hundred roundings of 2.2e-16; seen ≤ 1.5e-14 absolute on torques of ~50 Nm), while a
misplaced fixed joint or an inertia left unrotated shows at 1e-3 or more; the floor 1 (Nm, kg·m²) keeps the bound
meaningful where the reference vanishes, far below the plant's torque resolution (~1e-3 Nm).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from spatial_cases import evaluator, urdf_model

from mrm_codegen.spec.arm import ArmGeometry, load_urdf, misaligned_axis

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
REL = 1e-12

#: (shipped copy, example-robot-data original, joints Pinocchio keeps (the Panda's fingers locked), n)
ARMS = {"ur5": ("urdf/ur5.urdf", "ur_description/urdf/ur5_robot.urdf", None, 6),
        "panda": ("urdf/panda.urdf", "panda_description/urdf/panda.urdf", 7, 7)}


def _close(ours: np.ndarray, ref: np.ndarray, what: str) -> None:
    err, scale = np.abs(ours - ref).max(), max(np.abs(ref).max(), 1.0)
    assert err <= REL * scale, f"{what}: |ours - pinocchio| = {err:.3e} > {REL:g} * {scale:.3e}"


def rows(geometry: ArmGeometry) -> list[dict]:
    return [{"rotation": L.rotation, "translation": L.translation, "axis": L.axis, "mass": L.mass, "com": L.com,
             "inertia": L.inertia} for L in geometry.links]


def original(relative: str) -> Path:
    import importlib.metadata

    from spatial_cases import ROBOTS
    return Path(str(importlib.metadata.distribution("example-robot-data").locate_file(f"{ROBOTS}/{relative}")))


@pytest.mark.parametrize("name", sorted(ARMS))
def test_loaded_arm_agrees_with_pinocchio(name: str) -> None:
    """The shipped copy through yourdfpy and spec/urdf.py vs the original through Pinocchio: fixed joints merged
    (UR5's ee_link, the Panda's link8, hand and fingers locked at zero), inertias moved and rotated."""
    copy, orig, keep, n = ARMS[name]
    geometry = load_urdf(EXAMPLES / copy, n, 0.0, copy)
    assert geometry.n == n and geometry.gravity == (0.0, 0.0, -9.81)
    model = urdf_model(orig, keep=keep)
    data = model.createData()
    ev = evaluator(f"urdf {name}", rows(geometry), geometry.gravity)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        M, bias, G, _, _ = ev(q, qd, np.zeros(n))
        Mp = pin.crba(model, data, q)
        _close(M.reshape(n, n), np.triu(Mp) + np.triu(Mp, 1).T, f"{name}: M(q)")
        _close(bias, pin.rnea(model, data, q, qd, np.zeros(n)), f"{name}: C(q, qd) qd + G(q)")
        _close(G, pin.computeGeneralizedGravity(model, data, q), f"{name}: G(q)")


def test_the_original_and_the_copy_load_alike() -> None:
    """The UR5 original (meshes, gazebo and transmission elements) reads to the same arm as the shipped copy."""
    copy, orig, _, n = ARMS["ur5"]
    a, b = load_urdf(original(orig), n, 0.01, "x"), load_urdf(EXAMPLES / copy, n, 0.01, "x")
    assert a.links == b.links


def test_rotor_axis_is_the_joint_axis_in_the_parent_frame_misaligned() -> None:
    """z_mi = R_i⁰ a_i turned by the misalignment: unit, at angle ε from the nominal axis (cos ε = D of (17))."""
    copy, _, _, n = ARMS["panda"]
    eps = 0.01
    g = load_urdf(EXAMPLES / copy, n, eps, copy)
    for L in g.links:
        nominal = np.array(L.rotation) @ np.array(L.axis)
        zm = np.array(L.motor_axis)
        assert abs(np.linalg.norm(zm) - 1) < 1e-15
        assert abs(zm @ nominal - np.cos(eps)) < 1e-15
        assert np.allclose(zm, misaligned_axis(nominal, eps), rtol=0, atol=0)


def test_the_shipped_copies_are_current() -> None:
    """examples/urdf/*.urdf are what tools/urdf_copies.py writes from the installed example-robot-data."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import urdf_copies
    finally:
        sys.path.remove(str(ROOT / "tools"))
    assert urdf_copies.main(["--check"]) == 0
