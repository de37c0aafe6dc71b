"""The generated controllers, as the simulation uses them.

The proposed controller is built exactly as ``mrm-codegen generate`` builds it, by the same pipeline
(:mod:`mrm_codegen.pipeline.build`): the C library of :func:`~mrm_codegen.pipeline.build.controller_library`
(called through its flat API ``mrm_aci_init`` / ``mrm_aci_step``, status codes checked; or the float32
library through ``mrm_f32_aci_init`` / ``mrm_f32_aci_step``) and the NumPy module of
:func:`~mrm_codegen.pipeline.build.numpy_module` — but in memory, for the structure at hand (ablations,
other specs). For the shipped reference spec the text equals ``generated/`` apart from the banner
(``tests/test_simulate_generated.py`` checks it); the loop compiles it with the deterministic math
(:data:`SIM_MATH`: the same text but for the elementary functions, which are kernels, checked by the same test). The
baseline (not a generated product) goes through the same printers, function by function
(:func:`~mrm_codegen.pipeline.build.controller_cores`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

from mrm_codegen.backends import c, numpy_backend
from mrm_codegen.backends.c import math_kernels
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.errors import UserError
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.pipeline import build
from mrm_codegen.symbolic.layout import Structure

BASENAME, PREFIX = c.LIBRARY_NAMES["double"]
BANNER = ("Built in memory by mrm-codegen simulate with the generate pipeline.",)

#: the compiled loop's math (docs/simulation.md, "Deterministic math"): the generated library is compiled with every
#: elementary function a kernel (``math_kernels.DETERMINISTIC``), and the loop file's plant, sensors, reference and
#: baseline call the same kernels under the prefix :data:`SIM_PREFIX` (:data:`SIM_KERNELS`), so that no libm
#: variant the CPU selects at load time can change a bit of the trajectory
SIM_MATH = math_kernels.DETERMINISTIC
SIM_PREFIX = "mrm_sim_"
SIM_KERNELS = math_kernels.symbols(SIM_PREFIX, SIM_MATH, "double")
#: how ``settings.math`` names it in metrics.json and verify's report
SIM_MATH_RECORD = "deterministic kernels"
#: the loop's compiler flags: no contraction of a * b + c into a fused multiply-add (clang contracts by default on
#: any target with FMA, e.g. aarch64; gcc in its GNU modes), so every target rounds every operation as the C says
SIM_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off")

#: glue giving the loop template ctrl_init/ctrl_step over the generated flat API (double: the loop's vectors
#: are the library's unions)
FLAT_GLUE = r"""
#include "mrm_aci.h"
static int ctrl_init(const double* meas, const double* ref, const double* params, double* state)
{
    return mrm_aci_init((const mrm_params*)params, (const mrm_meas*)meas, (const mrm_ref*)ref, (mrm_state*)state);
}
static int ctrl_step(const double* state, const double* meas, const double* ref, const double* params,
                     double* u, double* state_next, double* diag)
{
    mrm_state s;
    mrm_output out;
    memcpy(s.v, state, sizeof s.v);
    const int status = mrm_aci_step((const mrm_params*)params, &s, (const mrm_meas*)meas, (const mrm_ref*)ref,
                                    &out);
    memcpy(state_next, s.v, sizeof s.v);
    memcpy(u, out.v, sizeof(double) * N);
    memcpy(diag, out.v + N, sizeof(double) * N_DIAG);
    return status;
}
"""

#: the same glue over the float32 library: the plant and the loop stay double; every value crosses the
#: controller's boundary rounded to float, as on a float32 MCU reading its sensors and parameters. The
#: controller state lives in the loop as double but is always a float's value (float -> double -> float is
#: exact), so the controller sees exactly its own float32 state from sample to sample.
F32_BOUNDARY = r"""
#include "mrm_aci_f32.h"
static void to_f32(float* dst, const double* src, int n)
{
    for (int i = 0; i < n; ++i) dst[i] = (float)src[i];
}
static void to_f64(double* dst, const float* src, int n)
{
    for (int i = 0; i < n; ++i) dst[i] = (double)src[i];
}
"""

FLAT_GLUE_F32 = F32_BOUNDARY + r"""
static int ctrl_init(const double* meas, const double* ref, const double* params, double* state)
{
    mrm_f32_params p;
    mrm_f32_meas m;
    mrm_f32_ref r;
    mrm_f32_state s;
    to_f32(p.v, params, MRM_F32_N_PARAMS);
    to_f32(m.v, meas, MRM_F32_N_MEAS);
    to_f32(r.v, ref, MRM_F32_N_REF);
    const int status = mrm_f32_aci_init(&p, &m, &r, &s);
    to_f64(state, s.v, MRM_F32_N_STATE);
    return status;
}
static int ctrl_step(const double* state, const double* meas, const double* ref, const double* params,
                     double* u, double* state_next, double* diag)
{
    mrm_f32_params p;
    mrm_f32_meas m;
    mrm_f32_ref r;
    mrm_f32_state s;
    mrm_f32_output out;
    to_f32(p.v, params, MRM_F32_N_PARAMS);
    to_f32(m.v, meas, MRM_F32_N_MEAS);
    to_f32(r.v, ref, MRM_F32_N_REF);
    to_f32(s.v, state, MRM_F32_N_STATE);
    const int status = mrm_f32_aci_step(&p, &s, &m, &r, &out);
    to_f64(state_next, s.v, MRM_F32_N_STATE);
    to_f64(u, out.v, N);
    to_f64(diag, out.v + N, N_DIAG);
    return status;
}
"""

#: the glue of each precision of the generated library (the keys of ``c.LIBRARY_NAMES``)
GLUE = {Precision.DOUBLE: FLAT_GLUE, Precision.SINGLE: FLAT_GLUE_F32}
PRECISIONS = tuple(GLUE)

#: glue for functions printed one by one (the baseline): they cannot fail
CORE_GLUE = r"""
static int ctrl_init(const double* meas, const double* ref, const double* params, double* state)
{
    ctrl_init_core(meas, ref, params, state);
    return 0;
}
static int ctrl_step(const double* state, const double* meas, const double* ref, const double* params,
                     double* u, double* state_next, double* diag)
{
    ctrl_step_core(state, meas, ref, params, u, state_next, diag);
    return 0;
}
"""


@dataclass(frozen=True)
class LibraryValues:
    """The numbers printed into the generated library as ``generate`` prints them: the params initializer
    and the degraded mode's rule (``None`` with the baseline, which has no generated library)."""

    params: tuple[float, ...]
    degraded: DegradedRule | None


def proposed_library(st: Structure, values: LibraryValues, precision: Precision | str = Precision.DOUBLE,
                     math: MathLib | str = MathLib.LIBM) -> dict[str, str]:
    """``mrm_aci.h`` / ``mrm_aci.c`` (double) or ``mrm_aci_f32.h`` / ``.c`` (single), as ``generate`` writes
    them (``math="libm"``); the loop compiles them with :data:`SIM_MATH`."""
    if values.degraded is None:
        raise ValueError("the generated library needs the spec's degraded rule")
    return build.controller_library(st, values.params, precision, BANNER, degraded=values.degraded, math=math)


def controller_c(st: Structure, method: str, values: LibraryValues, precision: Precision | str = Precision.DOUBLE
                 ) -> tuple[dict[str, str], str]:
    """(extra source files, C text defining ``ctrl_init`` and ``ctrl_step``) for the loop, with the deterministic
    math (:data:`SIM_MATH`: the library's own kernels; the baseline calls the loop file's, :data:`SIM_KERNELS`).
    ``precision`` selects the generated library (the baseline, not a generated product, is double only)."""
    precision = Precision.parse(precision, "precision")
    if method == "proposed":
        return proposed_library(st, values, precision, SIM_MATH), GLUE[precision]
    if not precision.is_default:
        raise UserError(f"precision = '{precision}': the {method} controller is simulated in double only "
                        "(only the proposed controller is generated in float32)")
    return {}, build.controller_cores(st, method, ("ctrl_init_core", "ctrl_step_core"), SIM_KERNELS) + CORE_GLUE


@cache
def controller_numpy(st: Structure, method: str) -> tuple[Callable, Callable]:
    """(init, step) of the NumPy printing of the method (the generated module's functions for "proposed")."""
    init, step = build.controller_functions(st, method)
    if method == "proposed":
        text = build.numpy_module(st, PREFIX, BANNER, [0.0] * step.port("params").size)
    else:
        text = "import numpy as np\n\n" + numpy_backend.emit_function(init, PREFIX + init.name) + "\n" \
            + numpy_backend.emit_function(step, PREFIX + step.name)
        text += "\n\ndef _port(x, size, name, dtype):\n    return np.asarray(x, dtype=dtype)\n"
    env: dict = {}
    exec(compile(text, f"<generated numpy: {method}>", "exec"), env)  # noqa: S102 - our generated module
    return env[PREFIX + init.name], env[PREFIX + step.name]
