"""Named layouts of the controller's ports: parameters, state, measurements, reference, diagnostics.

The layout is structural (it depends on n, the NN sizes and the switches, never on numeric values),
so gains and centres can change at run time without regenerating code. Element names are the
C/NumPy identifiers; joints are numbered from 1 (``j1_…``) as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.port_layout import Field, Layout

#: THE declaration of the per-joint scalar parameters of the ``params`` port, in port order: name (the
#: C/NumPy identifier after ``j<i>_``), unit, meaning and the spec field its value is read from (a
#: per-joint spec field gives joint i its i-th value, a scalar one gives every joint the same value).
#: Adding a gain is one line here (plus its spec field in ``spec/schema.py`` and its doc line); the
#: controller's port, ``param_values``, the component laws' ``jparams``, the manifest, the fuzz tables and
#: the spec validation all read it. ``friction_eps``: the smoothing, or 1 when it is 0 (parameters.py).
JOINT_PARAM_FIELDS: tuple[Field, ...] = (
    Field("gear", "1", "gear ratio gamma_i (Table 1)", source="model.gear"),
    Field("motor_inertia", "kg*m^2", "motor inertia I_im (Table 1)", source="model.motor_inertia"),
    Field("fb", "Nm*s/rad", "viscous friction estimate (16)", source="model.fb"),
    Field("fc", "Nm", "Coulomb friction estimate (16)", source="model.fc"),
    Field("fs", "Nm", "Stribeck friction estimate (16)", source="model.fs"),
    Field("ftau", "s^2/rad^2", "Stribeck shape (16)", source="model.ftau"),
    Field("c_F", "1/Nm", "flexspline stiffening (8)", source="model.c_F"),
    Field("e_F10", "Nm/rad", "flexspline stiffness at zero torque (8)", source="model.e_F10"),
    Field("c_W", "1/Nm", "wave-generator stiffening (11)", source="model.c_W"),
    Field("e_W10", "Nm/rad", "wave-generator stiffness at zero torque (11)", source="model.e_W10"),
    Field("tau_clamp", "Nm", "tan-argument clamp torque of (13) (E9)", source="model.tau_clamp"),
    Field("u_max", "Nm", "motor torque saturation (71)", source="model.u_max"),
    Field("alpha_e", "1/s", "filtered-error gain (24)", source="gains.alpha_e"),
    Field("alpha_iv", "1/s", "RISE gain (37)", source="gains.alpha_iv"),
    Field("beta_iv", "1/s", "RISE filter gain (38)", source="gains.beta_iv"),
    Field("gamma_iv", "1/s^2", "RISE integral gain (38)", source="gains.gamma_iv"),
    Field("eta_iv1", "rad/s^3", "RISE sign gain (38)", source="gains.eta_iv1"),
    Field("P_v", "1", "identifier learning rate (42)", source="gains.P_v"),
    Field("W_bar", "1", "identifier projection radius (42, A6)", source="gains.W_bar"),
    Field("alpha_c", "1", "critic learning rate (57)", source="gains.alpha_c"),
    Field("alpha_a", "1", "u-actor learning rate (67)", source="gains.alpha_a"),
    Field("alpha_p", "1", "p-actor learning rate (68)", source="gains.alpha_p"),
    Field("gamma_p", "1", "disturbance attenuation (23)", source="gains.gamma_p"),
    Field("Q", "Nm^2*s^2/rad^2", "cost weight on l^2 (23)", source="cost.Q"),
    Field("R", "1/Nm^2", "cost weight on u^2 (23)", source="cost.R"),
    Field("critic_scale", "rad/s", "critic centre spacing s (A13)", source="critic.scale"),
    Field("critic_width", "(rad/s)^2", "critic basis width b (A13)", source="critic.width"),
    Field("id_width", "1", "identifier RBF width beta_v (34)", source="identifier.width"),
    Field("velocity_filter_hz", "Hz", "velocity filter cutoff (docs/plant.md §6)",
          source="controller.velocity_filter_hz"),
    Field("ldot_filter_hz", "Hz", "l-dot filter cutoff (A9)", source="controller.ldot_filter_hz"),
    Field("friction_eps", "rad/s", "sgn smoothing of u_i1 friction (A14; unused when exact)",
          source="interpretation.friction_sgn_smoothing", check="pos"),
)

#: the sampling period, shared by every joint (the first element of ``params``)
PERIOD = Field("T", "s", "controller sampling period T (A14, I3)", source="controller.sample_period")


def joint_param_fields() -> tuple[Field, ...]:
    """:data:`JOINT_PARAM_FIELDS`, read when a layout is built (so a test can extend the declaration)."""
    return JOINT_PARAM_FIELDS


def joint_params_from(*tables: str) -> tuple[str, ...]:
    """The declared per-joint parameters whose spec field is in one of ``tables`` (``"gains"``, ``"cost"``), in the
    port's order (read when called, like :func:`joint_param_fields`)."""
    return tuple(f.name for f in joint_param_fields() if f.source.split(".")[0] in tables)


#: (name, unit, meaning) of :data:`JOINT_PARAM_FIELDS`, for readers that print the table
JOINT_PARAMS: tuple[tuple[str, str, str], ...] = tuple((f.name, f.unit, f.meaning) for f in JOINT_PARAM_FIELDS)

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


#: the simulation-only ablations of the proposed law: docs/baseline.md B2 ("u2", "u3", "tauF": one term of (71)
#: or (32) set to 0) and B3 ("nn": the identifier NN output ŵ_ivᵀσ_iv ≡ 0 in (36), (39), (50) and its weights
#: frozen, the RISE term (37) kept; "p_player": p̂_i ≡ 0 wherever it enters, i.e. γ_ip → ∞)
ABLATIONS: tuple[str, ...] = ("u2", "u3", "tauF", "nn", "p_player")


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
    #: simulation-only ablations of the proposed law (:data:`ABLATIONS`; docs/baseline.md B2, B3)
    ablations: tuple[str, ...] = ()

    @classmethod
    def from_spec(cls, spec: Spec, ablations: tuple[str, ...] = ()) -> Structure:
        unknown = set(ablations) - set(ABLATIONS)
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


def param_layout(st: Structure) -> Layout:
    """The ``params`` port of ``init`` and ``step``: T, then per joint the declared scalars, the identifier
    input normalisation and RBF centres (A5, dimension :meth:`Structure.id_input_dim`) and w_c0 (A13)."""
    joints = []
    for i in range(st.n):
        d = st.id_input_dim(i)
        joints.append((
            *joint_param_fields(),
            # |A_j| or |A_j| omega, 1 for a zero amplitude (A5): > 0 whatever the amplitude's sign
            Field("id_scale", "SI", "identifier input normalisation (A5)", d, vector=True,
                  source="reference.amplitude", check="pos"),
            *(Field(f"id_c{k}", "1", f"identifier RBF centre {k} (34)", d, vector=True, source="reference",
                    check="any") for k in range(st.n_hidden_id)),
            Field("w_c0", "1", "initial critic weights (A13)", st.n_hidden_c, vector=True, source="critic",
                  check="any"),
        ))
    return Layout("params", "run-time parameters (the spec's values are in the generated initializer)",
                  (PERIOD,), tuple(joints))


def joint_param_layout() -> Layout:
    """The component laws' ``jparams`` port: T and one joint's declared scalars, without the joint prefix
    (the caller passes joint i's elements of ``params``)."""
    return Layout("jparams", "one joint's parameter block: T, then the per-joint scalars of the step's params",
                  (PERIOD, *joint_param_fields()))


def joint_signal_layout(port: str, description: str, fields: Sequence[tuple[str, str, str]], n: int) -> Layout:
    """A port of per-joint scalars (MEAS, REF, DIAG, the torque command): ``j<i>_<name>`` for each joint."""
    block = tuple(Field(name, unit, meaning) for name, unit, meaning in fields)
    return Layout(port, description, (), (block,) * n)


#: state fields that init sets from the current sample alone (I2): the sample-to-sample memory of the
#: velocity and l-dot differences. The flat API's degraded mode re-seeds them from init at the first valid
#: sample after a run of rejected ones, so that a gap of m periods is not differenced as one period
#: (docs/reliability.md "Degraded mode"); every learned or integrated field is kept.
SAMPLE_MEMORY_FIELDS: tuple[str, ...] = ("pos_prev", "vel_filt", "l_prev", "ldot_filt")


def state_layout(n: int, fields: Sequence[tuple[str, int, str, str]], port: str = "state",
                 description: str = "controller state, per joint (layout: docs/equations.md)") -> Layout:
    """A state port from (name, size, unit, meaning) fields (:meth:`Structure.state_fields`): size-1 fields
    are scalars ``j<i>_<name>``, larger ones vectors ``j<i>_<name>_<k>``."""
    block = tuple(Field(name, unit, meaning, size, vector=size != 1) for name, size, unit, meaning in fields)
    return Layout(port, description, (), (block,) * n)


#: the torque command port's one field per joint
U_FIELDS: tuple[tuple[str, str, str], ...] = (("u", "Nm", "applied motor torque u_i (71)"),)
