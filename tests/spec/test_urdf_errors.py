"""Bad URDFs and bad URDF specs: one line naming the element, exit 2 through the loader's SpecError, nothing written.

Each case is a small URDF written here (a valid planar 2R arm, then one defect) next to a 2-joint spec derived from
specs/reference.toml with ``robot.urdf`` (the link tables and axes left out, as docs/spec.md says), run through
``mrm-codegen generate --spec … --out …``; the output folder must not appear.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_spec_validation import assert_one_line_error, run
from tests_paths import ROOT

from mrm_codegen.spec.loader import load_spec

LINK = ('<link name="{name}"><inertial><origin xyz="{cx} 0 0" rpy="0 0 0"/><mass value="{m}"/>'
        '<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>')
JOINT = ('<joint name="{name}" type="{type}"><parent link="{parent}"/><child link="{child}"/>'
         '<origin xyz="{x} 0 {z}" rpy="0 0 0"/><axis xyz="0 1 0"/>{extra}</joint>')


def arm(*, j2_type: str = "revolute", m2: str = "0.6", izz2: str = "0.005", iyy2: str = "0.005", extra_joint: str = "",
        extra_link: str = "", j2_parent: str = "l1", j2_extra: str = "") -> str:
    """A 2R arm in the xz plane (axes y, gravity −z), optionally with one defect."""
    links = [
        '<link name="base"/>',
        LINK.format(name="l1", cx=0.2, m=1.5, ixx=0.001, iyy=0.010, izz=0.010),
        LINK.format(name="l2", cx=0.15, m=m2, ixx=0.001, iyy=iyy2, izz=izz2),
        extra_link,
    ]
    joints = [
        JOINT.format(name="j1", type="revolute", parent="base", child="l1", x=0, z=0.1, extra=""),
        JOINT.format(name="j2", type=j2_type, parent=j2_parent, child="l2", x=0.25, z=0, extra=j2_extra),
        extra_joint,
    ]
    return '<?xml version="1.0"?>\n<robot name="two">\n' + "\n".join(links + joints) + "\n</robot>\n"


def urdf_spec(urdf: str = "arm.urdf", extra: str = "", keep_links: bool = False) -> str:
    """specs/reference.toml turned into a URDF spec: ``urdf`` in [robot], axes and link tables left out."""
    out = []
    for line in (ROOT / "specs" / "reference.toml").read_text(encoding="utf-8").splitlines():
        key = line.split("=")[0].strip()
        if key in ("z_link", "z_motor") or (key in ("length", "mass", "com", "inertia") and not keep_links):
            continue
        out.append(line)
        if line.startswith("n_joints"):
            out.append(f'urdf = "{urdf}"')
            out.append(extra)
    return "\n".join(out) + "\n"


THIRD = LINK.format(name="l3", cx=0.1, m=0.3, ixx=0.001, iyy=0.002, izz=0.002)
#: a tool fixed to l2, and joint limits of ±0.5 rad
TOOL = ('<joint name="tool" type="fixed"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0" rpy="0 0 0"/>'
        '</joint>')
LIMIT = '<limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>'


def planar_spec(extra: str) -> str:
    """specs/reference.toml (planar, no URDF) with ``extra`` in [robot]."""
    text = (ROOT / "specs" / "reference.toml").read_text(encoding="utf-8")
    return text.replace("\nn_joints = 2", f"\nn_joints = 2\n{extra}", 1)

#: name → (URDF text or None for no file, spec text, texts the one line must show)
CASES: dict[str, tuple[str | None, str, tuple[str, ...]]] = {
    "missing file": (None, urdf_spec(), ("robot.urdf = arm.urdf", "no such file")),
    "directory": (None, urdf_spec("."), ("robot.urdf = .", "not a directory")),
    "not XML": ("<robot name='x'><link name=", urdf_spec(), ("robot.urdf = arm.urdf", "URDF")),
    "prismatic joint": (arm(j2_type="prismatic"), urdf_spec(), ('joint "j2"', "'prismatic'")),
    "floating joint": (arm(j2_type="floating"), urdf_spec(), ('joint "j2"', "'floating'")),
    "planar joint": (arm(j2_type="planar"), urdf_spec(), ('joint "j2"', "'planar'")),
    "two moving children": (arm(extra_link=THIRD, extra_joint=JOINT.format(
        name="j3", type="revolute", parent="l1", child="l3", x=0, z=0.1, extra="")), urdf_spec(),
        ("serial chain", '"j2"', '"j3"')),
    "zero mass": (arm(m2="0"), urdf_spec(), ('link "l2"', "positive mass")),
    "inertia not positive semi-definite": (arm(izz2="-0.005"), urdf_spec(), ('link "l2"', "positive semi-definite")),
    "point-mass body (inertia not positive definite)": (arm(izz2="0", iyy2="0"), urdf_spec(),
                                                         ('link "l2" (moved by joint "j2")', "positive definite")),
    "more revolute joints than n_joints": (arm(extra_link=THIRD, extra_joint=JOINT.format(
        name="j3", type="revolute", parent="l2", child="l3", x=0.25, z=0, extra="")), urdf_spec(),
        ("robot.n_joints = 2", "j1, j2, j3")),
    "fewer revolute joints than n_joints": (arm(j2_type="fixed"), urdf_spec(), ("robot.n_joints = 2", "has 1")),
    "mimic joint": (arm(j2_extra='<mimic joint="j1"/>'), urdf_spec(), ('joint "j2"', "mimic")),
    "joint names an unknown link": (arm(j2_parent="nowhere"), urdf_spec(), ('joint "j2"', "'nowhere'")),
    "link table with a URDF": (arm(), urdf_spec(keep_links=True), ("plant.links.length = ", "robot.urdf")),
    "reference beyond the joint's limits": (arm(j2_extra=LIMIT),
                                            urdf_spec(), ("reference.amplitude[1] = ", '"j2"', "[-0.5, 0.5]")),
    "limits reversed": (arm(j2_extra='<limit lower="0.5" upper="-0.5" effort="1" velocity="1"/>'), urdf_spec(),
                        ('joint "j2"', "lower <= upper")),
    "axis disagrees with the URDF": (arm(), urdf_spec(extra="z_link = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]"),
                                     ("robot.z_link[0] = ", 'joint "j1"')),
    # robot.base_link / tip_link / locked (docs/spec.md): the name and a few valid ones, or the chain's defect
    "tip_link names no link": (arm(), urdf_spec(extra='tip_link = "l_2"'),
                               ("robot.tip_link = 'l_2'", "a link of arm.urdf", "3 links: base, l1, l2",
                                "did you mean 'l2'?")),
    "base_link names no link": (arm(), urdf_spec(extra='base_link = "foo"'),
                                ("robot.base_link = 'foo'", "3 links: base, l1, l2")),
    "locked names no joint": (arm(), urdf_spec(extra='locked = {j3 = 0.1}'),
                              ("robot.locked.j3 = 0.1", "a joint of arm.urdf", "2 joints: j1, j2")),
    "locked joint is fixed": (arm(extra_link=THIRD, extra_joint=TOOL), urdf_spec(extra='locked = {tool = 0.0}'),
                              ("robot.locked.tool = 0.0", "revolute, continuous or prismatic", "is fixed")),
    "locked beyond the joint's limits": (arm(j2_extra=LIMIT), urdf_spec(extra='locked = {j2 = "40 deg"}'),
                                         ("robot.locked.j2 = '40 deg'", "within joint \"j2\"'s URDF limits",
                                          "[-0.5, 0.5] rad")),
    "locked revolute joint in a length unit": (arm(), urdf_spec(extra='locked = {j2 = "3 mm"}'),
                                               ("robot.locked.j2 = '3 mm'", "unit of angle", "revolute joint")),
    "locked is not a table": (arm(), urdf_spec(extra="locked = 0.5"), ("robot.locked = 0.5", "{joint_name = ")),
    "tip not below the base": (arm(), urdf_spec(extra='base_link = "l2"\ntip_link = "l1"'),
                               ("robot.tip_link = 'l1'", "below robot.base_link 'l2'", "root link 'base'")),
    "prismatic joint on the chain": (arm(j2_type="prismatic"), urdf_spec(extra='tip_link = "l2"'),
                                     ('joint "j2"', "'prismatic'", "robot.locked")),
    "unlocked joint off the chain on a moving body": (
        arm(extra_link=THIRD, extra_joint=JOINT.format(name="grip", type="revolute", parent="l2", child="l3", x=0.1,
                                                       z=0, extra="")),
        urdf_spec(extra='tip_link = "l2"'), ('joint "grip"', "robot.locked to hold it", 'joint "j2"')),
    "chain shorter than n_joints": (arm(), urdf_spec(extra='tip_link = "l1"\nlocked = {j2 = 0.0}'),
                                    ("robot.n_joints = 2", "the chain from 'base' to 'l1' has 1: j1", "robot.locked")),
    "tip_link without a URDF": (None, planar_spec('tip_link = "l2"'),
                                ("robot.tip_link = 'l2'", "no value without robot.urdf")),
}


def write_case(tmp_path: Path, name: str) -> Path:
    urdf, spec, _ = CASES[name]
    if urdf is not None:
        (tmp_path / "arm.urdf").write_text(urdf, encoding="utf-8")
    path = tmp_path / "spec.toml"
    path.write_text(spec, encoding="utf-8")
    return path


def test_the_template_is_a_valid_urdf_spec(tmp_path: Path) -> None:
    """Without a defect the case template loads: the cases fail for their defect alone."""
    (tmp_path / "arm.urdf").write_text(arm(), encoding="utf-8")
    (tmp_path / "spec.toml").write_text(urdf_spec(), encoding="utf-8")
    spec = load_spec(tmp_path / "spec.toml")
    assert spec.urdf_chain is not None and [b.joint for b in spec.urdf_chain.bodies] == ["j1", "j2"]
    assert spec.robot.z_link == ((0.0, 1.0, 0.0), (0.0, 1.0, 0.0)) == spec.robot.z_motor
    assert spec.plant.links.mass == ()


@pytest.mark.parametrize("name", sorted(CASES))
def test_generate_refuses_a_bad_urdf(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_case(tmp_path, name)
    out_dir = tmp_path / "out"
    rc, out, err = run(["generate", "--spec", str(spec), "--out", str(out_dir)], capsys)
    assert_one_line_error(rc, out, err, f"{spec}: ", *CASES[name][2])
    assert not out_dir.exists()
