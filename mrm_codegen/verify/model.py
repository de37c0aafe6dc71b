"""Access to the symbolic model the code is generated from: the controller IR, its parameter values and
the quantities the conditions are stated in.

Everything the verifier evaluates is taken from :func:`mrm_codegen.pipeline.build.controller_functions` (the
same IR functions, from the same cache, that ``generate`` prints and ``simulate`` runs) and
:func:`mrm_codegen.symbolic.parameters.param_values` (the same numbers the generated initializer holds), so
a condition speaks for the generated code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.pipeline.interface import ParamValues
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function, Port
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values


def rational(x: float) -> sp.Rational:
    """The exact rational value of a float as a SymPy number."""
    return sp.Rational(x)


@dataclass
class ControllerModel:
    """The spec, its controller structure, the step IR and the parameter vector, built once."""

    spec: Spec

    @cached_property
    def structure(self) -> Structure:
        return Structure.from_spec(self.spec)

    @cached_property
    def step(self) -> Function:
        return controller_functions(self.structure)[1]

    @cached_property
    def init(self) -> Function:
        return controller_functions(self.structure)[0]

    @cached_property
    def step_casadi(self):
        from mrm_codegen.backends.casadi import to_casadi

        return to_casadi(self.step)

    @cached_property
    def init_casadi(self):
        from mrm_codegen.backends.casadi import to_casadi

        return to_casadi(self.init)

    @cached_property
    def params(self) -> list[float]:
        return param_values(self.spec)

    @cached_property
    def param_by_name(self) -> ParamValues:
        return ParamValues.on_port(self.port("params"), self.params)

    def param(self, joint: int, name: str) -> float:
        """Per-joint parameter ``name`` of joint ``joint`` (0-based)."""
        return self.param_by_name[f"j{joint + 1}_{name}"]

    def port(self, name: str) -> Port:
        """The step's input or output port ``name``."""
        return self.step.port(name)

    def input_symbol(self, port: str, name: str) -> sp.Symbol:
        p = self.port(port)
        for sig, v in zip(p.signals, p.values, strict=True):
            if sig.name == name:
                return v  # type: ignore[return-value]
        raise KeyError(f"{port}.{name}")

    @cached_property
    def _body(self) -> dict[sp.Symbol, sp.Expr]:
        return {a.target: a.expr for a in self.step.body}

    def intermediate(self, name: str) -> sp.Symbol:
        for a in self.step.body:
            if a.target.name == name:
                return a.target
        raise KeyError(f"no intermediate {name!r} in the step IR")

    def inline(self, expr: sp.Expr, stop: frozenset[sp.Symbol] = frozenset()) -> sp.Expr:
        """``expr`` written in terms of the step's inputs (and the ``stop`` intermediates)."""
        memo: dict[sp.Symbol, sp.Expr] = {}

        def resolve(s: sp.Symbol) -> sp.Expr:
            if s in memo:
                return memo[s]
            e = self._body[s]
            subs = {d: resolve(d) for d in e.free_symbols if d in self._body and d not in stop}
            memo[s] = e.xreplace(subs)
            return memo[s]

        subs = {d: resolve(d) for d in sp.sympify(expr).free_symbols if d in self._body and d not in stop}
        return sp.sympify(expr).xreplace(subs)

    def param_substitution(self) -> dict[sp.Symbol, sp.Rational]:
        """Every parameter symbol → the exact rational value of its float."""
        port = self.port("params")
        return {s: rational(v) for s, v in zip(port.values, self.params, strict=True)}

    def reference_substitution(self, phase: sp.Symbol) -> dict[sp.Symbol, sp.Expr]:
        """The ref port on the spec's sine reference (E23) at phase φ = 2πt/period:
        q_d = offset + A sin φ, q̇_d = A ω cos φ, q̈_d = −A ω² sin φ (exact rationals and π)."""
        ref = self.spec.reference
        if ref.kind != "sine":
            raise ValueError(f"reference kind {ref.kind!r}")
        omega = 2 * sp.pi / rational(ref.period)
        out: dict[sp.Symbol, sp.Expr] = {}
        for j in range(self.spec.n):
            a, off = rational(ref.amplitude[j]), rational(ref.offset[j])
            out[self.input_symbol("ref", f"j{j + 1}_q_d")] = off + a * sp.sin(phase)
            out[self.input_symbol("ref", f"j{j + 1}_qd_d")] = a * omega * sp.cos(phase)
            out[self.input_symbol("ref", f"j{j + 1}_qdd_d")] = -a * omega**2 * sp.sin(phase)
        return out

    def input_gain(self, joint: int) -> float:
        """B_i = 1/(I_im γ_i) (21), as a float (exact forms are built from the spec floats by callers)."""
        m = self.spec.model
        return 1.0 / (m.motor_inertia[joint] * m.gear[joint])


def reference_omega(spec: Spec) -> float:
    return 2.0 * math.pi / spec.reference.period
