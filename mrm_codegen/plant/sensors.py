"""Sensors of a joint module (docs/plant.md §5): what the controller's ``meas`` port receives.

* link: 19-bit absolute encoder, floor quantisation, LSB 2π/2^19 = 1.2e-5 rad;
* motor: 500-line incremental encoder ×4 quadrature, floor quantisation, 2π/2000 rad at the motor;
  the reading is synthesised from the compliance, θ_M = γ(q + δ(τ_J)) (P0, docs/plant.md §1), or is the
  elastic motor angle itself (P1). Its direction follows the controller's E7 torsion convention, so that
  the controller's (2) returns +δ(τ_J) when the motor drives the link;
* motor torque: the commanded (held) torque, plus optional noise (ideal linear power amplifier);
* the joint torque sensor is ground truth only and never reaches the controller.
"""

from __future__ import annotations

import sympy as sp

from mrm_codegen.plant import transmission
from mrm_codegen.plant.dynamics import param_port, state_port, vector_port
from mrm_codegen.plant.layout import PlantStructure
from mrm_codegen.symbolic.ir import Builder, Function
from mrm_codegen.symbolic.layout import MEAS, joint_signal_layout

Expr = sp.Expr


def quantise(x: Expr, lsb: Expr) -> Expr:
    """Floor quantisation of an encoder: the largest multiple of the resolution not above x."""
    return sp.floor(x / lsb) * lsb


def build_sensors(ps: PlantStructure) -> Function:
    """(x, τ_J at the end of the last interval, held u, torque noise, params) → meas."""
    b = Builder()
    xport, x = state_port(ps)
    tport, tau_J = vector_port("tau_J_prev", "joint torque at the sample (P0: algebraic, end of last interval)",
                               "tau_J", "Nm", "joint torque", ps.n)
    uport, u_prev = vector_port("u_held", "torque command held over the last interval", "u", "Nm",
                                "held command", ps.n)
    nport, noise = vector_port("noise", "motor torque measurement noise sample", "noise", "Nm", "noise", ps.n)
    pport, P = param_port(ps)
    per = []
    for i in range(ps.n):
        J = P.joints[i]
        tJ = tau_J[i] if ps.level == "P0" else x[i]["tau_J"]
        delta = b.let(f"j{i + 1}_torsion", transmission.torsion(tJ, J["gear"], J["c_F"], J["e_F10"], J["c_W"],
                                                                 J["e_W10"]), "(4), (8), (11)", "true torsion")
        q = x[i]["q"]
        theta = b.let(f"j{i + 1}_theta", J["gear"] * (q + J["torsion_dir"] * delta), "(2), E7",
                      "motor angle in the controller's encoder frame")
        if ps.quantised:
            q = b.let(f"j{i + 1}_q_enc", quantise(q, J["link_lsb"]), "docs/plant.md §5", "link encoder")
            theta = b.let(f"j{i + 1}_theta_enc", quantise(theta, J["motor_lsb"]), "docs/plant.md §5", "motor encoder")
        per.append({"q_link": q, "theta_motor": theta, "tau_motor": u_prev[i] + noise[i]})
    out = joint_signal_layout("meas", "measurements in the controller's layout (symbolic/layout.py MEAS)", MEAS,
                              ps.n).bind({}, per)
    return b.function("plant_sensors", "encoder and current readings of the joint modules (docs/plant.md §5)",
                      ("(2)", "(4)", "(8)", "(11)", "(14)"), (xport, tport, uport, nport, pport), (out,))
