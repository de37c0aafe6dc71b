"""The four groups of conditions ``verify`` evaluates, one function each, in the report's order: Theorem 1
(the identifier's derivative bound by branch and bound, then T1a/T1b), the sampled-data loop (and the
encoder quantisation through it), the exact constants (the game, C4, the plant's properties), and the
trajectory conditions sampled on a simulated run. Each adds its conditions and its time to one
:class:`Evaluation`."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from mrm_codegen.progress import stage
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.spec.schema import Spec
from mrm_codegen.verify import constants, quantisation, sampled_loop, theorem1, trajectory
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import Condition, Verdict

#: the simulated run the sampled conditions use: the spec's experiment, cut to this length [s]
VERIFY_DURATION = 20.0


@dataclass
class Evaluation:
    """What the groups found: the conditions in report order, the seconds each stage took, the sampled
    trajectory and the loop analysis (the report's figures), and the simulated run's header entry."""

    conditions: list[Condition] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    trajectory: trajectory.TrajectoryData | None = None
    loop: sampled_loop.LoopAnalysis | None = None
    simulation: dict[str, Any] | None = None

    @contextmanager
    def timed(self, name: str) -> Iterator[None]:
        t = time.perf_counter()
        yield
        self.timings[name] = time.perf_counter() - t


def usable_checks(model: ControllerModel, checks: Sequence[str]) -> tuple[list[str], str | None]:
    """The groups that can run on this model, and why the others cannot (None when all can): a spec built in
    code and not validated may have no parameter vector (game fit, centres); load_valid_spec refuses those."""
    try:
        model.params  # noqa: B018 - the parameter vector (game fit, centres) may be impossible for this spec
    except ValueError as exc:
        # only the exact parameter conditions can be evaluated; they say why (e.g. game infeasible)
        return [c for c in checks if c == "constants"], f"the controller's parameters cannot be built: {exc}"
    return list(checks), None


def theorem1_group(ev: Evaluation, model: ControllerModel, rel_tol: float, quiet: bool) -> None:
    """T1a/T1b from S' = sup ||d sigma_iv / d xhat_iv||, bounded per joint by branch and bound to ``rel_tol``."""
    with ev.timed("theorem1"):
        with stage("verify: branch and bound", model.spec.n, quiet, unit="joint") as bar:
            bounds = []
            for i in range(model.spec.n):
                bounds.append(theorem1.identifier_derivative_bound(model, i, rel_tol=rel_tol))
                bar.update(1)
        ev.conditions += theorem1.theorem1_conditions(model, bounds)


def loop_group(ev: Evaluation, model: ControllerModel) -> None:
    """The sampled-data loop's certificate, then the encoder quantisation through the same loop."""
    with ev.timed("loop"):
        c, ev.loop = sampled_loop.loop_conditions(model)
        ev.conditions += c
    with ev.timed("quantisation"):
        ev.conditions += quantisation.quantisation_conditions(model.spec,
                                                              ev.loop.loop if ev.loop is not None else None)


def constants_group(ev: Evaluation, spec: Spec) -> None:
    """The exact conditions on the spec's numbers: the game's feasibility, C4, the plant's properties."""
    with ev.timed("constants"):
        ev.conditions += constants.game_feasibility(spec) + constants.c4_conditions(spec)
        ev.conditions += constants.property_conditions(spec)


def simulated_run(spec: Spec, duration: float, quiet: bool = True) -> Any:
    """The proposed method's compiled closed loop over ``duration`` s, the run the trajectory conditions sample."""
    from mrm_codegen.simulate import run_closed_loop
    from mrm_codegen.simulate.scenario import timing

    with stage("verify: simulation", timing(spec, duration)[3], quiet, unit="sample") as bar:
        return run_closed_loop(spec, method="proposed", duration=duration, controller_impl="c",
                               progress=bar.update)


def trajectory_group(ev: Evaluation, model: ControllerModel, log: Any | None, duration: float | None,
                     quiet: bool) -> None:
    """The conditions sampled on a run (``log``, or one simulated here); a run that diverges or fails is a
    result: those conditions are UNKNOWN and say why. The quantisation conditions are compared with the run."""
    spec = model.spec
    with ev.timed("simulation"):
        if log is None:
            dur = min(spec.reference.duration, VERIFY_DURATION) if duration is None else duration
            try:
                log = simulated_run(spec, dur, quiet)
            except SimulationDiverged as exc:  # a result: no run to sample, and the report says why
                log = None
                why = f"the simulated run diverged: {exc.divergence.line()}; no trajectory to sample"
                ev.conditions += trajectory.unavailable(model, why)
                ev.simulation = {"description": f"none: the {dur:g}-s run {exc.divergence.line()}",
                                 "diverged": exc.divergence.as_json()}
            except Exception as exc:  # noqa: BLE001 - any failure of the run leaves these conditions UNKNOWN
                log = None
                ev.conditions += trajectory.unavailable(model, f"simulation failed: {type(exc).__name__}: {exc}")
    with ev.timed("trajectory"):
        if log is not None:
            c, ev.trajectory = trajectory.trajectory_conditions(model, log)
            ev.conditions += c
            quantisation.compare_with_run([c for c in ev.conditions if c.id.startswith("Q[")], log)
            ev.simulation = {"description": trajectory.run_description(log), "settings": log.settings}


def blocked_conditions(spec: Spec, why: str) -> list[Condition]:
    """UNKNOWN rows for the model-dependent required conditions when the model cannot be built."""
    out = []
    for i in range(spec.n):
        for cid, eqs in (("T1a", ["Theorem 1"]), ("T1b", ["Theorem 1"]), ("rho", ["I3"]), ("Q", ["I3"])):
            out.append(Condition(id=f"{cid}[j{i + 1}]", equations=eqs, statement="needs the controller model",
                                 verdict=Verdict.UNKNOWN, method="not evaluated", margin=None, assumptions=[why],
                                 required=True, joint=i + 1))
    return out
