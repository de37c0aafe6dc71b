"""C99 backend: prints IR functions as ``math.h``-only C, in double or single precision.

Public API used by other parts of the product (the plant/simulation engineer compiles plant + loop
with it):

- :func:`emit_c_core` — one self-contained C99 function ``void <symbol>(const double* in0, …,
  double* out0, …)`` (one pointer per port, port order; ``float`` for ``precision="single"``).
- :func:`compile_shared` — ``gcc -O2 -fPIC -shared`` into a cache folder keyed by the content hash.

The controller library (typed structs, status codes, CasADi ABI, build files) is
:func:`emit_library`.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import re
import shutil
import subprocess
import tempfile
import textwrap
import unicodedata
from collections.abc import Mapping, Sequence
from importlib import resources

import sympy as sp
from sympy.printing.c import C99CodePrinter

from mrm_codegen.backends import contract
from mrm_codegen.backends.printing import ArithmeticMixin, format_literal
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.symbolic.ir import Function

_UNARY = {"exp": "exp", "tan": "tan", "atan": "atan", "tanh": "tanh", "sqrt": "sqrt", "sin": "sin",
          "cos": "cos", "log": "log", "pow": "pow", "fabs": "fabs", "fmin": "fmin", "fmax": "fmax"}

_GREEK = {"α": "alpha", "β": "beta", "γ": "gamma", "δ": "delta", "Δ": "Delta", "ε": "eps", "η": "eta",
          "θ": "theta", "λ": "lambda", "μ": "mu", "ν": "nu", "ξ": "xi", "Ξ": "Xi", "π": "pi", "ρ": "rho",
          "σ": "sigma", "τ": "tau", "φ": "phi", "ψ": "psi", "ω": "omega", "∇": "nabla", "∂": "d", "²": "^2",
          "≈": "~", "→": "->", "←": "<-", "±": "+-", "≤": "<=", "≥": ">=", "−": "-", "·": "*", "×": "x",
          "…": "...", "ᵀ": "^T", "⁻¹": "^-1", "⁺": "+", "‖": "||", "—": "-", "–": "-", "§": "sec. "}


def ascii_text(text: str) -> str:
    """ASCII rendering of a note for C comments (embedded toolchains may reject UTF-8 sources)."""
    out = []
    for ch in text:
        if ch in _GREEK:
            out.append(_GREEK[ch])
            continue
        for d in unicodedata.normalize("NFKD", ch):
            if d == "\u0302":
                out.append("hat")
            elif d == "\u0307":
                out.append("dot")
            elif ord(d) < 128:
                out.append(d)
    return "".join(out).replace("*/", "* /").replace("/*", "/ *")


class CPrinter(ArithmeticMixin, C99CodePrinter):
    """C99 expression printer: ``const``-free expressions over named locals, in one precision."""

    def __init__(self, precision: str = "double") -> None:
        if precision not in ("double", "single"):
            raise ValueError(precision)
        super().__init__({"strict": False, "order": "none"})  # args in SymPy's canonical order: no re-sorting
        self.precision = precision
        self.ctype = "double" if precision == "double" else "float"

    def literal(self, value: sp.Expr | float) -> str:
        s = format_literal(value, self.precision)
        return s + ("F" if self.precision == "single" else "")

    def fname(self, name: str) -> str:
        return _UNARY[name] + ("f" if self.precision == "single" else "")

    def call(self, name: str, args: list[sp.Expr]) -> str:
        return f"{self.fname(name)}({', '.join(self._print(a) for a in args)})"

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Function(self, expr: sp.Function) -> str:
        name = type(expr).__name__
        if name in ("exp", "tan", "atan", "tanh", "sin", "cos", "log"):
            return self.call(name, list(expr.args))
        raise NotImplementedError(f"no C printing for {name}")

    _print_exp = _print_Function
    _print_tan = _print_Function
    _print_atan = _print_Function
    _print_tanh = _print_Function
    _print_sin = _print_Function
    _print_cos = _print_Function
    _print_log = _print_Function

    def _print_Abs(self, expr: sp.Abs) -> str:
        return self.call("fabs", [expr.args[0]])

    def _minmax(self, name: str, args: Sequence[sp.Expr]) -> str:
        args = list(args)
        if len(args) == 1:
            return self._print(args[0])
        return f"{self.fname(name)}({self._print(args[0])}, {self._minmax(name, args[1:])})"

    def _print_Min(self, expr: sp.Min) -> str:
        return self._minmax("fmin", sp.ordered(expr.args))

    def _print_Max(self, expr: sp.Max) -> str:
        return self._minmax("fmax", sp.ordered(expr.args))

    def _print_sign(self, expr: sp.sign) -> str:
        # branch-free sgn with sgn(0) = 0 (12); a comparison yields int 0/1
        x = self._print(expr.args[0])
        z = self.literal(0)
        return f"(({self.ctype})(({x} > {z}) - ({x} < {z})))"

    def _print_Piecewise(self, expr: sp.Expr) -> str:  # pragma: no cover - the IR has none
        raise NotImplementedError("Piecewise is not printed; the IR uses Min/Max/sign")


def _port_arg_names(fn: Function) -> tuple[list[str], list[str]]:
    """Parameter names for the ports: the port names unless they clash with a local, else in0/out0."""
    locals_ = {str(s) for s in fn.input_symbols()} | {str(a.target) for a in fn.body}
    ins = [p.name for p in fn.inputs]
    outs = [p.name for p in fn.outputs]
    allnames = ins + outs
    if len(set(allnames)) != len(allnames) or set(allnames) & locals_:
        return [f"in{k}" for k in range(len(ins))], [f"out{k}" for k in range(len(outs))]
    return ins, outs


def _comment(text: str) -> str:
    return f"/* {ascii_text(text)} */" if text else ""


def emit_function_body(prog: Program, precision: str, in_names: Sequence[str], out_names: Sequence[str],
                       indent: str = "    ", alias_safe: bool = True) -> list[str]:
    """Statements of the function: loads, ``const`` steps with equation comments, stores.

    ``alias_safe``: every store after the last computation (outputs may alias inputs); otherwise each
    output is stored as soon as it is computed (fewer live values, outputs must not alias inputs)."""
    pr = CPrinter(precision)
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
                         f"{_comment(f'{sig.unit}: {sig.meaning}')}")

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
        tag = " ".join(t for t in (s.equation, s.note) if t)
        lines.append(f"{indent}const {ct} {s.name} = {pr.doprint(s.expr)};  {_comment(tag)}")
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


def emit_c_core(fn: Function, symbol: str, precision: str = "double", *, static: bool = False,
                program: Program | None = None, alias_safe: bool = True) -> str:
    """A self-contained C99 function for ``fn`` needing only ``math.h``.

    Signature ``void <symbol>(const double* in0, …, double* out0, …)``: one pointer per port in port
    order (parameter names are the port names when unambiguous), ``float`` for ``precision="single"``.
    Element ``k`` of a port is ``port.signals[k]`` (names, units and meanings in the IR/manifest).
    With ``alias_safe`` (default) every output is computed before the first store, so outputs may
    alias inputs (``rk4(x, u, x)``); ``alias_safe=False`` stores each output as soon as it is known
    (about 3 % fewer instructions; outputs must then not overlap inputs). The function is
    reentrant: no globals, no heap, only ``const`` locals. Inputs are not checked (that is the job of
    the controller's ``…_step`` wrapper); with finite inputs and positive divisor parameters every
    operation is defined.
    """
    prog = program or lower(fn)
    ct = "double" if precision == "double" else "float"
    ins, outs = _port_arg_names(fn)
    params = [f"const {ct}* {n}" for n in ins] + [f"{ct}* {n}" for n in outs]
    head = ["/*", *function_doc(fn), " */",
            f"{'static ' if static else ''}void {symbol}({', '.join(params)})", "{"]
    body = emit_function_body(prog, precision, ins, outs, alias_safe=alias_safe)
    text = "\n".join([*head, *body, "}"]) + "\n"
    if not static:
        text = "#include <math.h>\n\n" + text
    return text


# ---------------------------------------------------------------------------------------------
# compilation helper


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("MRM_CODEGEN_CACHE")
    if root:
        return pathlib.Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache"
    return base / "mrm-codegen"


def compile_shared(sources: Mapping[str, str], name: str, *, cc: str | None = None,
                   flags: Sequence[str] = ("-std=c99", "-O2"), cache_dir: pathlib.Path | None = None
                   ) -> pathlib.Path:
    """Compile C ``sources`` (file name → text; ``.h`` files are only written) into a shared library.

    ``cc`` defaults to ``$CC`` or ``gcc``; the command is ``cc <flags> -fPIC -shared *.c -o lib -lm``.
    The result is cached under ``$MRM_CODEGEN_CACHE`` (default ``~/.cache/mrm-codegen``) by a hash of
    the compiler, flags, names and contents, and written atomically (safe for concurrent callers).
    Returns the path of the ``.so`` (load it with ``ctypes.CDLL``). Raises ``RuntimeError`` with the
    compiler output on failure.
    """
    if not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"bad library name {name!r}")
    compiler = cc or os.environ.get("CC") or "gcc"
    exe = shutil.which(compiler)
    if exe is None:
        raise RuntimeError(f"C compiler {compiler!r} not found")
    h = hashlib.sha256()
    for part in (compiler, "\0".join(flags)):
        h.update(part.encode() + b"\1")
    for fname in sorted(sources):
        h.update(fname.encode() + b"\0" + sources[fname].encode() + b"\1")
    out_dir = cache_dir or _cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}-{h.hexdigest()[:20]}.so"
    if target.exists():
        return target
    with tempfile.TemporaryDirectory(prefix="mrm-cc-") as tmp:
        tdir = pathlib.Path(tmp)
        c_files = []
        for fname in sorted(sources):
            p = tdir / fname
            p.write_text(sources[fname])
            if fname.endswith(".c"):
                c_files.append(str(p))
        tmp_lib = out_dir / f".{target.name}.{os.getpid()}.tmp"
        cmd = [exe, *flags, "-fPIC", "-shared", f"-I{tdir}", *c_files, "-o", str(tmp_lib), "-lm"]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise RuntimeError(f"compilation failed: {' '.join(cmd)}\n{res.stdout}{res.stderr}")
            os.replace(tmp_lib, target)
        finally:  # also on Ctrl-C: no half-written library is left in the cache
            tmp_lib.unlink(missing_ok=True)
    return target


# ---------------------------------------------------------------------------------------------
# the controller library: typed structs, status codes, flat API, CasADi ABI, build files

#: casadi_real of every CasADi entry point: CasADi (external, acados, S-functions) passes double, so the
#: float library converts at this boundary instead of exporting a float ABI that CasADi would misread
CASADI_REAL = "double"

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


def _wrap_comment(texts: Sequence[str], width: int = 104) -> list[str]:
    out: list[str] = []
    for t in texts:
        out += textwrap.wrap(ascii_text(t), width, initial_indent=" * ", subsequent_indent=" *   ",
                             break_on_hyphens=False)
    return out


def _chunks(items: Sequence[str], per_line: int, indent: str) -> list[str]:
    return [indent + ", ".join(items[k:k + per_line]) + ("," if k + per_line < len(items) else "")
            for k in range(0, len(items), per_line)]


class _Lib:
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
        if ([p.name for p in init.inputs] != ["meas", "ref", "params"]
                or init.port("state0").size != step.port("state").size):
            raise ValueError("init must be (meas, ref, params) -> state0")
        # divisors of step and init, and the guards of the saturation (71) and the tan clamp (13)
        self.positive = [c.index for c in contract.checked_params(step, init)]

    # -- names
    def t(self, what: str) -> str:
        return f"{self.p}{what}"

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

    def _abi_protos(self, fn: Function) -> list[str]:
        s = self.t(fn.name)
        r, i = CASADI_REAL, "long long int"
        inside = "" if self.ct == CASADI_REAL else f"; the law runs in {self.ct}"
        return [
            f"/* {fn.name}: CasADi ABI (casadi_real = {r}, casadi_int = {i}{inside}); returns 0 */",
            f"int {s}(const {r}** arg, {r}** res, {i}* iw, {r}* w, int mem);",
            f"{i} {s}_n_in(void);",
            f"{i} {s}_n_out(void);",
            f"const char* {s}_name_in({i} i);",
            f"const char* {s}_name_out({i} i);",
            f"const {i}* {s}_sparsity_in({i} i);",
            f"const {i}* {s}_sparsity_out({i} i);",
            f"int {s}_work({i}* sz_arg, {i}* sz_res, {i}* sz_iw, {i}* sz_w);",
            f"int {s}_work_bytes({i}* sz_arg, {i}* sz_res, {i}* sz_iw, {i}* sz_w);",
            f"void {s}_incref(void);",
            f"void {s}_decref(void);",
            f"int {s}_checkout(void);",
            f"void {s}_release(int mem);",
        ]

    def _eval_proto(self, fn: Function) -> str:
        ins, outs = _port_arg_names(fn)
        params = [f"const {self.ct}* {n}" for n in ins] + [f"{self.ct}* {n}" for n in outs]
        return f"void {self.t(fn.name)}_eval({', '.join(params)})"

    def params_initializer(self) -> list[str]:
        lits = [self.pr.literal(v) for v in self.default_params]
        return [f"#define {self.P}PARAMS_DEFAULT_INIT {{{{ \\"] + \
            [ln + " \\" for ln in _chunks(lits, 6, "    ")] + ["}}"]

    def header(self) -> str:
        step, P, p, ct = self.step, self.P, self.p, self.ct
        guard = f"{self.basename.upper()}_H"
        n_out = step.port("u").size + step.port("diag").size
        sizes = [("joints", step.port("u").size), ("params", self.ports["params"].size),
                 ("state", self.ports["state"].size), ("meas", self.ports["meas"].size),
                 ("ref", self.ports["ref"].size), ("u", step.port("u").size), ("diag", step.port("diag").size),
                 ("output", n_out)]
        pos_names = [self.ports["params"].signals[k].name for k in self.positive]
        L: list[str] = ["/*", f" * {self.basename}.h: the decentralized ACI controller ({ct} precision).", " *"]
        L += _wrap_comment(self.banner)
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
        L += _wrap_comment(["Parameters that must lie in [2^-40, 2^40] (divisors, and the guards u_max, tau_clamp): "
                            + ", ".join(pos_names) + "."])
        L += [
            " * Elsewhere the math is guarded in the generated code: the tan argument of (13) is clamped (E9),",
            " * |u| <= u_max (71), the identifier weights are projected onto ||w|| <= W_bar (42, A6).",
            " *",
            *contract.header_lines([s.name for s in self.ports["params"].signals], self.default_params,
                                   step.port("u").size, p),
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
        L += self._union("output", self.n("output"), [*step.port("u").signals, *step.port("diag").signals],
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

    def _sparsity_tables(self) -> tuple[list[str], dict[int, str]]:
        sizes = sorted({p.size for fn in self.functions for p in (*fn.inputs, *fn.outputs)})
        L, names = [], {}
        for n in sizes:
            name = f"{self.p}sp_{n}"
            names[n] = name
            vals = [str(n), "1", "0", str(n), *[str(k) for k in range(n)]]
            L.append(f"/* dense {n}x1 column: nrow, ncol, colind[0..ncol], row[0..nnz-1] */")
            L.append(f"static const long long int {name}[{len(vals)}] = {{")
            L += _chunks(vals, 16, "    ")
            L += ["};", ""]
        return L, names

    def _abi_doc(self) -> list[str]:
        if self.ct == CASADI_REAL:
            return [" * (written to w, so w needs sz_w elements)."]
        text = (f"(sz_w of _work is 0: w is not used). casadi_real is {CASADI_REAL} here too, as CasADi passes it: "
                f"each entry rounds its inputs to {self.ct} into a local array (on the stack, its size fixed "
                f"at generation), runs the {self.ct} code of {self.p}<f>_eval and widens the results to "
                f"{CASADI_REAL} (exactly), so it returns the {self.ct} law's values; see docs/embedded.md.")
        return textwrap.wrap(text, 100, initial_indent=" * ", subsequent_indent=" * ", break_on_hyphens=False)

    def _boundary_helpers(self) -> list[str]:
        """``narrow``/``widen`` of the float library's CasADi entries (none for the double library)."""
        if self.ct == CASADI_REAL:
            return []
        p, ct, r = self.p, self.ct, CASADI_REAL
        return [
            f"/* CasADi entry points: casadi_real is {r} at the boundary, the law runs in {ct}. narrow rounds",
            f" * n inputs to {ct} (a NULL input reads as zeros, CasADi's convention); widen converts n results",
            f" * back ({ct} to {r} is exact; a NULL result is not wanted). */",
            f"static void {p}narrow({ct}* dst, const {r}* src, int n)",
            "{",
            "    int k;",
            "    for (k = 0; k < n; ++k) {",
            f"        dst[k] = (src != 0) ? ({ct})src[k] : {self.pr.literal(0)};",
            "    }",
            "}",
            "",
            f"static void {p}widen({r}* dst, const {ct}* src, int n)",
            "{",
            "    int k;",
            "    for (k = 0; (dst != 0) && (k < n); ++k) {",
            f"        dst[k] = ({r})src[k];",
            "    }",
            "}",
            "",
        ]

    def _abi_call(self, fn: Function) -> tuple[list[str], str]:
        """Body of the CasADi entry and the value of sz_w (a C expression)."""
        s = self.t(fn.name)
        ins, outs = fn.inputs, fn.outputs
        if self.ct == CASADI_REAL:
            args = [f"arg[{k}] ? arg[{k}] : {self.p}zeros" for k in range(len(ins))]
            off = 0
            for k, port in enumerate(outs):
                args.append(f"res[{k}] ? res[{k}] : w + {off}")
                off += port.size
            return ["    (void)iw;", "    (void)mem;", f"    {s}_eval(" + ", ".join(args) + ");"], str(off)
        # float copies of the inputs, then of the outputs, in a local array: w is declared double, and
        # reading floats through it would break C's effective-type rule for a caller's double array
        offs, off = [], 0
        for port in (*ins, *outs):
            offs.append(off)
            off += port.size
        L = [f"    {self.ct} fw[{off}];  /* {self.ct} copies: inputs then outputs */",
             "    (void)iw;", "    (void)w;", "    (void)mem;"]
        at = [f"fw + {o}" if o else "fw" for o in offs]
        L += [f"    {self.p}narrow({at[k]}, arg[{k}], {port.size});" for k, port in enumerate(ins)]
        L.append(f"    {s}_eval(" + ", ".join(at) + ");")
        L += [f"    {self.p}widen(res[{k}], {at[len(ins) + k]}, {port.size});" for k, port in enumerate(outs)]
        return L, "0"

    def _abi(self, fn: Function, sp_names: Mapping[int, str]) -> list[str]:
        s, r, i = self.t(fn.name), CASADI_REAL, "long long int"
        ins, outs = fn.inputs, fn.outputs
        body, sz_w = self._abi_call(fn)
        L = [f"int {s}(const {r}** arg, {r}** res, {i}* iw, {r}* w, int mem)", "{", *body]
        L += ["    return 0;", "}", ""]
        L += [f"{i} {s}_n_in(void) {{ return {len(ins)}; }}", f"{i} {s}_n_out(void) {{ return {len(outs)}; }}", ""]
        for kind, ports in (("in", ins), ("out", outs)):
            L += [f"const char* {s}_name_{kind}({i} i)", "{", "    switch (i) {"]
            L += [f'    case {k}: return "{p.name}";' for k, p in enumerate(ports)]
            L += ["    default: return 0;", "    }", "}", ""]
            L += [f"const {i}* {s}_sparsity_{kind}({i} i)", "{", "    switch (i) {"]
            L += [f"    case {k}: return {sp_names[p.size]};" for k, p in enumerate(ports)]
            L += ["    default: return 0;", "    }", "}", ""]
        L += [f"int {s}_work({i}* sz_arg, {i}* sz_res, {i}* sz_iw, {i}* sz_w)", "{",
              f"    if (sz_arg) *sz_arg = {len(ins)};", f"    if (sz_res) *sz_res = {len(outs)};",
              "    if (sz_iw) *sz_iw = 0;", f"    if (sz_w) *sz_w = {sz_w};", "    return 0;", "}", ""]
        # the same sizes in bytes (CasADi's _work_bytes convention: each count times its element size)
        def times(n: int) -> str:
            return f"{n} * " if n != 1 else ""
        L += [f"int {s}_work_bytes({i}* sz_arg, {i}* sz_res, {i}* sz_iw, {i}* sz_w)", "{",
              f"    if (sz_arg) *sz_arg = {times(len(ins))}({i})sizeof(const {r}*);",
              f"    if (sz_res) *sz_res = {times(len(outs))}({i})sizeof({r}*);",
              "    if (sz_iw) *sz_iw = 0;", f"    if (sz_w) *sz_w = {sz_w} * ({i})sizeof({r});",
              "    return 0;", "}", ""]
        L += [f"void {s}_incref(void) {{}}", f"void {s}_decref(void) {{}}",
              f"int {s}_checkout(void) {{ return 0; }}", f"void {s}_release(int mem) {{ (void)mem; }}", ""]
        return L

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
            *_chunks(idx, 16, "    "),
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
        L += _wrap_comment(self.banner)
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
            ins, outs = _port_arg_names(fn)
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


def emit_main(step: Function, *, prefix: str, basename: str, amplitude: Sequence[float], offset: Sequence[float],
              period: float, n_steps: int = 8) -> str:
    """``main.c``: run the spec's reference trajectory through init + step for ``n_steps`` samples.

    The "plant" is ideal tracking (q_link = q_d, no torsion, tau_motor = the last command); the example
    shows the calling sequence, not closed-loop behaviour (that is ``mrm-codegen simulate``).
    """
    p, P = prefix, prefix.upper()
    n = step.port("u").size
    lit = CPrinter("double").literal
    L = ["/* main.c: example use of the generated controller (see " + basename + ".h); generated. */",
         "#include <math.h>", "#include <stdio.h>", "", f'#include "{basename}.h"', "",
         "/* the spec's reference (E23): q_d = offset + amplitude sin(2 pi t / period) */",
         f"static const double amplitude[{P}N_JOINTS] = {{{', '.join(lit(a) for a in amplitude)}}};",
         f"static const double offset[{P}N_JOINTS] = {{{', '.join(lit(o) for o in offset)}}};",
         f"static const double period = {lit(period)};", "",
         "static void reference(double t, double q[], double qd[], double qdd[])", "{",
         f"    const double w = {lit(2 * sp.pi)} / period;", "    int i;",
         f"    for (i = 0; i < {P}N_JOINTS; ++i) {{",
         "        q[i] = offset[i] + amplitude[i] * sin(w * t);",
         "        qd[i] = amplitude[i] * w * cos(w * t);",
         "        qdd[i] = -amplitude[i] * w * w * sin(w * t);",
         "    }", "}", "",
         "int main(void)", "{",
         f"    {p}params params;", f"    {p}state state;", f"    {p}meas meas;", f"    {p}ref ref;",
         f"    {p}output out;",
         f"    double q[{P}N_JOINTS], qd[{P}N_JOINTS], qdd[{P}N_JOINTS];",
         f"    double u_last[{P}N_JOINTS] = {{0.0}};",
         "    int k;", "    int status;", "",
         f"    {p}default_params(&params);",
         f"    for (k = 0; k < {n_steps}; ++k) {{",
         "        const double t = k * params.f.T;",
         "        reference(t, q, qd, qdd);"]
    for i in range(n):
        j = f"j{i + 1}_"
        L += [f"        ref.f.{j}q_d = q[{i}];", f"        ref.f.{j}qd_d = qd[{i}];",
              f"        ref.f.{j}qdd_d = qdd[{i}];", f"        meas.f.{j}q_link = q[{i}];",
              f"        meas.f.{j}theta_motor = params.f.{j}gear * q[{i}];",
              f"        meas.f.{j}tau_motor = u_last[{i}];"]
    L += ["        if (k == 0) {",
          f"            status = {p}aci_init(&params, &meas, &ref, &state);",
          f"            if (status != {P}OK) {{",
          f'                printf("init: %s\\n", {p}status_message(status));',
          "                return 1;", "            }", "        }",
          f"        status = {p}aci_step(&params, &state, &meas, &ref, &out);",
          f"        if (status != {P}OK) {{",
          f'            printf("step %d: %s\\n", k, {p}status_message(status));',
          "            return 1;", "        }",
          '        printf("t = %.6f s", t);']
    for i in range(n):
        L += [f"        u_last[{i}] = out.f.j{i + 1}_u;",
              f'        printf("  u{i + 1} = %+.6e Nm", out.f.j{i + 1}_u);']
    L += ['        printf("\\n");', "    }", "    return 0;", "}", ""]
    return "\n".join(L)


def _render(template: str, values: Mapping[str, str]) -> str:
    """``templates/<template>`` with every ``@KEY@`` replaced by ``values[KEY]`` (all keys must be used)."""
    text = resources.files("mrm_codegen.backends").joinpath("templates", template).read_text(encoding="utf-8")
    for key, value in values.items():
        if f"@{key}@" not in text:
            raise ValueError(f"{template}: no @{key}@")
        text = text.replace(f"@{key}@", value)
    left = re.findall(r"@[A-Z_]+@", text)
    if left:
        raise ValueError(f"{template}: no value for {sorted(set(left))}")
    return text


def emit_makefile(basenames: Sequence[str], single: str | None) -> str:
    """GNU make: ``make`` builds ``lib<first>.a`` (all precisions) and the example ``main``; ``make shared``
    builds ``lib<first>.so`` from position-independent objects (``*.pic.o``)."""
    rules = []
    for b in basenames:
        extra = " -Wdouble-promotion" if b == single else ""
        for obj, pic in ((f"{b}.o", ""), (f"{b}.pic.o", " -fPIC")):
            rules += [f"{obj}: {b}.c {b}.h", f"\t$(CC) $(CFLAGS){extra}{pic} -c {b}.c -o $@", ""]
    return _render("Makefile.in", {
        "NAME": basenames[0],
        "OBJS": " ".join(f"{b}.o" for b in basenames),
        "PIC_OBJS": " ".join(f"{b}.pic.o" for b in basenames),
        "OBJECT_RULES": "\n".join(rules),
    })


def emit_cmake(basenames: Sequence[str], single: str | None) -> str:
    """CMake package: static target ``<first>::<first>``, shared ``<first>::<first>_shared``, the example
    behind an option, ``install()`` with an exported target and ``<first>Config.cmake``."""
    name = basenames[0]
    options = ""
    if single:
        options = ('if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")\n'
                   f"  set_source_files_properties({single}.c PROPERTIES COMPILE_OPTIONS -Wdouble-promotion)\n"
                   "endif()\n")
    return _render("CMakeLists.txt.in", {
        "NAME": name,
        "UPPER": name.upper(),
        "SOURCES": " ".join(f"{b}.c" for b in basenames),
        "HEADERS": " ".join(f"{b}.h" for b in basenames),
        "SOURCE_OPTIONS": options,
    })
