"""One interpreter base for every consumer of the IR: the walk of a Function and the dispatch of each
node to a per-operator rule.

The walk (:func:`walk`) is the order every consumer follows: bind the input ports' symbols, evaluate
each assignment in order, then the output ports. :class:`Interpreter` adds the dispatch: a node's
kind (:func:`~mrm_codegen.symbolic.operators.kind_of`) selects the subclass's rule ``op_<kind>``, and
every value is memoised, so a sub-expression shared by several assignments is evaluated once. A
consumer supplies only its rules, one per kind of :data:`~mrm_codegen.symbolic.operators.OPERATORS`
(``op_Number`` for literals, ``op_Symbol`` if it does not look symbols up in :attr:`env`); a missing
rule is a TypeError when the consumer is made. A consumer that also takes expressions from outside
the IR (the ball enclosures of verify/, the CasADi translation of the plant's torsion) handles those
extra nodes in :meth:`Interpreter.extension`, kept apart from the IR's rules.

:class:`Compiler` is the interpreter whose values are slots of a straight-line program: the walk
runs once and the program (one closure per distinct node) runs per call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Generic, TypeVar

import sympy as sp

from mrm_codegen.symbolic.ir import Assignment, Function, Port
from mrm_codegen.symbolic.operators import OPERATORS, kind_of

V = TypeVar("V")


def walk(fn: Function, load: Callable[[int, int, sp.Symbol], None], assign: Callable[[Assignment], None],
         output: Callable[[Port], None]) -> None:
    """Inputs → body → outputs: ``load`` each input element (port position, index in the port, symbol),
    ``assign`` each body assignment in order, then ``output`` each output port."""
    for p, port in enumerate(fn.inputs):
        for k, sym in enumerate(port.values):
            load(p, k, sym)  # type: ignore[arg-type]
    for a in fn.body:
        assign(a)
    for port in fn.outputs:
        output(port)


def unary(f: Callable[[Any], Any]) -> Callable[[Any, sp.Basic], Any]:
    """The rule ``f(value of the only argument)``, e.g. ``op_exp = unary(mpmath.exp)``."""
    def rule(self: Interpreter, e: sp.Basic) -> Any:
        return f(self(e.args[0]))
    return rule


def rules_of(cls: type) -> set[str]:
    """The operator kinds ``cls`` has a rule for (its ``op_<kind>`` methods)."""
    return {name[3:] for name in dir(cls) if name.startswith("op_")}


class Interpreter(Generic[V]):
    """Memoised per-operator evaluation of SymPy expressions over bound symbols (see the module)."""

    #: the consumer's name in messages
    NAME: ClassVar[str] = "interpreter"
    #: a number-valued compound node (2π, √2) goes to ``op_Number`` whole: for consumers that model
    #: the printers, which fold a product's numeric factors into one literal rounded once
    FOLD_NUMBERS: ClassVar[bool] = False

    def __init__(self) -> None:
        missing = sorted(set(OPERATORS) - rules_of(type(self)))
        if missing:
            raise TypeError(f"{type(self).__name__}: no rule for the IR operator(s) {', '.join(missing)}")
        self.env: dict[sp.Basic, V] = {}
        self.memo: dict[sp.Basic, V] = {}
        self.defs: dict[sp.Basic, sp.Expr] = {}
        self._rules: dict[str, Callable[[Any], V]] = {k: getattr(self, "op_" + k) for k in OPERATORS}

    def bind(self, symbol: sp.Basic, value: V) -> None:
        """Give ``symbol`` its value (before any expression using it is evaluated)."""
        self.env[symbol] = value

    def define(self, fn: Function) -> None:
        """Evaluate ``fn``'s intermediates on demand: a body symbol gets the value of its assignment the
        first time an expression needs it (only the assignments the asked expressions depend on run)."""
        self.defs.update({a.target: a.expr for a in fn.body})

    def __call__(self, expr: sp.Basic | float) -> V:
        e = expr if isinstance(expr, sp.Basic) else sp.sympify(expr)
        try:
            return self.memo[e]
        except KeyError:
            pass
        kind = kind_of(e)
        if kind == "Symbol":
            r = self.op_Symbol(e)  # type: ignore[arg-type]
        elif self.FOLD_NUMBERS and e.is_number:
            r = self._rules["Number"](e)
        elif kind is None:
            r = self.extension(e)
        else:
            r = self._rules[kind](e)
        self.memo[e] = r
        return r

    def op_Symbol(self, e: sp.Symbol) -> V:
        if e in self.env:
            return self.env[e]
        if e in self.defs:
            return self(self.defs[e])
        raise KeyError(f"{self.NAME}: free symbol {e} has no value (not an input or an earlier assignment)")

    def extension(self, e: sp.Basic) -> V:
        """A node outside the IR's operator set (only from expressions that are not IR Functions)."""
        raise TypeError(f"{self.NAME}: unsupported SymPy node {type(e).__name__}: {e}")

    def run(self, fn: Function, inputs: Sequence[Sequence[V]]) -> list[list[V]]:
        """The outputs of ``fn`` (one list per output port) with ``inputs`` (one sequence per input port)."""
        if len(inputs) != len(fn.inputs):
            raise ValueError(f"{fn.name}: {len(inputs)} inputs given, {len(fn.inputs)} ports")
        for port, vals in zip(fn.inputs, inputs, strict=True):
            if len(vals) != port.size:
                raise ValueError(f"{fn.name}: input {port.name} has {len(vals)} elements, expected {port.size}")
        outs: list[list[V]] = []
        walk(fn, lambda p, k, sym: self.bind(sym, inputs[p][k]),
             lambda a: self.bind(a.target, self(a.expr)),
             lambda port: outs.append([self(v) for v in port.values]))
        return outs


class Compiler(Interpreter[int]):
    """An interpreter whose values are slots of a straight-line program over ``symbols``: a rule returns
    :meth:`emit` of a function of its operands' values (or :meth:`constant`)."""

    def __init__(self, symbols: Sequence[sp.Basic]) -> None:
        super().__init__()
        for k, s in enumerate(symbols):
            self.bind(s, k)
        self.n_symbols = len(symbols)
        self.code: list[tuple[Callable[..., Any], tuple[int, ...]]] = []

    def emit(self, f: Callable[..., Any], *operands: int) -> int:
        """A new slot holding ``f(*values of the operand slots)``."""
        self.code.append((f, operands))
        return self.n_symbols + len(self.code) - 1

    def constant(self, value: Any) -> int:
        return self.emit(lambda: value)

    def program(self, outputs: Sequence[int]) -> Callable[..., list[Any]]:
        """``f(*values of the symbols) -> [value of each output slot]``."""
        code, n, outs = tuple(self.code), self.n_symbols, tuple(outputs)

        def run(*xs: Any) -> list[Any]:
            if len(xs) != n:
                raise ValueError(f"{self.NAME} program: {len(xs)} arguments, {n} symbols")
            v = list(xs)
            for f, ks in code:
                v.append(f(*[v[k] for k in ks]))
            return [v[k] for k in outs]

        return run
