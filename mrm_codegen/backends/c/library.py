"""The controller library in one precision: header and source (typed structs, status codes, flat API).

The CasADi entry points come from :mod:`~mrm_codegen.backends.c.casadi_abi`, each function's body from
:mod:`~mrm_codegen.backends.c.printer`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp

from mrm_codegen.backends import contract
from mrm_codegen.backends.c.casadi_abi import CASADI_REAL, CasadiAbiMixin
from mrm_codegen.backends.c.printer import CPrinter, emit_function_body, function_doc, port_arg_names
from mrm_codegen.backends.c.text import chunks, wrap_comment
from mrm_codegen.backends.printing import ascii_text
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.symbolic.ir import Function

#: status codes of the flat API (value, suffix, meaning); documented in the header
STATUS_CODES: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "success: outputs written, state advanced"),
    (1, "ERR_NULL", "a pointer argument is NULL (out, when not NULL, is zeroed)"),
    (2, "ERR_PARAMS", "a parameter is not finite, or a divisor or guard (u_max, tau_clamp) parameter is outside "
        "[2^-40, 2^40]"),
    (3, "ERR_INPUT", "a measurement or reference element is not finite (NaN or +-inf)"),
    (4, "ERR_STATE", "the controller state is not finite (re-initialise with ..._init)"),
    (5, "ERR_RESULT", "a result overflowed to a non-finite value"),
)


class _Lib(CasadiAbiMixin):
    """Text of one precision's header and source."""

    def __init__(self, step: Function, init: Function, components: Sequence[Function],
                 programs: Mapping[str, Program], default_params: Sequence[float], precision: str, prefix: str,
                 basename: str, banner: Sequence[str]) -> None:
        self.step, self.init, self.components = step, init, list(components)
        self.functions = [init, step, *components]
        self.programs = programs
        self.default_params = list(default_params)
        self.precision = precision
        self.ct = "double" if precision == "double" else "float"
        self.p = prefix
        self.P = prefix.upper()
        self.basename = basename
        self.banner = list(banner)
        self.pr = CPrinter(precision)
        self.ports = {p.name: p for p in step.inputs}
        if [p.name for p in step.inputs] != ["state", "meas", "ref", "params"]:
            raise ValueError("step inputs must be (state, meas, ref, params)")
        if [p.name for p in step.outputs] != ["u", "state_next", "diag"]:
            raise ValueError("step outputs must be (u, state_next, diag)")
        if [p.name for p in init.inputs] != ["meas", "ref", "params"] or init.outputs[0].size != step.inputs[0].size:
            raise ValueError("init must be (meas, ref, params) -> state0")
        # divisors of step and init, and the guards of the saturation (71) and the tan clamp (13)
        self.positive = [c.index for c in contract.checked_params(step, init)]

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
        step, P, p, ct = self.step, self.P, self.p, self.ct
        guard = f"{self.basename.upper()}_H"
        n_out = step.outputs[0].size + step.outputs[2].size
        sizes = [("joints", step.outputs[0].size), ("params", self.ports["params"].size),
                 ("state", self.ports["state"].size), ("meas", self.ports["meas"].size),
                 ("ref", self.ports["ref"].size), ("u", step.outputs[0].size), ("diag", step.outputs[2].size),
                 ("output", n_out)]
        pos_names = [self.ports["params"].signals[k].name for k in self.positive]
        L: list[str] = ["/*", f" * {self.basename}.h: the decentralized ACI controller ({ct} precision).", " *"]
        L += wrap_comment(self.banner)
        L += [
            " *",
            " * Flat API (firmware):",
            f" *   {p}default_params(&params);                   the spec's values",
            f" *   status = {p}aci_init(&params, &meas, &ref, &state);   at the first sample",
            f" *   status = {p}aci_step(&params, &state, &meas, &ref, &out);   every T seconds",
            " * All data lives in caller-owned structs (no heap, no mutable globals, no VLAs); every function",
            " * is reentrant (one state struct per controller instance). Each struct is a union of the vector",
            " * `v` the generated code uses and the same elements by name in `f` (e.g. out.f.j1_u).",
            " *",
            " * Status codes (all non-OK codes leave the state unchanged and set every element of out to 0,",
            " * so u = 0):",
        ]
        for val, suffix, meaning in STATUS_CODES:
            L.append(f" *   {P}{suffix} = {val}: {meaning}")
        L += wrap_comment(["Parameters that must lie in [2^-40, 2^40] (divisors, and the guards u_max, tau_clamp): "
                            + ", ".join(pos_names) + "."])
        L += [
            " * Elsewhere the math is guarded in the generated code: the tan argument of (13) is clamped (E9),",
            " * |u| <= u_max (71), the identifier weights are projected onto ||w|| <= W_bar (42, A6).",
            " *",
            *contract.header_lines([s.name for s in self.ports["params"].signals], self.default_params,
                                   step.outputs[0].size, p),
            " *",
            " * CasADi ABI: every generated function f (init, step and the component laws) is also exported as",
            f" * {p}<f>(arg, res, iw, w, mem) with {p}<f>_n_in/_n_out/_name_in/_name_out/_sparsity_in/",
            " * _sparsity_out/_work (dense column vectors in CasADi's compressed-column format), for CasADi",
            " * `external`, acados and S-function wrappers. NULL arg[i] reads zeros, NULL res[i] is skipped",
            *self._abi_doc(),
            " * These do not check their inputs; the flat API does.",
            f" * {p}<f>_eval(in..., out...) is the same code with one pointer per port. In both, outputs must",
            " * not overlap inputs (each output is stored as soon as it is computed); the flat API takes care",
            " * of the in-place state update.",
            " */",
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            "#ifdef __cplusplus",
            'extern "C" {',
            "#endif",
            "",
        ]
        for what, size in sizes:
            L.append(f"#define {self.n(what)} {size}")
        L.append("")
        L.append("enum {")
        for k, (val, suffix, meaning) in enumerate(STATUS_CODES):
            comma = "," if k + 1 < len(STATUS_CODES) else ""
            L.append(f"    {P}{suffix} = {val}{comma}  /* {meaning} */")
        L += ["};", ""]
        L += self._union("params", self.n("params"), self.ports["params"].signals,
                         self.ports["params"].description + "; SI units")
        L += self._union("state", self.n("state"), self.ports["state"].signals, self.ports["state"].description)
        L += self._union("meas", self.n("meas"), self.ports["meas"].signals, self.ports["meas"].description)
        L += self._union("ref", self.n("ref"), self.ports["ref"].signals, self.ports["ref"].description)
        L += self._union("output", self.n("output"), [*step.outputs[0].signals, *step.outputs[2].signals],
                         "step output: u (motor torque command, (71)) then the diagnostics")
        L += ["/* brace initializer of a params struct with the spec's values */", *self.params_initializer(), ""]
        L += [
            "/* Fill params with the spec's values. */",
            f"void {p}default_params({p}params* params);",
            f"/* {P}OK, or {P}ERR_NULL / {P}ERR_PARAMS (non-finite, or a divisor/guard parameter outside "
            "[2^-40, 2^40]). */",
            f"int {p}check_params(const {p}params* params);",
            "/* Initial state from the first measurement and reference sample (I2, docs/decisions.md). */",
            f"int {p}aci_init(const {p}params* params, const {p}meas* meas, const {p}ref* ref, {p}state* state);",
            "/* One sample: writes out (u and diagnostics) and advances state; see the status codes. */",
            f"int {p}aci_step(const {p}params* params, {p}state* state, const {p}meas* meas, const {p}ref* ref,",
            f"    {p}output* out);",
            "/* A short English text for a status code. */",
            f"const char* {p}status_message(int status);",
            "",
        ]
        for fn in self.functions:
            L += ["/*", *function_doc(fn), " */", self._eval_proto(fn) + ";", *self._abi_protos(fn), ""]
        L += ["#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
        return "\n".join(L)

    # -- source
    def _finite_helpers(self) -> list[str]:
        ct, p = self.ct, self.p
        z = self.pr.literal(0)
        return [
            "/* 1 when every element is finite. x*0 is 0 for finite x and NaN for NaN and +-inf, so the sum",
            " * is 0 exactly when all are finite; four partial sums keep the adds independent (branch-free,",
            " * about 2 instructions per element instead of ~6 for isfinite). */",
            f"static int {p}all_finite(const {ct}* v, int n)",
            "{",
            f"    {ct} s0 = {z}, s1 = {z}, s2 = {z}, s3 = {z};",
            "    int k = 0;",
            "    for (; k + 4 <= n; k += 4) {",
            f"        s0 += v[k] * {z};",
            f"        s1 += v[k + 1] * {z};",
            f"        s2 += v[k + 2] * {z};",
            f"        s3 += v[k + 3] * {z};",
            "    }",
            "    for (; k < n; ++k) {",
            f"        s0 += v[k] * {z};",
            "    }",
            f"    return (s0 + s1) + (s2 + s3) == {z};",
            "}",
            "",
            f"static void {p}zero({ct}* v, int n)",
            "{",
            "    int k;",
            "    for (k = 0; k < n; ++k) {",
            f"        v[k] = {self.pr.literal(0)};",
            "    }",
            "}",
            "",
        ]

    def _check_params(self) -> list[str]:
        p, P = self.p, self.P
        idx = [str(k) for k in self.positive] or ["0"]
        lo, hi = (self.pr.literal(sp.Float(v, 17)) for v in contract.DIVISOR_RANGE)
        return [
            "/* params elements used as divisors or guards (u_max, tau_clamp): each must lie in [2^-40, 2^40],",
            " * so that every parameter-only denominator (a product of at most three of them) stays a normal",
            " * number and its reciprocal is finite (a check of > 0 alone lets I_m = gear = 1e200 underflow",
            " * B_i = 1/(I_m gear) to 0). */",
            f"static const int {p}divisor_params[{len(idx)}] = {{",
            *chunks(idx, 16, "    "),
            "};",
            "",
            f"int {p}check_params(const {p}params* params)",
            "{",
            "    int k;",
            "    int ok;",
            "    if (params == 0) {",
            f"        return {P}ERR_NULL;",
            "    }",
            f"    ok = {p}all_finite(params->v, {self.n('params')});",
            f"    for (k = 0; k < {len(self.positive)}; ++k) {{",
            f"        ok &= (params->v[{p}divisor_params[k]] >= {lo}) && (params->v[{p}divisor_params[k]] <= {hi});",
            "    }",
            f"    return ok ? {P}OK : {P}ERR_PARAMS;",
            "}",
            "",
        ]

    def _flat_api(self) -> list[str]:
        p, P = self.p, self.P
        msgs = [f"    case {P}{suffix}: return \"{meaning}\";" for _, suffix, meaning in STATUS_CODES]
        return [
            f"void {p}default_params({p}params* params)",
            "{",
            f"    static const {p}params defaults = {P}PARAMS_DEFAULT_INIT;",
            "    if (params != 0) {",
            "        *params = defaults;",
            "    }",
            "}",
            "",
            f"const char* {p}status_message(int status)",
            "{",
            "    switch (status) {",
            *msgs,
            '    default: return "unknown status";',
            "    }",
            "}",
            "",
            f"int {p}aci_init(const {p}params* params, const {p}meas* meas, const {p}ref* ref, {p}state* state)",
            "{",
            f"    {p}state next;",
            "    int status;",
            "    if (params == 0 || meas == 0 || ref == 0 || state == 0) {",
            f"        return {P}ERR_NULL;",
            "    }",
            f"    status = {p}check_params(params);",
            f"    if (status == {P}OK && !({p}all_finite(meas->v, {self.n('meas')}) && "
            f"{p}all_finite(ref->v, {self.n('ref')}))) {{",
            f"        status = {P}ERR_INPUT;",
            "    }",
            f"    if (status != {P}OK) {{",
            "        return status;",
            "    }",
            f"    {p}init_eval(meas->v, ref->v, params->v, next.v);",
            f"    if (!{p}all_finite(next.v, {self.n('state')})) {{",
            f"        return {P}ERR_RESULT;",
            "    }",
            "    *state = next;",
            f"    return {P}OK;",
            "}",
            "",
            f"int {p}aci_step(const {p}params* params, {p}state* state, const {p}meas* meas, const {p}ref* ref,",
            f"    {p}output* out)",
            "{",
            f"    {p}state next;",
            "    int status;",
            "    if (out == 0) {",
            f"        return {P}ERR_NULL;",
            "    }",
            "    if (params == 0 || state == 0 || meas == 0 || ref == 0) {",
            f"        {p}zero(out->v, {self.n('output')});",
            f"        return {P}ERR_NULL;",
            "    }",
            f"    status = {p}check_params(params);",
            f"    if (status == {P}OK && !({p}all_finite(meas->v, {self.n('meas')}) && "
            f"{p}all_finite(ref->v, {self.n('ref')}))) {{",
            f"        status = {P}ERR_INPUT;",
            "    }",
            f"    if (status == {P}OK && !{p}all_finite(state->v, {self.n('state')})) {{",
            f"        status = {P}ERR_STATE;",
            "    }",
            f"    if (status == {P}OK) {{",
            f"        {p}step_eval(state->v, meas->v, ref->v, params->v, out->v, next.v, out->v + {self.n('u')});",
            f"        if (!({p}all_finite(out->v, {self.n('output')}) && {p}all_finite(next.v, {self.n('state')}))) {{",
            f"            status = {P}ERR_RESULT;",
            "        }",
            "    }",
            f"    if (status != {P}OK) {{",
            f"        {p}zero(out->v, {self.n('output')});",
            "        return status;",
            "    }",
            "    *state = next;",
            f"    return {P}OK;",
            "}",
            "",
        ]

    def source(self) -> str:
        p, ct = self.p, self.ct
        L = ["/*", f" * {self.basename}.c: generated; see {self.basename}.h. Do not edit; regenerate.", " *"]
        L += wrap_comment(self.banner)
        L += [" */", "#include <math.h>", "", f'#include "{self.basename}.h"', "",
              "/* The input checks rely on IEEE NaN/inf semantics, which these options remove. */",
              "#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__",
              '#error "compile without -ffast-math / -ffinite-math-only: the NaN/inf guards need IEEE semantics"',
              "#endif",
              "/* gcc -march=native on AVX-512 hosts vectorises into ymm16-31, which vzeroupper does not clean:",
              " * every call into glibc's SSE-encoded exp wrapper then stalls (8-12x slower steps, see",
              " * docs/benchmarks.md). Without AVX-512 code here the step runs at its -O2 speed. */",
              "#if defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__))",
              '#pragma GCC target("no-avx512f")',
              "#endif",
              ""]
        L.append("/* compile-time layout checks: the named fields alias the vectors exactly */")
        for tname, size in (("params", "params"), ("state", "state"), ("meas", "meas"), ("ref", "ref"),
                            ("output", "output")):
            L.append(f"typedef char {p}layout_check_{tname}[(sizeof((({p}{tname}*)0)->f) == "
                     f"sizeof({ct}) * {self.n(size)}) ? 1 : -1];")
        L.append("")
        if ct == CASADI_REAL:
            max_in = max(port.size for fn in self.functions for port in fn.inputs)
            L += ["/* read by the CasADi entry points for a NULL input (CasADi: missing input = 0) */",
                  f"static const {ct} {p}zeros[{max_in}] = {{{self.pr.literal(0)}}};", ""]
        sp_lines, sp_names = self._sparsity_tables()
        L += sp_lines
        L += self._finite_helpers()
        L += self._boundary_helpers()
        for fn in self.functions:
            prog = self.programs[fn.name]
            ins, outs = port_arg_names(fn)
            L += ["/*", *function_doc(fn), " */", self._eval_proto(fn), "{",
                  *emit_function_body(prog, self.precision, ins, outs, alias_safe=False), "}", ""]
            L += self._abi(fn, sp_names)
        L += self._check_params()
        L += self._flat_api()
        return "\n".join(L)


def emit_library(step: Function, init: Function, components: Sequence[Function], default_params: Sequence[float],
                 *, precision: str, prefix: str, basename: str, banner: Sequence[str] = (),
                 programs: Mapping[str, Program] | None = None) -> dict[str, str]:
    """Header and source of the controller library in one precision: ``{basename}.h``, ``{basename}.c``."""
    fns = [init, step, *components]
    progs = dict(programs or {})
    for fn in fns:
        if fn.name not in progs:
            progs[fn.name] = lower(fn)
    lib = _Lib(step, init, components, progs, default_params, precision, prefix, basename, banner)
    return {f"{basename}.h": lib.header(), f"{basename}.c": lib.source()}
