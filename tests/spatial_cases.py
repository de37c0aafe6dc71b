"""Arms for tests/plant/test_plant_spatial.py, built once as a :class:`SpatialArm` and once as a Pinocchio Model.

Pinocchio (PyPI ``pin``, a test dependency) is the independent check: its Model is built here directly from the
same numbers (joint placement, axis, mass, centre of mass, inertia about it), or read by its own URDF parser
from example-robot-data's files, and converted to a SpatialArm joint by joint.
"""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pinocchio as pin
import sympy as sp

from mrm_codegen.plant.spatial import SpatialArm, SpatialLink, dynamics_function
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.evaluate import Evaluator

ROBOTS = "cmeel.prefix/share/example-robot-data/robots"
_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def arm(rows: list[dict], gravity) -> SpatialArm:
    """A SpatialArm from numeric rows (rotation, translation, axis, mass, com, inertia)."""
    def m(a) -> sp.Matrix:
        return sp.Matrix(3, 3, [sp.Float(float(x)) for x in np.asarray(a).ravel()])

    def v(a) -> list[sp.Expr]:
        return [sp.Float(float(x)) for x in a]
    return SpatialArm(tuple(SpatialLink(m(r["rotation"]), v(r["translation"]), v(r["axis"]), sp.Float(float(r["mass"])),
                                        v(r["com"]), m(r["inertia"])) for r in rows), v(gravity))


def pin_model(rows: list[dict], gravity) -> pin.Model:
    model = pin.Model()
    parent = 0
    for k, r in enumerate(rows):
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.asarray(r["axis"], dtype=float)),
                             pin.SE3(np.asarray(r["rotation"], dtype=float), np.asarray(r["translation"], dtype=float)),
                             f"joint{k + 1}")
        model.appendBodyToJoint(jid, pin.Inertia(float(r["mass"]), np.asarray(r["com"], dtype=float),
                                                 np.asarray(r["inertia"], dtype=float)), pin.SE3.Identity())
        parent = jid
    model.gravity.linear = np.asarray(gravity, dtype=float)
    return model


def planar_rows(length, mass, com, inertia, off_plane: float = 0.0) -> list[dict]:
    """The planar arm of plant/rigid_body.py as a spatial arm: axes z, links along x, gravity −y (q_1 from the
    horizontal). ``off_plane`` sets I_xx, I_yy, which a planar motion about z must not feel."""
    rows = []
    for i in range(len(mass)):
        rows.append({"rotation": np.eye(3), "translation": [length[i - 1] if i else 0.0, 0.0, 0.0],
                     "axis": [0.0, 0.0, 1.0], "mass": mass[i], "com": [com[i], 0.0, 0.0],
                     "inertia": np.diag([off_plane, 2 * off_plane, inertia[i]])})
    return rows


def shipped_rows(spec: Spec) -> tuple[list[dict], list[float]]:
    L = spec.plant.links
    return planar_rows(L.length, L.mass, L.com, L.inertia, off_plane=0.003), [0.0, -L.gravity, 0.0]


def random_rows(n: int, seed: int) -> tuple[list[dict], list[float]]:
    """Random axes, placements (rotation about a random axis, translation up to 0.3 m), masses, centres of mass
    and SPD inertias (A Aᵀ + 1e-3 I)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        A = rng.normal(size=(3, 3)) * 0.05
        axis = rng.normal(size=3)
        rows.append({"rotation": _rotation(rng.normal(size=3), rng.uniform(-np.pi, np.pi)),
                     "translation": rng.uniform(-0.3, 0.3, 3), "axis": axis / np.linalg.norm(axis),
                     "mass": rng.uniform(0.5, 3.0), "com": rng.uniform(-0.1, 0.1, 3),
                     "inertia": A @ A.T + 1e-3 * np.eye(3)})
    return rows, [0.0, 0.0, -9.81]


def urdf_model(relative: str, keep: int | None = None) -> pin.Model:
    """A Model from an example-robot-data URDF (Pinocchio's parser); joints after the first ``keep`` are
    locked at zero (the Panda's prismatic fingers)."""
    path = importlib.metadata.distribution("example-robot-data").locate_file(f"{ROBOTS}/{relative}")
    model = pin.buildModelFromUrdf(str(path))
    if keep is not None and model.njoints - 1 > keep:
        model = pin.buildReducedModel(model, list(range(keep + 1, model.njoints)), pin.neutral(model))
    return model


def rows_from_model(model: pin.Model) -> tuple[list[dict], list[float]]:
    """Joint-by-joint rows of a serial Pinocchio model of RX/RY/RZ joints."""
    rows = []
    for j in range(1, model.njoints):
        assert model.parents[j] == j - 1, "serial chain"
        X, Y = model.jointPlacements[j], model.inertias[j]
        rows.append({"rotation": X.rotation, "translation": X.translation, "axis": _AXES[model.joints[j].shortname()],
                     "mass": Y.mass, "com": Y.lever, "inertia": Y.inertia})
    return rows, list(model.gravity.linear)


_EVALUATORS: dict[str, Evaluator] = {}


def evaluator(key: str, rows: list[dict], gravity) -> Evaluator:
    """The arm's dynamics Function, built once per ``key`` (the test session reuses it)."""
    if key not in _EVALUATORS:
        _EVALUATORS[key] = Evaluator(dynamics_function(arm(rows, gravity)))
    return _EVALUATORS[key]
