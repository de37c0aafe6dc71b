"""The numbers of the plant ``params`` port (plant/layout.py), from the spec and its arm geometry.

The link side is :func:`mrm_codegen.spec.arm.arm_geometry` (the spatial arm every command uses); the link
inertias M_ii(q) that the torsional damping (docs/plant.md §1) and verify's loop check need are evaluated from
the plant's own mass matrix (the CRBA of :mod:`spatial`, the same IR as the simulated plant), never derived a
second time.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import sympy as sp

from mrm_codegen.plant.dynamics import arm_at, param_port
from mrm_codegen.plant.layout import PLANT_JOINT_PARAMS, PlantStructure, plant_param_layout
from mrm_codegen.spec.arm import ArmGeometry, arm_geometry
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.ir import Builder, PortBuilder

#: reference torque of the damping design (docs/plant.md §1: 10 % of critical at the 2 Nm stiffness)
DAMPING_REFERENCE_TORQUE = 2.0


def link_rows(geometry: ArmGeometry) -> list[dict[str, float]]:
    """The link fields of :data:`~mrm_codegen.plant.layout.PLANT_JOINT_PARAMS`, per joint."""
    rows = []
    for L in geometry.links:
        row = {f"rot_{r}{c}": L.rotation[r][c] for r in range(3) for c in range(3)}
        for k, ax in enumerate("xyz"):
            row |= {f"pos_{ax}": L.translation[k], f"axis_{ax}": L.axis[k], f"com_{ax}": L.com[k],
                    f"zm_{ax}": L.motor_axis[k]}
        I = L.inertia
        row |= {"mass": L.mass, "I_xx": I[0][0], "I_xy": I[0][1], "I_xz": I[0][2], "I_yy": I[1][1],
                "I_yz": I[1][2], "I_zz": I[2][2]}
        rows.append({k: float(v) for k, v in row.items()})
    return rows


@cache
def _mass_matrix(n: int) -> Evaluator:
    """M(q) of the plant arm (row-major) as a function of q and the plant params: the plant's own CRBA."""
    b = Builder()
    qb = PortBuilder("q", "joint angles")
    q = qb.add_vector("q", n, "rad", "joint angles")
    pport, P = param_port(PlantStructure(n, "P0"))
    M = arm_at(b, P, q, "").M
    out = PortBuilder("M", "link mass matrix")
    out.add_vector("M", n * n, "kg*m^2", "M(q), row-major", list(M))
    return Evaluator(b.function("plant_mass_matrix", "link mass matrix M(q) (CRBA)", ("docs/plant.md §2",),
                                (qb.freeze(), pport), (out.freeze(),)))


def mass_matrix(n: int, q: list[float], params: list[float]) -> np.ndarray:
    """M(q) (n × n) of the plant with the ``params`` vector (only its link fields matter)."""
    return np.asarray(_mass_matrix(n)(np.asarray(q, dtype=float), np.asarray(params, dtype=float))[0]).reshape(n, n)


def _link_params(spec: Spec) -> list[float]:
    """A params vector with the spec's link fields (the motor-side fields zero: M(q) does not read them)."""
    geometry = arm_geometry(spec)
    motor = {name: 0.0 for name, _, _ in PLANT_JOINT_PARAMS}
    g = geometry.gravity
    return plant_param_layout(spec.n).vector({"g_x": g[0], "g_y": g[1], "g_z": g[2]},
                                            [motor | r for r in link_rows(geometry)])


def link_inertias(spec: Spec, q: list[float]) -> list[float]:
    """Link inertia M_ii(q) seen by each joint: the diagonal of the plant's mass matrix (docs/plant.md §2)."""
    return [float(v) for v in np.diag(mass_matrix(spec.n, q, _link_params(spec)))]


def damping_coefficients(spec: Spec) -> list[float]:
    """b_J = 2 ζ √(k J_red) per joint (docs/plant.md §1): k the stiffness 1/C at 2 Nm, J_red the two-mass reduced
    inertia of the link inertia M_ii(q = 0) and the reflected rotor γ² I_m."""
    from mrm_codegen.plant.transmission import compliance

    J_link = link_inertias(spec, [0.0] * spec.n)
    out = []
    for i in range(spec.n):
        c = spec.plant.compliance
        gear, Im = spec.model.gear[i], spec.model.motor_inertia[i]
        C = float(compliance(sp.Float(DAMPING_REFERENCE_TORQUE), gear, c.c_F[i], c.e_F10[i], c.c_W[i], c.e_W10[i]))
        J_m = Im * gear**2
        J_red = J_link[i] * J_m / (J_link[i] + J_m)
        out.append(2.0 * spec.plant.compliance.damping_ratio * math.sqrt(J_red / C))
    return out


def plant_param_values(spec: Spec) -> list[float]:
    """The plant ``params`` vector: the gravity vector, then per joint :data:`PLANT_JOINT_PARAMS` in order."""
    p = spec.plant
    geometry = arm_geometry(spec)
    b_J = damping_coefficients(spec)
    s = p.sensors
    torsion_dir = 1.0 if spec.interpretation.torsion_sign == "motor_minus_link" else -1.0
    rows = []
    for i, link in enumerate(link_rows(geometry)):
        row = {
            "gear": spec.model.gear[i], "motor_inertia": spec.model.motor_inertia[i],
            "fb": p.friction.fb[i], "fc": p.friction.fc[i], "fs": p.friction.fs[i], "ftau": p.friction.ftau[i],
            "f_pos": p.friction.position_amplitude[i], "v_s": p.friction.smoothing,
            "c_F": p.compliance.c_F[i], "e_F10": p.compliance.e_F10[i], "c_W": p.compliance.c_W[i],
            "e_W10": p.compliance.e_W10[i], "b_J": b_J[i],
            "link_lsb": 2.0 * math.pi / 2**s.link_bits,
            "motor_lsb": 2.0 * math.pi / (s.motor_lines * s.quadrature),
            "torsion_dir": torsion_dir,
        } | link
        rows.append({k: float(v) for k, v in row.items()})
    g = geometry.gravity
    return plant_param_layout(spec.n).vector({"g_x": g[0], "g_y": g[1], "g_z": g[2]}, rows)


def true_axes(spec: Spec) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The link axes z_li and the true motor axes z_mi of (17) in the base frame at q = 0 (for a planar arm the
    products z_mi·z_lj and z_mi·(z_lk × z_lj) of (17) do not depend on q)."""
    R0 = np.eye(3)
    zl, zm = [], []
    for L in arm_geometry(spec).links:
        zm.append(R0 @ np.array(L.motor_axis))  # fixed in frame i − 1
        R0 = R0 @ np.array(L.rotation)
        zl.append(R0 @ np.array(L.axis))
    return zl, zm
