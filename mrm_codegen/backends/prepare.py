"""The parameter-only part of a scheduled step, hoisted into a ``prepare`` function (issue 15 item 3).

A step computes, every sample, values that depend on nothing but the ``params`` port: the tan clamps'
``atan`` of (13), the reciprocals of parameter expressions the IR names (``inv_…``, (21), (32), (34),
(51) …), the filter coefficients ``2 pi T f`` and ``1/(1 + 2 pi T f)``, products of widths and scales.
:func:`split` finds them on the step's :class:`~mrm_codegen.backends.schedule.Program` — derived, not
listed: a step is parameter-only when every free symbol of its expression is a ``params`` load or an
earlier parameter-only step — and cuts the program in two:

- ``prepare(params) → prepared``: the parameter-only steps, in their order; ``prepared`` holds those of
  them the rest of the step reads (or stores), one named field each;
- ``step_prepared(state, meas, ref, params, prepared) → (u, state_next, diag)``: every other step,
  reading the hoisted values from ``prepared`` instead of computing them.

The two programs hold the step's own expressions (the same SymPy objects, not re-lowered), so the
printers write the same operations in the same order: in IEEE arithmetic without contraction the
composition is bit-for-bit the plain step (a hoisted value goes through memory in its own precision,
which is exact). With floating-point contraction (``-ffp-contract=fast`` on an FMA target) a product
that the plain step fused into an add may be rounded on its own in ``prepare``; the difference is then
one rounding of that product, inside the error budget of the step (each budget already allows every
operation to round).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from mrm_codegen.symbolic.ir import Assignment, Function, Port, Signal

from .schedule import Load, Program, Step, Store

#: the port of hoisted values and the name of the function that fills it
PREPARED = "prepared"


@dataclass(frozen=True)
class Split:
    """The two halves of a step program (see the module docstring)."""

    prepare: Program
    step_prepared: Program

    @property
    def fields(self) -> tuple[Signal, ...]:
        """The ``prepared`` port's fields, in order."""
        return self.prepare.fn.port(PREPARED).signals

    def depends_on(self) -> dict[str, frozenset[str]]:
        """Each prepared field → the ``params`` elements (names) it is computed from."""
        params = {ld.name for ld in self.prepare.loads}
        deps: dict[str, frozenset[str]] = {}
        for s in self.prepare.steps:
            d: set[str] = set()
            for x in s.expr.free_symbols:
                d |= {x.name} if x.name in params else set(deps.get(x.name, ()))
            deps[s.name] = frozenset(d)
        return {f.name: deps[f.name] for f in self.fields}


def parameter_only(prog: Program, port: str = "params") -> list[Step]:
    """The steps of ``prog`` whose value depends on the input port ``port`` only (and on at least one of
    its elements): the closure over the schedule's dependency order."""
    k = prog.fn.input_index(port)
    known = {ld.name for ld in prog.loads if ld.port == k}
    hoisted: list[Step] = []
    for s in prog.steps:
        free = {x.name for x in s.expr.free_symbols}
        if free and free <= known:
            known.add(s.name)
            hoisted.append(s)
    return hoisted


def _symbols(prog: Program) -> dict[str, sp.Symbol]:
    """Every symbol of the program by name (the steps' own objects, so that the halves print the same)."""
    out: dict[str, sp.Symbol] = {str(s): s for s in prog.fn.input_symbols()}
    for s in prog.steps:
        out.update({x.name: x for x in s.expr.free_symbols})
    for s in prog.steps:
        out.setdefault(s.name, sp.Symbol(s.name, real=True))
    return out


def split(prog: Program, port: str = "params") -> Split:
    """Cut the step program ``prog`` into ``prepare`` and ``step_prepared`` (see the module docstring)."""
    fn = prog.fn
    hoisted = parameter_only(prog, port)
    names = {s.name for s in hoisted}
    rest = [s for s in prog.steps if s.name not in names]
    read = set()
    for s in rest:
        read |= {x.name for x in s.expr.free_symbols}
    for st in prog.stores:
        read |= {x.name for x in st.value.free_symbols}
    fields = [s for s in hoisted if s.name in read]
    sym = _symbols(prog)
    # each field's formula for its comment, over parameters and other fields: a hoisted value that is not a
    # field (e.g. cse1 = 2 pi T) is written out, so a comment never names a value the header does not show
    formula: dict[str, sp.Expr] = {}
    field_names = {s.name for s in fields}
    for s in hoisted:
        formula[s.name] = s.expr.xreplace({x: formula[x.name] for x in s.expr.free_symbols
                                           if x.name in formula and x.name not in field_names})
    signals = tuple(Signal(s.name, "SI", f"{s.tag}: {s.name} = {sp.sstr(formula[s.name])}" if s.tag
                           else f"{s.name} = {sp.sstr(formula[s.name])}") for s in fields)
    pin = fn.input_index(port)
    params_port = fn.inputs[pin]

    prepared_out = Port(PREPARED, f"values of {fn.name} that depend on {port} only, filled by prepare",
                        signals, tuple(sym[s.name] for s in fields))
    prepare_fn = Function(
        "prepare", f"the {port}-only values of {fn.name} (its atan, reciprocals and filter coefficients)",
        fn.equations, (params_port,), (prepared_out,),
        tuple(Assignment(sym[s.name], s.expr, s.equation, s.note) for s in hoisted))
    used = set()
    for s in hoisted:
        used |= {x.name for x in s.expr.free_symbols}
    prepare = Program(prepare_fn, tuple(Load(0, ld.index, ld.name) for ld in prog.loads
                                        if ld.port == pin and ld.name in used),
                      tuple(hoisted), tuple(Store(0, k, sym[s.name], s.note) for k, s in enumerate(fields)))

    prepared_in = Port(PREPARED, prepared_out.description, signals, tuple(sym[s.name] for s in fields))
    step_fn = Function(
        f"{fn.name}_prepared", f"{fn.description}; the {port}-only values read from {PREPARED} (prepare)",
        fn.equations, (*fn.inputs, prepared_in), fn.outputs,
        tuple(Assignment(sym[s.name], s.expr, s.equation, s.note) for s in rest))
    loads = [ld for ld in prog.loads if ld.port != pin or ld.name in read]
    loads += [Load(len(fn.inputs), k, s.name) for k, s in enumerate(fields)]
    return Split(prepare, Program(step_fn, tuple(loads), tuple(rest), prog.stores))
