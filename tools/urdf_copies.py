"""Write the kinematics-and-inertia copies of example-robot-data's UR5 and Panda URDFs shipped in examples/urdf/.

    python tools/urdf_copies.py            # rewrite examples/urdf/{ur5,panda}.urdf from the installed package
    python tools/urdf_copies.py --check    # exit 1 if a copy differs from what this would write

What a copy keeps: every <link> with its <inertial>, every <joint> with its origin, axis and limits, in file
order. What it drops: <visual>, <collision> (meshes are not redistributed here and the plant does not use them),
<gazebo>, <transmission> and comments. The Panda's two finger joints (prismatic, the second a <mimic>) become
fixed at their zero position: the arm has 7 joint modules, and the loader refuses prismatic and mimic joints
(docs/spec.md). Both changes are stated in the copy's header, as Apache-2.0 (the Panda's licence) asks.
The provenance (package version, original path and sha256) is in examples/urdf/PROVENANCE.md; a test
(tests/spec/test_spec_urdf.py) checks the copies against the originals through Pinocchio.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "examples" / "urdf"
ROBOTS = "cmeel.prefix/share/example-robot-data/robots"
#: (copy, original under ROBOTS, joints locked at zero, licence of the original)
COPIES = (
    ("ur5.urdf", "ur_description/urdf/ur5_robot.urdf", (), "BSD (upstream ur_description); example-robot-data: "
     "BSD-2-Clause, LICENSE.example-robot-data"),
    ("panda.urdf", "panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2"),
     "Apache-2.0, LICENSE.franka_description"),
)
DROP = ("visual", "collision", "gazebo", "transmission")


def original(relative: str) -> Path:
    return Path(str(importlib.metadata.distribution("example-robot-data").locate_file(f"{ROBOTS}/{relative}")))


def copy_text(relative: str, locked: tuple[str, ...], licence: str) -> str:
    src = original(relative)
    root = ET.fromstring(src.read_bytes())
    for parent in root.iter():
        for child in list(parent):
            if child.tag in DROP:
                parent.remove(child)
    for joint in root.iter("joint"):
        if joint.get("name") in locked:
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
                for e in joint.findall(tag):
                    joint.remove(e)
    ET.indent(root, space="  ")
    version = importlib.metadata.version("example-robot-data")
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    changes = "visual, collision, gazebo and transmission elements and comments removed"
    if locked:
        changes += "; joints " + ", ".join(locked) + " made fixed at zero (type, axis, limit, mimic removed)"
    header = (f"<!-- Copy of example-robot-data {version}: robots/{relative} (sha256 {sha}).\n"
              f"     Changed by mrm-codegen tools/urdf_copies.py: {changes}.\n"
              f"     Licence of the original: {licence}; see PROVENANCE.md. -->\n")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + header + ET.tostring(root, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a shipped copy is stale")
    args = ap.parse_args(argv)
    stale = []
    for name, relative, locked, licence in COPIES:
        text = copy_text(relative, locked, licence)
        target = OUT / name
        if args.check:
            if not target.exists() or target.read_text(encoding="utf-8") != text:
                stale.append(name)
        else:
            OUT.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
            print(f"wrote {target.relative_to(ROOT)}")
    if stale:
        print("stale: " + ", ".join(stale) + " (run python tools/urdf_copies.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
