"""Named layouts of the controller's ports: parameters, state, measurements, reference, diagnostics.

The layout is structural (it depends on n, the NN sizes and the switches, never on numeric values),
so gains and centres can change at run time without regenerating code. Element names are the
C/NumPy identifiers; joints are numbered from 1 (``j1_…``) as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

from mrm_codegen.spec.schema import Spec

#: per-joint scalar parameters: (name, unit, meaning)
JOINT_PARAMS: tuple[tuple[str, str, str], ...] = (
    ("gear", "1", "gear ratio gamma_i (Table 1)"),
    ("motor_inertia", "kg*m^2", "motor inertia I_im (Table 1)"),
    ("fb", "Nm*s/rad", "viscous friction estimate (16)"),
    ("fc", "Nm", "Coulomb friction estimate (16)"),
    ("fs", "Nm", "Stribeck friction estimate (16)"),
    ("ftau", "s^2/rad^2", "Stribeck shape (16)"),
    ("c_F", "1/Nm", "flexspline stiffening (8)"),
    ("e_F10", "Nm/rad", "flexspline stiffness at zero torque (8)"),
    ("c_W", "1/Nm", "wave-generator stiffening (11)"),
    ("e_W10", "Nm/rad", "wave-generator stiffness at zero torque (11)"),
    ("tau_clamp", "Nm", "tan-argument clamp torque of (13) (E9)"),
    ("u_max", "Nm", "motor torque saturation (71)"),
    ("alpha_e", "1/s", "filtered-error gain (24)"),
    ("alpha_iv", "1/s", "RISE gain (37)"),
    ("beta_iv", "1/s", "RISE filter gain (38)"),
    ("gamma_iv", "1/s^2", "RISE integral gain (38)"),
    ("eta_iv1", "rad/s^3", "RISE sign gain (38)"),
    ("P_v", "1", "identifier learning rate (42)"),
    ("W_bar", "1", "identifier projection radius (42, A6)"),
    ("alpha_c", "1", "critic learning rate (57)"),
    ("alpha_a", "1", "u-actor learning rate (67)"),
    ("alpha_p", "1", "p-actor learning rate (68)"),
    ("gamma_p", "1", "disturbance attenuation (23)"),
    ("Q", "Nm^2*s^2/rad^2", "cost weight on l^2 (23)"),
    ("R", "1/Nm^2", "cost weight on u^2 (23)"),
    ("critic_scale", "rad/s", "critic centre spacing s (A13)"),
    ("critic_width", "(rad/s)^2", "critic basis width b (A13)"),
    ("id_width", "1", "identifier RBF width beta_v (34)"),
    ("velocity_filter_hz", "Hz", "velocity filter cutoff (docs/plant.md §6)"),
    ("ldot_filter_hz", "Hz", "l-dot filter cutoff (A9)"),
    ("friction_eps", "rad/s", "sgn smoothing of u_i1 friction (A14; unused when exact)"),
)

MEAS: tuple[tuple[str, str, str], ...] = (
    ("q_link", "rad", "link encoder angle q_i^L"),
    ("theta_motor", "rad", "motor encoder angle theta_i^M (motor side)"),
    ("tau_motor", "Nm", "motor torque from the current tau_im (14)"),
)

REF: tuple[tuple[str, str, str], ...] = (
    ("q_d", "rad", "desired position q_id"),
    ("qd_d", "rad/s", "desired velocity"),
    ("qdd_d", "rad/s^2", "desired acceleration"),
)

DIAG: tuple[tuple[str, str, str], ...] = (
    ("x2", "rad/s", "velocity estimate x_i2 (docs/plant.md §6)"),
    ("e", "rad", "position error e_i (24)"),
    ("edot", "rad/s", "velocity error (24)"),
    ("l", "rad/s", "filtered error l_i (24)"),
    ("tau_F_hat", "Nm", "joint torque estimate (13)"),
    ("u1", "Nm", "model compensation u_i1 (32)"),
    ("u2", "Nm", "learning compensation u_i2 (50)"),
    ("u3", "Nm", "zero-sum control u_i3 (64)"),
    ("p_hat", "rad/s^2", "worst-case disturbance p_i (65)"),
    ("nu_hat", "rad/s^2", "identified nu_i + p_i (39)"),
    ("e_iv", "rad/s", "identifier error (37)"),
    ("J_hat", "1", "critic value (55)"),
    ("U", "1", "utility (26)"),
    ("ldot", "rad/s^2", "l-dot in the critic regressor (A9)"),
    ("u3_actor", "Nm", "u-actor output (61)"),
    ("p_actor", "rad/s^2", "p-actor output (62)"),
    ("u_unsat", "Nm", "u_i1 + u_i2 + u_i3 before saturation (71)"),
)


@dataclass(frozen=True)
class Structure:
    """Everything structural about the controller (fixes the generated code's shape)."""

    n: int
    n_hidden_id: int
    n_hidden_c: int
    torsion_sign: str
    identifier_state: str
    id_nn_input: str
    id_reference_inputs: str
    velocity_source: str
    ldot_source: str
    utility_u: str
    utility_p: str
    critic_basis: str
    critic_init: str
    u3_source: str
    u2_sgn: bool
    friction_smoothing: bool
    #: simulation-only ablations of the proposed law (docs/baseline.md B2): any of "u2", "u3", "tauF"
    ablations: tuple[str, ...] = ()

    @classmethod
    def from_spec(cls, spec: Spec, ablations: tuple[str, ...] = ()) -> Structure:
        unknown = set(ablations) - {"u2", "u3", "tauF"}
        if unknown:
            raise ValueError(f"unknown ablations {sorted(unknown)}")
        it = spec.interpretation
        return cls(
            n=spec.n, n_hidden_id=spec.identifier.n_hidden, n_hidden_c=spec.critic.n_hidden,
            torsion_sign=it.torsion_sign, identifier_state=it.identifier_state, id_nn_input=it.id_nn_input,
            id_reference_inputs=it.id_reference_inputs, velocity_source=it.velocity_source,
            ldot_source=it.ldot_source, utility_u=it.utility_u, utility_p=it.utility_p,
            critic_basis=it.critic_basis, critic_init=it.critic_init, u3_source=it.u3_source,
            u2_sgn=it.u2_sgn, friction_smoothing=it.friction_sgn_smoothing > 0, ablations=tuple(ablations),
        )

    def id_reference_joints(self, i: int) -> list[int]:
        """Joints (0-based) whose reference [q_d, qd_d] enters joint i's identifier input x_v (A2)."""
        return list(range(i + 1)) if self.id_reference_inputs == "lower_and_own" else list(range(i))

    def id_input_dim(self, i: int) -> int:
        """Dimension of x̂_v for joint i: 2 per reference joint plus the identifier state (A2)."""
        return 2 * len(self.id_reference_joints(i)) + 1

    def state_fields(self) -> list[tuple[str, int, str, str]]:
        """Per-joint state: (name, size, unit, meaning), in order (I2 for initial values)."""
        nh, nc = self.n_hidden_id, self.n_hidden_c
        xiv_unit = "rad/s"
        return [
            ("xhat_iv", 1, xiv_unit, "identifier state x̂_iv (36)"),
            ("xi_lin", 1, "rad/s^2", "RISE integral, linear part (38)"),
            ("xi_sgn", 1, "rad/s^2", "RISE integral, sgn part (38)"),
            ("w_iv", nh, "rad/s^2", "identifier weights (42)"),
            ("w_c", nc, "1", "critic weights (57)"),
            ("w_a", nc, "Nm", "u-actor weights (67)"),
            ("w_p", nc, "rad/s^2", "p-actor weights (68)"),
            ("pos_prev", 1, "rad", "previous position sample of the velocity source"),
            ("vel_filt", 1, "rad/s", "filtered velocity x_i2"),
            ("l_prev", 1, "rad/s", "previous filtered error"),
            ("ldot_filt", 1, "rad/s^2", "filtered l-dot (A9a)"),
        ]

    def state_size_per_joint(self) -> int:
        return sum(size for _, size, _, _ in self.state_fields())
