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
import shutil
import subprocess
import tempfile
import unicodedata
from collections.abc import Mapping, Sequence

import sympy as sp
from sympy.printing.c import C99CodePrinter

from mrm_codegen.backends.printing import ArithmeticMixin, format_literal
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.symbolic.ir import Function

_UNARY = {"exp": "exp", "tan": "tan", "atan": "atan", "tanh": "tanh", "sqrt": "sqrt", "sin": "sin",
          "cos": "cos", "log": "log", "pow": "pow", "fabs": "fabs", "fmin": "fmin", "fmax": "fmax"}

_GREEK = {"α": "alpha", "β": "beta", "γ": "gamma", "δ": "delta", "Δ": "Delta", "ε": "eps", "η": "eta",
          "θ": "theta", "λ": "lambda", "μ": "mu", "ν": "nu", "ξ": "xi", "Ξ": "Xi", "π": "pi", "ρ": "rho",
          "σ": "sigma", "τ": "tau", "φ": "phi", "ψ": "psi", "ω": "omega", "∇": "nabla", "∂": "d", "²": "^2",
          "≈": "~", "→": "->", "←": "<-", "±": "+-", "≤": "<=", "≥": ">=", "−": "-", "·": "*", "×": "x",
          "…": "...", "ᵀ": "^T", "⁻¹": "^-1", "⁺": "+", "‖": "||", "—": "-", "–": "-"}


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
        super().__init__({"strict": False})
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
                       indent: str = "    ") -> list[str]:
    """Statements of the function: loads, ``const`` steps with equation comments, stores."""
    pr = CPrinter(precision)
    ct = pr.ctype
    fn = prog.fn
    lines: list[str] = []
    used_in = {ld.port for ld in prog.loads}
    for k, name in enumerate(in_names):
        if k not in used_in:
            lines.append(f"{indent}(void){name};  /* not needed by this function */")
    for ld in prog.loads:
        sig = fn.inputs[ld.port].signals[ld.index]
        lines.append(f"{indent}const {ct} {ld.name} = {in_names[ld.port]}[{ld.index}];  "
                     f"{_comment(f'{sig.unit}: {sig.meaning}')}")
    for s in prog.steps:
        tag = " ".join(t for t in (s.equation, s.note) if t)
        lines.append(f"{indent}const {ct} {s.name} = {pr.doprint(s.expr)};  {_comment(tag)}")
    for st in prog.stores:
        lines.append(f"{indent}{out_names[st.port]}[{st.index}] = {pr.doprint(st.value)};")
    return [ln.rstrip() for ln in lines]


def function_doc(fn: Function, prefix: str = " * ") -> list[str]:
    lines = [f"{prefix}{ascii_text(fn.description)}", f"{prefix}Implements {', '.join(fn.equations)}."]
    for kind, ports in (("in ", fn.inputs), ("out", fn.outputs)):
        for p in ports:
            lines.append(f"{prefix}{kind} {p.name}[{p.size}]: {ascii_text(p.description)}")
    return lines


def emit_c_core(fn: Function, symbol: str, precision: str = "double", *, static: bool = False,
                program: Program | None = None) -> str:
    """A self-contained C99 function for ``fn`` needing only ``math.h``.

    Signature ``void <symbol>(const double* in0, …, double* out0, …)``: one pointer per port in port
    order (parameter names are the port names when unambiguous), ``float`` for ``precision="single"``.
    Element ``k`` of a port is ``port.signals[k]`` (names, units and meanings in the IR/manifest).
    Every output is computed before the first store, so outputs may alias inputs. The function is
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
    body = emit_function_body(prog, precision, ins, outs)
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
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            tmp_lib.unlink(missing_ok=True)
            raise RuntimeError(f"compilation failed: {' '.join(cmd)}\n{res.stdout}{res.stderr}")
        os.replace(tmp_lib, target)
    return target
