"""C99 expression printer and function emitter: IR functions as ``math.h``-only C, in double or single.

:func:`emit_c_core` is the public entry used outside the controller library (the simulation compiles
plant + loop with it): one self-contained C99 function ``void <symbol>(const double* in0, …,
double* out0, …)`` (one pointer per port, port order; ``float`` for ``precision="single"``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp
from sympy.printing.c import C99CodePrinter

from mrm_codegen.backends.printing import ArithmeticMixin, ascii_text, format_literal
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.options import Precision
from mrm_codegen.symbolic.ir import Function

_UNARY = {"exp": "exp", "tan": "tan", "atan": "atan", "tanh": "tanh", "sqrt": "sqrt", "sin": "sin",
          "cos": "cos", "log": "log", "pow": "pow", "fabs": "fabs", "fmin": "fmin", "fmax": "fmax",
          "floor": "floor"}


class CPrinter(ArithmeticMixin, C99CodePrinter):
    """C99 expression printer: ``const``-free expressions over named locals, in one precision."""

    def __init__(self, precision: Precision | str = Precision.DOUBLE, kernels: Mapping[str, str] | None = None
                 ) -> None:
        """``kernels``: the generated kernel to call for a function (``exp``, ``tan``: ``generate --math
        kernels``); every other function is libm's."""
        self.precision = Precision.parse(precision, "precision")
        super().__init__({"strict": False, "order": "none"})  # args in SymPy's canonical order: no re-sorting
        self.ctype = self.precision.c_type
        self.kernels = dict(kernels or {})

    def literal(self, value: sp.Expr | float) -> str:
        s = format_literal(value, self.precision)
        return s + self.precision.literal_suffix

    BACKEND = "C"

    def fname(self, name: str) -> str:
        if name in self.kernels:
            return self.kernels[name]
        return _UNARY[name] + self.precision.function_suffix

    def call(self, name: str, args: list[sp.Expr]) -> str:
        return f"{self.fname(name)}({', '.join(self._print(a) for a in args)})"

    def _print_Abs(self, expr: sp.Abs) -> str:
        return self.call("fabs", [expr.args[0]])

    def min_max(self) -> tuple[str, str]:
        return self.fname("fmin"), self.fname("fmax")

    def _print_sign(self, expr: sp.sign) -> str:
        # branch-free sgn with sgn(0) = 0 (12); a comparison yields int 0/1
        x = self._print(expr.args[0])
        z = self.literal(0)
        return f"(({self.ctype})(({x} > {z}) - ({x} < {z})))"

    def _print_Piecewise(self, expr: sp.Expr) -> str:  # pragma: no cover - the IR has none
        raise NotImplementedError("Piecewise is not printed; the IR uses Min/Max/sign")


def port_arg_names(fn: Function) -> tuple[list[str], list[str]]:
    """Parameter names for the ports: the port names unless they clash with a local, else in0/out0."""
    locals_ = {str(s) for s in fn.input_symbols()} | {str(a.target) for a in fn.body}
    ins = [p.name for p in fn.inputs]
    outs = [p.name for p in fn.outputs]
    allnames = ins + outs
    if len(set(allnames)) != len(allnames) or set(allnames) & locals_:
        return [f"in{k}" for k in range(len(ins))], [f"out{k}" for k in range(len(outs))]
    return ins, outs


def comment(text: str) -> str:
    return f"/* {ascii_text(text)} */" if text else ""


def emit_function_body(prog: Program, precision: str, in_names: Sequence[str], out_names: Sequence[str],
                       indent: str = "    ", alias_safe: bool = True,
                       kernels: Mapping[str, str] | None = None) -> list[str]:
    """Statements of the function: loads, ``const`` steps with equation comments, stores.

    ``alias_safe``: every store after the last computation (outputs may alias inputs); otherwise each
    output is stored as soon as it is computed (fewer live values, outputs must not alias inputs).
    ``kernels``: see :class:`CPrinter`."""
    pr = CPrinter(precision, kernels)
    ct = pr.ctype
    fn = prog.fn
    lines: list[str] = []
    used_in = {ld.port for ld in prog.loads}
    for k, name in enumerate(in_names):
        if k not in used_in:
            lines.append(f"{indent}(void){name};  /* not needed by this function */")
    # each input is read right before its first use (short live ranges: fewer spills across libm calls)
    pending = {ld.name: ld for ld in prog.loads}

    def load(names) -> None:
        for name in sorted(names, key=lambda n: (pending[n].port, pending[n].index)):
            ld = pending.pop(name)
            sig = fn.inputs[ld.port].signals[ld.index]
            lines.append(f"{indent}const {ct} {ld.name} = {in_names[ld.port]}[{ld.index}];  "
                         f"{comment(f'{sig.unit}: {sig.meaning}')}")

    def uses(e: sp.Expr) -> list[str]:
        return [str(x) for x in e.free_symbols if str(x) in pending]
    late = list(prog.stores)
    early: dict[str, list] = {}
    if not alias_safe:
        step_names = {s.name for s in prog.steps}
        late = []
        for st in prog.stores:
            name = str(st.value) if st.value.is_Symbol else ""
            if name in step_names:
                early.setdefault(name, []).append(st)
            else:
                load(uses(st.value))
                lines.append(f"{indent}{out_names[st.port]}[{st.index}] = {pr.doprint(st.value)};")
    for s in prog.steps:
        load(uses(s.expr))
        lines.append(f"{indent}const {ct} {s.name} = {pr.doprint(s.expr)};  {comment(s.tag)}")
        for st in early.get(s.name, ()):
            lines.append(f"{indent}{out_names[st.port]}[{st.index}] = {s.name};")
    for st in late:
        load(uses(st.value))
    for st in late:
        lines.append(f"{indent}{out_names[st.port]}[{st.index}] = {pr.doprint(st.value)};")
    return [ln.rstrip() for ln in lines]


def function_doc(fn: Function, prefix: str = " * ") -> list[str]:
    lines = [f"{prefix}{ascii_text(fn.description)}", f"{prefix}Implements {', '.join(fn.equations)}."]
    for kind, ports in (("in ", fn.inputs), ("out", fn.outputs)):
        for p in ports:
            lines.append(f"{prefix}{kind} {p.name}[{p.size}]: {ascii_text(p.description)}")
    return lines


def emit_c_core(fn: Function, symbol: str, precision: Precision | str = Precision.DOUBLE, *, static: bool = False,
                program: Program | None = None, alias_safe: bool = True,
                kernels: Mapping[str, str] | None = None) -> str:
    """A self-contained C99 function for ``fn`` needing only ``math.h``.

    Signature ``void <symbol>(const double* in0, …, double* out0, …)``: one pointer per port in port
    order (parameter names are the port names when unambiguous), ``float`` for ``precision="single"``.
    Element ``k`` of a port is ``port.signals[k]`` (names, units and meanings in the IR/manifest).
    With ``alias_safe`` (default) every output is computed before the first store, so outputs may
    alias inputs (``rk4(x, u, x)``); ``alias_safe=False`` stores each output as soon as it is known
    (about 3 % fewer instructions; outputs must then not overlap inputs). The function is
    reentrant: no globals, no heap, only ``const`` locals. Inputs are not checked (that is the job of
    the controller's ``…_step`` wrapper); with finite inputs and positive divisor parameters every
    operation is defined. ``kernels``: see :class:`CPrinter` (the simulation's deterministic math calls kernels
    the caller defines before this text, ``backends/c/math_kernels.py``).
    """
    prog = program or lower(fn)
    ct = Precision.parse(precision, "precision").c_type
    ins, outs = port_arg_names(fn)
    params = [f"const {ct}* {n}" for n in ins] + [f"{ct}* {n}" for n in outs]
    head = ["/*", *function_doc(fn), " */",
            f"{'static ' if static else ''}void {symbol}({', '.join(params)})", "{"]
    body = emit_function_body(prog, precision, ins, outs, alias_safe=alias_safe, kernels=kernels)
    text = "\n".join([*head, *body, "}"]) + "\n"
    if not static:
        text = "#include <math.h>\n\n" + text
    return text
