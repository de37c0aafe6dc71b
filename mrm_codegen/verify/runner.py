"""Orchestration of ``mrm-codegen verify``: every condition, then the report."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrm_codegen import output
from mrm_codegen.errors import UserError
from mrm_codegen.progress import stage
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.spec.loader import shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify import constants, quantisation, report, sampled_loop, theorem1, trajectory
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import Condition, Verdict, summarize

#: the simulated run the sampled conditions use: the spec's experiment, cut to this length [s]
VERIFY_DURATION = 20.0
CHECKS = ("theorem1", "constants", "loop", "trajectory")
#: the generate output a report speaks for unless ``--generated`` names another (``generate``'s default --out)
DEFAULT_GENERATED = Path("generated")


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


def _read_manifest(manifest: Path) -> tuple[bytes, dict[str, Any]]:
    """The bytes and the document of a ``generate`` manifest; ValueError saying why it is not one."""
    try:
        raw = manifest.read_bytes()
    except OSError as exc:
        raise ValueError(f"{manifest}: {exc.strerror or 'cannot be read'}") from None
    try:
        doc = json.loads(raw)
    except ValueError:
        raise ValueError(f"{manifest}: not JSON") from None
    if not (isinstance(doc, dict) and isinstance(doc.get("files"), dict) and isinstance(doc.get("spec"), dict)):
        raise ValueError(f"{manifest}: not a manifest of `mrm-codegen generate` (no spec and files entries)")
    return raw, doc


def _changed_file(folder: Path, shown: Path, files: dict[str, Any]) -> str | None:
    """The first file the manifest lists that is missing from ``folder`` or differs from its sha256
    (named under ``shown``, the folder as the report records it)."""
    for name in sorted(files):
        try:
            data = (folder / name).read_bytes()
        except OSError:
            return f"{shown / name} is missing"
        if hashlib.sha256(data).hexdigest() != files[name]:
            return f"{shown / name} differs from its manifest"
    return None


def check_generated(folder: str) -> Path:
    """``--generated DIR`` before any work: DIR must hold a ``generate`` manifest (UserError naming the
    option otherwise); whether it was made from this spec is a result of the report, not an error."""
    path = Path(folder)
    if not path.is_dir():
        raise UserError(f"--generated = {folder!r}: expected a folder written by `mrm-codegen generate` "
                        f"({'not a folder' if path.exists() else 'no such folder'})")
    try:
        _read_manifest(path / "manifest.json")
    except ValueError as exc:
        raise UserError(f"--generated = {folder!r}: expected a folder written by `mrm-codegen generate` ({exc})"
                        ) from None
    return path


def generated_files(spec_sha: str, folder: Path = DEFAULT_GENERATED) -> dict[str, Any]:
    """The generated files this report speaks for: those of ``folder/manifest.json`` if it was made from
    the same spec (same sha256) and every file it lists is in ``folder`` with its sha256, else none (the
    note says why). Paths are recorded as :func:`output.shown_path` gives them (relative to the working
    folder when inside it), so that the report is the same on every machine."""
    manifest = folder / "manifest.json"
    shown = Path(output.shown_path(folder))
    try:
        raw, doc = _read_manifest(manifest)
    except ValueError as exc:
        note = str(exc).replace(str(manifest), str(shown / "manifest.json")) if manifest.is_file() else \
            f"no {shown / 'manifest.json'}"
        return {"manifest": None, "manifest_sha256": None, "files": None, "note": note}
    sha = hashlib.sha256(raw).hexdigest()
    made_for = doc["spec"].get("sha256")
    entry = str(shown / "manifest.json")
    if made_for != spec_sha:
        return {"manifest": entry, "manifest_sha256": sha, "files": None,
                "note": f"{entry} was generated from another spec (sha256 {made_for})"}
    changed = _changed_file(folder, shown, doc["files"])
    if changed is not None:
        return {"manifest": entry, "manifest_sha256": sha, "files": None, "note": changed}
    return {"manifest": entry, "manifest_sha256": sha, "files": doc["files"],
            "note": "generated from this spec"}


def _simulate(spec: Spec, duration: float, quiet: bool = True) -> Any:
    from mrm_codegen.simulate import run_closed_loop
    from mrm_codegen.simulate.scenario import timing

    with stage("verify: simulation", timing(spec, duration)[3], quiet, unit="sample") as bar:
        return run_closed_loop(spec, method="proposed", duration=duration, controller_impl="c",
                               progress=bar.update)


def verify_spec(spec: Spec, spec_file: Path, *, checks: Sequence[str] = CHECKS, log: Any | None = None,
                duration: float | None = None, rel_tol: float = 1e-10, spec_shown: str | None = None,
                quiet: bool = True, generated: Path = DEFAULT_GENERATED) -> VerifyResult:
    """Evaluate the selected groups of conditions (all by default). ``log`` replaces the simulation;
    ``spec_shown`` is how the report names the spec file (default: ``spec_file`` as given);
    ``generated`` the generate output the report speaks for (:func:`generated_files`);
    ``quiet=False`` shows progress of the long stages (branch and bound, simulation) on a terminal."""
    unknown = set(checks) - set(CHECKS)
    if unknown:
        raise ValueError(f"unknown checks {sorted(unknown)}")
    model = ControllerModel(spec)
    try:
        model.params  # noqa: B018 - the parameter vector (game fit, centres) may be impossible for this spec
    except ValueError as exc:  # a spec built in code, not validated (load_valid_spec refuses these)
        # only the exact parameter conditions can be evaluated; they say why (e.g. game infeasible)
        checks = [c for c in checks if c == "constants"]
        blocked = f"the controller's parameters cannot be built: {exc}"
    else:
        blocked = None
    conds: list[Condition] = []
    timings: dict[str, float] = {}
    traj_data = loop = None
    sim_header = None
    t0 = time.perf_counter()
    if "theorem1" in checks:
        with stage("verify: branch and bound", spec.n, quiet, unit="joint") as bar:
            bounds = []
            for i in range(spec.n):
                bounds.append(theorem1.identifier_derivative_bound(model, i, rel_tol=rel_tol))
                bar.update(1)
        conds += theorem1.theorem1_conditions(model, bounds)
        timings["theorem1"] = time.perf_counter() - t0
    if "loop" in checks:
        t = time.perf_counter()
        c, loop = sampled_loop.loop_conditions(model)
        conds += c
        timings["loop"] = time.perf_counter() - t
        t = time.perf_counter()
        conds += quantisation.quantisation_conditions(spec, loop.loop if loop is not None else None)
        timings["quantisation"] = time.perf_counter() - t
    if "constants" in checks:
        t = time.perf_counter()
        conds += constants.game_feasibility(spec) + constants.c4_conditions(spec)
        conds += constants.property_conditions(spec)
        timings["constants"] = time.perf_counter() - t
    if "trajectory" in checks:
        t = time.perf_counter()
        if log is None:
            dur = min(spec.reference.duration, VERIFY_DURATION) if duration is None else duration
            try:
                log = _simulate(spec, dur, quiet)
            except SimulationDiverged as exc:  # a result: no run to sample, and the report says why
                log = None
                why = f"the simulated run diverged: {exc.divergence.line()}; no trajectory to sample"
                conds += trajectory.unavailable(model, why)
                sim_header = {"description": f"none: the {dur:g}-s run {exc.divergence.line()}",
                              "diverged": exc.divergence.as_json()}
            except Exception as exc:  # noqa: BLE001 - any failure of the run leaves these conditions UNKNOWN
                log = None
                conds += trajectory.unavailable(model, f"simulation failed: {type(exc).__name__}: {exc}")
        timings["simulation"] = time.perf_counter() - t
        t = time.perf_counter()
        if log is not None:
            c, traj_data = trajectory.trajectory_conditions(model, log)
            conds += c
            quantisation.compare_with_run([c for c in conds if c.id.startswith("Q[")], log)
            sim_header = {"description": trajectory.run_description(log), "settings": log.settings}
        timings["trajectory"] = time.perf_counter() - t
    if blocked is not None:
        conds += _blocked(spec, blocked)
    sha = spec_sha256(spec_file)
    header = {
        "tool": report.tool_header(),
        "spec": {"name": spec.meta.name, "file": spec_shown if spec_shown is not None else output.shown_path(spec_file),
                 "sha256": sha, **({"urdf": spec.urdf_chain.record()} if spec.urdf_chain is not None else {})},
        "generated": generated_files(sha, generated),
        "simulation": sim_header,
        "checks": list(checks),
    }
    return VerifyResult(conds, summarize(conds), header, traj_data, loop, timings)


def _blocked(spec: Spec, why: str) -> list[Condition]:
    """UNKNOWN rows for the model-dependent required conditions when the model cannot be built."""
    out = []
    for i in range(spec.n):
        for cid, eqs in (("T1a", ["Theorem 1"]), ("T1b", ["Theorem 1"]), ("rho", ["I3"]), ("Q", ["I3"])):
            out.append(Condition(id=f"{cid}[j{i + 1}]", equations=eqs, statement="needs the controller model",
                                 verdict=Verdict.UNKNOWN, method="not evaluated", margin=None, assumptions=[why],
                                 required=True, joint=i + 1))
    return out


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
