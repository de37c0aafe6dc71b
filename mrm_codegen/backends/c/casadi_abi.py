"""The CasADi ABI of the controller library: ``<f>(arg, res, iw, w, mem)`` and its query functions.

Every generated function is also exported the way CasADi's ``CodeGenerator`` exports one (dense
column vectors in compressed-column sparsity), so CasADi ``external``, acados and S-function wrappers
call the generated law directly. The float library keeps ``casadi_real`` double at this boundary.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence

from mrm_codegen.backends.c.printer import CPrinter
from mrm_codegen.backends.c.text import chunks, render_lines
from mrm_codegen.symbolic.ir import Function

#: casadi_real of every CasADi entry point: CasADi (external, acados, S-functions) passes double, so the
#: float library converts at this boundary instead of exporting a float ABI that CasADi would misread
CASADI_REAL = "double"
#: casadi_int, as CasADi's generated code declares it
CASADI_INT = "long long int"


class CasadiAbiMixin:
    """CasADi entry points of one precision's library (mixed into its text builder, which sets these)."""

    p: str  # the symbol prefix
    ct: str  # the C type of the law
    pr: CPrinter
    functions: Sequence[Function]

    def t(self, what: str) -> str:
        return f"{self.p}{what}"

    def _abi_protos(self, fn: Function) -> list[str]:
        inside = "" if self.ct == CASADI_REAL else f"; the law runs in {self.ct}"
        return render_lines("casadi_abi.h.in", {"NAME": fn.name, "S": self.t(fn.name), "R": CASADI_REAL,
                                                "I": CASADI_INT, "INSIDE": inside})

    def _sparsity_tables(self) -> tuple[list[str], dict[int, str]]:
        sizes = sorted({p.size for fn in self.functions for p in (*fn.inputs, *fn.outputs)})
        L, names = [], {}
        for n in sizes:
            name = f"{self.p}sp_{n}"
            names[n] = name
            vals = [str(n), "1", "0", str(n), *[str(k) for k in range(n)]]
            L.append(f"/* dense {n}x1 column: nrow, ncol, colind[0..ncol], row[0..nnz-1] */")
            L.append(f"static const {CASADI_INT} {name}[{len(vals)}] = {{")
            L += chunks(vals, 16, "    ")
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
        return render_lines("casadi_boundary.c.in", {"P": self.p, "CT": self.ct, "R": CASADI_REAL,
                                                     "ZERO": self.pr.literal(0)})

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
        ins, outs = fn.inputs, fn.outputs
        body, sz_w = self._abi_call(fn)

        # _work_bytes gives the sizes of _work in bytes (CasADi's convention: each count times its element size)
        def times(n: int) -> str:
            return f"{n} * " if n != 1 else ""
        return render_lines("casadi_abi.c.in", {
            "S": self.t(fn.name), "R": CASADI_REAL, "I": CASADI_INT, "BODY": body,
            "N_IN": str(len(ins)), "N_OUT": str(len(outs)), "SZ_W": sz_w,
            "NAMES_IN": [f'    case {k}: return "{p.name}";' for k, p in enumerate(ins)],
            "NAMES_OUT": [f'    case {k}: return "{p.name}";' for k, p in enumerate(outs)],
            "SPARSITY_IN": [f"    case {k}: return {sp_names[p.size]};" for k, p in enumerate(ins)],
            "SPARSITY_OUT": [f"    case {k}: return {sp_names[p.size]};" for k, p in enumerate(outs)],
            "ARG_BYTES": times(len(ins)), "RES_BYTES": times(len(outs)),
        })
