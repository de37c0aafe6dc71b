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
from mrm_codegen.backends import accuracy, c, numpy_backend
from mrm_codegen.backends.schedule import Program, divisor_parameters, lower
from mrm_codegen.errors import UserError
from mrm_codegen.spec import load_spec, shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.components import build_components
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values

BASENAME = "mrm_aci"
PREFIX = {"double": "mrm_", "single": "mrm_f32_"}
FILE_BASE = {"double": BASENAME, "single": f"{BASENAME}_f32"}
NUMPY_PREFIX = "mrm_"
#: samples of the error-budget estimate (fixed seed: the manifest must not change between runs)
BUDGET_SAMPLES = 256
BUDGET_SEED = 20240613


def _precisions(precision: str) -> list[str]:
    table = {"double": ["double"], "single": ["single"], "both": ["double", "single"]}
    if precision not in table:
        raise UserError(f"--precision = {precision!r}: expected one of double, single, both")
    return table[precision]


def _sig2(x: float) -> float:
    """Two significant digits: the budgets are estimates, and fewer digits keep them machine-stable."""
    return float(f"{x:.2g}")


def build_functions(spec: Spec) -> tuple[Function, Function, list[Function]]:
    st = Structure.from_spec(spec)
    return build_step(st), build_init(st), build_components(st)


def error_budgets(fns: list[Function], programs: Mapping[str, Program], spec: Spec, module: types.ModuleType,
                  single: bool, params: list[float] | None = None) -> dict[str, dict]:
    """Per function and output signal: rounding-error bounds (double, single) and the single-precision
    error measured by running the generated NumPy code in float32 against float64, over
    ``BUDGET_SAMPLES`` physical inputs (:func:`accuracy.physical_inputs`, fixed seed)."""
    rng = np.random.default_rng(BUDGET_SEED)
    out: dict[str, dict] = {}
    for fn in fns:
        draws = rng.random((BUDGET_SAMPLES, accuracy.n_draws(fn)))
        ins = accuracy.physical_inputs(fn, spec, draws, params=params)
        _, b64 = accuracy.error_bound(fn, ins, accuracy.U_DOUBLE)
        entry: dict[str, list] = {"double_bound": [[_sig2(float(v)) for v in np.max(b, axis=0)] for b in b64]}
        if single:
            _, b32 = accuracy.error_bound(fn, ins, accuracy.U_SINGLE, input_rel=accuracy.U_SINGLE)
            entry["single_bound"] = [[_sig2(float(v)) for v in np.max(b, axis=0)] for b in b32]
            f = getattr(module, NUMPY_PREFIX + fn.name)
            module.np = _Float64Libm()  # type: ignore[attr-defined]
            with np.errstate(all="ignore"):
                r64 = f(*ins)
                r32 = f(*[a.astype(np.float32) for a in ins], dtype=np.float32)
            entry["single_measured"] = [[_sig2(float(v)) for v in np.max(np.abs(x32.astype(np.float64) - x64), axis=0)]
                                        for x32, x64 in zip(r32, r64, strict=True)]
        out[fn.name] = entry
    return out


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


def _port_json(port, budgets: Mapping[str, list] | None = None, k: int = 0) -> dict:
    signals = []
    for j, s in enumerate(port.signals):
        d = {"name": s.name, "unit": s.unit, "meaning": s.meaning}
        if budgets:
            d["error_budget"] = {key: budgets[key][k][j] for key in budgets}
        signals.append(d)
    return {"name": port.name, "size": port.size, "description": port.description, "signals": signals}


def _check_divisor_range(step: Function, defaults: list[float]) -> None:
    """The generated library rejects divisor/guard parameters outside ``contract.DIVISOR_RANGE``
    (ERR_PARAMS); refuse to generate a library whose own default parameters it would reject."""
    from mrm_codegen.backends import contract
    from mrm_codegen.backends.schedule import divisor_parameters

    names = [s.name for s in step.inputs[3].signals]
    lo, hi = contract.DIVISOR_RANGE
    for k in sorted(set(divisor_parameters(step, 3)) | set(contract.guard_indices(names))):
        if not lo <= defaults[k] <= hi:
            raise UserError(f"params {names[k]} = {defaults[k]!r}: expected a divisor/guard parameter in "
                            f"[2^-40, 2^40] = [{lo:.3g}, {hi:.3g}] (the generated check_params rejects it)")


def build_files(spec: Spec, spec_file: Path, precision: str, shipped: bool) -> dict[str, bytes]:
    """Every generated file (relative path → bytes), manifest included."""
    precs = _precisions(precision)
    step, init, comps = build_functions(spec)
    fns = [init, step, *comps]
    programs = {fn.name: lower(fn) for fn in fns}
    defaults = param_values(spec)
    _check_divisor_range(step, defaults)
    sha = spec_sha256(spec_file)
    banner = [f"Generated by mrm-codegen {__version__} from spec '{spec.meta.name}' ({spec_file.name}, "
              f"sha256 {sha[:16]}...). Do not edit; regenerate with `mrm-codegen generate`."]
    files: dict[str, str] = {}
    for prec in precs:
        lib = c.emit_library(step, init, comps, defaults, precision=prec, prefix=PREFIX[prec],
                             basename=FILE_BASE[prec], banner=banner, programs=programs)
        files.update({f"c/{name}": text for name, text in lib.items()})
    first = precs[0]
    files["c/main.c"] = c.emit_main(step, prefix=PREFIX[first], basename=FILE_BASE[first],
                                    amplitude=spec.reference.amplitude, offset=spec.reference.offset,
                                    period=spec.reference.period)
    bases = [FILE_BASE[p] for p in precs]
    single = FILE_BASE["single"] if "single" in precs else None
    files["c/Makefile"] = c.emit_makefile(bases, single)
    files["c/CMakeLists.txt"] = c.emit_cmake(bases, single)
    np_text = numpy_backend.emit_module(fns, NUMPY_PREFIX, banner, defaults, programs)
    files[f"numpy/{BASENAME}.py"] = np_text

    module = types.ModuleType(f"_{BASENAME}_budget")
    exec(compile(np_text, f"numpy/{BASENAME}.py", "exec"), module.__dict__)  # noqa: S102 - our own output
    budgets = error_budgets(fns, programs, spec, module, "single" in precs, defaults)

    data = {name: text.encode("utf-8") for name, text in files.items()}
    manifest = {
        "generator": {"name": "mrm-codegen", "version": __version__},
        "spec": {"name": spec.meta.name, "file": spec_file.name, "shipped_default": shipped, "sha256": sha},
        "precisions": precs,
        "c": {
            "standard": "C99, #include <math.h> only; no heap, no mutable globals, no VLAs; reentrant",
            "libraries": {p: {"header": f"c/{FILE_BASE[p]}.h", "source": f"c/{FILE_BASE[p]}.c",
                              "prefix": PREFIX[p], "real": "double" if p == "double" else "float"}
                          for p in precs},
            "build": {"make": "c/Makefile", "cmake": "c/CMakeLists.txt", "example": "c/main.c",
                      "static_library": f"lib{bases[0]}.a"},
            "flat_api": {"default_params": "<prefix>default_params", "check_params": "<prefix>check_params",
                         "init": "<prefix>aci_init", "step": "<prefix>aci_step",
                         "status_message": "<prefix>status_message",
                         "structs": ["<prefix>params", "<prefix>state", "<prefix>meas", "<prefix>ref",
                                     "<prefix>output"]},
            "status_codes": [{"value": v, "name": f"<PREFIX>{s}", "meaning": m} for v, s, m in c.STATUS_CODES],
            "divisor_params": [step.inputs[3].signals[k].name for k in divisor_parameters(step, 3)],
            "casadi_abi": {"casadi_real": {p: ("double" if p == "double" else "float") for p in precs},
                           "casadi_int": "long long int",
                           "functions": "<prefix><name> with _n_in, _n_out, _name_in, _name_out, _sparsity_in, "
                                        "_sparsity_out, _work, _work_bytes, _incref, _decref, _checkout, "
                                        "_release"},
        },
        "numpy": {"module": f"numpy/{BASENAME}.py", "prefix": NUMPY_PREFIX, "default_params": "DEFAULT_PARAMS"},
        "error_budget": {
            "method": "per output signal, max over samples of: *_bound = first-order rounding-error bound "
                      "(mrm_codegen.backends.accuracy.error_bound; single includes rounding the inputs to "
                      "float); single_measured = |generated NumPy in float32 - in float64|. Absolute, in "
                      "the signal's unit. The float32 run rounds float64 elementary functions to float "
                      "(a correctly rounded libm), so it does not depend on the machine.",
            "samples": BUDGET_SAMPLES, "seed": BUDGET_SEED,
            "inputs": "mrm_codegen.backends.accuracy.physical_inputs (joint 1 for the component laws)",
            "summary": {},
        },
        "functions": [],
        "files": {},
    }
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
            "outputs": [_port_json(p, b, k) for k, p in enumerate(fn.outputs)],
            "transcendental_calls": programs[fn.name].transcendental_calls(),
        })
    manifest["error_budget"]["summary"] = {
        fn.name: {port.name: {key: max(vals) for key, vals in
                              ((k, budgets[fn.name][k][j]) for k in budgets[fn.name])}
                  for j, port in enumerate(fn.outputs)}
        for fn in (step, init)}
    manifest["files"] = {name: hashlib.sha256(data[name]).hexdigest() for name in sorted(data)}
    data["manifest.json"] = (json.dumps(manifest, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
    return data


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


def run_generate(spec_path: str | None, out_dir: str, precision: str) -> int:
    _precisions(precision)
    out = Path(out_dir)
    output.check_out(out, str(out_dir), RECORD)  # before any work: fail in well under a second
    spec = load_spec(spec_path)
    spec_file = Path(spec_path) if spec_path is not None else shipped_spec_path()
    files = build_files(spec, spec_file, precision, shipped=spec_path is None)
    write_atomic(out, files, out_dir)
    sys.stdout.write(f"mrm-codegen: wrote {len(files)} files to {out_dir} (spec '{spec.meta.name}', "
                     f"precision {precision})\n")
    return 0


def spec_with_joints(n: int, base: str | Path | None = None) -> str:
    """TOML text of ``base`` (default: the shipped spec) with n joints: every per-joint field (schema
    metadata ``per_joint`` or ``length = "n"``) cycled to length n. For scaling studies (benchmarks,
    tests of generation for n = 2, 4, 7, 16)."""
    import dataclasses

    from mrm_codegen.spec.dump import dump_spec
    from mrm_codegen.spec.loader import parse_spec

    base_spec = load_spec(base)
    n0 = base_spec.n

    def cycle(obj):
        changes = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                changes[f.name] = cycle(v)
            elif (f.metadata.get("per_joint") or f.metadata.get("length") == "n") and isinstance(v, tuple):
                changes[f.name] = tuple(v[k % n0] for k in range(n))
        return dataclasses.replace(obj, **changes)

    spec = cycle(base_spec)
    spec = dataclasses.replace(spec, robot=dataclasses.replace(spec.robot, n_joints=n))
    text = dump_spec(spec)
    parse_spec(text, source=f"spec_with_joints({n})")  # validate
    return text
