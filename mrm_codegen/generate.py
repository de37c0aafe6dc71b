"""``mrm-codegen generate``: C and NumPy code plus ``manifest.json`` from a spec.

Output layout (``--out``, default ``generated/``)::

    c/mrm_aci.h, c/mrm_aci.c            double precision (prefix mrm_)
    c/mrm_aci_f32.h, c/mrm_aci_f32.c    single precision (prefix mrm_f32_), with --precision single|both
    c/main.c, c/Makefile, c/CMakeLists.txt
    numpy/mrm_aci.py                    pure NumPy, same function names and input order as the C ABI
    manifest.json                       the interface: functions, ports, signals, units, hashes, error budgets

Byte-for-byte reproducible: no timestamps or absolute paths, every collection in a fixed order, every
number printed round-trip. Written atomically: everything goes to a temporary folder next to
``--out`` which then replaces it; on failure the previous output is left untouched.
"""

from __future__ import annotations

import hashlib
import json
import sys
import types
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mrm_codegen import __version__, output
from mrm_codegen.backends import accuracy, box_bound, budget, c, contract, cross
from mrm_codegen.backends.c import math_kernels, prepared, targets
from mrm_codegen.backends.c.build_system import build_system_files
from mrm_codegen.backends.schedule import Program
from mrm_codegen.errors import UserError
from mrm_codegen.options import MathLib, Options, Precision
from mrm_codegen.pipeline import build, inputs
from mrm_codegen.spec import shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values
from mrm_codegen.validation import load_valid_spec

BASENAME = c.LIBRARY_NAMES[Precision.DOUBLE][0]
PREFIX = {prec: prefix for prec, (_, prefix) in c.LIBRARY_NAMES.items()}
FILE_BASE = {prec: base for prec, (base, _) in c.LIBRARY_NAMES.items()}
NUMPY_PREFIX = "mrm_"
#: samples of the error-budget estimate (fixed seed: the manifest must not change between runs)
BUDGET_SAMPLES = 256
BUDGET_SEED = 20240613


def _sig2(x: float) -> float:
    """Two significant digits: the budgets are estimates, and fewer digits keep them machine-stable."""
    return float(f"{x:.2g}")


def error_budgets(fns: list[Function], programs: Mapping[str, Program], spec: Spec, module: types.ModuleType,
                  single: bool, params: list[float] | None = None, math: MathLib = MathLib.LIBM
                  ) -> dict[str, list[list[dict]]]:
    """Per function, output port and signal: the rounding-error budget of each precision and the
    float32 error measured by running the generated NumPy code in float32 against float64.

    A signal whose every input the contract declares (:func:`inputs.declared_inputs`: meas/ref ranges,
    the spec's parameters) gets ``double_bound``/``single_bound``, a bound over the whole contract
    (:func:`box_bound.bound_over_box`). Any other signal (it depends on the state, which the contract
    admits with any finite value, or on a component's internal inputs) gets ``double_sampled``/
    ``single_sampled``: the largest bound at ``BUDGET_SAMPLES`` physical inputs (:func:`inputs.sample_inputs`,
    fixed seed) — an estimate, not a bound. Bounds and estimates are rounded up to two digits;
    ``single_measured`` (to nearest) is measured at those samples and at the worst points of the bounds.
    ``math``: the C's exp (libm, or the kernel whose proven bound then enters the bounds).
    """
    pv = list(params) if params is not None else param_values(spec)
    rng = np.random.default_rng(BUDGET_SEED)
    precs = [(Precision.DOUBLE, accuracy.U_DOUBLE)] + ([(Precision.SINGLE, accuracy.U_SINGLE)] if single else [])
    out: dict[str, list[list[dict]]] = {}
    for fn in fns:
        draws = rng.random((BUDGET_SAMPLES, inputs.n_draws(fn)))
        ins = inputs.sample_inputs(fn, spec, draws, pv)
        decl = inputs.declared_inputs(fn, spec, pv)
        sampled = {name: budget.point_bounds(fn, ins, u, math=math) for name, u in precs}
        where = {sym: (p, k) for p, port in enumerate(fn.inputs) for k, sym in enumerate(port.values)}
        worst: list[list[np.ndarray]] = []  # inputs at the worst points of the single bounds
        ports = []
        for k, port in enumerate(fn.outputs):
            entries = []
            for j, expr in enumerate(port.values):
                e: dict[str, float] = {}
                if budget.dependencies(fn, expr) <= set(decl):
                    for name, u in precs:
                        r = box_bound.bound_over_box(fn, expr, decl, u, math_mode=math)
                        e[f"{name}_bound"] = budget.round_up(r.bound)
                        if name is Precision.SINGLE and r.best_point:
                            x = [a[:1].copy() for a in ins]
                            for sym, v in r.best_point.items():
                                x[where[sym][0]][0, where[sym][1]] = v
                            worst.append(x)
                else:
                    for name, _ in precs:
                        e[f"{name}_sampled"] = budget.round_up(float(np.max(sampled[name][k][:, j])))
                entries.append(e)
            ports.append(entries)
        if single:
            err = _float32_error(module, fn, ins)
            err_worst = _float32_error(module, fn, [np.concatenate([w[p] for w in worst]) for p in range(len(ins))]
                                       ) if worst else None
            for k, entries in enumerate(ports):
                for j, e in enumerate(entries):
                    # the worst points put contract inputs next to sample 0's state: measured only where
                    # the signal does not depend on the state
                    both = err_worst is not None and "single_bound" in e
                    e["single_measured"] = _sig2(max(err[k][j], err_worst[k][j]) if both else err[k][j])
        out[fn.name] = ports
    return out


def _float32_error(module: types.ModuleType, fn: Function, ins: list[np.ndarray]) -> list[list[float]]:
    """max |generated NumPy in float32 - in float64| per output signal over a batch of inputs."""
    f = getattr(module, NUMPY_PREFIX + fn.name)
    module.np = _Float64Libm()  # type: ignore[attr-defined]
    with np.errstate(all="ignore"):
        r64 = f(*ins)
        r32 = f(*[a.astype(np.float32) for a in ins], dtype=np.float32)
    return [[float(v) for v in np.max(np.abs(x32.astype(np.float64) - x64), axis=0)]
            for x32, x64 in zip(r32, r64, strict=True)]


def _budget_summary(entries: list[dict]) -> dict[str, float]:
    """Largest budget of a port's signals per key; a "_bound" only if every signal has one (a maximum
    that includes an estimate is an estimate)."""
    summary: dict[str, float] = {}
    for name in Precision:
        vals = [e.get(f"{name}_bound", e.get(f"{name}_sampled")) for e in entries]
        if None in vals:
            continue
        kind = "bound" if all(f"{name}_bound" in e for e in entries) else "sampled"
        summary[f"{name}_{kind}"] = max(vals)
    if all("single_measured" in e for e in entries):
        summary["single_measured"] = max(e["single_measured"] for e in entries)
    return summary


class _Float64Libm:
    """``np`` for the float32 measurement: elementary functions evaluated in float64 and rounded to the
    argument's precision (machine-independent, unlike NumPy's float32 SIMD loops); all else is NumPy."""

    _WRAPPED = ("exp", "tan", "arctan", "tanh", "sin", "cos", "log")

    def __getattr__(self, name: str):
        f = getattr(np, name)
        if name not in self._WRAPPED:
            return f

        def wrapped(x):
            x = np.asarray(x)
            return f(x.astype(np.float64)).astype(x.dtype)

        return wrapped


def _port_json(port, budgets: list[dict] | None = None) -> dict:
    signals = []
    for j, s in enumerate(port.signals):
        d = {"name": s.name, "unit": s.unit, "meaning": s.meaning}
        if budgets:
            d["error_budget"] = budgets[j]
        signals.append(d)
    return {"name": port.name, "size": port.size, "description": port.description, "signals": signals}


def _target(opts: Options) -> targets.Target | None:
    t = targets.TARGETS[opts.target]
    if t is not None and not set(t.precisions) & set(opts.precisions):
        raise UserError(f"--target {opts.target} runs the {' or '.join(t.precisions)} library only: expected "
                        f"--precision {'single or both' if t.precisions == (Precision.SINGLE,) else 'any'}")
    return t


def build_files(spec: Spec, spec_file: Path, precision: str | Precision, shipped: bool, target: str = "host",
                math: str | MathLib = MathLib.LIBM) -> dict[str, bytes]:
    """:func:`files_for` the options' spellings (or members), parsed here once."""
    return files_for(spec, spec_file, Options.parse(precision, math, target, both=True), shipped)


def files_for(spec: Spec, spec_file: Path, opts: Options, shipped: bool) -> dict[str, bytes]:
    """Every generated file (relative path → bytes), manifest included; ``opts.target`` adds its build files
    (:mod:`mrm_codegen.backends.c.targets`) and a ``target`` entry to the manifest; ``opts.math`` kernels
    has the C call the generated exp kernel (``c.MATH_MODES``) and adds a ``c.math`` entry to the manifest."""
    precs, math = list(opts.precisions), opts.math
    tgt = _target(opts)
    st = Structure.from_spec(spec)
    init, step = build.controller_functions(st)
    fns = build.library_functions(st)
    programs = build.programs(st)
    defaults = param_values(spec)
    checked = build.checked_params(st)
    sha = spec_sha256(spec_file)
    banner = [f"Generated by mrm-codegen {__version__} from spec '{spec.meta.name}' ({spec_file.name}, "
              f"sha256 {sha[:16]}...). Do not edit; regenerate with `mrm-codegen generate`."]
    files: dict[str, str] = {}
    for prec in precs:
        lib = build.controller_library(st, defaults, prec, banner, degraded=inputs.degraded_rule(spec), math=math)
        files.update({f"c/{name}": text for name, text in lib.items()})
    first = precs[0]
    files["c/main.c"] = c.emit_main(step, prefix=PREFIX[first], basename=FILE_BASE[first],
                                    amplitude=spec.reference.amplitude, offset=spec.reference.offset,
                                    period=spec.reference.period)
    bases = [FILE_BASE[p] for p in precs]
    files.update(build_system_files(precs, tgt))
    np_text = build.numpy_module(st, NUMPY_PREFIX, banner, defaults)
    files[f"numpy/{BASENAME}.py"] = np_text

    module = types.ModuleType(f"_{BASENAME}_budget")
    exec(compile(np_text, f"numpy/{BASENAME}.py", "exec"), module.__dict__)  # noqa: S102 - our own output
    budgets = error_budgets(fns, programs, spec, module, opts.has_single, defaults, math)

    data = {name: text.encode("utf-8") for name, text in files.items()}
    manifest = {
        "generator": {"name": "mrm-codegen", "version": __version__},
        "spec": {"name": spec.meta.name, "file": spec_file.name, "shipped_default": shipped, "sha256": sha,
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
        "numpy": {"module": f"numpy/{BASENAME}.py", "prefix": NUMPY_PREFIX, "default_params": "DEFAULT_PARAMS"},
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
    if tgt is not None:
        manifest["target"] = targets.target_manifest(tgt, [(p, FILE_BASE[p]) for p in precs])
        manifest["target"].update(_target_resources(tgt, spec, step, files, precs))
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
        fn.name: {port.name: _budget_summary(budgets[fn.name][k]) for k, port in enumerate(fn.outputs)}
        for fn in (step, init)}
    manifest["files"] = {name: hashlib.sha256(data[name]).hexdigest() for name in sorted(data)}
    data["manifest.json"] = (json.dumps(manifest, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
    return data


def _target_resources(t: targets.Target, spec: Spec, step: Function, files: Mapping[str, str],
                      precs: list[Precision]) -> dict[str, object]:
    """The manifest's resource fields of ``t``. With the cross toolchain, newlib and QEMU installed:
    ``resources_status`` "measured" and ``resources``, the report of each library the target runs
    (backends/resources.py; instructions per step counted over the spec's reference with ideal tracking).
    Else "not measured" and ``resources_not_measured`` naming the missing tool; every other generated byte
    is the same either way, so one machine can generate for another."""
    from mrm_codegen.backends import resources
    from mrm_codegen.backends.c.firmware import ideal_tracking_inputs

    missing = cross.missing_for_measurement(f"--target {t.name}: resource report not measured")
    if missing is not None:
        return {"resources_status": "not measured", "resources_not_measured": cross.not_measured_entry(t, missing)}
    meas, ref = ideal_tracking_inputs(step, spec.reference.amplitude, spec.reference.offset, spec.reference.period,
                                      spec.model.gear, spec.controller.sample_period, resources.COUNT_STEPS)
    sources = {name.removeprefix("c/"): text for name, text in files.items()
               if name.startswith("c/") and name.endswith((".c", ".h"))}
    libs = [(FILE_BASE[p], PREFIX[p], p.c_type) for p in precs if p in t.precisions]
    sizes = {name: step.port(name).size for name in ("state", "u", "diag")}
    return {"resources_status": "measured", "resources": resources.target_resources(
        t, sources, libs, sizes, meas, ref, spec.controller.sample_period)}


# ---------------------------------------------------------------------------------------------
# atomic output


#: the record of what ``generate`` wrote: manifest.json's ``files`` (sha256 of every other file)
RECORD = output.RECORDS["generate"]


def write_atomic(out: Path, files: Mapping[str, bytes], shown: str) -> None:
    def fill(stage: Path) -> None:
        for name in sorted(files):
            p = stage / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(files[name])

    output.replace_folder(out, shown, RECORD, fill)


def run_generate(spec_path: str | None, out_dir: str, opts: Options) -> int:
    """``opts``: parsed once by the CLI (:meth:`Options.parse` with ``both``)."""
    tgt = _target(opts)
    out = Path(out_dir)
    output.check_out(out, str(out_dir), RECORD)  # before any work: fail in well under a second
    spec = load_valid_spec(spec_path)
    spec_file = Path(spec_path) if spec_path is not None else shipped_spec_path()
    files = files_for(spec, spec_file, opts, shipped=spec_path is None)
    write_atomic(out, files, out_dir)
    entry = json.loads(files["manifest.json"]).get("target", {}).get("resources_not_measured")
    if entry is not None:  # not an error: the sources are written, another machine can build and measure them
        sys.stderr.write(f"mrm-codegen: note: {entry['note']}\n")
    where = (("" if tgt is None else f", target {opts.target}")
             + ("" if opts.math.is_default else f", math {opts.math}"))
    sys.stdout.write(f"mrm-codegen: wrote {len(files)} files to {out_dir} (spec '{spec.meta.name}', "
                     f"precision {opts.precision_spelling}{where})\n")
    return 0
