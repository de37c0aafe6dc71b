"""The CasADi translation of the IR agrees with the SymPy source, values and derivatives.

Tolerances. Values: CasADi and the Evaluator compute the same straight-line expressions in float64
with different operation orders; with ≲ 100 operations per output and no catastrophic cancellation
on the sampled inputs the difference is a few hundred ulps at most, so rtol = 1e-11 relative to the
magnitude of the port (atol) and of the element (rtol). Jacobians: CasADi's forward/reverse AD vs
the chain rule of SymPy's own derivatives (same math, different evaluation): rtol = 1e-9;
vs central finite differences with h = 1e-6·max(1, |x|): truncation O(h²·f''') plus rounding
O(eps·|f|/h) ≈ 1e-10·|f|, so rtol = 1e-5 relative to the port magnitude.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from tests_paths import SPECS

from mrm_codegen.backends.casadi import ExprTranslator, jacobian_function, to_casadi
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.ir import Builder, Function, PortBuilder, real
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values


def _random_inputs(fn: Function, params: np.ndarray, rng: np.random.Generator, scale: float = 0.1) -> list[np.ndarray]:
    ins = []
    for port in fn.inputs:
        if port.name == "params":
            ins.append(params.copy())
        else:
            ins.append(rng.normal(size=port.size) * scale)
    return ins


def _casadi_eval(cf: ca.Function, ins: list[np.ndarray]) -> list[np.ndarray]:
    return [np.asarray(o, dtype=float).ravel() for o in cf.call([ca.DM(x) for x in ins])]


@pytest.fixture(scope="module")
def ref_step(reference_step):
    return reference_step  # tests/conftest.py, shared with test_jacobians and test_verify_ball


@pytest.fixture(scope="module")
def ref_step_casadi(reference_step_casadi):
    return reference_step_casadi  # tests/conftest.py


@pytest.fixture(scope="module")
def ref_step_evaluator(ref_step):
    return Evaluator(ref_step)


def test_ports_are_named_as_the_ir(ref_step, ref_step_casadi):
    cf = ref_step_casadi
    assert [cf.name_in(k) for k in range(cf.n_in())] == [p.name for p in ref_step.inputs]
    assert [cf.name_out(k) for k in range(cf.n_out())] == [p.name for p in ref_step.outputs]
    assert [cf.size1_in(k) for k in range(cf.n_in())] == [p.size for p in ref_step.inputs]
    assert [cf.size1_out(k) for k in range(cf.n_out())] == [p.size for p in ref_step.outputs]


@pytest.mark.parametrize("scale", [0.1, 3.0])
def test_step_values_match_the_evaluator(ref_step, ref_step_casadi, ref_step_evaluator, reference_params, scale):
    """Random inputs, small (clamps inactive) and large (saturation, projection, tan clamp active)."""
    rng = np.random.default_rng(1)
    batch = [_random_inputs(ref_step, reference_params, rng, scale) for _ in range(20)]
    stacked = [np.stack([b[k] for b in batch]) for k in range(len(ref_step.inputs))]
    expected = ref_step_evaluator(*stacked)
    for row, ins in enumerate(batch):
        got = _casadi_eval(ref_step_casadi, ins)
        for port, e, g in zip(ref_step.outputs, expected, got, strict=True):
            atol = 1e-11 * max(1.0, float(np.max(np.abs(e[row]))))
            np.testing.assert_allclose(g, e[row], rtol=1e-11, atol=atol, err_msg=f"{port.name} sample {row}")


def test_init_and_paper_step_match_the_evaluator(paper_spec, reference_structure, reference_params):
    rng = np.random.default_rng(2)
    for st, params in ((reference_structure, reference_params),
                       (Structure.from_spec(paper_spec), np.array(param_values(paper_spec)))):
        for fn in (build_init(st), build_step(st)):
            cf = to_casadi(fn)
            ins = _random_inputs(fn, params, rng)
            for e, g in zip(Evaluator(fn)(*ins), _casadi_eval(cf, ins), strict=True):
                np.testing.assert_allclose(g, e, rtol=1e-11, atol=1e-11 * max(1.0, float(np.max(np.abs(e)))))


def _sympy_jvp(fn: Function, ins: list[np.ndarray], directions: list[np.ndarray]) -> list[np.ndarray]:
    """Directional derivative of every output by the chain rule over the IR body, each step's partial
    derivatives taken by SymPy (sign' = DiracDelta -> 0 off the kink, Max' = Heaviside)."""
    val: dict[sp.Symbol, float] = {}
    tan: dict[sp.Symbol, float] = {}
    for port, x, d in zip(fn.inputs, ins, directions, strict=True):
        for s, xv, dv in zip(port.values, x, d, strict=True):
            val[s], tan[s] = float(xv), float(dv)

    def run(expr: sp.Expr) -> tuple[float, float]:
        free = sorted(expr.free_symbols, key=str)
        args = [val[s] for s in free]
        v = float(sp.lambdify(free, expr, "math")(*args)) if free else float(expr)
        smooth = expr.replace(sp.Max, _max_piecewise).replace(sp.Min, _min_piecewise)
        t = 0.0
        for s in free:
            if tan[s] == 0.0:
                continue
            dexpr = sp.diff(smooth, s).replace(sp.DiracDelta, lambda *a: sp.Integer(0))
            t += float(sp.lambdify(free, dexpr, "math")(*args)) * tan[s]
        return v, t

    for a in fn.body:
        val[a.target], tan[a.target] = run(a.expr)
    return [np.array([run(v)[1] for v in port.values]) for port in fn.outputs]


def _max_piecewise(*args: sp.Expr) -> sp.Expr:
    out = args[0]
    for a in args[1:]:
        out = sp.Piecewise((out, out >= a), (a, True))
    return out


def _min_piecewise(*args: sp.Expr) -> sp.Expr:
    out = args[0]
    for a in args[1:]:
        out = sp.Piecewise((out, out <= a), (a, True))
    return out


def test_jacobians_match_sympy_and_finite_differences(ref_step, ref_step_casadi, reference_params):
    """d(outputs)/d(state, meas, ref) along random directions (params held fixed)."""
    rng = np.random.default_rng(3)
    cf = ref_step_casadi
    ins = _random_inputs(ref_step, reference_params, rng)
    dirs = [rng.normal(size=p.size) if p.name != "params" else np.zeros(p.size) for p in ref_step.inputs]
    jvp_sympy = _sympy_jvp(ref_step, ins, dirs)
    h = 1e-6
    plus = _casadi_eval(cf, [x + h * d for x, d in zip(ins, dirs, strict=True)])
    minus = _casadi_eval(cf, [x - h * d for x, d in zip(ins, dirs, strict=True)])
    for k, port in enumerate(ref_step.outputs):
        jvp_ad = np.zeros(port.size)
        for j, in_port in enumerate(ref_step.inputs):
            if in_port.name == "params":
                continue
            jac = np.asarray(jacobian_function(cf, port.name, in_port.name).call([ca.DM(x) for x in ins])[0])
            jvp_ad += jac @ dirs[j]
        scale = max(1.0, float(np.max(np.abs(jvp_ad))))
        np.testing.assert_allclose(jvp_ad, jvp_sympy[k], rtol=1e-9, atol=1e-9 * scale, err_msg=port.name)
        fd = (plus[k] - minus[k]) / (2 * h)
        np.testing.assert_allclose(jvp_ad, fd, rtol=1e-5, atol=1e-5 * scale, err_msg=port.name)


def _all_nodes_function() -> Function:
    """One expression per operator of the IR's set (every other node is refused when a Function is built)."""
    b = Builder()
    pb = PortBuilder("x", "inputs")
    x, y, z = (pb.add(n, "1", n) for n in ("x", "y", "z"))
    exprs = [
        sp.Rational(1, 3) * x + sp.pi * y - 3 * z + sp.Float(0.1),
        x**3 + y**-2 + sp.sqrt(z**2 + 1),
        sp.exp(x) * sp.sin(x) * sp.cos(y) + sp.tan(z / 4),
        sp.atan(z) + sp.tanh(z) + sp.Abs(x - y) + sp.sign(z),
        sp.floor(3 * x),
        sp.Min(x, y, z) + sp.Max(x, 2 * y),
    ]
    out = PortBuilder("f", "outputs")
    for k, e in enumerate(exprs):
        out.add(f"f{k}", "1", "", b.let(f"t{k}", e, "", ""))
    return b.function("nodes", "", (), (pb.freeze(),), (out.freeze(),))


def test_every_supported_node_translates_exactly():
    fn = _all_nodes_function()
    cf = to_casadi(fn)
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.uniform(-2, 2, size=3)
        expected = Evaluator(fn)(x)[0]
        np.testing.assert_allclose(_casadi_eval(cf, [x])[0], expected, rtol=1e-13, atol=1e-13)


def test_nodes_outside_the_ir_translate_exactly():
    """The translator's extensions (verify/ translates the plant's torsion, not an IR Function), against
    SymPy's own NumPy evaluation: the same float64 operations, so 1e-13 is a few ulp of values up to ten."""
    x, y, z = (real(n) for n in ("x", "y", "z"))
    exprs = [
        -sp.E * z + (z**2 + 1) ** sp.Rational(3, 2) + 1 / sp.sqrt(x**2 + 2) + sp.log(y**2 + 1),
        sp.asin(x / 10) + sp.acos(y / 10) + sp.atan2(y, x) + sp.sinh(x) + sp.cosh(y) + sp.ceiling(3 * y),
        sp.Piecewise((x, x > y), (y**2, sp.And(y >= z, sp.Not(sp.Eq(x, 0)))), (z, True)),
        sp.Piecewise((1, sp.Or(x < -0.5, sp.Ne(y, y))), (sp.Integer(2), x <= 0.5), (3, True)),
        (y**2 + 1) ** x,
    ]
    sx = ca.SX.sym("v", 3)
    t = ExprTranslator({x: sx[0], y: sx[1], z: sx[2]})
    cf = ca.Function("ext", [sx], [ca.vertcat(*[t(e) for e in exprs])])
    want = sp.lambdify((x, y, z), exprs, "numpy")
    rng = np.random.default_rng(5)
    for _ in range(50):
        v = rng.uniform(-2, 2, size=3)
        np.testing.assert_allclose(_casadi_eval(cf, [v])[0], np.array(want(*v), dtype=float), rtol=1e-13,
                                   atol=1e-13)


def test_unsupported_node_is_rejected():
    t = ExprTranslator({real("x"): ca.SX.sym("x")})
    with pytest.raises(TypeError, match="unsupported SymPy node"):
        t(sp.gamma(real("x")))
    with pytest.raises(KeyError, match="no value"):
        t(real("unbound"))


def test_batched_evaluation_matches_the_numpy_printer_per_row_and_keeps_shapes():
    """``batched`` (the Python simulation's plant) against the straight-line NumPy function of the same IR
    (:mod:`mrm_codegen.backends.pyfunc`, an independent printer): the 2-joint RK4 step at random states of a
    batch, row by row, a single (size,) call and a (1, size) input broadcast against (B, size). Tolerance:
    the same straight-line expressions in another operation order, rtol 1e-12 with an absolute floor of
    1e-12 × the port's magnitude (the states hold q ~ 1 rad and θ_M ~ 100 rad side by side)."""
    from mrm_codegen.backends.casadi import batched
    from mrm_codegen.backends.pyfunc import compile_python
    from mrm_codegen.plant import PlantStructure, build_rk4
    from mrm_codegen.plant.parameters import plant_param_values
    from mrm_codegen.spec import load_spec

    ps = PlantStructure(2, "P1", quantised=False)
    fn = build_rk4(ps)
    fast, slow = batched(fn), compile_python(fn)
    p = np.array(plant_param_values(load_spec(SPECS / "reference.toml")))
    rng = np.random.default_rng(4)
    B, nx = 5, fn.port("x").size
    X = rng.normal(size=(B, nx)) * np.where(np.arange(nx) % 2, 5.0, 1.0)
    U = rng.normal(0, 0.1, size=(B, ps.n))
    tm = np.array([[0.01, 5e-5]])  # (1, 2): broadcast over the batch
    pulse = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])
    got = fast(X, U, tm, pulse, p[None])[0]
    want = slow(X, U, np.repeat(tm, B, 0), np.repeat(pulse, B, 0), np.repeat(p[None], B, 0))[0]
    assert got.shape == (B, nx)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    one = fast(X[2], U[2], tm[0], pulse[0], p)[0]
    assert one.shape == (nx,)
    np.testing.assert_array_equal(one, got[2])
    assert not np.any(X[2] == got[2])  # the step moved every state
