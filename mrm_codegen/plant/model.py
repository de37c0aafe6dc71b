"""The plant as IR functions: one fixed-step RK4 step, the algebraic outputs, and the energy.

``plant_rk4``: (x, u, [t, h], pulse, params) → x(t + h), the classical 4-stage Runge–Kutta step of
:func:`mrm_codegen.plant.dynamics.rhs` with u held (zero-order hold) and the collision pulse evaluated at
each stage time. ``plant_outputs``: τ_J, q̈, d_c, τ_ext at one state (the torque sensor's ground truth).
"""

from __future__ import annotations

import sympy as sp

from mrm_codegen.plant import collisions
from mrm_codegen.plant.dynamics import gravity_torque, mechanical_energy, param_port, rhs, state_port, vector_port
from mrm_codegen.plant.layout import PlantStructure
from mrm_codegen.symbolic.ir import Builder, Function, PortBuilder

Expr = sp.Expr


def _time_port() -> tuple:
    pb = PortBuilder("time", "step start time and step size")
    t = pb.add("t", "s", "time at the start of the step")
    h = pb.add("h", "s", "RK4 step size (plant.dt)")
    return pb.freeze(), t, h


def build_rk4(ps: PlantStructure) -> Function:
    b = Builder()
    xport, x = state_port(ps)
    uport, u = vector_port("u", "held motor torque command", "u", "Nm", "motor torque tau_i", ps.n)
    tport, t, h = _time_port()
    cport, pulse = collisions.pulse_port(ps.n)
    pport, P = param_port(ps)
    fields = [f for f, _, _ in ps.state_fields()]
    stages: list[list[dict[str, Expr]]] = []
    xs = x
    for s, (c_t, c_k) in enumerate(((0, None), (sp.Rational(1, 2), 0), (sp.Rational(1, 2), 1), (1, 2)), start=1):
        if c_k is not None:
            xs = [{f: b.let(f"s{s}_x{i}_{f}", x[i][f] + c_t * h * stages[c_k][i][f], "RK4", f"stage {s} state")
                   for f in fields} for i in range(ps.n)]
        d_c, tau_ext = collisions.disturbances(pulse, t + c_t * h)
        d_c = [b.let(f"s{s}_dc{i}", d, "(19)", "collision, motor side") for i, d in enumerate(d_c)]
        tau_ext = [b.let(f"s{s}_text{i}", d, "docs/plant.md §4", "collision, link side") for i, d in enumerate(tau_ext)]
        k, _ = rhs(b, ps, P, xs, u, d_c, tau_ext, f"s{s}_")
        stages.append([{f: b.let(f"s{s}_k{i}_{f}", k[i][f], "RK4", f"stage {s} slope") for f in fields}
                       for i in range(ps.n)])
    out = PortBuilder("x_next", "plant state after one RK4 step")
    for i in range(ps.n):
        for f, unit, meaning in ps.state_fields():
            k1, k2, k3, k4 = (stages[s][i][f] for s in range(4))
            out.add(f"x_next_j{i + 1}_{f}", unit, meaning, x[i][f] + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6)
    return b.function("plant_rk4", f"one RK4 step of the {ps.level} plant (docs/plant.md §1, §7)",
                      ("(15)", "(16)", "(17)", "(19)"), (xport, uport, tport, cport, pport), (out.freeze(),))


def build_outputs(ps: PlantStructure) -> Function:
    b = Builder()
    xport, x = state_port(ps)
    uport, u = vector_port("u", "held motor torque command", "u", "Nm", "motor torque tau_i", ps.n)
    tport, t, _ = _time_port()
    cport, pulse = collisions.pulse_port(ps.n)
    pport, P = param_port(ps)
    d_c, tau_ext = collisions.disturbances(pulse, t)
    d_c = [b.let(f"dc{i}", d, "(19)", "collision, motor side") for i, d in enumerate(d_c)]
    tau_ext = [b.let(f"text{i}", d, "docs/plant.md §4", "collision, link side") for i, d in enumerate(tau_ext)]
    _, aux = rhs(b, ps, P, x, u, d_c, tau_ext, "")
    out = PortBuilder("truth", "plant ground truth at the state")
    for i in range(ps.n):
        out.add(f"j{i + 1}_tau_J", "Nm", "transmitted joint torque (torque sensor)", aux["tau_J"][i])
        out.add(f"j{i + 1}_qdd", "rad/s^2", "link acceleration", aux["qdd"][i])
        out.add(f"j{i + 1}_d_c", "Nm", "motor-side collision d_ic", d_c[i])
        out.add(f"j{i + 1}_tau_ext", "Nm", "link-side collision", tau_ext[i])
    return b.function("plant_outputs", "plant ground truth (torque sensor, accelerations, collisions)",
                      ("(15)", "(19)"), (xport, uport, tport, cport, pport), (out.freeze(),))


TRUTH_FIELDS = ("tau_J", "qdd", "d_c", "tau_ext")


def build_energy(ps: PlantStructure) -> Function:
    """Total mechanical energy of the plant state (tests: conservation without friction and input)."""
    b = Builder()
    xport, x = state_port(ps)
    pport, P = param_port(ps)
    out = PortBuilder("energy", "total mechanical energy")
    out.add("E", "J", "kinetic (links, rotors) + gravity (+ spring, P1)", mechanical_energy(b, ps, P, x))
    return b.function("plant_energy", "plant energy", (), (xport, pport), (out.freeze(),))


def build_gravity(ps: PlantStructure) -> Function:
    """G(q): the static holding torque τ_J = G(q) of the link side at rest (initial state, tests)."""
    b = Builder()
    xport, x = state_port(ps)
    pport, P = param_port(ps)
    G = gravity_torque(b, P, [xi["q"] for xi in x])
    out = PortBuilder("G", "gravity torque")
    for i in range(ps.n):
        out.add(f"j{i + 1}_G", "Nm", "gravity torque G_i(q)", G[i])
    return b.function("plant_gravity", "gravity torque G(q)", (), (xport, pport), (out.freeze(),))
