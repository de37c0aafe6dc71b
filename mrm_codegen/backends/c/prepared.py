"""The prepared step of the controller library: ``<prefix>aci_prepare`` and ``<prefix>aci_step_prepared``.

``prepare`` runs ``check_params``, evaluates the step's params-only values
(:func:`mrm_codegen.backends.prepare.split`) into a ``<prefix>prepared`` struct and writes a checksum of
the params it read; ``step_prepared`` recomputes the checksum before anything else and refuses a
``prepared`` that does not match the params it is given (``ERR_STALE_PREPARED``, state unchanged), so a
gain changed without re-preparing cannot run silently. The checksum and its guarantee:
``templates/prepared.c.in``; the use and cost: docs/embedded.md, "The prepared step".
"""

from __future__ import annotations

from mrm_codegen.backends.c.printer import CPrinter, emit_function_body, function_doc, port_arg_names
from mrm_codegen.backends.c.text import render, render_lines
from mrm_codegen.backends.prepare import PREPARED, Split

#: the checksum's word type, offset basis and prime per precision (FNV-1a, 64-bit for the double
#: library; 32-bit for float, whose parameters are 32-bit words and whose targets have no fast 64-bit multiply)
#: (plain u-suffixed constants: C99 gives them the first unsigned type they fit, and MISRA 7.2 asks for the u)
_FNV = {"double": ("uint64_t", "64", "14695981039346656037u", "1099511628211u"),
        "single": ("uint32_t", "32", "2166136261u", "16777619u")}


#: the prepared step's flat-API functions in manifest.json's ``c.flat_api``
FLAT_API = {"prepare": "<prefix>aci_prepare", "step_prepared": "<prefix>aci_step_prepared"}


def manifest_entry(cut: Split, numpy_prefix: str) -> dict:
    """The prepared step in ``manifest.json`` (``c.prepared``): its functions, checksum, budget and fields,
    each field with the params elements it is computed from."""
    deps = cut.depends_on()
    return {"c_eval": {"prepare": "<prefix>prepare_eval", "step_prepared": "<prefix>step_prepared_eval"},
            "numpy": {"prepare": numpy_prefix + cut.prepare.fn.name,
                      "step_prepared": numpy_prefix + cut.step_prepared.fn.name},
            "checksum": "rounds h = rotl((h ^ w) * FNV prime, half the width) from FNV-1a's offset basis over every "
                        "params element's IEEE bits (64-bit words in double, 32-bit in float), in four lanes "
                        "(element k in lane k % 4) combined by four more rounds; written by aci_prepare, compared "
                        "first by aci_step_prepared (else ERR_STALE_PREPARED)",
            "error_budget": "that of step: step_prepared after prepare performs the step's operations in its order",
            "fields": [{"name": f.name, "meaning": f.meaning, "params": sorted(deps[f.name])} for f in cut.fields]}


class PreparedMixin:
    """The prepared step's header and source parts (mixed into the library's text builder, which sets these)."""

    p: str
    P: str
    ct: str
    pr: CPrinter
    precision: str
    kernels: dict[str, str]
    split: Split
    # also from the library builder: t(), _union(), _eval_proto(), eval_args()

    def _prepared_values(self) -> dict[str, str]:
        ut, bits, basis, prime = _FNV[self.precision]
        return {"P": self.p, "PU": self.P, "CT": self.ct, "UT": ut, "UBITS": bits, "BASIS": basis, "PRIME": prime,
                "HALF": str(int(bits) // 2)}

    def prepared_size(self) -> tuple[str, int]:
        return f"{self.P}N_PREPARED", len(self.split.fields)

    def prepared_types(self) -> list[str]:
        """Header: the prepared values union and the prepared struct."""
        macro = self.prepared_size()[0]
        values = self._union("prepared_values", macro, self.split.fields,
                             f"{self.split.prepare.fn.port(PREPARED).description} (the values, by name)")
        v = self._prepared_values()
        return render_lines("prepared.h.in", {"P": v["P"], "UT": v["UT"], "UBITS": v["UBITS"], "VALUES": values})

    def prepared_protos(self) -> list[str]:
        """Header: the flat API of the prepared step and its two eval functions."""
        p, P = self.p, self.P
        lines = [
            f"/* {P}OK, or {P}ERR_NULL / {P}ERR_PARAMS (check_params): the step's params-only values into",
            " * prepared, with the checksum of params; on refusal prepared is made stale for params. */",
            f"int {p}aci_prepare(const {p}params* params, {p}prepared* prepared);",
            f"/* {p}aci_step with the params-only values read from prepared: {P}ERR_STALE_PREPARED (state",
            " * unchanged, out zeroed) unless prepared was made by aci_prepare from params equal bit for bit. */",
            f"int {p}aci_step_prepared(const {p}params* params, const {p}prepared* prepared, {p}state* state,",
            f"    const {p}meas* meas, const {p}ref* ref, {p}output* out);", ""]
        for prog in (self.split.prepare, self.split.step_prepared):
            lines += ["/*", *function_doc(prog.fn), " */", self._eval_proto(prog.fn) + ";", ""]
        return lines

    def prepared_source(self) -> list[str]:
        """Source: the checksum, the two eval functions and the flat API."""
        functions: list[str] = []
        for prog in (self.split.prepare, self.split.step_prepared):
            ins, outs = port_arg_names(prog.fn)
            functions += ["/*", *function_doc(prog.fn), " */", self._eval_proto(prog.fn), "{",
                          *emit_function_body(prog, self.precision, ins, outs, alias_safe=False,
                                              kernels=self.kernels),
                          "}", ""]
        v = self._prepared_values()
        return render("prepared.c.in", {
            **v, "UT_ZERO": f"({v['UT']})0", "FUNCTIONS": functions,
            "PREPARE_ARGS": self.eval_args(self.split.prepare.fn),
            "STEP_PREPARED_ARGS": self.eval_args(self.split.step_prepared.fn, break_before_last=True),
        }).removesuffix("\n").split("\n")
