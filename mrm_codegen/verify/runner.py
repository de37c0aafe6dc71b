"""Orchestration of ``mrm-codegen verify``: every condition, then the report."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrm_codegen import output
from mrm_codegen.errors import UserError
from mrm_codegen.spec.loader import shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify import groups, report, sampled_loop, trajectory
from mrm_codegen.verify.coverage import DEFAULT_GENERATED, check_generated, generated_files
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import Condition, summarize

#: the groups of conditions (:mod:`.groups`), all evaluated by default
CHECKS = ("theorem1", "constants", "loop", "trajectory")


@dataclass
class VerifyResult:
    conditions: list[Condition]
    summary: dict[str, Any]
    header: dict[str, Any]
    trajectory: trajectory.TrajectoryData | None = None
    loop: sampled_loop.LoopAnalysis | None = None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return exit_code(self.summary)

    def condition(self, cid: str) -> Condition:
        for c in self.conditions:
            if c.id == cid:
                return c
        raise KeyError(cid)


def exit_code(summary: dict[str, Any]) -> int:
    """0 when every required condition is PROVED, 1 otherwise."""
    return 0 if summary["pass"] else 1


def verify_spec(spec: Spec, spec_file: Path, *, checks: Sequence[str] = CHECKS, log: Any | None = None,
                duration: float | None = None, rel_tol: float = 1e-10, spec_shown: str | None = None,
                quiet: bool = True, generated: Path = DEFAULT_GENERATED) -> VerifyResult:
    """Evaluate the selected groups of conditions (all by default), in the report's order. ``log`` replaces the
    simulation; ``spec_shown`` is how the report names the spec file (default: ``spec_file`` as given);
    ``generated`` the generate output the report speaks for (:func:`.coverage.generated_files`);
    ``quiet=False`` shows progress of the long stages (branch and bound, simulation) on a terminal."""
    unknown = set(checks) - set(CHECKS)
    if unknown:
        raise ValueError(f"unknown checks {sorted(unknown)}")
    model = ControllerModel(spec)
    checks, blocked = groups.usable_checks(model, checks)
    ev = groups.Evaluation()
    if "theorem1" in checks:
        groups.theorem1_group(ev, model, rel_tol, quiet)
    if "loop" in checks:
        groups.loop_group(ev, model)
    if "constants" in checks:
        groups.constants_group(ev, spec)
    if "trajectory" in checks:
        groups.trajectory_group(ev, model, log, duration, quiet)
    if blocked is not None:
        ev.conditions += groups.blocked_conditions(spec, blocked)
    header = report_header(spec, spec_file, spec_shown, generated, ev.simulation, checks)
    return VerifyResult(ev.conditions, summarize(ev.conditions), header, ev.trajectory, ev.loop, ev.timings)


def report_header(spec: Spec, spec_file: Path, spec_shown: str | None, generated: Path,
                  simulation: dict[str, Any] | None, checks: Sequence[str]) -> dict[str, Any]:
    """report.json's header: the tool, the spec (its sha256 decides whether ``generated`` is covered), the
    generated code the report speaks for, the simulated run and the groups evaluated."""
    sha = spec_sha256(spec_file)
    return {
        "tool": report.tool_header(),
        "spec": {"name": spec.meta.name, "file": spec_shown if spec_shown is not None else output.shown_path(spec_file),
                 "sha256": sha, **({"urdf": spec.urdf_chain.record()} if spec.urdf_chain is not None else {})},
        "generated": generated_files(sha, generated),
        "simulation": simulation,
        "checks": list(checks),
    }


def run_verify(spec_path: str | None, out_dir: str, *, checks: Sequence[str] = CHECKS,
               duration: float | None = None, quiet: bool = False, timings: dict[str, float] | None = None,
               generated: str | None = None) -> int:
    """The ``verify`` command: exit 0 when every required condition is PROVED, 1 otherwise; user errors
    (bad spec, unwritable output, a ``generated`` folder without a generate manifest) raise
    :class:`~mrm_codegen.errors.UserError` (exit 2). ``generated``: the generate output the report speaks
    for (default ``generated/``, "not covered" when it is absent)."""
    out = Path(out_dir)
    report.check_out(out, out_dir)
    gen = DEFAULT_GENERATED if generated is None else check_generated(generated)
    unknown = set(checks) - set(CHECKS)
    if unknown:
        raise UserError(f"verify: unknown checks {sorted(unknown)} (expected some of {', '.join(CHECKS)})")
    spec = load_valid_spec(spec_path)
    spec_file = Path(spec_path) if spec_path is not None else shipped_spec_path()
    result = verify_spec(spec, spec_file, checks=checks, duration=duration, spec_shown=output.shown_spec(spec_path),
                         quiet=quiet, generated=gen)
    t_report = time.perf_counter()
    report.write_report(out, out_dir, result.header, result.conditions, result.summary, result.trajectory,
                        result.loop)
    if timings is not None:
        timings.update(result.timings, report=time.perf_counter() - t_report)
    if not quiet:
        s = result.summary
        print(f"verify {spec.meta.name}: {'PASS' if s['pass'] else 'NOT PASSED'} — "
              f"{s['required_proved']}/{s['required']} required PROVED; {report.verdict_line(result.conditions)}"
              f" -> {out}/report.md", file=sys.stdout)
    return result.exit_code
