"""URDF input (spec/urdf.py, spec/arm.py): the loaded arm against Pinocchio's own URDF parser, the shipped copies.

The independent check: yourdfpy reads the file for the tool, Pinocchio's ``buildModelFromUrdf`` reads the original
of example-robot-data for the test; the tool's ArmGeometry, turned into plant/spatial.py's dynamics, must give
Pinocchio's M(q), bias C(q, q̇)q̇ + G(q) and G(q). Tolerance as in tests/plant/test_plant_spatial.py:
|ours − Pinocchio|_max ≤ 1e-12 · max(|Pinocchio|_max, 1): both sides compute the same float64 quantity by different
operation orders (a few hundred roundings of 2.2e-16; seen ≤ 1.5e-14 absolute on torques of ~50 Nm), while a
misplaced fixed joint or an inertia left unrotated shows at 1e-3 or more; the floor 1 (Nm, kg·m²) keeps the bound
meaningful where the reference vanishes, far below the plant's torque resolution (~1e-3 Nm).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from spatial_cases import evaluator, urdf_model
from tests_paths import ROOT

from mrm_codegen.spec.arm import ArmGeometry, arm_geometry, load_urdf, misaligned
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.cli]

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


def _copied_from() -> str:
    """The example-robot-data version the shipped copies were made from (their header says it)."""
    head = (EXAMPLES / "urdf/ur5.urdf").read_text(encoding="utf-8").split("\n", 2)[1]
    return head.split("Copy of example-robot-data ", 1)[1].split(":", 1)[0]


def _same_originals() -> None:
    """The comparisons with the originals need the package version the copies were made from (another version
    may change the files: then rerun tools/urdf_copies.py and tools/example_specs.py, and review the diff)."""
    import importlib.metadata

    installed = importlib.metadata.version("example-robot-data")
    if installed != _copied_from():
        pytest.skip(f"example-robot-data {installed} installed, the copies are of {_copied_from()}")


def original(relative: str) -> Path:
    import importlib.metadata

    from spatial_cases import ROBOTS
    return Path(str(importlib.metadata.distribution("example-robot-data").locate_file(f"{ROBOTS}/{relative}")))


@pytest.mark.parametrize("name", sorted(ARMS))
def test_loaded_arm_agrees_with_pinocchio(name: str) -> None:
    """The shipped copy through yourdfpy and spec/urdf.py vs the original through Pinocchio: fixed joints merged
    (UR5's ee_link, the Panda's link8, hand and fingers locked at zero), inertias moved and rotated."""
    _same_originals()
    copy, orig, keep, n = ARMS[name]
    geometry = load_urdf(EXAMPLES / copy, n, 0.0, copy)
    assert geometry.n == n and geometry.gravity == (0.0, 0.0, -9.81)
    model = urdf_model(orig, keep=keep)
    agrees_with_pinocchio(f"urdf {name}", geometry, model, seed=7)


def agrees_with_pinocchio(name: str, geometry: ArmGeometry, model: object, seed: int) -> None:
    """M(q), C(q, q̇) q̇ + G(q) and G(q) of the plant built from ``geometry`` equal Pinocchio's (CRBA, RNEA) at
    five random states, to REL relative with a floor of 1."""
    n = geometry.n
    data = model.createData()
    ev = evaluator(name, rows(geometry), geometry.gravity)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        M, bias, G, _, _ = ev(q, qd, np.zeros(n))
        Mp = pin.crba(model, data, q)
        _close(M.reshape(n, n), np.triu(Mp) + np.triu(Mp, 1).T, f"{name}: M(q)")
        _close(bias, pin.rnea(model, data, q, qd, np.zeros(n)), f"{name}: C(q, qd) qd + G(q)")
        _close(G, pin.computeGeneralizedGravity(model, data, q), f"{name}: G(q)")


def test_the_original_and_the_copy_load_alike() -> None:
    """The UR5 original (meshes, gazebo and transmission elements) reads to the same arm as the shipped copy."""
    _same_originals()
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
        assert tuple(zm) == misaligned(nominal, eps)


def _tool(name: str):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        return __import__(name)
    finally:
        sys.path.remove(str(ROOT / "tools"))


def test_the_shipped_copies_are_current() -> None:
    """examples/urdf/*.urdf are what tools/urdf_copies.py writes from the installed example-robot-data."""
    _same_originals()
    assert _tool("urdf_copies").main(["--check"]) == 0


def test_the_example_specs_are_current() -> None:
    """examples/{ur5,panda}.toml are what tools/example_specs.py writes (its rule: the motor side scaled to each
    joint's static gravity torque, computed by Pinocchio on the shipped URDF)."""
    assert _tool("example_specs").main(["--check"]) == 0


# --- the spec field ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(ARMS))
def test_example_spec_derives_the_axes_pinocchio_sees(name: str) -> None:
    """robot.z_link of an example spec (left out, so derived) is each joint axis at q = 0 in the base frame, as
    Pinocchio's forward kinematics of the original URDF places it (1e-12: rpy angles typed to 16 digits leave
    ~1e-16 in the rotations); z_motor is the same axis (the misalignment is the plant's)."""
    _same_originals()
    _, orig, keep, n = ARMS[name]
    spec = load_valid_spec(EXAMPLES / f"{name}.toml")
    model = urdf_model(orig, keep=keep)
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(n))
    for i in range(n):
        axis = {"RX": 0, "RY": 1, "RZ": 2}[model.joints[i + 1].shortname()[-2:]]
        ref = data.oMi[i + 1].rotation[:, axis]
        assert np.abs(np.array(spec.robot.z_link[i]) - ref).max() <= 1e-12, (name, i)
    assert spec.robot.z_motor == spec.robot.z_link
    assert arm_geometry(spec) == load_urdf(EXAMPLES / ARMS[name][0], n, spec.plant.links.misalignment,
                                           ARMS[name][0], spec.plant.links.gravity)


def test_the_manifest_records_the_urdf_and_its_sha256(tmp_path: Path) -> None:
    """A changed URDF changes generate's manifest (its sha256 of the bytes read); a planar spec has no record, so
    the shipped outputs are unchanged."""
    from test_urdf_errors import arm, urdf_spec

    from mrm_codegen.generate import build_files

    (tmp_path / "arm.urdf").write_text(arm(), encoding="utf-8")
    (tmp_path / "spec.toml").write_text(urdf_spec(), encoding="utf-8")
    first = load_valid_spec(tmp_path / "spec.toml").urdf_chain.record()
    assert first == {"file": "arm.urdf", "sha256": hashlib.sha256((tmp_path / "arm.urdf").read_bytes()).hexdigest()}
    (tmp_path / "arm.urdf").write_text(arm(m2="0.7"), encoding="utf-8")
    second = load_valid_spec(tmp_path / "spec.toml")
    assert second.urdf_chain.record()["sha256"] != first["sha256"]
    manifest = json.loads(build_files(second, tmp_path / "spec.toml", "double", shipped=False)["manifest.json"])
    assert manifest["spec"]["urdf"] == second.urdf_chain.record()
    assert load_valid_spec(None).urdf_chain is None


def test_a_relative_urdf_is_relative_to_the_spec_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """From another working folder the example spec still finds examples/urdf/ (docs/spec.md)."""
    monkeypatch.chdir(tmp_path)
    spec = load_valid_spec(EXAMPLES / "ur5.toml")
    assert spec.urdf_chain is not None and spec.urdf_chain.path == str((EXAMPLES / "urdf/ur5.urdf").resolve())


def test_dump_of_a_urdf_spec_reads_back_next_to_the_spec(tmp_path: Path) -> None:
    """``mrm-codegen spec`` prints ``robot.urdf`` as the spec wrote it (relative to the spec file) and leaves out
    what the URDF gives; saved next to the spec (here: a copy of examples/ with the URDF beside it), the text reads
    back to the same arm and the same values."""
    import shutil

    spec = load_valid_spec(EXAMPLES / "panda.toml")
    text = dump_spec(spec)
    assert "length =" not in text and 'urdf = "urdf/panda.urdf"' in text and str(EXAMPLES) not in text
    (tmp_path / "urdf").mkdir()
    shutil.copy(EXAMPLES / "urdf/panda.urdf", tmp_path / "urdf/panda.urdf")
    (tmp_path / "dumped.toml").write_text(text, encoding="utf-8")
    back = load_valid_spec(tmp_path / "dumped.toml")
    assert back.urdf_chain.bodies == spec.urdf_chain.bodies and back.urdf_chain.sha256 == spec.urdf_chain.sha256
    same = dataclasses.replace(back, urdf_chain=spec.urdf_chain)
    assert same == spec


def test_dump_of_a_urdf_spec_saved_in_another_folder_reads_the_same_urdf(tmp_path: Path) -> None:
    """``tune`` writes best.toml into its --out folder and ``sweep`` its worst cases into worst/: with that
    ``folder`` the dumped ``robot.urdf`` is the URDF the spec read, relative to the folder (not the spec's own
    text, which names a file beside the saved spec that does not exist), so the saved spec loads the same arm."""
    spec = load_valid_spec(EXAMPLES / "panda.toml")
    folder = tmp_path / "tune" / "worst"
    folder.mkdir(parents=True)
    text = dump_spec(spec, folder=folder)
    assert 'urdf = "urdf/panda.urdf"' not in text  # the spec's own relative text would name folder/urdf/panda.urdf
    (folder / "best.toml").write_text(text, encoding="utf-8")
    back = load_valid_spec(folder / "best.toml")
    assert back.urdf_chain.path == spec.urdf_chain.path and back.urdf_chain.sha256 == spec.urdf_chain.sha256
    # the rest is the same spec: only the path's text (robot.urdf, the chain's record of it) differs
    robot = dataclasses.replace(back.robot, urdf=spec.robot.urdf)
    assert dataclasses.replace(back, robot=robot, urdf_chain=spec.urdf_chain) == spec
    assert dump_spec(spec) == dump_spec(spec, folder=EXAMPLES)  # saved next to the spec: the text is unchanged


def test_the_7_joint_example_generates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`mrm-codegen generate --spec examples/panda.toml` (issue 12's 7-DoF arm) succeeds, and its manifest names the
    URDF and its sha256 (the time is a benchmark, docs/benchmarks.md, not asserted: the machine is shared)."""
    from test_spec_validation import run

    out = tmp_path / "panda"
    rc, stdout, err = run(["generate", "--spec", str(EXAMPLES / "panda.toml"), "--out", str(out),
                           "--precision", "double"], capsys)
    assert rc == 0, err
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    sha = hashlib.sha256((EXAMPLES / "urdf/panda.urdf").read_bytes()).hexdigest()
    assert manifest["spec"]["urdf"] == {"file": "urdf/panda.urdf", "sha256": sha}


def random_urdf(seed: int, n: int = 4) -> str:
    """A random serial arm with what the example files leave out: rotated inertial frames, oblique and non-unit
    axes, continuous joints, fixed links between moving joints and a fixed side branch (a tool and a sensor)."""
    rng = np.random.default_rng(seed)

    def num(v) -> str:
        return " ".join(f"{x:.17g}" for x in v)

    def link(name: str) -> str:
        A = rng.normal(size=(3, 3)) * 0.05
        inertia = A @ A.T + 1e-3 * np.eye(3)
        return (f'<link name="{name}"><inertial><origin xyz="{num(rng.uniform(-0.1, 0.1, 3))}" '
                f'rpy="{num(rng.uniform(-np.pi, np.pi, 3))}"/><mass value="{rng.uniform(0.2, 3):.17g}"/>'
                f'<inertia ixx="{inertia[0, 0]:.17g}" ixy="{inertia[0, 1]:.17g}" ixz="{inertia[0, 2]:.17g}" '
                f'iyy="{inertia[1, 1]:.17g}" iyz="{inertia[1, 2]:.17g}" izz="{inertia[2, 2]:.17g}"/></inertial></link>')

    def joint(name: str, kind: str, parent: str, child: str) -> str:
        axis = "" if kind == "fixed" else f'<axis xyz="{num(rng.normal(size=3) * 2)}"/>'
        if kind == "revolute":  # urdfdom (Pinocchio's parser) requires the limits of a revolute joint
            axis += '<limit lower="-3.2" upper="3.2" effort="10" velocity="1"/>'
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{num(rng.uniform(-0.3, 0.3, 3))}" rpy="{num(rng.uniform(-np.pi, np.pi, 3))}"/>'
                f'{axis}</joint>')
    parts, parent = ['<link name="base"/>'], "base"
    for i in range(n):
        kind = "continuous" if i % 2 else "revolute"
        parts += [link(f"m{i}"), joint(f"j{i}", kind, parent, f"m{i}")]
        parts += [link(f"f{i}"), joint(f"fx{i}", "fixed", f"m{i}", f"f{i}")]  # moves with joint i
        parent = f"f{i}"
    parts += [link("tool"), joint("tool_joint", "fixed", parent, "tool"),
              link("sensor"), joint("sensor_joint", "fixed", "f1", "sensor")]  # a fixed branch mid-chain
    return '<robot name="random">' + "".join(parts) + "</robot>"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_trees_agree_with_pinocchio(seed: int, tmp_path: Path) -> None:
    """Random URDFs through yourdfpy and spec/urdf.py vs the same text through Pinocchio's parser: M, bias, G."""
    text, n = random_urdf(seed), 4
    (tmp_path / "arm.urdf").write_text(text, encoding="utf-8")
    geometry = load_urdf(tmp_path / "arm.urdf", n, 0.0, "arm.urdf")
    model = pin.buildModelFromXML(text)
    model.gravity.linear = np.array(geometry.gravity)
    data = model.createData()
    ev = evaluator(f"random urdf {seed}", rows(geometry), geometry.gravity)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        M, bias, G, _, _ = ev(q, qd, np.zeros(n))
        qp = pin.integrate(model, pin.neutral(model), q)  # a continuous joint's configuration is (cos q, sin q)
        Mp = pin.crba(model, data, qp)
        _close(M.reshape(n, n), np.triu(Mp) + np.triu(Mp, 1).T, f"random {seed}: M(q)")
        _close(bias, pin.rnea(model, data, qp, qd, np.zeros(n)), f"random {seed}: C(q, qd) qd + G(q)")
        _close(G, pin.computeGeneralizedGravity(model, data, qp), f"random {seed}: G(q)")
