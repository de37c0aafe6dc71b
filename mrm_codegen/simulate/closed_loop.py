"""Python API of the closed-loop simulation (used by the CLI, the benchmark and the verification engineer).

    log = run_closed_loop(spec, method="proposed", duration=None, ablations=(), controller_impl="c", seed=None)

``controller_impl``: ``"c"`` — plant, controller and loop compiled from the IR (fast path);
``"numpy"`` — the generated NumPy controller with the Python plant; ``"symbolic"`` — the controller
evaluated from its SymPy expressions (the reference), Python plant. All three run the same loop.
``precision="single"`` (with ``"c"``) runs the float32 generated library on the same double plant.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from mrm_codegen.simulate.baseline_tuning import tune_baseline
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.runs import IMPLS, run_many, run_scenario
from mrm_codegen.simulate.scenario import ParamEdit, make_scenario
from mrm_codegen.simulate.super_twisting_tuning import tune_super_twisting
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import load_valid_spec

__all__ = ["IMPLS", "as_spec", "run_closed_loop", "run_many", "run_scenario"]


def as_spec(spec: Spec | str | Path | None) -> Spec:
    return spec if isinstance(spec, Spec) else load_valid_spec(spec)


def run_closed_loop(spec: Spec | str | Path | None, method: str = "proposed", duration: float | None = None,
                    ablations: Sequence[str] = (), controller_impl: str = "c", seed: int | None = None, *,
                    baseline_gains: Sequence[float] | None = None, log_every: int = 1, quantised: bool = True,
                    progress: Callable[[int], None] | None = None, precision: str = "double",
                    edit_params: ParamEdit | None = None) -> SimulationLog:
    """One closed-loop run of the paper's experiment on the reference plant (docs/plant.md).

    ``seed`` replaces the spec's collision seed. For ``method="baseline"`` without ``baseline_gains`` the
    switching gain k_r is tuned first (:func:`mrm_codegen.simulate.baseline_tuning.tune_baseline`), for
    ``method="super_twisting"`` its (k1, k2) (:func:`mrm_codegen.simulate.super_twisting_tuning.tune_super_twisting`;
    ``baseline_gains`` then k1, k2 of each joint in turn).
    ``log_every`` keeps every n-th controller sample; ``quantised=False`` gives ideal sensors.
    ``edit_params(kind, names, values)`` runs other controller and plant parameter vectors than the spec's
    (:mod:`mrm_codegen.simulate.scenario`), also in the baseline's tuning.
    """
    sp_ = as_spec(spec)
    if method == "baseline" and baseline_gains is None:
        baseline_gains = tune_baseline(sp_, duration, seed, edit_params=edit_params).gains
    if method == "super_twisting" and baseline_gains is None:
        baseline_gains = tune_super_twisting(sp_, duration, seed, edit_params=edit_params).gains
    s = make_scenario(sp_, method, duration, tuple(ablations), seed,
                      None if baseline_gains is None else tuple(baseline_gains), quantised, edit_params=edit_params)
    return run_scenario(s, controller_impl, log_every, progress, precision)
