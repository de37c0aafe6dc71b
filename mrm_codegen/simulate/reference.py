"""The desired trajectory of Section IV as an IR function (so the compiled loop computes it too).

E23: q_id(t) = offset_i + A_i sin(2π t/period); q̇_id and q̈_id by differentiation, never by hand.
"""

from __future__ import annotations

import math

import sympy as sp

from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Builder, Function, PortBuilder
from mrm_codegen.symbolic.layout import REF, joint_signal_layout


def desired_position(t: sp.Expr, amplitude: sp.Expr, offset: sp.Expr, omega: sp.Expr) -> sp.Expr:
    """E23: q_id = offset + A sin(ω t), ω = 2π/period (printed as a ramp)."""
    return offset + amplitude * sp.sin(omega * t)


def build_reference(n: int) -> Function:
    b = Builder()
    tp = PortBuilder("time", "sample time")
    t = tp.add("t", "s", "time")
    pp = PortBuilder("ref_params", "trajectory parameters")
    omega = pp.add("omega", "rad/s", "2 pi / period")
    per = []
    for i in range(n):
        A = pp.add(f"j{i + 1}_amplitude", "rad", "amplitude A_i")
        c = pp.add(f"j{i + 1}_offset", "rad", "offset")
        q = desired_position(t, A, c, omega)
        per.append({"q_d": q, "qd_d": sp.diff(q, t), "qdd_d": sp.diff(q, t, 2)})
    out = joint_signal_layout("ref", "reference sample in the controller's layout (symbolic/layout.py REF)", REF,
                              n).bind({}, [{k: b.share(v) for k, v in vals.items()} for vals in per])
    return b.function("reference", "desired trajectory (E23)", ("E23",), (tp.freeze(), pp.freeze()), (out,))


def reference_param_values(spec: Spec) -> list[float]:
    r = spec.reference
    vals = [2.0 * math.pi / r.period]
    for i in range(spec.n):
        vals += [r.amplitude[i], r.offset[i]]
    return vals
