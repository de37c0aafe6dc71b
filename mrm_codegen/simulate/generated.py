"""The generated controllers, as the simulation uses them.

The proposed controller is built exactly as ``mrm-codegen generate`` builds it, by the same pipeline
(:mod:`mrm_codegen.pipeline.build`): the C library of :func:`~mrm_codegen.pipeline.build.controller_library`
(called through its flat API ``mrm_aci_init`` / ``mrm_aci_step``, status codes checked; or the float32
library through ``mrm_f32_aci_init`` / ``mrm_f32_aci_step``) and the NumPy module of
:func:`~mrm_codegen.pipeline.build.numpy_module` — but in memory, for the structure at hand (ablations,
other specs). For the shipped reference spec the text equals ``generated/`` apart from the banner
(``tests/simulate/test_simulate_generated.py`` checks it); the loop compiles it with the deterministic math
(:data:`~mrm_codegen.backends.c.harness.SIM_MATH`: the same text but for the elementary functions, which are kernels,
checked by the same test). The baseline (not a generated product) goes through the same printers, function by
function (:func:`~mrm_codegen.pipeline.build.controller_cores`). The loop around them is the C back end's
(:mod:`mrm_codegen.backends.c.harness`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

from mrm_codegen.backends import c, numpy_backend
from mrm_codegen.backends.c.harness import CORE_NAMES, SIM_KERNELS, SIM_MATH
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.errors import UserError
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.pipeline import build
from mrm_codegen.symbolic.layout import Structure

_, PREFIX = c.LIBRARY_NAMES["double"]
BANNER = ("Built in memory by mrm-codegen simulate with the generate pipeline.",)

#: how ``settings.math`` names the loop's math (:data:`SIM_MATH`) in metrics.json and verify's report
SIM_MATH_RECORD = "deterministic kernels"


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
    """What the loop file's controller is made of, with the deterministic math (:data:`SIM_MATH`): (the generated
    library's files, "") for the proposed method in ``precision``; ({}, the C text of the method's init and step
    named :data:`~mrm_codegen.backends.c.harness.CORE_NAMES`, calling the loop file's kernels
    :data:`SIM_KERNELS`) for the baseline, which is not a generated product and is simulated in double only."""
    precision = Precision.parse(precision, "precision")
    if method == "proposed":
        return proposed_library(st, values, precision, SIM_MATH), ""
    if not precision.is_default:
        raise UserError(f"precision = '{precision}': the {method} controller is simulated in double only "
                        "(only the proposed controller is generated in float32)")
    return {}, build.controller_cores(st, method, CORE_NAMES, SIM_KERNELS)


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
