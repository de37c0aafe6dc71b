"""Structure, port layouts and parameter values of the simulated plant (docs/plant.md).

Like the controller (``symbolic/layout.py``) the generated plant code depends only on structure
(n, level P0/P1, quantised or ideal sensors); every number is a run-time parameter, so one compiled
plant serves every spec of the same shape, every parameter mismatch and every seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import sympy as sp

from mrm_codegen.spec import axes
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.port_layout import Field, Layout

#: per-joint plant parameters: (name, unit, meaning)
PLANT_JOINT_PARAMS: tuple[tuple[str, str, str], ...] = (
    ("gear", "1", "gear ratio gamma_i"),
    ("motor_inertia", "kg*m^2", "rotor inertia I_im"),
    ("fb", "Nm*s/rad", "true viscous friction (16)"),
    ("fc", "Nm", "true Coulomb friction (16)"),
    ("fs", "Nm", "true Stribeck friction (16)"),
    ("ftau", "s^2/rad^2", "true Stribeck shape (16)"),
    ("f_pos", "Nm", "position-dependent friction amplitude a_p (16) f_ip"),
    ("v_s", "rad/s", "plant sgn smoothing tanh(v/v_s) (docs/plant.md §3)"),
    ("c_F", "1/Nm", "true flexspline stiffening (8)"),
    ("e_F10", "Nm/rad", "true flexspline stiffness at zero torque (8)"),
    ("c_W", "1/Nm", "true wave-generator stiffening (11)"),
    ("e_W10", "Nm/rad", "true wave-generator stiffness at zero torque (11)"),
    ("b_J", "Nm*s/rad", "torsional damping of the elastic transmission (P1, docs/plant.md §1)"),
    ("length", "m", "link length l_i"),
    ("mass", "kg", "link mass m_i"),
    ("com", "m", "centre of mass distance l_ci"),
    ("inertia", "kg*m^2", "link inertia about its centre of mass I_i"),
    ("zl_x", "1", "link axis z_li, x"), ("zl_y", "1", "link axis z_li, y"), ("zl_z", "1", "link axis z_li, z"),
    ("zm_x", "1", "true motor axis z_mi, x"), ("zm_y", "1", "true motor axis z_mi, y"),
    ("zm_z", "1", "true motor axis z_mi, z"),
    ("link_lsb", "rad", "link encoder resolution 2 pi / 2^bits"),
    ("motor_lsb", "rad", "motor encoder resolution 2 pi / (lines * quadrature), motor side"),
    ("torsion_dir", "1", "+1 if the controller's torsion is theta_M/gear - q_L (E7), -1 for (2) as printed"),
)

#: reference torque of the damping design (docs/plant.md §1: 10 % of critical at the 2 Nm stiffness)
DAMPING_REFERENCE_TORQUE = 2.0


@dataclass(frozen=True)
class PlantStructure:
    n: int
    level: str  # "P0" quasi-rigid, "P1" elastic two-mass (docs/plant.md §1)
    quantised: bool = True  # False: ideal sensors (tests, oracles)

    @classmethod
    def from_spec(cls, spec: Spec, quantised: bool = True) -> PlantStructure:
        return cls(n=spec.n, level=spec.plant.level, quantised=quantised)

    def state_fields(self) -> list[tuple[str, str, str]]:
        """Per-joint plant state (name, unit, meaning)."""
        fields = [("q", "rad", "link angle q_i"), ("qd", "rad/s", "link velocity")]
        if self.level == "P1":
            fields += [("omega_m", "rad/s", "motor velocity (motor side)"),
                       ("tau_J", "Nm", "elastic joint torque (torque-state form, docs/plant.md §1)")]
        return fields

    def state_names(self) -> list[str]:
        return [f"j{i + 1}_{f}" for i in range(self.n) for f, _, _ in self.state_fields()]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _misaligned(z: np.ndarray, angle: float) -> np.ndarray:
    """z rotated by ``angle`` about a fixed axis perpendicular to it (docs/plant.md §2: D = cos ε)."""
    e = np.eye(3)[int(np.argmin(np.abs(z)))]
    k = _unit(np.cross(z, e))
    return z * math.cos(angle) + np.cross(k, z) * math.sin(angle) + k * np.dot(k, z) * (1 - math.cos(angle))


def check_planar(spec: Spec) -> None:
    """The plant is a planar arm: all link axes parallel (docs/plant.md §2). The loader refuses other specs with
    the same rule (:func:`mrm_codegen.spec.axes.first_non_parallel`); this guards specs built in code."""
    i = axes.first_non_parallel(spec.robot.z_link)
    if i is not None:
        raise ValueError(f"robot.z_link[{i}] is not parallel to z_link[0]: the simulated plant is a planar arm")


@cache
def _link_diag_inertia(n: int):
    """Diagonal of the link mass matrix M(q) (:func:`~mrm_codegen.plant.rigid_body.mass_matrix`), as a NumPy
    function of q and the link parameters."""
    from mrm_codegen.plant.rigid_body import LinkSymbols, mass_matrix

    q = sp.symbols(f"q0:{n}")
    syms = [sp.symbols(f"{k}0:{n}") for k in ("l", "m", "c", "I")]
    M = mass_matrix(q, LinkSymbols(*syms, g_perp=sp.Symbol("g")))
    return sp.lambdify([q, *syms], [M[i, i] for i in range(n)], "numpy")


def link_inertias(spec: Spec, q: list[float]) -> list[float]:
    """Link inertia M_ii(q) seen by each joint: the diagonal of the plant arm's mass matrix (docs/plant.md §2)."""
    L = spec.plant.links
    return [float(v) for v in _link_diag_inertia(spec.n)(list(q), L.length, L.mass, L.com, L.inertia)]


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
    """The plant ``params`` vector: g_perp, then per joint :data:`PLANT_JOINT_PARAMS` in order."""
    check_planar(spec)
    p = spec.plant
    z_axis = np.array(axes.unit_axis(spec.robot.z_link[0]))
    g_perp = p.links.gravity * float(np.linalg.norm(np.cross(z_axis, [0.0, 0.0, 1.0])))
    b_J = damping_coefficients(spec)
    s = p.sensors
    torsion_dir = 1.0 if spec.interpretation.torsion_sign == "motor_minus_link" else -1.0
    rows = []
    for i in range(spec.n):
        zl = axes.unit_axis(spec.robot.z_link[i])
        zm = _misaligned(np.array(axes.unit_axis(spec.robot.z_motor[i])), p.links.misalignment)
        row = {
            "gear": spec.model.gear[i], "motor_inertia": spec.model.motor_inertia[i],
            "fb": p.friction.fb[i], "fc": p.friction.fc[i], "fs": p.friction.fs[i], "ftau": p.friction.ftau[i],
            "f_pos": p.friction.position_amplitude[i], "v_s": p.friction.smoothing,
            "c_F": p.compliance.c_F[i], "e_F10": p.compliance.e_F10[i], "c_W": p.compliance.c_W[i],
            "e_W10": p.compliance.e_W10[i], "b_J": b_J[i],
            "length": p.links.length[i], "mass": p.links.mass[i], "com": p.links.com[i],
            "inertia": p.links.inertia[i],
            "zl_x": zl[0], "zl_y": zl[1], "zl_z": zl[2], "zm_x": zm[0], "zm_y": zm[1], "zm_z": zm[2],
            "link_lsb": 2.0 * math.pi / 2**s.link_bits,
            "motor_lsb": 2.0 * math.pi / (s.motor_lines * s.quadrature),
            "torsion_dir": torsion_dir,
        }
        rows.append({k: float(v) for k, v in row.items()})
    return plant_param_layout(spec.n).vector({"g_perp": g_perp}, rows)


def plant_param_layout(n: int) -> Layout:
    """The plant ``params`` port: g_perp, then per joint :data:`PLANT_JOINT_PARAMS` (symbols and values)."""
    block = tuple(Field(name, unit, meaning) for name, unit, meaning in PLANT_JOINT_PARAMS)
    return Layout("plant_params", "plant parameters (plant/layout.py: plant_param_values)",
                  (Field("g_perp", "m/s^2", "gravity component in the plane of motion"),), (block,) * n)


def plant_param_names(n: int) -> list[str]:
    return plant_param_layout(n).names()
