"""Structure and port layouts of the simulated plant (docs/plant.md); the values are plant/parameters.py.

Like the controller (``symbolic/layout.py``) the generated plant code depends only on structure
(n, level P0/P1, quantised or ideal sensors); every number is a run-time parameter, so one compiled
plant serves every spec of the same shape, every parameter mismatch and every seed.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    *((f"rot_{r}{c}", "1", f"joint placement rotation R0_i[{r}][{c}] (frame i in frame i-1 at q = 0)")
      for r in range(3) for c in range(3)),
    *((f"pos_{k}", "m", f"origin of frame i in frame i-1, {k}") for k in "xyz"),
    *((f"axis_{k}", "1", f"joint axis a_i in frame i, {k}") for k in "xyz"),
    ("mass", "kg", "link mass m_i"),
    *((f"com_{k}", "m", f"centre of mass of link i in frame i, {k}") for k in "xyz"),
    *((f"I_{k}", "kg*m^2", f"link inertia about its centre of mass in frame i, {k}")
      for k in ("xx", "xy", "xz", "yy", "yz", "zz")),
    *((f"zm_{k}", "1", f"true motor axis z_mi in frame i-1, {k}") for k in "xyz"),
    ("link_lsb", "rad", "link encoder resolution 2 pi / 2^bits"),
    ("motor_lsb", "rad", "motor encoder resolution 2 pi / (lines * quadrature), motor side"),
    ("torsion_dir", "1", "+1 if the controller's torsion is theta_M/gear - q_L (E7), -1 for (2) as printed"),
)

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


def plant_param_layout(n: int) -> Layout:
    """The plant ``params`` port: the gravity vector, then per joint :data:`PLANT_JOINT_PARAMS` (symbols and
    values): the motor side and the spatial link of :class:`~mrm_codegen.spec.arm.LinkFrame`."""
    block = tuple(Field(name, unit, meaning) for name, unit, meaning in PLANT_JOINT_PARAMS)
    return Layout("plant_params", "plant parameters (plant/parameters.py: plant_param_values)",
                  tuple(Field(f"g_{k}", "m/s^2", f"gravity acceleration in the base frame, {k}") for k in "xyz"),
                  (block,) * n)


def plant_param_names(n: int) -> list[str]:
    return plant_param_layout(n).names()
