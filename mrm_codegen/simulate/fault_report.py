"""``simulate --faults FILE``: one compiled run per fault, its measures against the stated bounds, and the
report (``faults.json``, ``faults.md``, a figure per fault) in the simulate output folder.

The bounds (docs/faults.md gives the reasons):

* **torque**: at every sample the command reaching the plant is finite and |u_i| <= u_max_i (the
  saturation (71) on OK steps; the degraded rule on the others, whose u_last comes from an OK step, whose
  holding torque is clamped to u_max and whose |u_safe| <= u_max is checked by the spec validation);
* **excursion**: |e_i| <= :data:`E_FAULT_RAD` from the fault's start to the end of the recovery window;
* **recovery**: |e_i| back inside the steady band |e_i| < :data:`E_STEADY_RAD` (the paper's steady-state
  bound, Section IV), and staying there for :data:`DWELL_S`, within T_rec of the fault's end, where
  T_rec = ln(E_FAULT_RAD / E_STEADY_RAD) / alpha_e + :data:`L_SETTLE_S` (:func:`recovery_bound`): once the
  filtered error l = edot + alpha_e e (24) is back at 0 the position error decays as exp(-alpha_e t), a
  2-s time constant at the paper's alpha_e = 0.5 1/s, so no controller can be asked to do better than
  that from the largest allowed excursion; L_SETTLE_S is the time l is given to settle.

The faulted runs use the collision-free twin of the spec (a pulse in the recovery window would be counted
against the fault) with the same seed, precision and duration as the normal runs.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen.progress import stage
from mrm_codegen.simulate.fault_loop import FaultLog, compiled_fault_loop, run_fault
from mrm_codegen.simulate.faults import KINDS, Fault, FaultPlan
from mrm_codegen.simulate.metrics import DWELL_S, STEADY_START_S
from mrm_codegen.simulate.scenario import Scenario

#: excursion bound [rad]: 3 deg, 12.5 mm at the tip of a 0.25-m link; 25 x the paper's steady bound 2e-3 rad
E_FAULT_RAD = 0.05
#: the steady band [rad]: the paper's steady-state bound of the proposed method (Section IV)
E_STEADY_RAD = 2e-3
#: the time [s] the filtered error l (24) is given to settle: the collision recovery window (metrics.POST_S)
L_SETTLE_S = 1.0
LOG_EVERY = 4  # 1 kHz logs, as the normal runs


def run_plan(s: Scenario, plan: FaultPlan, precision: str, quiet: bool,
             params: np.ndarray | None = None) -> tuple[FaultLog, list[FaultLog]]:
    """The fault-free run and one run per fault, two at a time (ctypes releases the GIL); ``params``: the
    controller parameters given at run time (default the scenario's, :func:`run_fault`)."""
    from mrm_codegen.simulate.c_loop import library_defaults

    compiled_fault_loop(s.st, s.ps, library_defaults(s), precision)  # compile once, before the threads
    jobs: list[tuple[Fault | None, np.ndarray | None]] = [(None, None)]
    jobs += [(f, f.mask(s.T, s.K, plan.seed, k)) for k, f in enumerate(plan.faults)]
    with stage("faults", len(jobs), quiet, unit="run") as bar, ThreadPoolExecutor(max_workers=2) as pool:
        def one(job: tuple[Fault | None, np.ndarray | None]) -> FaultLog:
            log = run_fault(s, job[0], job[1], LOG_EVERY, precision, params)
            bar.update(1)
            return log
        logs = list(pool.map(one, jobs))
    return logs[0], logs[1:]


def recovery_bound(alpha_e: Sequence[float]) -> list[float]:
    """T_rec of each joint [s]: the exp(-alpha_e t) decay from E_FAULT_RAD to E_STEADY_RAD plus L_SETTLE_S."""
    return [math.log(E_FAULT_RAD / E_STEADY_RAD) / a + L_SETTLE_S for a in alpha_e]


def settling_time(t: np.ndarray, e: np.ndarray, t_end: float, bound: float) -> float | None:
    """Seconds after ``t_end`` until |e| < E_STEADY_RAD for DWELL_S, within ``bound``; None if not."""
    w = np.flatnonzero((t >= t_end - 1e-9) & (t <= t_end + bound + DWELL_S))
    if w.size < 2:
        return None
    m = max(1, int(round(DWELL_S / (t[1] - t[0]))))
    inside = (np.abs(e[w]) < E_STEADY_RAD).astype(int)
    runs = np.convolve(inside, np.ones(m, dtype=int), "valid")
    ok = np.flatnonzero(runs == m)
    if ok.size and t[w[ok[0]]] - t_end <= bound:
        return round(max(0.0, float(t[w[ok[0]]] - t_end)), 9)  # a sample time: no rounding residue
    return None


def fault_measures(f: Fault, log: FaultLog, bound: list[float], u_max: np.ndarray, hits: int) -> dict[str, Any]:
    n = len(bound)
    row: dict[str, Any] = {
        "name": f.name, "kind": f.kind, "signal": f.signal, "joint": None if f.joint is None else f.joint + 1,
        "start_s": f.start, "duration_s": f.duration, "rate": f.rate, "counts": f.counts, "value": f.value,
        "hit_samples": hits, "non_ok_steps": log.non_ok, "missed_periods": log.missed,
        "nonfinite_u_samples": log.nonfinite_u, "max_abs_u_Nm": [float(v) for v in log.max_abs_u],
        "u_max_Nm": [float(v) for v in u_max],
    }
    row["torque_ok"] = bool(log.nonfinite_u == 0 and np.all(log.max_abs_u <= u_max * (1 + 1e-12)))
    if log.diverged is not None:
        row.update({"diverged": log.diverged.as_json(), "pass": False})
        return row
    during = (log.t >= f.start) & (log.t < f.end)
    window = (log.t >= f.start) & (log.t <= f.end + max(bound))
    row["max_abs_e_during_rad"] = [float(np.abs(log.e[during, j]).max()) if during.any() else 0.0 for j in range(n)]
    row["max_abs_e_rad"] = [float(np.abs(log.e[window, j]).max()) for j in range(n)]
    row["recovery_s"] = [settling_time(log.t, log.e[:, j], f.end, bound[j]) for j in range(n)]
    row["excursion_ok"] = bool(max(row["max_abs_e_rad"]) <= E_FAULT_RAD)
    row["recovered"] = all(r is not None for r in row["recovery_s"])
    row["pass"] = bool(row["torque_ok"] and row["excursion_ok"] and row["recovered"])
    return row


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")[:40] or "fault"


def report(s: Scenario, plan: FaultPlan, shown: str, sha: str, precision: str, nominal: FaultLog,
           logs: list[FaultLog]) -> dict[str, Any]:
    """faults.json's document."""
    steady = nominal.t >= STEADY_START_S
    bound = recovery_bound(s.spec.gains.alpha_e)
    u_max = np.array(s.spec.model.u_max)
    rows = []
    for k, (f, lg) in enumerate(zip(plan.faults, logs, strict=True)):
        row = fault_measures(f, lg, bound, u_max, int(f.mask(s.T, s.K, plan.seed, k).sum()))
        row["figure"] = f"fault{k + 1:02d}_{slug(f.name)}.png"
        rows.append(row)
    d = s.spec.degraded
    return {
        "settings": {
            "faults_file": shown, "faults_sha256": sha, "seed": plan.seed, "controller_precision": precision,
            "duration_s": s.duration, "controller_period_s": s.T, "collision_mode": "none (collision-free twin)",
            "log_rate_hz": 1.0 / (s.T * LOG_EVERY), "steady_start_s": STEADY_START_S,
            "degraded": {"hold_periods": d.hold_periods, "holding_ramp_periods": d.holding_ramp_periods,
                         "holding_periods": d.holding_periods, "ramp_periods": d.ramp_periods,
                         "holding_filter_periods": d.holding_filter_periods, "safe_torque_Nm": list(d.safe_torque)},
            "bounds": {"excursion_rad": E_FAULT_RAD, "steady_band_rad": E_STEADY_RAD, "recovery_s": bound,
                       "recovery": "ln(excursion / steady band) / alpha_e + l settling time",
                       "l_settle_s": L_SETTLE_S, "dwell_s": DWELL_S,
                       "torque": "finite and |u_i| <= u_max_i at every sample"},
        },
        "nominal": {"steady_max_abs_e_rad": [float(v) for v in np.abs(nominal.e[steady]).max(axis=0)],
                    "non_ok_steps": nominal.non_ok},
        "faults": rows,
        "summary": {"n_faults": len(rows), "n_pass": sum(r["pass"] for r in rows),
                    "torque_ok": all(r["torque_ok"] for r in rows)},
    }


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v)
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown(doc: dict[str, Any]) -> str:
    st, b = doc["settings"], doc["settings"]["bounds"]
    lines = [
        "# Fault injection — closed loop through the degraded mode", "",
        f"Faults file `{st['faults_file']}` (seed {st['seed']}), controller precision {st['controller_precision']}, "
        f"{st['duration_s']:g} s per run, collision-free plant; one run per fault. Degraded mode: hold "
        f"{st['degraded']['hold_periods']} periods, ramp {st['degraded']['holding_ramp_periods']} periods to the "
        f"holding torque (tau_F_hat / gear low-passed over {st['degraded']['holding_filter_periods']} periods; "
        "0: off), "
        f"hold it {st['degraded']['holding_periods']} periods, ramp {st['degraded']['ramp_periods']} periods to "
        f"{_fmt(st['degraded']['safe_torque_Nm'])} Nm (docs/faults.md).", "",
        f"Bounds: torque finite and \\|u_i\\| <= u_max_i at every sample; \\|e_i\\| <= {b['excursion_rad']:g} rad "
        f"from the fault's start to the end of the recovery window; back in the steady band \\|e_i\\| < "
        f"{b['steady_band_rad']:g} rad (the paper's steady bound) for {b['dwell_s']:g} s within T_rec = "
        f"{_fmt(b['recovery_s'])} s of its end ({b['recovery']}). Fault-free steady max \\|e\\|: "
        f"{_fmt(doc['nominal']['steady_max_abs_e_rad'])} rad.", "",
        f"**{doc['summary']['n_pass']} of {doc['summary']['n_faults']} faults within all bounds; torque finite and "
        f"within u_max in {'every' if doc['summary']['torque_ok'] else 'NOT every'} run.**", "",
        "| # | fault | kind | window [s] | hit samples | non-OK steps | missed | non-finite u | max \\|u\\| [Nm] "
        "| max \\|e\\| during [rad] | max \\|e\\| to end of window [rad] | recovery [s] | pass |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(doc["faults"]):
        if "diverged" in r:
            lines.append(f"| {k + 1} | {r['name']} | {r['kind']} | {r['start_s']:g}+{r['duration_s']:g} | "
                         f"{r['hit_samples']} | {r['non_ok_steps']} | {r['missed_periods']} | "
                         f"{r['nonfinite_u_samples']} | {_fmt(r['max_abs_u_Nm'])} | diverged at "
                         f"{r['diverged']['t_s']:g} s | — | — | **FAIL** |")
            continue
        lines.append(
            f"| {k + 1} | {r['name']} | {r['kind']} | {r['start_s']:g}+{r['duration_s']:g} | {r['hit_samples']} | "
            f"{r['non_ok_steps']} | {r['missed_periods']} | {r['nonfinite_u_samples']} | {_fmt(r['max_abs_u_Nm'])} | "
            f"{_fmt(r['max_abs_e_during_rad'])} | {_fmt(r['max_abs_e_rad'])} | {_fmt(r['recovery_s'])} | "
            f"{'pass' if r['pass'] else '**FAIL**'} |")
    lines += ["", "Kinds: " + "; ".join(f"`{k}`: {v}" for k, v in KINDS.items()) + ".", "",
              "Figures: " + ", ".join(f"`{r['figure']}`" for r in doc["faults"]) + "."]
    return "\n".join(lines) + "\n"


def write_report(out: Path, doc: dict[str, Any], nominal: FaultLog, logs: list[FaultLog], plan: FaultPlan) -> None:
    (out / "faults.json").write_text(json.dumps(doc, indent=2) + "\n")
    (out / "faults.md").write_text(markdown(doc))
    from mrm_codegen.simulate.fault_figures import fault_figure

    bounds = doc["settings"]["bounds"]
    for f, lg, row in zip(plan.faults, logs, doc["faults"], strict=True):
        fault_figure(out / row["figure"], f, lg, nominal, bounds["steady_band_rad"], bounds["excursion_rad"],
                     max(bounds["recovery_s"]))
