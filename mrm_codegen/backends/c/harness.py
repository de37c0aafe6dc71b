"""The simulation harness in C: the zero-order-hold closed loop around the plant and a controller.

One loop (``templates/sim_loop.c.in``) serves every run: the plain run, where the first non-OK status stops
the loop, and the fault-injection run, the same loop with its fault hook given a fault and the controller
called through its degraded mode. The controller is either a generated library, reached through its flat
API across one precision boundary (``templates/sim_library.c.in``, double or float32), or functions printed
one by one (``templates/sim_cores.c.in``, the baseline). Every call the harness writes — the plant's,
sensors', reference's and controller's functions and the library's flat API — binds its arguments by port
name (:func:`call`): the argument order is read from the function's ports or the library's
:data:`~mrm_codegen.backends.c.library.FLAT_API`, never typed in. One signature is the harness's own and written
by hand: the controller adapter ``ctrl_init``/``ctrl_step`` that both adapter templates define and the loop
calls (state, meas, ref, params in that order, the same in the three files). The Python side of
``mrm_sim_run`` is bound by name as well (:class:`Loop`).

This module sees the IR only; what to simulate (the plant's structure, the scenario) is the caller's.
"""

from __future__ import annotations

import ctypes
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrm_codegen.backends.c import math_kernels
from mrm_codegen.backends.c.library import FLAT_API, LIBRARY_NAMES, OUTPUT_PORTS
from mrm_codegen.backends.c.printer import emit_c_core
from mrm_codegen.backends.c.text import render
from mrm_codegen.options import Precision
from mrm_codegen.symbolic.ir import Function

#: the loop's math (docs/simulation.md, "Deterministic math"): the generated library is compiled with every
#: elementary function a kernel (``math_kernels.DETERMINISTIC``), and the loop file's plant, sensors, reference and
#: baseline call the same kernels under the prefix :data:`SIM_PREFIX` (:data:`SIM_KERNELS`), so that no libm
#: variant the CPU selects at load time can change a bit of the trajectory
SIM_MATH = math_kernels.DETERMINISTIC
SIM_PREFIX = "mrm_sim_"
SIM_KERNELS = math_kernels.symbols(SIM_PREFIX, SIM_MATH, "double")
#: the loop's compiler flags: no contraction of a * b + c into a fused multiply-add (clang contracts by default on
#: any target with FMA, e.g. aarch64; gcc in its GNU modes), so every target rounds every operation as the C says
SIM_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off")

#: the names of the baseline's functions in the loop file
CORE_NAMES = ("ctrl_init_core", "ctrl_step_core")

#: ``mrm_sim_run``'s parameters (name, C type), in the order of the C signature; Python passes them by name
RUN_PARAMS: tuple[tuple[str, str], ...] = (
    ("k0", "long"), ("k1", "long"), ("n_sub", "long"), ("T", "double"), ("h", "double"),
    ("cparams", "const double*"), ("pparams", "const double*"), ("rparams", "const double*"),
    ("pulse_table", "const double*"), ("pulse_index", "const long*"), ("noise", "const double*"),
    ("x", "double*"), ("tau_J", "double*"), ("u_held", "double*"), ("c", "double*"), ("truth", "double*"),
    ("dg", "void*"), ("op", "long"), ("elem", "long"), ("value", "double"), ("mask", "const long*"),
    ("log_every", "long"), ("log_u", "double*"), ("log_diag", "double*"), ("log_state", "double*"),
    ("log_x", "double*"), ("log_ref", "double*"), ("log_truth", "double*"), ("log_meas", "double*"),
    ("log_status", "long*"), ("stats", "double*"), ("fail", "long*"), ("fail_io", "double*"),
)

#: the fault hook's op codes (``templates/sim_loop.c.in``)
FAULT_OPS = {"none": 0, "add": 1, "hold": 2, "set": 3, "miss": 4, "corrupt": 5}

_CTYPES = {"long": ctypes.c_long, "double": ctypes.c_double, "void*": ctypes.c_void_p,
           "double*": ctypes.POINTER(ctypes.c_double), "const double*": ctypes.POINTER(ctypes.c_double),
           "long*": ctypes.POINTER(ctypes.c_long), "const long*": ctypes.POINTER(ctypes.c_long)}


@dataclass(frozen=True)
class Signature:
    """A C function's ports in argument order, inputs then outputs, each with its signals' names."""

    symbol: str
    inputs: tuple[tuple[str, tuple[str, ...]], ...]
    outputs: tuple[tuple[str, tuple[str, ...]], ...]

    @classmethod
    def of(cls, fn: Function, symbol: str) -> Signature:
        """The signature :func:`~mrm_codegen.backends.c.printer.emit_c_core` prints for ``fn``."""
        def ports(ps: Sequence) -> tuple[tuple[str, tuple[str, ...]], ...]:
            return tuple((p.name, tuple(str(s.name) for s in p.signals)) for p in ps)
        return cls(symbol, ports(fn.inputs), ports(fn.outputs))

    def signals(self, port: str) -> tuple[str, ...]:
        return dict(self.inputs + self.outputs)[port]

    def size(self, port: str) -> int:
        return len(self.signals(port))


def call(symbol: str, order: Sequence[str], args: Mapping[str, str]) -> str:
    """``symbol(...)`` with ``args`` (port name → C expression) in the order ``order``; every port bound once."""
    if sorted(order) != sorted(args):
        missing, extra = sorted(set(order) - set(args)), sorted(set(args) - set(order))
        raise ValueError(f"{symbol}: ports {list(order)}; unbound {missing}, unknown {extra}")
    return f"{symbol}({', '.join(args[name] for name in order)})"


def call_fn(sig: Signature, args: Mapping[str, str]) -> str:
    return call(sig.symbol, [n for n, _ in sig.inputs + sig.outputs], args)


@dataclass(frozen=True)
class Emitted:
    """C text of functions and their signatures (JSON-able, so a caller may cache the pair on disk)."""

    text: str
    signatures: dict[str, Signature]

    def to_json(self) -> str:
        return json.dumps({"text": self.text, "signatures": {k: [s.inputs, s.outputs] for k, s in
                                                              self.signatures.items()}})

    @classmethod
    def from_json(cls, data: str) -> Emitted:
        d = json.loads(data)
        def ports(ps: list) -> tuple[tuple[str, tuple[str, ...]], ...]:
            return tuple((name, tuple(signals)) for name, signals in ps)
        sigs = {k: Signature(k, ports(ins), ports(outs)) for k, (ins, outs) in d["signatures"].items()}
        return cls(d["text"], sigs)


def emit_functions(fns: Mapping[str, Function]) -> Emitted:
    """Static double C functions (symbol → IR function) with the loop's deterministic kernels."""
    text = "\n".join(emit_c_core(fn, sym, Precision.DOUBLE, static=True, kernels=SIM_KERNELS)
                     for sym, fn in fns.items())
    return Emitted(text, {sym: Signature.of(fn, sym) for sym, fn in fns.items()})


#: what the loop calls in the plant, by the symbols of :func:`emit_functions`
PLANT_SYMBOLS = ("plant_rk4", "plant_outputs", "plant_sensors", "reference")


def _library_glue(step: Function, precision: Precision, corrupt: str) -> list[str]:
    basename, p = LIBRARY_NAMES[precision]
    params = [s.name for s in step.port("params").signals]
    if corrupt not in params:
        raise ValueError(f"corrupt = {corrupt!r}: expected a field of the params port")
    offsets, at = {}, 0
    for name in OUTPUT_PORTS:  # the output union's ports, in its order
        offsets[name], at = at, at + step.port(name).size
    bound = {"params": "&p", "meas": "&m", "ref": "&r", "state": "&s", "out": "&out", "dg": "mode"}
    return render("sim_library.c.in", {
        "BASENAME": basename, "CT": precision.c_type, "P": p, "PU": p.upper(), "CORRUPT": corrupt,
        "INIT_CALL": call(f"{p}aci_init", FLAT_API["aci_init"], _only(bound, FLAT_API["aci_init"])),
        "STEP_CALL": call(f"{p}aci_step", FLAT_API["aci_step"], _only(bound, FLAT_API["aci_step"])),
        "STEP_DEGRADED_CALL": call(f"{p}aci_step_degraded", FLAT_API["aci_step_degraded"],
                                   _only(bound, FLAT_API["aci_step_degraded"])),
        "U_AT": str(offsets["u"]), "DIAG_AT": str(offsets["diag"]),
    }).splitlines()


def _only(bound: Mapping[str, str], names: Sequence[str]) -> dict[str, str]:
    return {k: v for k, v in bound.items() if k in names}


def _cores_glue(init: Function, step: Function, cores: str) -> list[str]:
    i, s = Signature.of(init, CORE_NAMES[0]), Signature.of(step, CORE_NAMES[1])
    return render("sim_cores.c.in", {
        "CORES": cores,
        "INIT_CALL": call_fn(i, {"meas": "meas", "ref": "ref", "params": "params", "state0": "state"}),
        "STEP_CALL": call_fn(s, {"state": "state", "meas": "meas", "ref": "ref", "params": "params", "u": "u",
                                 "state_next": "state_next", "diag": "diag"}),
    }).splitlines()


def loop_source(what: str, plant: Emitted, init: Function, step: Function, *,
                library: Precision | None = None, cores: str = "", corrupt: str = "") -> str:
    """The loop file ``sim.c``: sizes, the deterministic kernels the plant and the controller's text call, the
    plant functions (``plant``: :data:`PLANT_SYMBOLS`), the controller — the generated library in
    ``library``'s precision (its files compiled beside, :data:`SIM_MATH`; ``corrupt``: the params field a
    corrupting fault sets to NaN) or, with ``library`` None, ``cores``, the text of :data:`CORE_NAMES`
    printed from ``init``/``step`` — and the loop. ``what`` describes the run in the file's first line."""
    sig = plant.signatures
    rk4, outputs, sensors, reference = (sig[k] for k in PLANT_SYMBOLS)
    n = step.port("u").size
    truth = sig["plant_outputs"].outputs[0][0]
    ctrl = _cores_glue(init, step, cores) if library is None else \
        _library_glue(step, Precision.parse(library, "precision"), corrupt)
    sizes = {"N": n, "N_MEAS": step.port("meas").size, "N_REF": step.port("ref").size,
             "N_C": step.port("state").size, "N_DIAG": step.port("diag").size, "N_X": rk4.size("x"),
             "N_TRUTH": outputs.size(truth), "N_PULSE": rk4.size("pulse")}
    body = plant.text + "\n".join(ctrl)
    kernels = math_kernels.deterministic_source(Precision.DOUBLE, SIM_PREFIX, body)
    return render("sim_loop.c.in", {
        "WHAT": what, "SIZES": [f"#define {k} {v}" for k, v in sizes.items()], "KERNELS": kernels,
        "PLANT": plant.text.rstrip("\n"), "CONTROLLER": ctrl,
        "TAU_J_AT": ", ".join(str(k) for k in _tau_j_at(outputs, n)),
        "FAULT_ENUM": "enum { " + ", ".join(f"FAULT_{op.upper()} = {code}" for op, code in FAULT_OPS.items()) + " };",
        "RUN_PARAMS": ",\n                 ".join(f"{t} {name}"
                                                  for name, t in RUN_PARAMS),
        "SENSORS_CALL": call_fn(sensors, {"x": "x", "tau_J_prev": "tau_J", "u_held": "u_held", "noise": "noise_k",
                                          "plant_params": "pparams", "meas": "meas"}),
        "REFERENCE_CALL": call_fn(reference, {"time": "tt", "ref_params": "rparams", "ref": "ref"}),
        "RK4_CALL": call_fn(rk4, {"x": "x", "u": "u", "time": "tt", "pulse": "pulse", "plant_params": "pparams",
                                  "x_next": "x"}),
        "OUTPUTS_CALL": call_fn(outputs, {"x": "x", "u": "u", "time": "tt", "pulse": "pulse",
                                          "plant_params": "pparams", truth: "truth"}),
    })


def _tau_j_at(outputs: Signature, n: int) -> list[int]:
    """Where each joint's tau_J sits in the plant's truth output, found by its signal name."""
    names = outputs.signals(outputs.outputs[0][0])
    return [names.index(f"j{i + 1}_tau_J") for i in range(n)]


class Loop:
    """``mrm_sim_run`` of a compiled loop file, called with its :data:`RUN_PARAMS` by name (None: a NULL
    pointer); ``dg_size`` the bytes of the degraded mode's state a fault run provides as ``dg``."""

    def __init__(self, path: Path) -> None:
        self._lib = ctypes.CDLL(str(path))
        self._run = self._lib.mrm_sim_run
        self._run.restype = ctypes.c_long
        self._run.argtypes = [_CTYPES[t] for _, t in RUN_PARAMS]
        self._lib.mrm_sim_dg_size.restype = ctypes.c_long
        self.dg_size = int(self._lib.mrm_sim_dg_size())

    def __call__(self, **args: object) -> int:
        """``mrm_sim_run`` with every parameter by name: numbers, None (NULL) or, for a pointer, a C-contiguous
        NumPy array of its element type (float64 for ``double*``, int64 for ``long*``) or a ctypes buffer."""
        names = [name for name, _ in RUN_PARAMS]
        if set(args) != set(names):
            raise TypeError(f"mrm_sim_run: unbound {[k for k in names if k not in args]}, "
                            f"unknown {sorted(set(args) - set(names))}")
        self._check(args)
        return int(self._run(*(_arg(name, ctype, args[name]) for name, ctype in RUN_PARAMS)))

    def _check(self, args: dict[str, object]) -> None:
        """What the loop reads without a size of its own: log_every divides k, the failure record is always
        written on a failure, mask is read at every sample below k1, dg is the degraded mode's buffer (only a
        controller with a degraded mode has one)."""
        if not isinstance(args["log_every"], int) or args["log_every"] < 1:
            raise ValueError(f"mrm_sim_run: log_every = {args['log_every']!r}, expected an integer >= 1")
        for name in ("fail", "fail_io"):
            if args[name] is None:
                raise ValueError(f"mrm_sim_run: {name} must be given (the loop records a failure in it)")
        mask, k1 = args["mask"], args["k1"]
        if mask is not None and len(mask) < k1:  # type: ignore[arg-type]
            raise ValueError(f"mrm_sim_run: mask has {len(mask)} samples, the run reads {k1}")  # type: ignore[arg-type]
        dg = args["dg"]
        if dg is not None and (self.dg_size == 0 or ctypes.sizeof(dg) < self.dg_size):  # type: ignore[arg-type]
            raise ValueError(f"mrm_sim_run: dg must be a buffer of {self.dg_size} bytes for this controller"
                             if self.dg_size else "mrm_sim_run: this controller has no degraded mode (dg must be None)")


def _arg(name: str, ctype: str, value: object) -> object:
    if not isinstance(value, np.ndarray):
        return value
    want = {"double*": np.float64, "long*": np.int64}[ctype.removeprefix("const ")]
    if value.dtype != want or not value.flags.c_contiguous:
        raise TypeError(f"mrm_sim_run: {name} must be a C-contiguous {np.dtype(want)} array, not {value.dtype}")
    return value.ctypes.data_as(_CTYPES[ctype])
