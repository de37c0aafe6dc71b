"""Python API of the closed-loop simulation (used by the CLI, the benchmark and the verification engineer).

    log = run_closed_loop(spec, method="proposed", duration=None, ablations=(), controller_impl="c", seed=None)

``controller_impl``: ``"c"`` — plant, controller and loop compiled from the IR (fast path);
``"numpy"`` — the generated NumPy controller with the Python plant; ``"symbolic"`` — the controller
evaluated from its SymPy expressions (the reference), Python plant. All three run the same loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mrm_codegen.errors import UserError
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.scenario import Scenario, make_scenario
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import load_valid_spec

IMPLS = ("c", "numpy", "symbolic")


def as_spec(spec: Spec | str | Path | None) -> Spec:
    return spec if isinstance(spec, Spec) else load_valid_spec(spec)


def run_scenario(s: Scenario, controller_impl: str = "c", log_every: int = 1,
                 progress: Callable[[int], None] | None = None) -> SimulationLog:
    if controller_impl == "c":
        from mrm_codegen.simulate.c_loop import run_c

        return run_c(s, log_every=log_every, chunk=max(1, round(1.0 / s.T)), progress=progress)
    if controller_impl in ("numpy", "symbolic"):
        from mrm_codegen.simulate.python_loop import run_python

        return run_python([s], controller_impl, log_every=log_every, progress=progress)[0]
    raise UserError(f"controller_impl = {controller_impl!r}: expected one of {', '.join(IMPLS)}")


def run_closed_loop(spec: Spec | str | Path | None, method: str = "proposed", duration: float | None = None,
                    ablations: Sequence[str] = (), controller_impl: str = "c", seed: int | None = None, *,
                    baseline_gains: Sequence[float] | None = None, log_every: int = 1, quantised: bool = True,
                    progress: Callable[[int], None] | None = None) -> SimulationLog:
    """One closed-loop run of the paper's experiment on the reference plant (docs/plant.md).

    ``seed`` replaces the spec's collision seed. For ``method="baseline"`` without ``baseline_gains`` the
    switching gain k_r is tuned first (:func:`mrm_codegen.simulate.baseline_tuning.tune_baseline`).
    ``log_every`` keeps every n-th controller sample; ``quantised=False`` gives ideal sensors.
    """
    sp_ = as_spec(spec)
    if method == "baseline" and baseline_gains is None:
        from mrm_codegen.simulate.baseline_tuning import tune_baseline

        baseline_gains = tune_baseline(sp_, duration, seed).gains
    s = make_scenario(sp_, method, duration, tuple(ablations), seed,
                      None if baseline_gains is None else tuple(baseline_gains), quantised)
    return run_scenario(s, controller_impl, log_every, progress)


def run_many(scenarios: Sequence[Scenario], controller_impl: str = "c", log_every: int = 1,
             workers: int = 2, progress: Callable[[int], None] | None = None) -> list[SimulationLog]:
    """Independent scenarios in parallel. The compiled loop releases the GIL (ctypes), so threads use
    both cores; the Python paths run each batch of same-structure scenarios vectorised instead.
    ``progress(k)`` is called with the samples done, from whichever thread did them."""
    if controller_impl != "c":
        from mrm_codegen.simulate.python_loop import run_python

        batch = len(scenarios)  # one step of the vectorised loop advances every scenario
        return run_python(list(scenarios), controller_impl, log_every=log_every,
                          progress=None if progress is None else lambda k: progress(k * batch))
    if scenarios:  # compile once before the threads start
        from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults

        for s in scenarios:
            compiled_loop(s.st, s.ps, s.method, library_defaults(s))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: run_scenario(s, "c", log_every, progress), scenarios))
