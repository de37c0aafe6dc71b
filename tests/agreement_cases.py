"""The arms of the verify/simulate agreement test (tests/verify/test_verify_simulate_agreement.py): the shipped specs,
seeded coarse-encoder, slow-sample and high-gain variants of the reference, the 6-joint UR5 example and a 5-joint
arm (the UR5 with its last joint fixed: the first five joints of the example spec)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from closed_loop_cases import perturbations
from tests_paths import SPECS
from verify_cases import spec_text

from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.simulate.report import PAPER_STEADY
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify.runner import verify_spec
from mrm_codegen.verify.verdict import Verdict

ROOT = SPECS.parent
EXAMPLES = ROOT / "examples"


def five_joint_ur5(folder: Path) -> Path:
    """examples/ur5.toml cut to its first five joints, with a copy of urdf/ur5.urdf whose wrist_3_joint is fixed
    (the tool hangs from wrist 2); every per-joint list loses its last entry."""
    urdf = (EXAMPLES / "urdf" / "ur5.urdf").read_text(encoding="utf-8")
    fixed, count = re.subn(r'<joint name="wrist_3_joint" type="revolute">', '<joint name="wrist_3_joint" '
                           'type="fixed">', urdf)
    assert count == 1
    (folder / "ur5_5dof.urdf").write_text(fixed, encoding="utf-8")
    lines = []
    for line in (EXAMPLES / "ur5.toml").read_text(encoding="utf-8").splitlines():
        m = re.match(r"^(\w+ = )\[([^\[\]]*)\](.*)$", line)
        if m and len(m.group(2).split(", ")) == 6:
            line = m.group(1) + "[" + ", ".join(m.group(2).split(", ")[:5]) + "]" + m.group(3)
        line = line.replace("n_joints = 6", "n_joints = 5").replace('urdf = "urdf/ur5.urdf"', 'urdf = "ur5_5dof.urdf"')
        line = line.replace('name = "ur5"', 'name = "ur5_5dof"')
        lines.append(line)
    path = folder / "ur5_5dof.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def variant(folder: Path, name: str, **changes: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(spec_text("reference", meta__name=f'"{name}"', **changes), encoding="utf-8")
    return path


def case_files(folder: Path) -> dict[str, Path]:
    """name -> spec file, written into ``folder`` where they are variants."""
    return {
        "reference": SPECS / "reference.toml",
        "paper": SPECS / "paper.toml",
        "coarse_encoder_12bit_seed3": variant(folder, "coarse12", plant_sensors__link_bits="12",
                                              plant_collisions__seed="3"),
        "slow_sample_1ms": variant(folder, "slow1ms", controller__sample_period='"1 ms"'),
        "high_gain_beta_x6": variant(folder, "highgain", gains__beta_iv="2100"),
        "ur5_6_joints": EXAMPLES / "ur5.toml",
        "ur5_5_joints": five_joint_ur5(folder),
    }


E_STEADY, EDOT_STEADY = PAPER_STEADY["proposed"]
#: name -> built to violate (some required condition not PROVED, and the simulation loses the band)
VIOLATING = {"coarse_encoder_12bit_seed3", "slow_sample_1ms", "high_gain_beta_x6"}


def _tracks(spec, edit) -> tuple[bool, str]:
    try:
        log = run_closed_loop(spec, duration=2.0, edit_params=edit)
    except SimulationDiverged as exc:
        return False, exc.divergence.line()
    worst = np.abs(log.e[log.t >= 1.0]).max(axis=0)
    return bool(np.all(worst < E_STEADY)), f"{edit}: max |e| over 1-2 s {np.array2string(worst, precision=3)} rad"


def check_agreement(name: str, path: Path, n_perturbations: int = 2) -> None:
    """The claim of tests/verify/test_verify_simulate_agreement.py on one arm (its docstring)."""
    spec = load_valid_spec(str(path))
    result = verify_spec(spec, path, checks=("loop", "constants"))
    required = [c for c in result.conditions if c.required and not c.id.startswith(("T1a", "T1b"))]
    not_proved = [f"{c.id} {c.verdict.value}" for c in required if c.verdict is not Verdict.PROVED]
    if name in VIOLATING:
        assert not_proved, f"{name} was built to violate, yet every required condition but T1 is PROVED"
        ok, why = _tracks(spec, None)
        assert not ok, f"{name}: not PROVED ({not_proved}) and the simulation indeed loses the band: {why}"
        return
    if not_proved:
        return  # allowed either way (the test module's docstring); the paper spec: rho and Q UNKNOWN
    runs = [_tracks(spec, e) for e in perturbations(n_perturbations)]
    assert all(ok for ok, _ in runs), f"{name}: every required condition but T1 PROVED, yet {runs}"
    floors = [c.details["edot_floor_bound_rad_s"] for c in result.conditions if c.id.startswith("Q[")]
    assert len(floors) == spec.n and all(f > EDOT_STEADY for f in floors), floors
