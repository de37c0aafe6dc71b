"""A chain picked out of a larger URDF (``robot.base_link``, ``robot.tip_link``, ``robot.locked``, docs/spec.md).

The independent check is Pinocchio: its own parser reads the example-robot-data original, ``buildReducedModel``
locks every joint that is not one of the chain's at the spec's locked positions (the others of the tree at 0) and
its CRBA, RNEA and gravity of that model must be the tool's plant's M(q), C(q, q̇)q̇ + G(q) and G(q). Pinocchio
keeps the whole tree (the other arm, the legs, the head, the locked gripper) and its world frame is the root
link's, so the comparison also checks what the tool leaves out (only what hangs from the fixed base) and its
gravity direction when the base link is not the root (a locked torso joint tilts it). Tolerance as in
tests/spec/test_spec_urdf.py: 1e-12 relative with a floor of 1 (Nm, kg·m²), two float64 computations of one quantity
in different operation orders; a lock at another position shows at 1e-5 kg·m² or more
(``test_the_lock_position_matters``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from spatial_cases import evaluator
from test_spec_urdf import REL, agrees_with_pinocchio, original, rows
from tests_paths import ROOT

from mrm_codegen.spec.arm import ArmGeometry, urdf_geometry
from mrm_codegen.spec.urdf import Selection, read_urdf

#: name → (example-robot-data file, base_link, tip_link, locked {joint: SI position}, n)
CHAINS: dict[str, tuple[str, str, str, dict[str, float], int]] = {
    # a humanoid: the left arm from the torso, its gripper locked half closed, the torso pitched (a tilted base)
    "talos left arm": ("talos_data/robots/talos_reduced.urdf", "torso_2_link", "arm_left_7_link",
                       {"gripper_left_joint": -0.5, "torso_2_joint": 0.3}, 7),
    # a dual-arm robot: the left arm, its two prismatic fingers (one a <mimic>) locked apart
    "baxter left arm": ("baxter_description/urdf/baxter.urdf", "torso", "left_wrist",
                        {"l_gripper_l_finger_joint": 0.01, "l_gripper_r_finger_joint": -0.01}, 7),
    # a gripper joint on a 6-joint arm, no base or tip given: the file's one chain once the gripper is locked
    "z1 gripper locked": ("z1_description/urdf/z1.urdf", "", "", {"jointGripper": -0.7}, 6),
    # the Panda original with its prismatic fingers locked open
    "panda fingers locked": ("panda_description/urdf/panda.urdf", "", "",
                             {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}, 7),
}


def chain_geometry(name: str) -> tuple[ArmGeometry, list[str]]:
    rel, base, tip, locked, n = CHAINS[name]
    chain = read_urdf(original(rel), n, rel, "test", Selection(base, tip, tuple(locked.items())))
    return urdf_geometry(chain, 0.0, 9.81), [b.joint for b in chain.bodies]


def reduced_model(rel: str, keep: list[str], locked: dict[str, float]) -> pin.Model:
    """Pinocchio's model of the file with every joint but ``keep`` locked: at its ``locked`` position, else 0."""
    model = pin.buildModelFromUrdf(str(original(rel)))
    q_ref = pin.neutral(model)
    for joint, value in locked.items():
        jid = model.getJointId(joint)
        q_ref[model.joints[jid].idx_q] = value  # revolute or prismatic: one coordinate
    lock = [jid for jid in range(1, model.njoints) if model.names[jid] not in keep]
    return pin.buildReducedModel(model, lock, q_ref)


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_the_selected_locked_chain_agrees_with_pinocchio(name: str) -> None:
    rel, _, _, locked, n = CHAINS[name]
    geometry, joints = chain_geometry(name)
    model = reduced_model(rel, joints, locked)
    assert list(model.names[1:]) == joints  # the same joints, in the same order
    assert geometry.n == n
    agrees_with_pinocchio(f"chain {name}", geometry, model, seed=11)


#: each chain's locks moved (the gripper 0.2 rad, the fingers 1 cm): what the comparison must be able to see
MOVED = {"z1 gripper locked": {"jointGripper": -0.5},
         "talos left arm": {"gripper_left_joint": -0.3, "torso_2_joint": 0.3},
         "baxter left arm": {"l_gripper_l_finger_joint": 0.0, "l_gripper_r_finger_joint": 0.0}}


@pytest.mark.parametrize("name", sorted(MOVED))
def test_the_lock_position_matters(name: str) -> None:
    """The comparison above can fail: Pinocchio's model with the locks elsewhere differs from the tool's M(q) by
    far more than the tolerance (seen: 2.2e-4, 4.2e-4 and 1.1e-5 kg·m² for the Z1, Talos and Baxter)."""
    rel, _, _, _, n = CHAINS[name]
    geometry, joints = chain_geometry(name)
    model = reduced_model(rel, joints, MOVED[name])
    data = model.createData()
    q = np.random.default_rng(3).uniform(-1, 1, n)
    M = evaluator(f"chain {name}", rows(geometry), geometry.gravity)(q, np.zeros(n), np.zeros(n))[0]
    Mp = pin.crba(model, data, q)
    err = np.abs(M.reshape(n, n) - (np.triu(Mp) + np.triu(Mp, 1).T)).max()
    assert err > 1e3 * REL * max(np.abs(Mp).max(), 1.0), err


def test_a_tilted_base_turns_gravity() -> None:
    """The Talos torso pitched by the lock of torso_2_joint (0.3 rad about y): gravity in the base frame is
    (0, 0, −g) of the root turned back by 0.3 rad, g (sin 0.3, 0, −cos 0.3) — up to the rounding of the
    rotations (1e-15)."""
    geometry, _ = chain_geometry("talos left arm")
    ref = 9.81 * np.array([np.sin(0.3), 0.0, -np.cos(0.3)])
    assert np.abs(np.array(geometry.gravity) - ref).max() <= 1e-14
    base = read_urdf(original(CHAINS["baxter left arm"][0]), 7, "b", "test",
                     Selection("torso", "left_wrist", tuple(CHAINS["baxter left arm"][3].items())))
    assert urdf_geometry(base, 0.0, 9.81).gravity == (0.0, 0.0, -9.81)  # baxter's torso is not turned


def test_what_hangs_from_the_base_is_not_part_of_the_arm(tmp_path: Path) -> None:
    """A second arm on the base (a revolute and a prismatic joint, which the chain could not hold) leaves the
    selected chain exactly as the file without it gives it."""
    from test_urdf_errors import JOINT, LINK, arm

    other = (LINK.format(name="r1", cx=0.2, m=1.0, ixx=0.001, iyy=0.01, izz=0.01)
             + LINK.format(name="r2", cx=0.1, m=0.5, ixx=0.001, iyy=0.005, izz=0.005))
    branch = (JOINT.format(name="r_j1", type="revolute", parent="base", child="r1", x=0, z=0.3, extra="")
              + JOINT.format(name="r_j2", type="prismatic", parent="r1", child="r2", x=0.2, z=0, extra=""))
    (tmp_path / "two.urdf").write_text(arm(extra_link=other, extra_joint=branch), encoding="utf-8")
    (tmp_path / "one.urdf").write_text(arm(), encoding="utf-8")
    two = read_urdf(tmp_path / "two.urdf", 2, "two.urdf", "t", Selection(tip_link="l2"))
    one = read_urdf(tmp_path / "one.urdf", 2, "one.urdf", "t")
    assert two.bodies == one.bodies and two.up == one.up


# --- a spec of one arm of a humanoid: spec and generate ----------------------------------------------------------

def talos_spec(tmp_path: Path) -> Path:
    """examples/panda.toml's 7-joint motor side on the Talos left arm: its URDF (absolute path), the chain and
    the lock, the reference moved to the middle of each joint's limits (±10°, inside every one of them)."""
    rel, base, tip, locked, n = CHAINS["talos left arm"]
    geometry_chain = read_urdf(original(rel), n, rel, "t", Selection(base, tip, tuple(locked.items())))
    mid = [(lo + hi) / 2 for lo, hi in (b.limits for b in geometry_chain.bodies)]
    text = (ROOT / "examples" / "panda.toml").read_text(encoding="utf-8")
    locks = ", ".join(f'{k} = "{v} rad"' for k, v in locked.items())
    text = re.sub(r'^urdf = .*$', f'urdf = "{original(rel)}"\nbase_link = "{base}"\ntip_link = "{tip}"\n'
                  f'locked = {{{locks}}}', text, count=1, flags=re.M)
    text = re.sub(r'^offset = .*$', "offset = [" + ", ".join(repr(m) for m in mid) + "]", text, count=1, flags=re.M)
    text = re.sub(r'^amplitude = \[".*$', 'amplitude = "10 deg"', text, count=1, flags=re.M)
    path = tmp_path / "talos_left_arm.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_spec_and_generate_on_one_arm_of_a_humanoid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`mrm-codegen spec` prints the selection as read (the lock in rad, SI), the printed text loads to the same
    spec (the same chain and locks), and `generate` builds the arm."""
    from test_spec_validation import run

    from mrm_codegen.validation import load_valid_spec

    spec = talos_spec(tmp_path)
    rc, out, err = run(["spec", "--spec", str(spec)], capsys)
    assert rc == 0, err
    assert 'base_link = "torso_2_link"' in out and 'tip_link = "arm_left_7_link"' in out
    assert "locked = {gripper_left_joint = -0.5, torso_2_joint = 0.3}" in out
    (tmp_path / "printed.toml").write_text(out, encoding="utf-8")
    assert load_valid_spec(tmp_path / "printed.toml") == load_valid_spec(spec)
    rc, _, err = run(["generate", "--spec", str(spec), "--out", str(tmp_path / "out"), "--precision", "double"],
                     capsys)
    assert rc == 0, err
    assert (tmp_path / "out" / "manifest.json").is_file()
