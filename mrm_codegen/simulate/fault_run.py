"""``simulate --faults FILE``: the fault plan, read and checked against the run before any work (a malformed
file fails with nothing run and nothing written), then the proposed controller run once per fault through
the generated library's degraded mode, and the report (docs/faults.md)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrm_codegen import output
from mrm_codegen.options import Precision
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.divergence import Divergence
from mrm_codegen.simulate.experiment import collision_free
from mrm_codegen.simulate.faults import FaultPlan, load_faults
from mrm_codegen.simulate.scenario import Scenario, make_scenario
from mrm_codegen.spec import spec_sha256
from mrm_codegen.spec.schema import Spec

if TYPE_CHECKING:  # the fault loop compiles its C: loaded only when --faults is given
    from mrm_codegen.simulate.fault_loop import FaultLog


@dataclass(frozen=True)
class FaultInjection:
    """The faults of ``file`` and the collision-free proposed scenario they are injected into."""

    file: str
    plan: FaultPlan
    scenario: Scenario


@dataclass(frozen=True)
class FaultResult:
    """The faults' report document, the runs behind it and the runs that diverged (each makes the exit code 1)."""

    fdoc: dict[str, Any]
    nominal: FaultLog
    logs: list[FaultLog]
    plan: FaultPlan
    diverged: list[Divergence]

    def settings(self) -> dict[str, str]:
        """metrics.json's ``settings.faults``: the file, where the report is, how many faults passed."""
        return {"file": self.fdoc["settings"]["faults_file"], "report": "faults.md, faults.json",
                "passed": f"{self.fdoc['summary']['n_pass']} of {self.fdoc['summary']['n_faults']}"}

    def write(self, folder: Path) -> None:
        from mrm_codegen.simulate import fault_report

        fault_report.write_report(folder, self.fdoc, self.nominal, self.logs, self.plan)


def plan_faults(faults: str | None, spec: Spec, duration: float | None) -> FaultInjection | None:
    """The plan of ``--faults``, every fault fitting in the run with time to recover before the steady
    window ends (:meth:`~mrm_codegen.simulate.faults.FaultPlan.check_fits`); None without the option."""
    if faults is None:
        return None
    from mrm_codegen.simulate.fault_report import recovery_bound

    plan = load_faults(faults, spec.n)
    scenario = make_scenario(collision_free(spec), "proposed", duration)
    plan.check_fits(scenario.duration, max(recovery_bound(spec.gains.alpha_e)) + mx.DWELL_S, mx.STEADY_START_S)
    return FaultInjection(faults, plan, scenario)


def run_faults(fp: FaultInjection | None, precision: Precision, quiet: bool) -> FaultResult | None:
    """The fault-free run and one run per fault (:func:`.fault_report.run_plan`) and their report."""
    if fp is None:
        return None
    from mrm_codegen.simulate import fault_report

    nominal, flogs = fault_report.run_plan(fp.scenario, fp.plan, precision, quiet)
    fdoc = fault_report.report(fp.scenario, fp.plan, output.shown_spec(fp.file), spec_sha256(Path(fp.file)),
                               precision, nominal, flogs)
    diverged = [dataclasses.replace(lg.diverged, method=f"fault {k + 1} ({f.name})")
                for k, (f, lg) in enumerate(zip(fp.plan.faults, flogs, strict=True)) if lg.diverged is not None]
    return FaultResult(fdoc, nominal, flogs, fp.plan, diverged)
