"""The spec schema: every field a spec may hold, its dimension, its range and what it means.

A spec is TOML (read with :mod:`tomllib`); the loader (:mod:`mrm_codegen.spec.loader`) walks these
dataclasses, converts units once (:mod:`mrm_codegen.spec.units`) and rejects anything else with one
line naming the field.  Field metadata:

``dim``      unit dimension (see ``units.UNITS``), for numbers;
``check``    ``"pos"`` (> 0), ``"nonneg"`` (>= 0), ``"any"`` (finite), ``"prob"`` (0 < x < 1);
``per_joint`` a scalar broadcast to all joints, or a list of exactly ``n_joints`` values;
``length``   a fixed list length (``"n"`` for n_joints);
``choices``  allowed string values;
``ref``      the equation / erratum / ambiguity id the field belongs to (traceability).

After loading, per-joint fields are ``tuple[float, ...]`` of length n, everything in SI. Numbers in the
sections of :data:`CONTROLLER_SECTIONS` reach the generated parameter or degraded-mode struct, so the loader also holds
them to the normal float32 range (the generator emits a float32 build).
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from mrm_codegen.spec.urdf import UrdfChain


def q(dim: str = "1", check: str = "pos", *, per_joint: bool = False, ref: str = "", doc: str = "",
      default: Any = None, length: int | str | None = None, urdf: str = "") -> Any:
    """A numeric field; ``urdf``: ``"derived"`` (optional with ``robot.urdf``, derived from the file) or
    ``"absent"`` (the URDF gives it: not allowed with ``robot.urdf``, the empty tuple then)."""
    meta = {"dim": dim, "check": check, "per_joint": per_joint, "ref": ref, "doc": doc, "length": length}
    if urdf:
        meta["urdf"] = urdf
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def choice(*choices: str, ref: str = "", doc: str = "", default: str | None = None) -> Any:
    """A string switch with a closed set of values."""
    meta = {"choices": choices, "ref": ref, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def flag(*, ref: str = "", doc: str = "", default: bool | None = None) -> Any:
    meta = {"bool": True, "ref": ref, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def integer(lo: int, hi: int, *, ref: str = "", doc: str = "", default: int | None = None) -> Any:
    meta = {"int": (lo, hi), "ref": ref, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def text(*, doc: str = "", default: str | None = None) -> Any:
    meta = {"text": True, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


PerJoint = tuple[float, ...]


@dataclass(frozen=True, kw_only=True)
class Meta:
    name: str = text(doc="short name of the spec")
    description: str = text(doc="what this spec is for", default="")
    format_version: int = integer(1, 1, doc="spec format version", default=1)


@dataclass(frozen=True, kw_only=True)
class Robot:
    n_joints: int = integer(1, 64, doc="number of joint modules n", ref="(17)")
    #: with ``urdf``, the axes are the URDF's joint axes at q = 0 in the base frame; given, they must agree
    z_link: tuple[tuple[float, ...], ...] = q("1", "any", length="n", ref="(17)", urdf="derived",
                                              doc="link-side rotation axis z_li of each joint (unit 3-vector)")
    z_motor: tuple[tuple[float, ...], ...] = q("1", "any", length="n", ref="(17)", urdf="derived",
                                               doc="motor rotation axis z_mi of each joint (unit 3-vector)")
    urdf: str = text(default="", doc="URDF file of the arm's links, relative to the spec file (docs/spec.md); "
                     "empty: the planar [plant.links] tables")
    base_link: str = text(default="", doc="with robot.urdf: the link the arm is mounted on, its frame the base frame "
                          "(empty: the file's root link)")
    tip_link: str = text(default="", doc="with robot.urdf: the last link of the chain; the chain is the path of "
                         "joints from base_link to it (empty: the one serial chain below base_link)")
    #: with ``urdf``: joint name → position, each joint read as a fixed one there (docs/spec.md)
    locked: tuple[tuple[str, float], ...] = field(default=(), metadata={
        "joint_positions": True, "doc": "with robot.urdf: joints fixed at a position, {name = position} in rad "
        "(revolute, continuous) or m (prismatic)"})


@dataclass(frozen=True, kw_only=True)
class Model:
    """The controller's model parameters (Table 1), per joint."""

    gear: PerJoint = q("1", "pos", per_joint=True, ref="Table 1, (15)", doc="gear ratio gamma_i")
    motor_inertia: PerJoint = q("inertia", "pos", per_joint=True, ref="Table 1, (15)", doc="I_im")
    fb: PerJoint = q("viscous", "nonneg", per_joint=True, ref="Table 1, (16), E10", doc="viscous friction estimate")
    fc: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, (16)", doc="Coulomb friction estimate")
    fs: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, (16)", doc="Stribeck friction estimate")
    ftau: PerJoint = q("stribeck", "nonneg", per_joint=True, ref="Table 1, (16)", doc="Stribeck shape f_itau")
    c_F: PerJoint = q("inv_torque", "pos", per_joint=True, ref="Table 1, (6), (8), (13), E9",
                      doc="flexspline stiffening c_iF")
    e_F10: PerJoint = q("stiffness", "pos", per_joint=True, ref="Table 1, (6), (8), (13), E9",
                        doc="flexspline zero-torque stiffness e_iF10")
    c_W: PerJoint = q("inv_torque", "pos", per_joint=True, ref="Table 1, (9), (11), E6, E10",
                      doc="wave-generator stiffening c_iW")
    e_W10: PerJoint = q("stiffness", "pos", per_joint=True, ref="Table 1, (9), (11)",
                        doc="wave-generator zero-torque stiffness e_iW10")
    tau_clamp: PerJoint = q("torque", "pos", per_joint=True, ref="(13), E9",
                            doc="joint torque at which the tan argument of (13) is clamped")
    u_max: PerJoint = q("torque", "pos", per_joint=True, ref="(71)", doc="motor torque saturation |u_i| <= u_max")


@dataclass(frozen=True, kw_only=True)
class Bounds:
    """Table 1 uncertainty upper bounds rho (not used by the control law; plant checks, E10)."""

    rho_fb: PerJoint = q("viscous", "nonneg", per_joint=True, ref="Table 1, Property 1")
    rho_fc: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, Property 1")
    rho_fs: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, Property 1")
    rho_ftau: PerJoint = q("stribeck", "nonneg", per_joint=True, ref="Table 1, Property 1")
    rho_die: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, (19), E11")
    rho_dic: PerJoint = q("torque", "nonneg", per_joint=True, ref="Table 1, (19), E11")
    rho_V: PerJoint = q("1", "nonneg", per_joint=True, ref="Table 1, (20)")
    rho_U: PerJoint = q("1", "nonneg", per_joint=True, ref="Table 1, (20)")
    rho_fip: PerJoint = q("1", "nonneg", per_joint=True, ref="Table 1, (16)")


@dataclass(frozen=True, kw_only=True)
class Gains:
    alpha_e: PerJoint = q("rate", "pos", per_joint=True, ref="(24)", doc="filtered-error gain alpha_ie")
    alpha_iv: PerJoint = q("rate", "pos", per_joint=True, ref="(37)", doc="RISE proportional gain")
    beta_iv: PerJoint = q("rate", "pos", per_joint=True, ref="(38)", doc="RISE filter gain")
    gamma_iv: PerJoint = q("rate2", "pos", per_joint=True, ref="(38)", doc="RISE integral gain")
    eta_iv1: PerJoint = q("jerk_rad", "nonneg", per_joint=True, ref="(38), E10", doc="RISE sign gain")
    P_v: PerJoint = q("1", "pos", per_joint=True, ref="(42), A4", doc="identifier learning rate P_iv = P_v I")
    W_bar: PerJoint = q("1", "pos", per_joint=True, ref="(42), A6", doc="projection radius ||w_iv|| <= W_bar")
    alpha_c: PerJoint = q("1", "pos", per_joint=True, ref="(57)", doc="critic learning rate")
    alpha_a: PerJoint = q("1", "pos", per_joint=True, ref="(67)", doc="u-actor learning rate")
    alpha_p: PerJoint = q("1", "pos", per_joint=True, ref="(68)", doc="p-actor learning rate")
    gamma_p: PerJoint = q("1", "pos", per_joint=True, ref="(23), (65)", doc="disturbance attenuation gamma_ip")


@dataclass(frozen=True, kw_only=True)
class Cost:
    Q: PerJoint = q("cost_q", "pos", per_joint=True, ref="(23), A10", doc="state weight Q_i (not in the paper)")
    R: PerJoint = q("cost_r", "pos", per_joint=True, ref="(23), A10", doc="control weight R_i (not in the paper)")


@dataclass(frozen=True, kw_only=True)
class Identifier:
    n_hidden: int = integer(1, 64, ref="(34), A5", doc="number of Gaussian neurons N_h")
    width: float = q("1", "pos", ref="(34), A5", doc="RBF width beta_v in normalised inputs")
    centres: str = choice("trajectory_phases", ref="A5", doc="how the RBF centres are placed")


@dataclass(frozen=True, kw_only=True)
class Critic:
    n_hidden: int = integer(1, 32, ref="(51), A7", doc="critic/actor neurons N_c (paper: 5)")
    scale: float = q("angular_velocity", "pos", ref="A13", doc="centre spacing s of the critic basis in l")
    width: float = q("1", "pos", ref="A13", doc="basis width b [(rad/s)^2]; 2 s^2 in the shipped specs")
    fit_range: float = q("angular_velocity", "pos", ref="A13",
                         doc="|l| range of the least-squares 'game' initial fit")


@dataclass(frozen=True, kw_only=True)
class Controller:
    sample_period: float = q("time", "pos", ref="A14, I3", doc="controller sampling period T")
    integrator: str = choice("forward_euler", ref="A14, I3", doc="discretisation of (36),(38),(42),(57),(67),(68)")
    velocity_filter_hz: float = q("frequency", "pos", ref="docs/plant.md §6", doc="cutoff of the velocity filter")
    ldot_filter_hz: float = q("frequency", "pos", ref="A9", doc="cutoff of the filtered derivative of l")


@dataclass(frozen=True, kw_only=True)
class Interpretation:
    """Every interpretation switch, each with the erratum or ambiguity it settles."""

    torsion_sign: str = choice("motor_minus_link", "link_minus_motor", ref="E7",
                               doc="delta_i = theta_M/gear - q_L (sign-corrected) or (2) as printed")
    identifier_state: str = choice("velocity", "filtered_error", ref="A1",
                                   doc="x_iv := x_i2 with u_iv = phi + B u, or x_iv := l_i")
    id_nn_input: str = choice("estimated", "measured", ref="A3",
                              doc="evaluate sigma_iv at the identifier state or at the measurement")
    id_reference_inputs: str = choice("lower_and_own", "lower", ref="A2",
                                      doc="reference states in x_v: lower joints plus own, or lower only (paper)")
    velocity_source: str = choice("link", "motor", ref="A1, docs/plant.md §6", doc="which encoder gives x_i2")
    ldot_source: str = choice("measured", "model", "game", ref="A9", doc="l_dot in the critic regressor (57)")
    utility_u: str = choice("u3", "full", ref="A10", doc="which u is penalised in U_i")
    utility_p: str = choice("critic", "actor", ref="A11", doc="p in U_i: (65) or the p-actor (62)")
    critic_basis: str = choice("even", "gauss", ref="A13", doc="even Gaussian pairs or plain Gaussians")
    critic_init: str = choice("game", "zero", ref="A13", doc="w_ic(0): scalar-game fit or 0 (paper)")
    u3_source: str = choice("critic", "actor", ref="A12", doc="u_i3 in (71): (64) or the u-actor (61)")
    u2_sgn: bool = flag(ref="E4", doc="u_i2 uses the same delta_iv as (36) incl. the sgn integral (true) or (71)")
    friction_sgn_smoothing: float = q("angular_velocity", "nonneg", ref="A14",
                                      doc="0: exact sgn (12) in u_i1; >0: tanh(x/eps) (flagged deviation)")


@dataclass(frozen=True, kw_only=True)
class Reference:
    """q_id(t) = offset_i + amplitude_i sin(2 pi t / period) (E23)."""

    kind: str = choice("sine", ref="E23")
    amplitude: PerJoint = q("angle", "any", per_joint=True, ref="E23")
    period: float = q("time", "pos", ref="E23")
    offset: PerJoint = q("angle", "any", per_joint=True, ref="E23", default=0.0)
    duration: float = q("time", "pos", ref="Section IV")


@dataclass(frozen=True, kw_only=True)
class Links:
    """Vertical-plane serial arm (docs/plant.md §2); used by the plant only. With ``robot.urdf`` the file gives
    the links: length, mass, com and inertia are left out (empty tuples), gravity and misalignment stay."""

    length: PerJoint = q("length", "pos", per_joint=True, urdf="absent")
    mass: PerJoint = q("mass", "pos", per_joint=True, urdf="absent")
    com: PerJoint = q("length", "nonneg", per_joint=True, urdf="absent")
    inertia: PerJoint = q("inertia", "pos", per_joint=True, urdf="absent")
    gravity: float = q("acceleration", "nonneg")
    misalignment: float = q("angle", "nonneg", ref="(17), (18)", doc="true motor-axis alignment error")


@dataclass(frozen=True, kw_only=True)
class TrueFriction:
    fb: PerJoint = q("viscous", "nonneg", per_joint=True, ref="(16)")
    fc: PerJoint = q("torque", "nonneg", per_joint=True, ref="(16)")
    fs: PerJoint = q("torque", "nonneg", per_joint=True, ref="(16)")
    ftau: PerJoint = q("stribeck", "nonneg", per_joint=True, ref="(16)")
    position_amplitude: PerJoint = q("torque", "nonneg", per_joint=True, ref="(16) f_ip")
    smoothing: float = q("angular_velocity", "pos", doc="plant sgn smoothing tanh(v/v_s)")


@dataclass(frozen=True, kw_only=True)
class TrueCompliance:
    c_F: PerJoint = q("inv_torque", "pos", per_joint=True, ref="(8)")
    e_F10: PerJoint = q("stiffness", "pos", per_joint=True, ref="(8)")
    c_W: PerJoint = q("inv_torque", "pos", per_joint=True, ref="(11)")
    e_W10: PerJoint = q("stiffness", "pos", per_joint=True, ref="(11)")
    damping_ratio: float = q("1", "nonneg", ref="docs/plant.md §1 P1")


@dataclass(frozen=True, kw_only=True)
class Collisions:
    mode: str = choice("A", "B", "none", ref="(19), docs/plant.md §4")
    amplitude: tuple[float, ...] = q("torque", "nonneg", length=2, ref="(19)", doc="[min, max] |pulse|")
    duration: tuple[float, ...] = q("time", "pos", length=2, doc="[min, max] pulse duration")
    gap: tuple[float, ...] = q("time", "pos", length=2, doc="[min, max] time between pulses")
    start: float = q("time", "nonneg")
    shape: str = choice("half_sine")
    seed: int = integer(0, 2**31 - 1)


@dataclass(frozen=True, kw_only=True)
class Sensors:
    link_bits: int = integer(8, 32, doc="link absolute encoder resolution")
    motor_lines: int = integer(1, 100000, doc="motor incremental encoder lines")
    quadrature: int = integer(1, 4, doc="quadrature multiplier")
    torque_noise: float = q("torque", "nonneg", doc="std of motor-torque measurement noise")


@dataclass(frozen=True, kw_only=True)
class Plant:
    level: str = choice("P0", "P1", ref="docs/plant.md §1")
    dt: float = q("time", "pos", doc="fixed RK4 plant step")
    links: Links = field(metadata={})
    friction: TrueFriction = field(metadata={})
    compliance: TrueCompliance = field(metadata={})
    collisions: Collisions = field(metadata={})
    sensors: Sensors = field(metadata={})


@dataclass(frozen=True, kw_only=True)
class Degraded:
    """The degraded mode of the generated flat API (``mrm_aci_step_degraded``, docs/faults.md) [PROP]: the
    torque command while the step reports an error status. Hold the last good command for K periods (a
    glitch of a few samples must not change it), ramp over Rh periods to the holding torque (the load term
    tau_F_hat / gear of (32), low-passed over the good steps with a time constant of F periods: the torque
    that holds the arm at rest against gravity) and hold it for H periods (a gap must not let the arm sag),
    then ramp over R periods to the safe torque (no energy put in without valid measurements for long).
    Optional table; every field has a default. F = 0, Rh = R, H = 0 is the rule before the holding torque
    (the ramp after K periods goes to the safe torque)."""

    hold_periods: int = integer(0, 1_000_000, default=40,
                                doc="K: periods the last good torque is held (40 = 10 ms at 4 kHz)")
    ramp_periods: int = integer(1, 1_000_000, default=400,
                                doc="R: periods of the linear ramp to safe_torque (400 = 100 ms at 4 kHz)")
    safe_torque: PerJoint = q("torque", "any", per_joint=True, default=0.0,
                              doc="motor torque after the second ramp, |safe_torque_i| <= u_max_i (0: torque off)")
    holding_ramp_periods: int = integer(1, 1_000_000, default=40,
                                        doc="Rh: periods of the ramp from the last good torque to the holding torque "
                                            "(40 = 10 ms at 4 kHz)")
    holding_periods: int = integer(0, 1_000_000, default=4000,
                                   doc="H: periods the holding torque is held between the ramps (4000 = 1 s at 4 kHz)")
    holding_filter_periods: int = integer(0, 1_000_000, default=400,
                                          doc="F: time constant of the holding-torque low-pass in periods (400 = "
                                              "100 ms at 4 kHz); 0: no holding torque, ramp to safe_torque")


@dataclass(frozen=True, kw_only=True)
class Spec:
    meta: Meta = field(metadata={})
    robot: Robot = field(metadata={})
    model: Model = field(metadata={})
    bounds: Bounds = field(metadata={})
    gains: Gains = field(metadata={})
    cost: Cost = field(metadata={})
    identifier: Identifier = field(metadata={})
    critic: Critic = field(metadata={})
    controller: Controller = field(metadata={})
    interpretation: Interpretation = field(metadata={})
    reference: Reference = field(metadata={})
    plant: Plant = field(metadata={})
    #: optional: a spec without the table gets the defaults
    degraded: Degraded = field(default_factory=Degraded, metadata={})
    #: not a TOML field: the chain the loader read from ``robot.urdf`` (None without one); ``spec/arm.py`` makes the
    #: arm from it. Part of the Spec's value, so two specs of different URDF contents never compare equal.
    urdf_chain: UrdfChain | None = field(default=None, metadata={"derived": True})

    @property
    def n(self) -> int:
        return self.robot.n_joints


#: [robot] keys that only mean something with ``robot.urdf`` (a planar spec may not give them)
URDF_ONLY: tuple[str, ...] = ("base_link", "tip_link", "locked")

#: Tables a spec may carry for one command, outside the Spec: validated by that command, ignored by the others
#: (``[tune]``: bounds per gain for ``mrm-codegen tune``, mrm_codegen/tune/space.py).
COMMAND_TABLES: tuple[str, ...] = ("tune",)

#: Sections whose numbers reach the generated controller's parameter struct (``symbolic/parameters.py``);
#: the loader holds them to the normal float32 range because the generator also emits a float32 build.
CONTROLLER_SECTIONS: tuple[str, ...] = ("model", "gains", "cost", "identifier", "critic", "controller",
                                        "interpretation", "reference", "degraded")


def iter_fields(cls: type = Spec, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field[Any]]]:
    """Every leaf field of the schema as (dotted path, field), in declaration order."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("derived"):
            continue
        if dataclasses.is_dataclass(hints[f.name]):
            yield from iter_fields(hints[f.name], f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f


@functools.cache
def _leaf_fields() -> dict[str, dataclasses.Field[Any]]:
    return dict(iter_fields())


def field_at(path: str) -> dataclasses.Field[Any] | None:
    """The leaf field at a dotted path (list indices stripped), or ``None`` if there is none."""
    return _leaf_fields().get(path.split("[", 1)[0])
