"""Lowering of an IR :class:`~mrm_codegen.symbolic.ir.Function` into a printable program.

Every backend (C, NumPy) prints the same :class:`Program`, so they evaluate the same operations:

1. *loads*: the input elements the function actually uses, bound to their signal names;
2. *steps*: straight-line ``const`` assignments in dependency order. IR assignments keep their name,
   equation and note (traceability); ``sympy.cse`` over all live expressions adds shared
   subexpressions (``cseN``), tagged with their first consumer's equation; compound output values
   become named steps too. Stored values keep the IR order, every other value is computed right
   before its first use (short live ranges, fewer spills around libm calls);
3. *stores*: output element ← a step name, an input name or a constant.

All values are computed before the first store, so an output may alias an input (in-place state
update). Integer powers keep a symbol base (``x**2`` prints as ``x*x``): any compound base is named
first, which also keeps SymPy from rewriting ``exp(a)**2`` into ``exp(2*a)`` (a second ``exp`` call).
Dead IR assignments (not reaching an output) are dropped.
"""

from __future__ import annotations

import keyword
import re
from dataclasses import dataclass

import sympy as sp

from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.operators import ELEMENTARY, kind_of

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

#: C99 keywords and libm/stdlib names a local may not shadow (the printers call these)
C_RESERVED = frozenset("""
auto break case char const continue default do double else enum extern float for goto if inline int long
register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while
_Bool _Complex _Imaginary exp expf tan tanf atan atanf sqrt sqrtf fabs fabsf fmin fminf fmax fmaxf tanh tanhf
pow powf sin sinf cos cosf log logf isfinite main np math
""".split())


@dataclass(frozen=True)
class Load:
    port: int
    index: int
    name: str


@dataclass(frozen=True)
class Step:
    name: str
    expr: sp.Expr
    equation: str
    note: str
    kind: str  # "body" (an IR assignment), "cse" (shared subexpression), "output" (compound output value)

    @property
    def tag(self) -> str:
        """The step's comment: its equation and note."""
        return " ".join(t for t in (self.equation, self.note) if t)


@dataclass(frozen=True)
class Store:
    port: int
    index: int
    value: sp.Expr  # a Symbol (load or step name) or a number
    note: str


@dataclass(frozen=True)
class Program:
    fn: Function
    loads: tuple[Load, ...]
    steps: tuple[Step, ...]
    stores: tuple[Store, ...]

    def transcendental_calls(self) -> dict[str, int]:
        """Count of elementary-function calls per function name (a guard against duplicated exp calls)."""
        counts: dict[str, int] = {}
        for s in self.steps:
            for node in sp.preorder_traversal(s.expr):
                if kind_of(node) in ELEMENTARY:
                    counts[type(node).__name__] = counts.get(type(node).__name__, 0) + 1
        return dict(sorted(counts.items()))


def check_identifier(name: str) -> str:
    if not _IDENT.match(name) or name in C_RESERVED or keyword.iskeyword(name):
        raise ValueError(f"{name!r} is not usable as a C/Python identifier")
    return name


def _live_body(fn: Function) -> list:
    needed: set[sp.Symbol] = set()
    for p in fn.outputs:
        for v in p.values:
            needed |= sp.sympify(v).free_symbols
    live = []
    for a in reversed(fn.body):
        if a.target in needed:
            live.append(a)
            needed |= a.expr.free_symbols
    return live[::-1]


def lower(fn: Function) -> Program:
    """Schedule ``fn`` (see the module docstring). Deterministic: no hash-order dependence."""
    names: set[str] = set()
    loads: list[Load] = []
    input_syms = set()
    body = _live_body(fn)
    used: set[sp.Symbol] = set()
    for a in body:
        used |= a.expr.free_symbols
    for p in fn.outputs:
        for v in p.values:
            used |= sp.sympify(v).free_symbols
    for pi, port in enumerate(fn.inputs):
        for k, sym in enumerate(port.values):
            names.add(check_identifier(str(sym)))
            input_syms.add(sym)
            if sym in used:
                loads.append(Load(pi, k, str(sym)))
    for a in body:
        if str(a.target) in names:
            raise ValueError(f"{fn.name}: duplicate name {a.target}")
        names.add(check_identifier(str(a.target)))

    # compound output values become named steps
    out_items: list[tuple[str, sp.Expr, str]] = []
    stores: list[Store] = []
    for po, port in enumerate(fn.outputs):
        for k, (sig, v) in enumerate(zip(port.signals, port.values, strict=True)):
            v = sp.sympify(v)
            if v.is_Atom:
                stores.append(Store(po, k, v, sig.meaning))
                continue
            name = check_identifier(f"{port.name}_{sig.name}")
            if name in names:
                raise ValueError(f"{fn.name}: output temporary {name} clashes")
            names.add(name)
            out_items.append((name, v, sig.meaning))
            stores.append(Store(po, k, sp.Symbol(name, real=True), sig.meaning))

    items = [(str(a.target), a.expr, a.equation, a.note, "body") for a in body]
    items += [(n, e, _equation_of(note), note, "output") for n, e, note in out_items]

    def fresh():
        k = 0
        while True:
            name = f"cse{k}"
            k += 1
            if name not in names:
                names.add(name)
                yield sp.Symbol(name, real=True)

    gen = fresh()
    repl, reduced = sp.cse([e for _, e, _, _, _ in items], symbols=gen, order="none")
    repl, reduced = _inline_negations(repl, reduced)
    temp_index = {sym: (k, e) for k, (sym, e) in enumerate(repl)}

    steps: list[Step] = []
    emitted: set[sp.Symbol] = set()
    pow_bases: dict[sp.Expr, sp.Symbol] = {}

    def name_pow_bases(expr: sp.Expr, equation: str) -> sp.Expr:
        """Replace compound bases of integer powers by named steps (emitted now, before the consumer)."""
        def visit(e: sp.Expr) -> sp.Expr:
            if e.is_Atom:
                return e
            args = [visit(a) for a in e.args]
            e2 = e.func(*args, evaluate=False) if args != list(e.args) else e
            if (isinstance(e2, sp.Pow) and e2.exp.is_Integer and abs(int(e2.exp)) >= 2
                    and not e2.base.is_Symbol):
                base = e2.base
                if base not in pow_bases:
                    sym = next(gen)
                    pow_bases[base] = sym
                    steps.append(Step(str(sym), base, equation, "named base of an integer power", "cse"))
                return sp.Pow(pow_bases[base], e2.exp, evaluate=False)
            return e2
        return visit(expr)

    def need(expr: sp.Expr, equation: str) -> None:
        pending = sorted((s for s in expr.free_symbols if s in temp_index and s not in emitted),
                         key=lambda s: temp_index[s][0])
        for s in pending:
            if s in emitted:
                continue
            sub = temp_index[s][1]
            need(sub, equation)
            emitted.add(s)
            steps.append(Step(str(s), name_pow_bases(sub, equation), equation, "shared subexpression", "cse"))

    for (name, _, equation, note, kind), red in zip(items, reduced, strict=True):
        need(red, equation)
        steps.append(Step(name, name_pow_bases(red, equation), equation, note, kind))
    return Program(fn, tuple(loads), tuple(_demand_order(steps, stores)), tuple(stores))


def _demand_order(steps: list[Step], stores: list[Store]) -> list[Step]:
    """Reorder so that each value is computed right before it is first needed.

    Stored values keep their order; everything else is emitted on demand, just before its first
    consumer (depth first, dependencies in their original order). Short live ranges matter: every libm
    call clobbers all floating-point registers, so a value live across a call is spilled to the stack.
    """
    by_name = {s.name: s for s in steps}
    index = {s.name: k for k, s in enumerate(steps)}
    stored = {str(st.value) for st in stores if st.value.is_Symbol}
    done: set[str] = set()
    out: list[Step] = []

    def emit(s: Step) -> None:
        stack = [(s, False)]
        while stack:
            node, expanded = stack.pop()
            if node.name in done:
                continue
            if expanded:
                done.add(node.name)
                out.append(node)
                continue
            stack.append((node, True))
            deps = sorted((str(x) for x in node.expr.free_symbols if str(x) in by_name and str(x) not in done),
                          key=index.__getitem__, reverse=True)
            stack += [(by_name[d], False) for d in deps]

    for s in steps:
        if s.name in stored:
            emit(s)
    for s in steps:
        emit(s)
    return out


def _inline_negations(repl: list, reduced: list) -> tuple[list, list]:
    """Put ``-x`` temporaries back inline: naming a negated symbol only adds ``-(-x)`` noise."""
    sub: dict[sp.Symbol, sp.Expr] = {}
    kept = []
    for sym, e in repl:
        e = e.xreplace(sub)
        if e.is_Mul and len(e.args) == 2 and e.args[0] == -1 and e.args[1].is_Symbol:
            sub[sym] = e
        else:
            kept.append((sym, e))
    return kept, [r.xreplace(sub) for r in reduced]


def _equation_of(meaning: str) -> str:
    """The last "(NN)" equation tag in a signal meaning, for output steps' comments."""
    tags = re.findall(r"\((\d+[a-z]?)\)", meaning)
    return f"({tags[-1]})" if tags else ""


def divisor_sites(fn: Function, port: str = "params") -> dict[int, str]:
    """Each element of the input port ``port`` (by name) that appears in a denominator → the equation of
    its first one. The one finder of parameter-only denominators in the package: its list, with the
    guards, is :func:`mrm_codegen.backends.contract.checked_params`.

    A denominator's parameters are its direct parameter symbols plus those of any parameter-only IR
    intermediate in it (e.g. B_i = 1/(I_im γ_i) in 1/B_i). Parameters inside state-dependent
    intermediates are not followed (a centre may be negative); those denominators are bounded away
    from 0 by construction (W̄ in max(‖w‖, W̄) is a direct symbol, ψᵀψ + 1 ≥ 1).
    """
    params = {s: k for k, s in enumerate(fn.inputs[fn.input_index(port)].values)}
    param_only: dict[sp.Symbol, set[sp.Symbol]] = {}
    for a in fn.body:
        deps: set[sp.Symbol] = set()
        ok = True
        for s in a.expr.free_symbols:
            if s in params:
                deps.add(s)
            elif s in param_only:
                deps |= param_only[s]
            else:
                ok = False
        if ok and deps:
            param_only[a.target] = deps
    sites: dict[int, str] = {}
    exprs = [(a.equation or a.target.name, a.expr) for a in fn.body]
    exprs += [(_equation_of(sig.meaning) or f"output {sig.name}", sp.sympify(v))
              for p in fn.outputs for sig, v in zip(p.signals, p.values, strict=True)]
    for where, e in exprs:
        for node in sp.preorder_traversal(e):
            if isinstance(node, sp.Pow) and node.exp.is_negative:
                for s in node.base.free_symbols:
                    found = {s} if s in params else param_only.get(s, set())
                    for f in found:
                        sites.setdefault(params[f], where)
    return sites
