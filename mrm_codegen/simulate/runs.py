"""Running built scenarios: one, or many in parallel, with the compiled or a Python controller.

Below both :mod:`.closed_loop` (the Python API, which tunes the baseline first) and :mod:`.baseline_tuning`
(which runs scenarios while it tunes), so neither has to import the other back.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

from mrm_codegen.errors import UserError
from mrm_codegen.options import Precision
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.scenario import Scenario

IMPLS = ("c", "numpy", "symbolic")


def _check_precision(controller_impl: str, precision: str) -> None:
    if not Precision.parse(precision, "precision").is_default:
        raise UserError(f"precision = '{precision}' with controller_impl = {controller_impl!r}: the float32 "
                        "controller is the compiled one; expected controller_impl = 'c'")


def run_scenario(s: Scenario, controller_impl: str = "c", log_every: int = 1,
                 progress: Callable[[int], None] | None = None, precision: Precision | str = Precision.DOUBLE
          ) -> SimulationLog:
    """``precision`` ("double" or "single": the float32 library) applies to the compiled controller only."""
    # the loops are imported here: loading either costs the C or NumPy back end, needed only when run
    if controller_impl == "c":
        from mrm_codegen.simulate.c_loop import run_c

        return run_c(s, log_every=log_every, chunk=max(1, round(1.0 / s.T)), progress=progress,
                     precision=precision)
    _check_precision(controller_impl, precision)
    if controller_impl in ("numpy", "symbolic"):
        from mrm_codegen.simulate.python_loop import run_python

        return run_python([s], controller_impl, log_every=log_every, progress=progress)[0]
    raise UserError(f"controller_impl = {controller_impl!r}: expected one of {', '.join(IMPLS)}")


def run_many(scenarios: Sequence[Scenario], controller_impl: str = "c", log_every: int = 1,
             workers: int = 2, progress: Callable[[int], None] | None = None,
             precision: Precision | str = Precision.DOUBLE) -> list[SimulationLog]:
    """Independent scenarios in parallel. The compiled loop releases the GIL (ctypes), so threads use
    both cores; the Python paths run each batch of same-structure scenarios vectorised instead.
    ``progress(k)`` is called with the samples done, from whichever thread did them."""
    if controller_impl != "c":
        _check_precision(controller_impl, precision)
        from mrm_codegen.simulate.python_loop import run_python

        batch = len(scenarios)  # one step of the vectorised loop advances every scenario
        return run_python(list(scenarios), controller_impl, log_every=log_every,
                          progress=None if progress is None else lambda k: progress(k * batch))
    if scenarios:  # compile once before the threads start
        from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults

        for s in scenarios:
            compiled_loop(s.st, s.ps, s.method, library_defaults(s), precision)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: run_scenario(s, "c", log_every, progress, precision), scenarios))
