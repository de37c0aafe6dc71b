"""The IR is closed: a declared operator set (mrm_codegen/symbolic/operators.py), checked when a Function
is built, and every consumer has a rule for exactly that set."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from flint import arb

from mrm_codegen.backends import accuracy as acc
from mrm_codegen.backends import budget
from mrm_codegen.backends.accuracy import _Bound, _Mp
from mrm_codegen.backends.c.printer import CPrinter
from mrm_codegen.backends.casadi import ExprTranslator, to_casadi
from mrm_codegen.backends.interval import _Interval
from mrm_codegen.backends.numpy_backend import NumpyPrinter
from mrm_codegen.backends.pyfunc import compile_python, python_source
from mrm_codegen.plant import PlantStructure
from mrm_codegen.plant.model import build_energy, build_gravity, build_outputs, build_rk4
from mrm_codegen.plant.parameters import plant_param_values
from mrm_codegen.plant.sensors import build_sensors
from mrm_codegen.simulate.reference import build_reference
from mrm_codegen.symbolic.baseline import build_baseline_init, build_baseline_step
from mrm_codegen.symbolic.components import build_components
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.evaluate import Evaluator, _NumpyRules
from mrm_codegen.symbolic.interpret import rules_of
from mrm_codegen.symbolic.ir import Builder, Function, PortBuilder, real
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.operators import OPERATORS, kind_of, undeclared
from mrm_codegen.verify.ball import _BallRules, precision, to_arb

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
    fns = [build_init(st), build_step(st), build_baseline_init(st), build_baseline_step(st), *build_components(st),
           build_baseline_init(st, "super_twisting"), build_baseline_step(st, "super_twisting")]
    for level in ("P0", "P1"):
        for quantised in (True, False):
            ps = PlantStructure(spec.n, level, quantised)
            fns += [build_rk4(ps), build_outputs(ps), build_energy(ps), build_gravity(ps), build_sensors(ps)]
    return [*fns, build_reference(spec.n)]


def test_every_function_the_tool_builds_passes(reference_spec, paper_spec):
    """Building is the check (Function.__post_init__); every interpretation switch is built by
    tests/symbolic/test_switches.py. Here: the operators they use are exactly the declared ones, none unused."""
    used: set[str | None] = set()
    for spec in (reference_spec, paper_spec):
        for fn in _tool_functions(spec):
            for e in [a.expr for a in fn.body] + [sp.sympify(v) for p in fn.outputs for v in p.values]:
                used |= {kind_of(n) for n in sp.preorder_traversal(e)}
    assert used == set(OPERATORS)


# --------------------------------------------------------------------------------------------------
# every consumer has a rule for exactly the declared set

CONSUMERS: dict[str, type] = {
    "symbolic.evaluate (Evaluator)": _NumpyRules,
    "backends.accuracy (mp oracle)": _Mp,
    "backends.accuracy (first-order error bound)": _Bound,
    "backends.interval (budget's interval bound)": _Interval,
    "verify.ball (ball arithmetic)": _BallRules,
    "backends.casadi (ExprTranslator)": ExprTranslator,
}


@pytest.mark.parametrize("name", list(CONSUMERS))
def test_each_consumer_has_a_rule_for_exactly_the_declared_operators(name):
    assert rules_of(CONSUMERS[name]) == set(OPERATORS), name


def test_an_operator_added_without_rules_fails_every_consumer(monkeypatch):
    """Declaring a new operator (here sinh) without a rule in a consumer is refused when that consumer is
    made, naming it: no consumer can silently fall through for a declared operator."""
    monkeypatch.setitem(OPERATORS, "sinh", sp.sinh)
    makers = {_NumpyRules: lambda: _NumpyRules([]), _Mp: _Mp, _Bound: lambda: _Bound(2.0**-53, 0.0),
              _Interval: lambda: _Interval(2.0**-53), _BallRules: lambda: _BallRules([]),
              ExprTranslator: ExprTranslator}
    for name, cls in CONSUMERS.items():
        assert "sinh" not in rules_of(cls), name
        with pytest.raises(TypeError, match=rf"^{cls.__name__}: no rule for the IR operator\(s\) sinh$"):
            makers[cls]()


PROBES = {"Add": X + 1, "Mul": 3 * X, "Pow": X**3, "exp": sp.exp(X), "log": sp.log(X), "sin": sp.sin(X),
          "cos": sp.cos(X), "tan": sp.tan(X), "atan": sp.atan(X), "tanh": sp.tanh(X), "Abs": sp.Abs(X),
          "sign": sp.sign(X), "floor": sp.floor(X), "Min": sp.Min(X, 1), "Max": sp.Max(X, 1)}
_LIBM = ("exp", "log", "sin", "cos", "tan", "tanh")
#: what each printer must write for the probe's operator (its own call, in its precision)
PRINTED = {
    "C double": {**{f: f + "(" for f in _LIBM}, "atan": "atan(", "Abs": "fabs(", "floor": "floor(",
                 "Min": "fmin(", "Max": "fmax(", "Pow": "(x*x*x)"},
    "C single": {**{f: f + "f(" for f in _LIBM}, "atan": "atanf(", "Abs": "fabsf(", "floor": "floorf(",
                 "Min": "fminf(", "Max": "fmaxf(", "Pow": "(x*x*x)"},
    "NumPy module": {**{f: f"np.{f}(" for f in _LIBM}, "atan": "np.arctan(", "Abs": "np.abs(", "sign": "np.sign(",
                     "floor": "np.floor(", "Min": "np.minimum(", "Max": "np.maximum(", "Pow": "(x*x*x)"},
    "pyfunc": {**{f: f"numpy.{f}(" for f in _LIBM}, "atan": "numpy.arctan(", "Abs": "abs(",
               "sign": "numpy.sign(", "floor": "numpy.floor(", "Min": "numpy.minimum", "Max": "numpy.maximum",
               "Pow": "**3"},
}


def _printers() -> dict[str, object]:
    return {"C double": CPrinter("double").doprint, "C single": CPrinter("single").doprint,
            "NumPy module": NumpyPrinter().doprint,
            "pyfunc": lambda e: python_source(_one(e, "output")).splitlines()[-1]}


def test_the_probes_cover_the_declared_operators():
    assert set(PROBES) | {"Symbol", "Number"} == set(OPERATORS)


@pytest.mark.parametrize("printer", list(PRINTED))
def test_each_printer_writes_every_declared_operator_with_its_own_call(printer):
    """The printers keep SymPy's code printers for the text; their operators are checked here against the
    declared set: every operator prints, elementary calls in the printer's precision and namespace."""
    doprint = _printers()[printer]
    for kind, e in PROBES.items():
        text = doprint(e)  # type: ignore[operator]
        want = PRINTED[printer].get(kind)
        assert want is None or want in text, (printer, kind, text)


# --------------------------------------------------------------------------------------------------
# the consumers agree on the real functions
#
# The controller's functions are compared already: tests/backends/test_codegen_accuracy.py checks the C library,
# the NumPy module and the Evaluator against the mp oracle within the first-order error bound, and
# tests/backends/test_to_casadi.py the CasADi translation against the Evaluator. Here: the plant's functions (the
# operators sin, cos and floor live only there) through pyfunc, the Evaluator, CasADi and ball arithmetic.


def _plant_inputs(fn: Function, spec, rng: np.random.Generator, batch: int) -> list[np.ndarray]:
    """Random inputs by port: a state and torques in [-1, 1], t in [0, 2] s with h = 1 ms, a pulse in
    progress, sensor noise in [-1, 1], the spec's plant parameters."""
    out = []
    for port in fn.inputs:
        if port.name == "plant_params":
            a = np.tile(plant_param_values(spec), (batch, 1))
        elif port.name == "time":
            a = np.stack([rng.uniform(0, 2, batch), np.full(batch, 1e-3)], axis=-1)
        elif port.name == "pulse":
            a = np.tile([0.0, 5.0] + [0.5] * (port.size - 2), (batch, 1))
        else:
            a = rng.uniform(-1, 1, (batch, port.size))
        out.append(a)
    return out


def _ball_run(fn: Function, inputs: list[np.ndarray]) -> list[list[arb]]:
    rules = _BallRules(fn.input_symbols())
    outs = rules.run(fn, [[rules.env[s] for s in p.values] for p in fn.inputs])
    program = rules.program([k for o in outs for k in o])
    return program(*[to_arb(float(v)) for a in inputs for v in a])


@pytest.mark.parametrize("level", ["P0", "P1"])
def test_the_consumers_agree_on_the_plant_functions(reference_spec, level):
    """pyfunc, the Evaluator and CasADi (float64) within the tolerance of the first-order error bound
    (accuracy.tolerance: 4u·|exact| + 2·bound, the bound from the conditioning of each formula at the
    sample, with a jump of floor allowed only where its argument is within its own error of an integer)
    of the mp oracle (50 digits); the oracle's value inside the ball enclosure (128 bits)."""
    rng = np.random.default_rng(10)
    ps = PlantStructure(reference_spec.n, level, True)
    for fn in (build_rk4(ps), build_outputs(ps), build_sensors(ps), build_energy(ps), build_gravity(ps)):
        ins = _plant_inputs(fn, reference_spec, rng, 8)
        _, bounds = acc.error_bound(fn, ins, acc.U_DOUBLE)
        interval = budget.point_bounds(fn, ins, acc.U_DOUBLE)  # the interval rules at points
        got = {"pyfunc": compile_python(fn)(*ins), "Evaluator": Evaluator(fn)(*ins)}
        cf = to_casadi(fn)
        got["CasADi"] = _casadi(cf, ins)
        for b in range(ins[0].shape[0]):
            x = [a[b] for a in ins]
            exact = acc.mp_evaluate(fn, x)
            with precision(128):
                balls = iter(_ball_run(fn, x))
            for k, port in enumerate(exact):
                ref = np.array([float(v) for v in port])
                tol = acc.tolerance(bounds[k][b], ref, acc.U_DOUBLE)
                for name, outs in got.items():
                    err = np.abs(outs[k][b] - ref)
                    assert np.all(err <= tol), (fn.name, name, fn.outputs[k].name, err.max(), tol)
                # the interval bound is a rigorous bound (no factor 2 needed) for code that rounds like
                # the IR; 4u|exact| covers the oracle's decimal reading of a Float literal
                err = np.abs(got["Evaluator"][k][b] - ref)
                assert np.all(err <= interval[k][b] + 4 * acc.U_DOUBLE * np.abs(ref)), (fn.name, "interval")
                # the ball: its enclosure within the same tolerance (the oracle reads a Float literal as
                # its decimal digits, the ball as its binary value, which the printers write)
                for j, ball in zip(range(len(port)), balls, strict=False):
                    gap = abs(float(ball.mid()) - ref[j]) - float(ball.rad())
                    assert gap <= tol[j], (fn.name, "ball", fn.outputs[k].signals[j].name, gap, tol[j])


def _casadi(cf, ins: list[np.ndarray]) -> list[np.ndarray]:
    rows = [[np.asarray(o, dtype=float).ravel() for o in cf.call([ca.DM(a[b]) for a in ins])]
            for b in range(ins[0].shape[0])]
    return [np.stack([r[k] for r in rows]) for k in range(len(rows[0]))]
