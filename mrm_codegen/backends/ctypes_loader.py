"""Call generated C functions from Python (tests, verification, benchmarks) through ctypes.

``GeneratedC(path, functions, precision, prefix)`` loads a shared library built from a generated
source (``compile_shared``) and exposes each IR function's ``<prefix><name>_eval`` entry point as a
NumPy-in/NumPy-out call, looping over a leading batch dimension.
"""

from __future__ import annotations

import ctypes
import pathlib
from collections.abc import Sequence

import numpy as np

from mrm_codegen.symbolic.ir import Function


class GeneratedC:
    def __init__(self, path: pathlib.Path | str, functions: Sequence[Function], precision: str = "double",
                 prefix: str = "mrm_", suffix: str = "_eval") -> None:
        self.lib = ctypes.CDLL(str(path))
        self.dtype = np.float64 if precision == "double" else np.float32
        ctype = ctypes.c_double if precision == "double" else ctypes.c_float
        self._ptr = ctypes.POINTER(ctype)
        self.functions = {fn.name: fn for fn in functions}
        self._symbols = {}
        for fn in functions:
            f = getattr(self.lib, prefix + fn.name + suffix)
            f.argtypes = [self._ptr] * (len(fn.inputs) + len(fn.outputs))
            f.restype = None
            self._symbols[fn.name] = f

    def __call__(self, name: str, *inputs: np.ndarray) -> list[np.ndarray]:
        """Outputs of function ``name``; inputs (size,) or (batch, size), converted to the library's type."""
        fn = self.functions[name]
        arrs = [np.asarray(a, dtype=self.dtype) for a in inputs]
        single = arrs[0].ndim == 1
        arrs = [np.atleast_2d(a) for a in arrs]
        batch = max(a.shape[0] for a in arrs)
        arrs = [np.ascontiguousarray(np.broadcast_to(a, (batch, p.size))) for a, p in
                zip(arrs, fn.inputs, strict=True)]
        outs = [np.zeros((batch, p.size), dtype=self.dtype) for p in fn.outputs]
        f = self._symbols[name]
        for b in range(batch):
            f(*[a[b].ctypes.data_as(self._ptr) for a in arrs], *[o[b].ctypes.data_as(self._ptr) for o in outs])
        return [o[0] for o in outs] if single else outs
