"""Right-hand side of the simulated plant (docs/plant.md §1, §2), written with the paper's equation functions.

Link side:  M(q) q̈ + C(q, q̇) q̇ + G(q) + r(q̈_m) = τ_J + τ_ext        (rigid body, :mod:`rigid_body`)
Motor side: I_im γ_i q̈_mi + τ_Ji/γ_i + f_ri + h_i + d_ci = τ_i        ((15) with the IDC h_i of (17))

q̈_mi = ω̇_mi/γ_i is the motor acceleration in link units and f_ri the true friction (16). The rotor of
joint i sits on link i−1; its absolute speed about z_mi is ω_mi + Σ_{j<i} (z_miᵀz_lj) q̇_j, which is
exactly what makes (17) the rotor's inertial coupling. r_j = Σ_{i>j} (∂h_i/∂q̈_j / I_im)·(τ_i − τ_Ji/γ_i
− f_ri − d_ci) is its reaction on link j (the transpose of (17) by virtual work, for full energy
consistency; docs/plant.md §2). With it the unforced, frictionless plant conserves energy (tests). The
gyroscopic part of (17) vanishes for the planar arm (z_lk × z_lj = 0), so its reaction is zero.

P0 (quasi-rigid): ω_m = γ q̇; τ_J is algebraic, (15) solved for it, and M + rotor terms form one SPD
system in q̈. P1 (elastic two-mass, torque-state form): states q, q̇, ω_m, τ_J with
τ̇_J = (ω_m/γ − q̇)/C(τ_J), plus torsional damping b_J(ω_m/γ − q̇) on both sides (not in the paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import sympy as sp

from mrm_codegen.plant import friction, rigid_body, transmission
from mrm_codegen.plant.layout import PlantStructure, plant_param_layout
from mrm_codegen.plant.linalg import ldl_solve
from mrm_codegen.symbolic.ir import Builder, Port, PortBuilder
from mrm_codegen.symbolic.joint_model import interconnection_torque, motor_side_acceleration

Expr = sp.Expr


@dataclass(frozen=True)
class PlantParams:
    g_perp: Expr
    joints: tuple[dict[str, Expr], ...]

    def links(self) -> rigid_body.LinkSymbols:
        return rigid_body.LinkSymbols([j["length"] for j in self.joints], [j["mass"] for j in self.joints],
                                      [j["com"] for j in self.joints], [j["inertia"] for j in self.joints],
                                      self.g_perp)

    def z_link(self) -> list[list[Expr]]:
        return [[j["zl_x"], j["zl_y"], j["zl_z"]] for j in self.joints]

    def z_motor(self) -> list[list[Expr]]:
        return [[j["zm_x"], j["zm_y"], j["zm_z"]] for j in self.joints]


def param_port(ps: PlantStructure) -> tuple[Port, PlantParams]:
    port, shared, joints = plant_param_layout(ps.n).symbols()
    return port, PlantParams(shared["g_perp"], tuple(joints))


def state_port(ps: PlantStructure, name: str = "x", description: str = "plant state") -> tuple[Port, list[dict]]:
    pb = PortBuilder(name, description)
    per = [{f: pb.add(f"{name}_j{i + 1}_{f}", unit, meaning) for f, unit, meaning in ps.state_fields()}
           for i in range(ps.n)]
    return pb.freeze(), per


def vector_port(name: str, description: str, field: str, unit: str, meaning: str, n: int) -> tuple[Port, list[Expr]]:
    pb = PortBuilder(name, description)
    vals = [pb.add(f"{name}_j{i + 1}_{field}", unit, meaning) for i in range(n)]
    return pb.freeze(), vals


@cache
def _arm(n: int):
    """Generic-symbol M, C q̇, G of the planar arm (derived once per n)."""
    q = list(sp.symbols(f"_q0:{n}", real=True))
    qd = list(sp.symbols(f"_qd0:{n}", real=True))
    syms = [list(sp.symbols(f"_{k}0:{n}", positive=True)) for k in ("l", "m", "c", "I")]
    g = sp.Symbol("_g", nonnegative=True)
    links = rigid_body.LinkSymbols(*syms, g_perp=g)
    M = rigid_body.mass_matrix(q, links)
    return q, qd, syms, g, M, rigid_body.coriolis_vector(q, qd, M), rigid_body.gravity_vector(q, links)


def arm_terms(P: PlantParams, q: Sequence[Expr], qd: Sequence[Expr]) -> tuple[sp.Matrix, list[Expr], list[Expr]]:
    """M(q), C(q, q̇) q̇, G(q) at the given (symbolic) state and parameters."""
    n = len(q)
    q0, qd0, syms, g, M, Cqd, G = _arm(n)
    links = P.links()
    sub = {**dict(zip(q0, q, strict=True)), **dict(zip(qd0, qd, strict=True)), g: links.g_perp}
    for gen, val in zip(syms, (links.length, links.mass, links.com, links.inertia), strict=True):
        sub.update(dict(zip(gen, val, strict=True)))
    return M.xreplace(sub), [c.xreplace(sub) for c in Cqd], [gi.xreplace(sub) for gi in G]


@cache
def _joint_torque_from_15():
    """(15) solved for the transmitted torque: τ_J = γ(τ − f − h − d − I_m γ q̈)."""
    qdd, tau, tJ, f, h, d, Im, gear = sp.symbols("qdd tau tJ f h d Im gear", real=True)
    sol = sp.solve(sp.Eq(qdd, motor_side_acceleration(tau, tJ, f, h, d, Im, gear)), tJ)
    assert len(sol) == 1
    return (qdd, tau, f, h, d, Im, gear), sol[0]


def joint_torque_15(qdd: Expr, tau: Expr, f: Expr, h: Expr, d: Expr, Im: Expr, gear: Expr) -> Expr:
    args, expr = _joint_torque_from_15()
    return expr.xreplace(dict(zip(args, (qdd, tau, f, h, d, Im, gear), strict=True)))


def _idc(P: PlantParams, qdd: Sequence[Expr], qd: Sequence[Expr]) -> list[Expr]:
    """(17) h_i for every joint with the true (misaligned) motor axes."""
    zm, zl = P.z_motor(), P.z_link()
    return [interconnection_torque(i, P.joints[i]["motor_inertia"], zm, zl, qdd, qd) for i in range(len(qd))]


def rotor_coupling(P: PlantParams, n: int) -> dict[tuple[int, int], Expr]:
    """κ_ij = ∂h_i/∂q̈_j / I_im = z_miᵀ z_lj for j < i, read off (17)."""
    a = [sp.Dummy(f"a{j}") for j in range(n)]
    h = _idc(P, a, [sp.Integer(0)] * n)
    return {(i, j): sp.diff(h[i], a[j]) / P.joints[i]["motor_inertia"] for i in range(n) for j in range(i)}


def _friction(J: dict[str, Expr], v: Expr, theta_m: Expr) -> Expr:
    return friction.true_friction(v, theta_m, J["fb"], J["fc"], J["fs"], J["ftau"], J["f_pos"], J["v_s"])


def _compliance_args(J: dict[str, Expr]) -> tuple[Expr, ...]:
    return (J["gear"], J["c_F"], J["e_F10"], J["c_W"], J["e_W10"])


def rhs(b: Builder, ps: PlantStructure, P: PlantParams, x: Sequence[dict[str, Expr]], u: Sequence[Expr],
        d_c: Sequence[Expr], tau_ext: Sequence[Expr], tag: str) -> tuple[list[dict[str, Expr]], dict[str, list[Expr]]]:
    """ẋ and algebraic outputs (τ_J transmitted, q̈) at one state; intermediates are named ``{tag}…``."""
    n = ps.n
    q = [xi["q"] for xi in x]
    qd = [xi["qd"] for xi in x]
    M, Cqd, G = arm_terms(P, q, qd)
    kappa = rotor_coupling(P, n)
    gear = [J["gear"] for J in P.joints]
    Im = [J["motor_inertia"] for J in P.joints]
    if ps.level == "P0":
        f = [b.let(f"{tag}f{i}", _friction(P.joints[i], qd[i], gear[i] * q[i]), "(16)",
                   "true friction at the link velocity (rigid gear); ripple phase theta_m = gear q") for i in range(n)]
        a = [sp.Dummy(f"qdd{j}") for j in range(n)]
        h = _idc(P, a, qd)
        tJ = [joint_torque_15(a[i], u[i], f[i], h[i], d_c[i], Im[i], gear[i]) for i in range(n)]
        net = [u[i] - tJ[i] / gear[i] - f[i] - d_c[i] for i in range(n)]
        res = [sum((M[j, k] * a[k] for k in range(n)), sp.Integer(0)) + Cqd[j] + G[j]
               + sum((kappa[i, j] * net[i] for i in range(j + 1, n)), sp.Integer(0)) - tJ[j] - tau_ext[j]
               for j in range(n)]
        A, rhs_vec = sp.linear_eq_to_matrix([sp.expand(r) for r in res], a)
        A = sp.Matrix(n, n, lambda r, c: b.let(f"{tag}A{min(r, c)}{max(r, c)}", sp.factor_terms(A[r, c]),
                                                "(15), (17)", "rigid-gear mass matrix M + rotor terms (SPD)"))
        rv = [b.let(f"{tag}r{j}", sp.factor_terms(rhs_vec[j]), "(15), (17)", "generalised force") for j in range(n)]
        qdd = ldl_solve(b, A, rv, f"{tag}acc", "(15), (17)", "link acceleration, rigid gear")
        sub = dict(zip(a, qdd, strict=True))
        tau_J = [b.let(f"{tag}tauJ{i}", tJ[i].xreplace(sub), "(15)", "transmitted joint torque") for i in range(n)]
        xdot = [{"q": qd[i], "qd": qdd[i]} for i in range(n)]
        return xdot, {"tau_J": tau_J, "qdd": qdd}
    # P1: elastic two-mass
    om = [xi["omega_m"] for xi in x]
    tJe = [xi["tau_J"] for xi in x]
    v = [b.let(f"{tag}v{i}", om[i] / gear[i], "(15)", "motor velocity in link units") for i in range(n)]
    theta_m = [transmission.motor_angle(q[i], tJe[i], *_compliance_args(P.joints[i])) for i in range(n)]
    f = [b.let(f"{tag}f{i}", _friction(P.joints[i], v[i], theta_m[i]), "(16)", "true friction at the motor velocity")
         for i in range(n)]
    tau_T = [b.let(f"{tag}tauT{i}", tJe[i] + P.joints[i]["b_J"] * (v[i] - qd[i]), "docs/plant.md §1",
                   "transmitted torque: elastic + torsional damping") for i in range(n)]
    net = [b.let(f"{tag}net{i}", u[i] - tau_T[i] / gear[i] - f[i] - d_c[i], "(15)",
                 "net torque on rotor i, I_m times its absolute acceleration") for i in range(n)]
    force = [tau_T[j] + tau_ext[j] - Cqd[j] - G[j] - sum((kappa[i, j] * net[i] for i in range(j + 1, n)), sp.Integer(0))
             for j in range(n)]
    Ml = sp.Matrix(n, n, lambda r, c: b.let(f"{tag}M{min(r, c)}{max(r, c)}", M[r, c], "docs/plant.md §2",
                                            "link mass matrix"))
    qdd = ldl_solve(b, Ml, [b.let(f"{tag}F{j}", force[j], "docs/plant.md §2", "link-side force") for j in range(n)],
                    f"{tag}acc", "docs/plant.md §2", "link acceleration")
    h = _idc(P, qdd, qd)
    qdd_m = [b.let(f"{tag}qddm{i}", motor_side_acceleration(u[i], tau_T[i], f[i], h[i], d_c[i], Im[i], gear[i]),
                   "(15)", "motor acceleration in link units") for i in range(n)]
    C = [transmission.compliance(tJe[i], *_compliance_args(P.joints[i])) for i in range(n)]
    xdot = [{"q": qd[i], "qd": qdd[i], "omega_m": gear[i] * qdd_m[i],
             "tau_J": b.let(f"{tag}dtauJ{i}", (v[i] - qd[i]) / C[i], "(8), (11)", "torque-state form")}
            for i in range(n)]
    return xdot, {"tau_J": tau_T, "qdd": qdd}


def spring_energy(tau: Expr, J: dict[str, Expr]) -> Expr:
    """W(τ) = ∫_0^τ s C(s) ds, the energy stored in the elastic transmission (P1).

    The generic antiderivative (``conds="none"``): SymPy's case split on c_W, e_W10, gear ≠ 0 would be a
    Piecewise, outside the IR's operators, and the spec requires all three positive."""
    s = sp.Symbol("_s", positive=True)
    c = transmission.compliance(s, *_compliance_args(J))
    t = sp.Symbol("_t", positive=True)
    w = sp.integrate(s * c, (s, 0, t), conds="none")
    return w.subs(t, sp.Abs(tau))


def mechanical_energy(ps: PlantStructure, P: PlantParams, x: Sequence[dict[str, Expr]]) -> Expr:
    """Total energy: link kinetic + rotor kinetic (absolute rotor speed, see module doc) + gravity (+ spring, P1)."""
    n = ps.n
    q = [xi["q"] for xi in x]
    qd = [xi["qd"] for xi in x]
    links = P.links()
    kappa = rotor_coupling(P, n)
    E = rigid_body.kinetic_energy(q, qd, links) + rigid_body.potential_energy(q, links)
    for i in range(n):
        J = P.joints[i]
        om = J["gear"] * qd[i] if ps.level == "P0" else x[i]["omega_m"]
        w_abs = om + sum((kappa[i, j] * qd[j] for j in range(i)), sp.Integer(0))
        E += J["motor_inertia"] * w_abs**2 / 2
        if ps.level == "P1":
            E += spring_energy(x[i]["tau_J"], J)
    return E
