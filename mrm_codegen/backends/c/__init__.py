"""C99 backend: prints IR functions as ``math.h``-only C, in double or single precision.

- :mod:`.printer` — the expression printer and :func:`emit_c_core`, one self-contained C99 function per IR
  function (the simulation compiles plant + loop with it);
- :mod:`.library` — the controller library :func:`emit_library` (typed structs, status codes, flat API;
  :func:`emit_controller_library` under the names generate and simulate share),
  with the CasADi entry points of :mod:`.casadi_abi`;
- :mod:`.build` — ``main.c``, the Makefile and CMake package; file shapes in ``templates/`` (:mod:`.text`).

Compiling and loading is :mod:`mrm_codegen.backends.toolchain`.
"""

from mrm_codegen.backends.c.build import emit_cmake, emit_main, emit_makefile
from mrm_codegen.backends.c.casadi_abi import CASADI_REAL
from mrm_codegen.backends.c.library import (
           LIBRARY_NAMES,
           MATH_MODES,
           STATUS_CODES,
           emit_controller_library,
           emit_library,
)
from mrm_codegen.backends.c.printer import CPrinter, emit_c_core, emit_function_body, function_doc

__all__ = ["CASADI_REAL", "LIBRARY_NAMES", "MATH_MODES", "STATUS_CODES", "CPrinter", "emit_c_core", "emit_cmake",
           "emit_controller_library", "emit_function_body", "emit_library", "emit_main", "emit_makefile",
           "function_doc"]
