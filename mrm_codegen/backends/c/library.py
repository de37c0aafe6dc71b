"""The controller library in one precision: header and source (typed structs, status codes, flat API).

The CasADi entry points come from :mod:`~mrm_codegen.backends.c.casadi_abi`, each function's body from
:mod:`~mrm_codegen.backends.c.printer`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp

from mrm_codegen.backends import contract
from mrm_codegen.backends.c import math_kernels
from mrm_codegen.backends.c.casadi_abi import CASADI_REAL, CasadiAbiMixin
from mrm_codegen.backends.c.prepared import PreparedMixin
from mrm_codegen.backends.c.printer import CPrinter, emit_function_body, function_doc, port_arg_names
from mrm_codegen.backends.c.text import chunks, render, wrap_comment
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.backends.prepare import split
from mrm_codegen.backends.printing import ascii_text
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.options import MATH_CHOICES, MathLib, Precision
from mrm_codegen.symbolic.ir import Function

#: status codes of the flat API (value, suffix, meaning); documented in the header
#: how the generated C evaluates exp: math.h, or the generated inline kernel with its proven bound
MATH_MODES = MATH_CHOICES

STATUS_CODES: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "success: outputs written, state advanced"),
    (1, "ERR_NULL", "a pointer argument is NULL (out, when not NULL, is zeroed)"),
    (2, "ERR_PARAMS", "a parameter is not finite, or a divisor or guard (u_max, tau_clamp) parameter is outside "
        "[2^-40, 2^40]"),
    (3, "ERR_INPUT", "a measurement or reference element is not finite (NaN or +-inf)"),
    (4, "ERR_STATE", "the controller state is not finite (re-initialise with ..._init)"),
    (5, "ERR_RESULT", "a result overflowed to a non-finite value"),
    (6, "ERR_STALE_PREPARED", "prepared does not match params (a parameter changed since ..._aci_prepare: "
        "prepare again)"),
)


#: the ports of the step's output union (``@P@output``), in its order: u, then the diagnostics
OUTPUT_PORTS = ("u", "diag")

#: the flat API's arguments by name, in the order of ``templates/library.h.in``'s prototypes (``out``: the
#: output union, ``dg``: the degraded mode's state): callers bind by these names (``harness.py``), and
#: ``tests/backends/test_sim_harness.py`` checks the header's prototypes against them
FLAT_API: dict[str, tuple[str, ...]] = {
    "aci_init": ("params", "meas", "ref", "state"),
    "aci_step": ("params", "state", "meas", "ref", "out"),
    "aci_step_degraded": ("params", "state", "meas", "ref", "dg", "out"),
}


#: the C expression each port of an eval function is bound to in the flat API's bodies (``library.c.in``,
#: ``prepared.c.in``): the caller's structs, the output union (u, then the diagnostics) and the next state
EVAL_BINDINGS: dict[str, str] = {
    "state": "state->v", "meas": "meas->v", "ref": "ref->v", "params": "params->v",
    "prepared": "prepared->values.v", "u": "out->v", "diag": "out->v + @PU@N_U", "state_next": "next.v",
    "state0": "next.v",
}


class _Lib(CasadiAbiMixin, PreparedMixin):
    """Text of one precision's header and source."""

    def __init__(self, step: Function, init: Function, components: Sequence[Function],
                 programs: Mapping[str, Program], default_params: Sequence[float], precision: Precision,
                 prefix: str, basename: str, banner: Sequence[str], degraded: DegradedRule, math: MathLib) -> None:
        self.step, self.init, self.components = step, init, list(components)
        self.functions = [init, step, *components]
        self.programs = programs
        self.default_params = list(default_params)
        self.precision = precision
        self.ct = precision.c_type
        self.p = prefix
        self.P = prefix.upper()
        self.basename = basename
        self.banner = list(banner)
        self.math = math
        self.kernels = math_kernels.symbols(prefix, math, precision) if math.uses_kernels else {}
        self.pr = CPrinter(precision, self.kernels)
        self.ports = {p.name: p for p in step.inputs}
        # the flat API binds every port by name (eval_args), in whatever order the function declares them
        if {p.name for p in step.inputs} != {"state", "meas", "ref", "params"}:
            raise ValueError("step inputs must be state, meas, ref, params")
        if {p.name for p in step.outputs} != {"u", "state_next", "diag"}:
            raise ValueError("step outputs must be u, state_next, diag")
        if ({p.name for p in init.inputs} != {"meas", "ref", "params"} or [p.name for p in init.outputs] != ["state0"]
                or init.port("state0").size != step.port("state").size):
            raise ValueError("init must be (meas, ref, params) -> state0")
        if len(degraded.safe_torque) != step.port("u").size:
            raise ValueError(f"degraded rule: {len(degraded.safe_torque)} safe torques for "
                             f"{step.port('u').size} joints")
        self.dg = degraded
        self._check_holding_source(step)
        # divisors of step and init, and the guards of the saturation (71) and the tan clamp (13)
        self.positive = [c.index for c in contract.checked_params(step, init)]
        # the step's params-only values, hoisted into aci_prepare (backends/prepare.py)
        self.split = split(programs[step.name])

    def _check_holding_source(self, step: Function) -> None:
        """The degraded mode's holding torque reads tau_F_hat of joint i from the output and gear, u_max of
        joint i from params: the indices the rule was given must name exactly those elements."""
        out = [s.name for s in (*step.port("u").signals, *step.port("diag").signals)]
        params = [s.name for s in self.ports["params"].signals]
        n = step.port("u").size
        src = self.dg.holding_source
        if self.dg.holding_filter_periods > 0 and len(src) != n:
            raise ValueError(f"degraded rule: holding torque sources for {len(src)} of {n} joints")
        for i, (k_tau, k_gear, k_umax) in enumerate(src):
            names = [out[k_tau] if 0 <= k_tau < len(out) else None,
                     params[k_gear] if 0 <= k_gear < len(params) else None,
                     params[k_umax] if 0 <= k_umax < len(params) else None]
            want = [f"j{i + 1}_tau_F_hat", f"j{i + 1}_gear", f"j{i + 1}_u_max"]
            if names != want:
                raise ValueError(f"degraded rule: holding torque source of joint {i + 1} is {names}, expected {want}")

    def eval_args(self, fn: Function, break_before_last: bool = False) -> str:
        """The argument list of a call of ``fn``'s eval function in the flat API's bodies: each port bound by its
        name to the caller's struct it lives in (:data:`EVAL_BINDINGS`), in the order ``fn`` declares them."""
        args = [EVAL_BINDINGS[p.name].replace("@PU@", self.P) for p in (*fn.inputs, *fn.outputs)]
        if break_before_last:  # the line would pass the width: the last argument continues it
            return ", ".join(args[:-1]) + ",\n            " + args[-1]
        return ", ".join(args)

    # -- names
    def n(self, what: str) -> str:
        return f"{self.P}N_{what.upper()}"

    # -- header
    def _union(self, tname: str, size_macro: str, signals: Sequence, doc: str) -> list[str]:
        lines = [f"/* {ascii_text(doc)} */", f"typedef union {self.t(tname)} {{",
                 f"    {self.ct} v[{size_macro}];  /* the vector the generated functions use */",
                 "    struct {"]
        for s in signals:
            lines.append(f"        {self.ct} {s.name};  /* [{s.unit}] {ascii_text(s.meaning)} */")
        lines += ["    } f;  /* the same elements by name */", f"}} {self.t(tname)};", ""]
        return lines

    def _eval_proto(self, fn: Function) -> str:
        ins, outs = port_arg_names(fn)
        params = [f"const {self.ct}* {n}" for n in ins] + [f"{self.ct}* {n}" for n in outs]
        return f"void {self.t(fn.name)}_eval({', '.join(params)})"

    def params_initializer(self) -> list[str]:
        lits = [self.pr.literal(v) for v in self.default_params]
        return [f"#define {self.P}PARAMS_DEFAULT_INIT {{{{ \\"] + \
            [ln + " \\" for ln in chunks(lits, 6, "    ")] + ["}}"]

    def header(self) -> str:
        """``templates/library.h.in`` with the spec's sizes, structs, parameters and functions."""
        step, P, p = self.step, self.P, self.p
        n_out = sum(step.port(name).size for name in OUTPUT_PORTS)
        sizes = [("joints", step.port("u").size), ("params", self.ports["params"].size),
                 ("state", self.ports["state"].size), ("meas", self.ports["meas"].size),
                 ("ref", self.ports["ref"].size), ("u", step.port("u").size), ("diag", step.port("diag").size),
                 ("output", n_out), ("prepared", self.prepared_size()[1])]
        pos_names = [self.ports["params"].signals[k].name for k in self.positive]
        enum = [f"    {P}{suffix} = {val}{',' if k + 1 < len(STATUS_CODES) else ''}  /* {meaning} */"
                for k, (val, suffix, meaning) in enumerate(STATUS_CODES)]
        unions = []
        for name in ("params", "state", "meas", "ref"):
            port = self.ports[name]
            unions += self._union(name, self.n(name), port.signals,
                                  port.description + ("; SI units" if name == "params" else ""))
        out_signals = [s for name in OUTPUT_PORTS for s in step.port(name).signals]
        unions += self._union("output", self.n("output"), out_signals,
                              "step output: u (motor torque command, (71)) then the diagnostics")
        functions = []
        for fn in self.functions:
            functions += ["/*", *function_doc(fn), " */", self._eval_proto(fn) + ";", *self._abi_protos(fn), ""]
        return render("library.h.in", {
            "BASENAME": self.basename, "CT": self.ct, "BANNER": wrap_comment(self.banner), "P": p, "PU": P,
            "GUARD": f"{self.basename.upper()}_H",
            "STATUS_LIST": [f" *   {P}{suffix} = {val}: {meaning}" for val, suffix, meaning in STATUS_CODES],
            "CHECKED_PARAMS": wrap_comment(["Parameters that must lie in [2^-40, 2^40] (divisors, and the guards "
                                            "u_max, tau_clamp): " + ", ".join(pos_names) + "."]),
            "CONTRACT": contract.header_lines([s.name for s in self.ports["params"].signals], self.default_params,
                                              step.port("u").size, p),
            "CASADI_DOC": self._abi_doc(),
            "SIZES": [f"#define {self.n(what)} {size}" for what, size in sizes],
            "STATUS_ENUM": enum, "UNIONS": unions, "PARAMS_INIT": self.params_initializer(),
            "FUNCTIONS": functions, **{k: v for k, v in self._degraded_values().items() if k != "DG_SAFE"},
            "PREPARED_TYPES": self.prepared_types(), "PREPARED_API": self.prepared_protos(),
        })

    def _degraded_values(self) -> dict[str, str]:
        """The degraded mode's numbers in the header's and the source's text (the rule: ``backends/degraded.py``)."""
        return {"DG_HOLD": str(self.dg.hold_periods), "DG_RAMP": str(self.dg.ramp_periods),
                "DG_HOLDING": str(self.dg.holding_periods), "DG_HOLDING_RAMP": str(self.dg.holding_ramp_periods),
                "DG_FILTER": str(self.dg.holding_filter_periods),
                "DG_SAFE": ", ".join(self.pr.literal(sp.Float(v, 17)) for v in self.dg.safe_torque),
                "DG_SAFE_DOC": ", ".join(f"{v:g}" for v in self.dg.safe_torque)}

    def _holding_tables(self) -> dict[str, str]:
        """Per joint, where the holding torque's sample tau_F_hat / gear (within u_max) comes from: the index
        of tau_F_hat in the output vector and of gear and u_max in params (0 when there are none: F = 0)."""
        n = self.step.port("u").size
        src = self.dg.holding_source or ((0, 0, 0),) * n
        return {"HOLDING_TAU": ", ".join(str(k[0]) for k in src), "HOLDING_GEAR": ", ".join(str(k[1]) for k in src),
                "HOLDING_U_MAX": ", ".join(str(k[2]) for k in src)}

    # -- source
    def source(self) -> str:
        """``templates/library.c.in``: the helpers, check_params and the flat API are C text there; the
        per-function parts (eval bodies, CasADi entries, tables) are printed here."""
        p, ct = self.p, self.ct
        zeros: list[str] = []
        if ct == CASADI_REAL:
            max_in = max(port.size for fn in self.functions for port in fn.inputs)
            zeros = ["/* read by the CasADi entry points for a NULL input (CasADi: missing input = 0) */",
                     f"static const {ct} {p}zeros[{max_in}] = {{{self.pr.literal(0)}}};", ""]
        sp_lines, sp_names = self._sparsity_tables()
        functions: list[str] = []
        for fn in self.functions:
            ins, outs = port_arg_names(fn)
            functions += ["/*", *function_doc(fn), " */", self._eval_proto(fn), "{",
                          *emit_function_body(self.programs[fn.name], self.precision, ins, outs, alias_safe=False,
                                              kernels=self.kernels),
                          "}", ""]
            functions += self._abi(fn, sp_names)
        prepared = self.prepared_source()
        kernels = []
        if self.math is MathLib.KERNELS:
            kernels = math_kernels.source(self.precision, p)
        elif self.math is MathLib.DETERMINISTIC:  # only the kernels the functions call (no unused tables)
            kernels = math_kernels.deterministic_source(self.precision, p, "\n".join([*functions, *prepared]))
        divisors = [str(k) for k in self.positive] or ["0"]  # C has no empty array
        lo, hi = (self.pr.literal(sp.Float(v, 17)) for v in contract.DIVISOR_RANGE)
        return render("library.c.in", {
            "BASENAME": self.basename, "BANNER": wrap_comment(self.banner), "P": p, "PU": self.P, "CT": ct,
            "INIT_ARGS": self.eval_args(self.init), "STEP_ARGS": self.eval_args(self.step),
            "ZERO": self.pr.literal(0), "CASADI_ZEROS": zeros, "SPARSITY": sp_lines,
            "CASADI_BOUNDARY": self._boundary_helpers(), "FUNCTIONS": functions,
            "MATH_KERNELS": kernels,
            "N_DIVISOR_TABLE": str(len(divisors)), "DIVISOR_TABLE": chunks(divisors, 16, "    "),
            "N_DIVISORS": str(len(self.positive)), "LO": lo, "HI": hi,
            "STATUS_MESSAGES": [f'    case {self.P}{suffix}: return "{meaning}";' for _, suffix, meaning in
                                STATUS_CODES],
            **{k: v for k, v in self._degraded_values().items() if k == "DG_SAFE"},
            "N_RESUME_TABLE": str(max(1, len(self.dg.resume_state))), "N_RESUME": str(len(self.dg.resume_state)),
            "RESUME_TABLE": chunks([str(k) for k in self.dg.resume_state] or ["0"], 16, "    "),
            **self._holding_tables(),
            "PREPARED": prepared,
        })

#: (file base name, symbol prefix) of each precision's controller library: one record for the names that
#: generate writes and the simulation compiles and calls, so that the two cannot drift apart
LIBRARY_NAMES: dict[Precision, tuple[str, str]] = {Precision.DOUBLE: ("mrm_aci", "mrm_"),
                                                   Precision.SINGLE: ("mrm_aci_f32", "mrm_f32_")}


def emit_library(step: Function, init: Function, components: Sequence[Function], default_params: Sequence[float],
                 *, precision: Precision | str, prefix: str, basename: str, degraded: DegradedRule,
                 banner: Sequence[str] = (), programs: Mapping[str, Program] | None = None,
                 math: MathLib | str = MathLib.LIBM) -> dict[str, str]:
    """Header and source of the controller library in one precision: ``{basename}.h``, ``{basename}.c``;
    ``math``: ``libm`` calls math.h's functions, ``kernels`` the generated inline kernels
    (backends/c/math_kernels.py), ``deterministic`` every elementary function as a kernel (the simulation's
    build, ``math_kernels.DETERMINISTIC``)."""
    fns = [init, step, *components]
    progs = dict(programs or {})
    for fn in fns:
        if fn.name not in progs:
            progs[fn.name] = lower(fn)
    lib = _Lib(step, init, components, progs, default_params, Precision.parse(precision, "precision"), prefix,
               basename, banner, degraded, MathLib.parse(math, "math", internal=True))
    return {f"{basename}.h": lib.header(), f"{basename}.c": lib.source()}


def emit_controller_library(step: Function, init: Function, components: Sequence[Function],
                            default_params: Sequence[float], precision: Precision | str, *,
                            degraded: DegradedRule, banner: Sequence[str] = (),
                            programs: Mapping[str, Program] | None = None,
                            math: MathLib | str = MathLib.LIBM) -> dict[str, str]:
    """:func:`emit_library` under the precision's :data:`LIBRARY_NAMES`: the library ``generate`` writes and
    ``simulate`` compiles in memory (only the banner differs)."""
    basename, prefix = LIBRARY_NAMES[precision]
    return emit_library(step, init, components, default_params, precision=precision, prefix=prefix,
                        basename=basename, degraded=degraded, banner=banner, programs=programs, math=math)
