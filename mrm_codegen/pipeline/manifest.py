"""``manifest.json``: the interface of the generated folder, rendered from the :class:`~.interface.Interface` —
functions, ports, signals with units and meanings, the libraries' names, the flat API, the checked
parameters, the error budgets and every file's sha256 (docs/embedded.md reads it)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

from mrm_codegen import __version__
from mrm_codegen.backends import c, contract
from mrm_codegen.backends.c import math_kernels, prepared
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.pipeline import build
from mrm_codegen.pipeline.budgets import BUDGET_SAMPLES, BUDGET_SEED, NUMPY_PREFIX, budget_summary
from mrm_codegen.pipeline.interface import Interface

#: the C library's file name and function prefix per precision, and the NumPy module's file name
BASENAME = c.LIBRARY_NAMES[Precision.DOUBLE][0]
PREFIX = {prec: prefix for prec, (_, prefix) in c.LIBRARY_NAMES.items()}
FILE_BASE = {prec: base for prec, (base, _) in c.LIBRARY_NAMES.items()}


def _port_json(port, budgets: list[dict] | None = None) -> dict:
    signals = []
    for j, s in enumerate(port.signals):
        d = {"name": s.name, "unit": s.unit, "meaning": s.meaning}
        if budgets:
            d["error_budget"] = budgets[j]
        signals.append(d)
    return {"name": port.name, "size": port.size, "description": port.description, "signals": signals}


def manifest_bytes(iface: Interface, files: Mapping[str, bytes], budgets: Mapping[str, list[list[dict]]], *,
                   spec_file: str, sha: str, shipped: bool, target: dict[str, Any] | None) -> bytes:
    """The manifest of ``files`` (every other generated file, by its path): ``budgets`` per function
    (:func:`~.budgets.error_budgets`), the spec file's name and sha256, whether it is the shipped default, and the
    ``--target`` entry (None for the host)."""
    spec, precs, math = iface.spec, list(iface.options.precisions), iface.options.math
    st, step, init, fns, checked = iface.structure, iface.step, iface.init, iface.functions, iface.checked
    programs = build.programs(st)
    bases = [FILE_BASE[p] for p in precs]
    manifest = {
        "generator": {"name": "mrm-codegen", "version": __version__},
        "spec": {"name": spec.meta.name, "file": spec_file, "shipped_default": shipped, "sha256": sha,
                 **({"urdf": spec.urdf_chain.record()} if spec.urdf_chain is not None else {})},
        "precisions": precs,
        "c": {
            "standard": "C99, #include <math.h> and <stdint.h> only; no heap, no mutable globals, no VLAs; reentrant",
            "libraries": {p: {"header": f"c/{FILE_BASE[p]}.h", "source": f"c/{FILE_BASE[p]}.c",
                              "prefix": PREFIX[p], "real": p.c_type}
                          for p in precs},
            "build": {"make": "c/Makefile", "cmake": "c/CMakeLists.txt", "example": "c/main.c",
                      "static_library": f"lib{bases[0]}.a", "shared_library": f"lib{bases[0]}.so",
                      "cmake_package": bases[0],
                      "cmake_targets": {"static": f"{bases[0]}::{bases[0]}",
                                        "shared": f"{bases[0]}::{bases[0]}_shared"},
                      "docs": "docs/embedded.md of mrm-codegen"},
            "flat_api": {"default_params": "<prefix>default_params", "check_params": "<prefix>check_params",
                         "init": "<prefix>aci_init", "step": "<prefix>aci_step",
                         "status_message": "<prefix>status_message", **prepared.FLAT_API,
                         "structs": ["<prefix>params", "<prefix>state", "<prefix>meas", "<prefix>ref",
                                     "<prefix>output", "<prefix>prepared"]},
            "prepared": prepared.manifest_entry(build.prepared_split(st), NUMPY_PREFIX),
            "status_codes": [{"value": v, "name": f"<PREFIX>{s}", "meaning": m} for v, s, m in c.STATUS_CODES],
            # the one list the generated check_params holds to divisor_params_range (else ERR_PARAMS)
            "divisor_params": [cp.name for cp in checked],
            "divisor_params_range": list(contract.DIVISOR_RANGE),
            "divisor_params_why": {cp.name: cp.why for cp in checked},
            "casadi_abi": {"casadi_real": {p: c.CASADI_REAL for p in precs},
                           "computes_in": {p: p.c_type for p in precs},
                           "conversion": "where computes_in differs from casadi_real, each entry rounds its inputs "
                                         "to computes_in in a local array and widens the results back (exactly), "
                                         "so it returns that library's values; it does not use w (sz_w = 0)",
                           "casadi_int": "long long int",
                           "functions": "<prefix><name> with _n_in, _n_out, _name_in, _name_out, _sparsity_in, "
                                        "_sparsity_out, _work, _work_bytes, _incref, _decref, _checkout, "
                                        "_release"},
        },
        "numpy": {"module": f"numpy/{BASENAME}.py", "prefix": NUMPY_PREFIX, "default_params": "DEFAULT_PARAMS",
                  "param_names": "PARAM_NAMES", "param_index": "PARAM_INDEX"},
        "error_budget": {
            "method": "per output signal, absolute, in the signal's unit: a budget for the error "
                      "|library(fl(x), fl(p)) - exact math(x, p)|, where x are the exact inputs, p the spec's "
                      "parameters (the library's default_params) and fl the rounding to the library's "
                      "precision: the float library is fed the float roundings of the exact values (that "
                      "rounding is part of the budget), the double library takes its doubles exactly. "
                      "*_bound: an upper bound over the whole input contract (mrm_codegen.backends.contract."
                      "INPUTS for meas/ref), given only to signals that depend on nothing else; computed by "
                      "mrm_codegen.backends.budget: interval rounding-error analysis in mean-value form "
                      "(no term dropped) maximised by branch and bound over the contract box "
                      "(mrm_codegen.backends.box_bound), assuming IEEE "
                      "round to nearest and libm exp/tan/atan/tanh within 4 ulp. *_sampled: the largest "
                      "such bound at the samples below: an estimate, NOT a bound over the inputs (the signal "
                      "depends on the state, which the contract admits with any finite value, or on a "
                      "component's internal inputs). Both rounded up to two digits. single_measured: "
                      "|generated NumPy in float32 - in float64| at the samples and at the worst points of "
                      "the bounds (float64 elementary functions rounded to float, so it does not depend on "
                      "the machine). docs/accuracy.md explains it.",
            "samples": BUDGET_SAMPLES, "seed": BUDGET_SEED,
            "inputs": "mrm_codegen.pipeline.inputs.sample_inputs: physical_inputs at the spec's parameters "
                      "(joint 1 for the component laws)",
            "summary": {},
        },
        "functions": [],
        "files": {},
    }
    if target is not None:
        manifest["target"] = target
    for fn in fns:
        b = budgets[fn.name]
        manifest["functions"].append({
            "name": fn.name,
            "description": fn.description,
            "equations": list(fn.equations),
            "c_symbol": {p: PREFIX[p] + fn.name for p in precs},
            "c_eval": {p: PREFIX[p] + fn.name + "_eval" for p in precs},
            "numpy_name": NUMPY_PREFIX + fn.name,
            "inputs": [_port_json(p) for p in fn.inputs],
            "outputs": [_port_json(p, b[k]) for k, p in enumerate(fn.outputs)],
            "transcendental_calls": programs[fn.name].transcendental_calls(),
        })
    if math is MathLib.KERNELS:
        manifest["c"]["math"] = math_kernels.manifest_entry(precs)
        manifest["error_budget"]["method"] = manifest["error_budget"]["method"].replace(
            math_kernels.BUDGET_FUNCTIONS[MathLib.LIBM], math_kernels.BUDGET_FUNCTIONS[MathLib.KERNELS])
    manifest["error_budget"]["summary"] = {
        fn.name: {port.name: budget_summary(budgets[fn.name][k]) for k, port in enumerate(fn.outputs)}
        for fn in (step, init)}
    manifest["files"] = {name: hashlib.sha256(files[name]).hexdigest() for name in sorted(files)}
    return (json.dumps(manifest, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
