"""The intermediate representation every backend prints: a function is a straight-line sequence of
named scalar assignments, each tagged with the paper equation it implements.

Backends (C, NumPy, CasADi) never see the spec or the paper; they see only :class:`Function`.
Named intermediates give traceability (a comment per assignment citing "(24)" etc.) and sharing:
:meth:`Builder.let` replaces any sub-expression that an earlier assignment already computed by
that assignment's symbol, so e.g. the ``exp`` inside a Gaussian and inside its derivative is
evaluated once.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import sympy as sp

from mrm_codegen.symbolic.operators import check_expressions


@dataclass(frozen=True)
class Signal:
    """One scalar element of a port: identifier-safe name, SI unit and meaning."""

    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class Port:
    """A dense vector input or output. For inputs ``values`` are symbols; for outputs, expressions."""

    name: str
    description: str
    signals: tuple[Signal, ...]
    values: tuple[sp.Expr, ...]

    @property
    def size(self) -> int:
        return len(self.signals)


@dataclass(frozen=True)
class Assignment:
    target: sp.Symbol
    expr: sp.Expr
    equation: str
    note: str


@dataclass(frozen=True)
class Function:
    name: str
    description: str
    equations: tuple[str, ...]
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    body: tuple[Assignment, ...]

    def __post_init__(self) -> None:
        # the closed operator set: a node no consumer has a rule for is refused here, where it is built
        check_expressions(self.name, [
            *((f"assignment {a.target} ({a.equation})", a.expr) for a in self.body),
            *((f"output {p.name}[{k}] ({sig.name})", v) for p in self.outputs
              for k, (sig, v) in enumerate(zip(p.signals, p.values, strict=True)))])

    def input_symbols(self) -> list[sp.Symbol]:
        return [s for p in self.inputs for s in p.values]  # type: ignore[misc]

    def input_index(self, name: str) -> int:
        """Position of the input port ``name`` in the argument list (consumers address ports by name, so
        reordering or adding a port cannot silently hand a consumer the wrong vector)."""
        for k, p in enumerate(self.inputs):
            if p.name == name:
                return k
        raise KeyError(f"{self.name} has no input port {name!r} (inputs: {[p.name for p in self.inputs]})")

    def output_index(self, name: str) -> int:
        """Position of the output port ``name`` among the outputs."""
        for k, p in enumerate(self.outputs):
            if p.name == name:
                return k
        raise KeyError(f"{self.name} has no output port {name!r} (outputs: {[p.name for p in self.outputs]})")

    def port(self, name: str) -> Port:
        """The input or output port called ``name`` (input and output names never coincide)."""
        ports = [p for p in (*self.inputs, *self.outputs) if p.name == name]
        if len(ports) != 1:
            raise KeyError(f"{self.name}: {len(ports)} ports named {name!r}")
        return ports[0]


def real(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


@dataclass
class PortBuilder:
    """Collects signals of one port in order."""

    name: str
    description: str
    signals: list[Signal] = field(default_factory=list)
    values: list[sp.Expr] = field(default_factory=list)

    def add(self, name: str, unit: str, meaning: str, value: sp.Expr | None = None) -> sp.Expr:
        if value is None:
            value = real(name)
        self.signals.append(Signal(name, unit, meaning))
        self.values.append(value)
        return value

    def add_vector(self, name: str, size: int, unit: str, meaning: str,
                   values: Sequence[sp.Expr] | None = None) -> list[sp.Expr]:
        return [self.add(f"{name}_{k}", unit, f"{meaning} [{k}]", None if values is None else values[k])
                for k in range(size)]

    def freeze(self) -> Port:
        return Port(self.name, self.description, tuple(self.signals), tuple(self.values))


class Builder:
    """Accumulates the body of one function."""

    def __init__(self) -> None:
        self.body: list[Assignment] = []
        self._known: dict[sp.Expr, sp.Symbol] = {}
        self._names: set[str] = set()
        self._invariant: set[sp.Symbol] = set()  # parameters and what depends on parameters only

    def parameters(self, port: Port) -> None:
        """Declare ``port`` as run-time parameters: divisions by parameter-only quantities are then
        computed once as named reciprocals (one division instead of one per use; gcc may not do this
        itself without -freciprocal-math)."""
        self._invariant |= {v for v in port.values if isinstance(v, sp.Symbol)}

    def _is_invariant(self, e: sp.Expr) -> bool:
        return bool(e.free_symbols) and e.free_symbols <= self._invariant

    def _hoist_reciprocals(self, e: sp.Expr, equation: str) -> sp.Expr:
        def visit(node: sp.Expr) -> sp.Expr:
            if node.is_Atom:
                return node
            node = node.func(*[visit(a) for a in node.args])
            if (isinstance(node, sp.Pow) and node.exp.is_Integer and node.exp < 0
                    and not node.base.is_Number and self._is_invariant(node.base)):
                base = node.base
                name = f"inv_{base.name}" if isinstance(base, sp.Symbol) else f"inv_{len(self.body)}"
                inv = self.let(name, 1 / base, equation, "reciprocal of a parameter expression")
                return inv if node.exp == -1 else inv ** (-node.exp)
            return node
        return visit(e)

    def let(self, name: str, expr: sp.Expr | float, equation: str, note: str) -> sp.Expr:
        """Name ``expr`` (an equation's result); returns the symbol to use downstream."""
        e = sp.sympify(expr).xreplace(self._known)
        if self._invariant and not (isinstance(e, sp.Pow) and e.exp == -1 and self._is_invariant(e.base)):
            e = self._hoist_reciprocals(e, equation).xreplace(self._known)
        if e.is_Atom:
            return e
        if e in self._known:
            return self._known[e]
        if name in self._names:
            raise ValueError(f"duplicate intermediate name {name!r}")
        sym = real(name)
        if self._is_invariant(e):
            self._invariant.add(sym)
        self._names.add(name)
        self.body.append(Assignment(sym, e, equation, note))
        self._known[e] = sym
        return sym

    def hoist_calls(self, name: str, exprs: Iterable[sp.Expr], equation: str, note: str) -> None:
        """Name every elementary-function call (exp, tan, …) inside ``exprs`` so that later expressions
        containing the same call (e.g. a derivative of a basis) reuse it instead of calling it again."""
        seen: list[sp.Expr] = []
        for e in exprs:
            for node in sp.preorder_traversal(sp.sympify(e).xreplace(self._known)):
                if isinstance(node, sp.Function) and not node.is_Atom and node not in seen:
                    seen.append(node)
        # innermost first, so that outer calls are written in terms of inner names
        seen.sort(key=sp.count_ops)
        for k, node in enumerate(seen):
            self.let(f"{name}_{k}", node, equation, note)

    def let_vector(self, name: str, exprs: Iterable[sp.Expr], equation: str, note: str) -> list[sp.Expr]:
        return [self.let(f"{name}_{k}", e, equation, f"{note} [{k}]") for k, e in enumerate(exprs)]

    def share(self, expr: sp.Expr) -> sp.Expr:
        """Rewrite ``expr`` in terms of already named intermediates (for outputs)."""
        return sp.sympify(expr).xreplace(self._known)

    def function(self, name: str, description: str, equations: Sequence[str], inputs: Sequence[Port],
                 outputs: Sequence[Port]) -> Function:
        inputs_named = {sig.name for p in inputs for sig in p.signals}
        clash = inputs_named & self._names
        if clash:
            raise ValueError(f"{name}: intermediates shadow inputs: {sorted(clash)}")
        outs = tuple(Port(p.name, p.description, p.signals, tuple(self.share(v) for v in p.values))
                     for p in outputs)
        return Function(name, description, tuple(equations), tuple(inputs), outs, tuple(self.body))
