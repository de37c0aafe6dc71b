"""The IR is closed: a declared operator set (mrm_codegen/symbolic/operators.py), checked when a Function
is built."""

from __future__ import annotations

import pytest
import sympy as sp

from mrm_codegen.plant import PlantStructure
from mrm_codegen.plant.model import build_energy, build_gravity, build_outputs, build_rk4
from mrm_codegen.plant.sensors import build_sensors
from mrm_codegen.simulate.reference import build_reference
from mrm_codegen.symbolic.baseline import build_baseline_init, build_baseline_step
from mrm_codegen.symbolic.components import build_components
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.ir import Builder, Function, PortBuilder, real
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.operators import OPERATORS, kind_of, undeclared

X = real("x")


def _one(expr: sp.Expr, where: str = "let") -> Function:
    b = Builder()
    pin = PortBuilder("xin", "")
    pin.add("x", "1", "input")
    x = pin.values[0]
    out = PortBuilder("yout", "")
    if where == "let":
        out.add("y", "1", "output", b.let("t", expr.subs(X, x), "(99)", "probe"))
    else:
        out.add("y", "1", "output", expr.subs(X, x))
    return b.function("probe", "", ("(99)",), (pin.freeze(),), (out.freeze(),))


@pytest.mark.parametrize("expr", [sp.sinh(X), sp.gamma(X) + 1, sp.asin(X), X ** sp.Rational(1, 3),
                                  sp.Piecewise((X, X > 0), (0, True)), X + sp.E, X * sp.oo])
@pytest.mark.parametrize("where", ["let", "output"])
def test_an_undeclared_operator_is_refused_where_the_function_is_built(expr, where):
    with pytest.raises(ValueError, match=r"^probe: (assignment t \(\(99\)\)|output yout\[0\] \(y\)) uses .*"
                                         r"not an IR operator") as err:
        _one(expr, where)
    assert ("assignment t" in str(err.value)) == (where == "let")


def test_the_message_names_the_operator():
    with pytest.raises(ValueError, match=r"uses sinh \(sinh\(x\)\)"):
        _one(sp.exp(X) + sp.sinh(X))
    with pytest.raises(ValueError, match=r"uses Pow with exponent 1/3"):
        _one(sp.cbrt(X))
    # direct construction is checked too, not only Builder.function
    port = PortBuilder("yout", "")
    port.add("y", "1", "", sp.gamma(X))
    with pytest.raises(ValueError, match="^direct: output yout"):
        Function("direct", "", (), (), (port.freeze(),), ())


def test_every_declared_operator_is_admitted():
    probes = [X + 1, 2 * X, X**2, X**-3, sp.sqrt(X), sp.exp(X), sp.log(X), sp.sin(X), sp.cos(X), sp.tan(X), sp.atan(X),
              sp.tanh(X), sp.Abs(X), sp.sign(X), sp.floor(X), sp.Min(X, 1), sp.Max(X, 2), X * sp.pi,
              X + sp.Float(0.5), X + sp.Rational(1, 3)]
    kinds = {kind_of(n) for e in probes for n in sp.preorder_traversal(e)}
    assert kinds == set(OPERATORS)  # the probes cover the set: each is admitted below
    for e in probes:
        assert undeclared(e) is None, e
        _one(e)


def _tool_functions(spec) -> list[Function]:
    st = Structure.from_spec(spec)
    fns = [build_init(st), build_step(st), build_baseline_init(st), build_baseline_step(st), *build_components(st)]
    for level in ("P0", "P1"):
        for quantised in (True, False):
            ps = PlantStructure(spec.n, level, quantised)
            fns += [build_rk4(ps), build_outputs(ps), build_energy(ps), build_gravity(ps), build_sensors(ps)]
    return [*fns, build_reference(spec.n)]


def test_every_function_the_tool_builds_passes(reference_spec, paper_spec):
    """Building is the check (Function.__post_init__); every interpretation switch is built by
    tests/test_switches.py. Here: the operators they use are exactly the declared ones, none unused."""
    used: set[str | None] = set()
    for spec in (reference_spec, paper_spec):
        for fn in _tool_functions(spec):
            for e in [a.expr for a in fn.body] + [sp.sympify(v) for p in fn.outputs for v in p.values]:
                used |= {kind_of(n) for n in sp.preorder_traversal(e)}
    assert used == set(OPERATORS)
