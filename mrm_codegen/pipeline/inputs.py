"""Numeric inputs of the generated functions, from a spec: physical samples and the contract's boxes.

The back ends see the IR and numbers only (docs/architecture.md): the accuracy oracle, the rounding-error
bounds and the error budgets (:mod:`mrm_codegen.backends.accuracy`, :mod:`mrm_codegen.backends.budget`)
take arrays and boxes. This module is given the spec and makes them:

- :func:`physical_inputs` maps uniform draws in [0, 1] to physically meaningful inputs of any generated
  function (reference on the spec's trajectory range, encoder readings consistent with a bounded torsion,
  weights in their operating range, the spec's parameters scaled by [1/2, 2]);
- :func:`sample_inputs`: the same at the spec's parameters (the samples of the manifest's budgets);
- :func:`declared_inputs`: the box the input contract declares (meas/ref ranges, the spec's parameters);
- :func:`degraded_rule`: the numbers of the flat API's degraded mode (the spec's ``[degraded]`` table).

Which field of the paper an input element is comes from the port layouts (:mod:`mrm_codegen.symbolic.layout`),
not from its name: a layout lists every element with its joint and field, and a component law's port that
has no layout is one vector field named like the port (``w_c`` → ``w_c_0 …``) or scalar fields.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import sympy as sp

from mrm_codegen.backends import contract
from mrm_codegen.backends.box_bound import Declared
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function, Port
from mrm_codegen.symbolic.layout import (
    DIAG,
    MEAS,
    REF,
    SAMPLE_MEMORY_FIELDS,
    Structure,
    joint_param_layout,
    joint_signal_layout,
    param_layout,
    state_layout,
)
from mrm_codegen.symbolic.parameters import joint_param_values, param_values
from mrm_codegen.symbolic.port_layout import Field, Layout

#: ports whose elements are parameters: sampled around, or declared at, the spec's values
PARAM_PORTS = ("params", "jparams")


def n_draws(fn: Function) -> int:
    """Uniform draws :func:`physical_inputs` consumes per sample (one per input element)."""
    return sum(p.size for p in fn.inputs)


# ---------------------------------------------------------------------------------------------
# which field each input element is


def input_layouts(st: Structure) -> dict[str, list[Layout]]:
    """The declared layouts of the input ports, by port name: the step's (joint blocks ``j<i>_``) and the
    component laws' (one joint, no prefix: the joint block as shared fields)."""
    state = state_layout(st.n, st.state_fields())
    meas = joint_signal_layout("meas", "", MEAS, st.n)
    ref = joint_signal_layout("ref", "", REF, st.n)
    out: dict[str, list[Layout]] = {"params": [param_layout(st)], "jparams": [joint_param_layout()]}
    for lay in (state, meas, ref):
        out[lay.port] = [lay, Layout(lay.port, lay.description, lay.joints[0] if lay.joints else ())]
    return out


def port_fields(port: Port, layouts: dict[str, list[Layout]]) -> list[tuple[int | None, str]]:
    """(joint, field) of every element of ``port``: joint None for a joint-free element (a shared field,
    or a component law's port)."""
    names = [s.name for s in port.signals]
    for lay in layouts.get(port.name, ()):
        if lay.names() == names:
            return [(j, f.name) for j, fields in lay.blocks() for f in fields for _ in range(f.size)]
    if names == Field(port.name, "", "", port.size, vector=True).names():
        return [(None, port.name)] * port.size  # a component's vector port: one field named like the port
    if port.name in layouts:
        raise ValueError(f"port {port.name!r} does not match its declared layout")
    return [(None, n) for n in names]


# ---------------------------------------------------------------------------------------------
# physical samples


class _Joint:
    """Physical scales of one joint from the spec."""

    def __init__(self, spec: Spec, i: int, w_c0: Sequence[float]) -> None:
        r = spec.reference
        self.p = joint_param_values(spec, i)
        omega = 2 * math.pi / r.period
        self.A = abs(r.amplitude[i]) + 1e-3
        self.off = r.offset[i]
        self.qd = self.A * omega
        self.qdd = self.A * omega**2
        self.v = 2 * self.qd + 0.5  # velocities (rad/s): reference plus tracking transients
        pj = self.p
        self.torsion = 1.5 * math.atan(pj["c_F"] * pj["tau_clamp"]) / (pj["c_F"] * pj["e_F10"])
        self.w_c = 3 * max(max((abs(x) for x in w_c0), default=0.0), 1e-6)


def physical_inputs(fn: Function, spec: Spec, draws: np.ndarray, joint: int = 0,
                    params: Sequence[float] | None = None) -> list[np.ndarray]:
    """Inputs of ``fn`` (arrays (batch, size) per port) from uniform ``draws`` (batch, n_draws(fn)).

    Elements of the step/init belong to the joint their layout gives; joint-free elements of the
    component laws use joint ``joint``'s scales and parameters. Each element uses its own draw d ∈ [0, 1]
    (d = 0.5 maps to the centre of its range, e.g. exactly 0 for symmetric ranges). ``params`` is
    ``param_values(spec)`` when the caller has it already (it is slow to recompute).
    """
    d = np.atleast_2d(np.asarray(draws, dtype=np.float64))
    if d.shape[1] != n_draws(fn):
        raise ValueError(f"{fn.name}: {d.shape[1]} draws, expected {n_draws(fn)}")
    st = Structure.from_spec(spec)
    pv = list(params) if params is not None else param_values(spec)
    lay = param_layout(st)
    joints = [_Joint(spec, i, pv[lay.slice("w_c0", i)]) for i in range(spec.n)]
    layouts = input_layouts(st)
    cols: dict[tuple[int, str], np.ndarray] = {}
    offsets = {}
    k = 0
    for port in fn.inputs:
        offsets[port.name] = k
        k += port.size

    def scale(x: np.ndarray) -> np.ndarray:  # parameters: the spec value times 2^[-1, 1]
        return np.exp2(2 * x - 1)

    # parameters and the reference first: the encoder samples are drawn around the reference's
    first = (*PARAM_PORTS, "ref", "meas")
    order = sorted(range(len(fn.inputs)), key=lambda j: first.index(fn.inputs[j].name)
                   if fn.inputs[j].name in first else len(first))
    out: list[np.ndarray | None] = [None] * len(fn.inputs)
    for pi in order:
        port = fn.inputs[pi]
        arr = np.empty((d.shape[0], port.size))
        for k, (j, field) in enumerate(port_fields(port, layouts)):
            x = d[:, offsets[port.name] + k]
            i = joint if j is None else j
            if port.name == "params":
                base = pv[k]
                arr[:, k] = base * scale(x) if base != 0 else 0.0
            elif port.name == "jparams":
                base = spec.controller.sample_period if field == "T" else joints[i].p[field]
                arr[:, k] = base * scale(x)
            else:
                arr[:, k] = _physical(field, joints[i], x, cols, i, spec)
            cols[(i, field)] = arr[:, k]
        out[pi] = arr
    return [a for a in out if a is not None]


def _physical(field: str, J: _Joint, x: np.ndarray, cols: dict, i: int, spec: Spec) -> np.ndarray:
    s = lambda r: r * (2 * x - 1)  # noqa: E731 - symmetric range [-r, r]
    p = J.p
    if field == "q_d":
        return J.off + s(J.A)
    if field == "qd_d":
        return s(J.qd)
    if field == "qdd_d":
        return s(J.qdd)
    if field == "q_link":
        q_d = cols.get((i, "q_d"), J.off)
        return q_d + s(0.05)
    if field == "theta_motor":
        q = cols.get((i, "q_link"), J.off)
        sign = 1.0 if spec.interpretation.torsion_sign == "motor_minus_link" else -1.0
        return p["gear"] * (q + sign * s(J.torsion))
    if field == "tau_motor":
        return s(1.2 * p["u_max"])
    if field in ("xhat_iv", "x2", "vel_filt"):
        return s(J.v)
    if field == "pos_prev":
        if spec.interpretation.velocity_source == "link":
            pos = cols.get((i, "q_link"), J.off)
        else:
            pos = cols.get((i, "theta_motor"), p["gear"] * J.off) / p["gear"]
        return pos - spec.controller.sample_period * s(J.v)
    if field in ("xi_lin", "xhat_dot"):
        return s(100.0)
    if field == "xi_sgn":
        return s(10.0)
    if field == "w_iv":
        return s(0.5 * p["W_bar"])
    if field == "w_c":
        return s(J.w_c)
    if field == "w_a":
        return s(0.5 * p["u_max"])
    if field == "w_p":
        return s(1.0)
    if field in ("l_prev", "l"):
        return s(J.v * 0.3)
    if field in ("ldot_filt", "ldot"):
        return s(5.0)
    if field == "tau_F_hat":
        return s(p["tau_clamp"])
    if field == "sigma_iv":
        return x
    if field == "dsigma_iv":
        return s(3.0)
    if field == "e_iv":
        return s(0.05)
    if field == "u_U":
        return s(p["u_max"])
    if field == "p_U":
        return s(1.0)
    raise KeyError(f"no physical range for field {field!r}")


def sample_inputs(fn: Function, spec: Spec, draws: np.ndarray, params: Sequence[float]) -> list[np.ndarray]:
    """:func:`physical_inputs` at the spec's parameters (their draws set to 1/2, which maps to the spec's
    value exactly), so that the samples see the library the contract describes."""
    d = np.array(draws, dtype=np.float64)
    k = 0
    for port in fn.inputs:
        if port.name in PARAM_PORTS:
            d[:, k:k + port.size] = 0.5
        k += port.size
    return physical_inputs(fn, spec, d, params=params)


# ---------------------------------------------------------------------------------------------
# the contract's box


def declared_inputs(fn: Function, spec: Spec, params: Sequence[float], joint: int = 0) -> dict[sp.Symbol, Declared]:
    """Every input element of ``fn`` the contract declares: meas/ref elements with their physical range
    (:data:`contract.INPUTS`), parameters at the spec's values. A component law's joint-free signals
    are joint ``joint``'s. Other inputs (the state, a component's internal signals) are absent: the
    contract admits any finite state."""
    ranges = {(r.port, r.field): r for r in contract.INPUTS}
    joints = [joint_param_values(spec, i) for i in range(spec.n)]
    layouts = input_layouts(Structure.from_spec(spec))
    out: dict[sp.Symbol, Declared] = {}
    for port in fn.inputs:
        for k, ((j, field), sym) in enumerate(zip(port_fields(port, layouts), port.values, strict=True)):
            i = joint if j is None else j
            if port.name == "params":
                v = float(params[k])
                out[sym] = Declared(v, v, "params")
            elif port.name == "jparams":
                v = spec.controller.sample_period if field == "T" else float(joints[i][field])
                out[sym] = Declared(v, v, "params")
            elif (port.name, field) in ranges:
                b = ranges[(port.name, field)].bound(joints[i])
                out[sym] = Declared(-b, b, "contract")
    return out


def degraded_rule(spec: Spec) -> DegradedRule:
    """K, R, H, F and u_safe of the generated flat API's degraded mode (``backends/degraded.py``), where the
    sample memory it re-seeds on resume sits in the state (``SAMPLE_MEMORY_FIELDS``), and where the holding
    torque's tau_F_hat (in the step output: u, then the diagnostics), gear and u_max (in params) sit."""
    d = spec.degraded
    st = Structure.from_spec(spec)
    layout = state_layout(st.n, st.state_fields())
    resume = sorted(k for i in range(st.n) for name in SAMPLE_MEMORY_FIELDS
                    for k in range(*layout.slice(name, i).indices(layout.size)))
    diag, params = joint_signal_layout("diag", "", DIAG, st.n), param_layout(st)
    source = tuple((st.n + diag.slice("tau_F_hat", i).start, params.slice("gear", i).start,
                    params.slice("u_max", i).start) for i in range(st.n))
    return DegradedRule(hold_periods=d.hold_periods, ramp_periods=d.ramp_periods,
                        safe_torque=tuple(float(v) for v in d.safe_torque), resume_state=tuple(resume),
                        holding_ramp_periods=d.holding_ramp_periods, holding_periods=d.holding_periods,
                        holding_filter_periods=d.holding_filter_periods, holding_source=source)
