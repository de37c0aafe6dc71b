"""The fault plan of tests/simulate/test_faults.py over many draws of the chaotic loop (docs/faults.md, "Robustness over
rounding"): the shipped values and N seeded random draws, each 1-3 controller or plant parameters (w_c0, the
RISE and critic gains, the friction model; the plant's friction, a link mass or inertia) moved by 1-4 ulp
with np.nextafter and the fault seed 3 or 11, for the shipped degraded mode and for the rule before the holding
torque (``holding_filter_periods = 0, holding_ramp_periods = 400, holding_periods = 0``: hold 10 ms, ramp
100 ms to u_safe = 0). Per fault the worst max |e| and recovery per joint over the draws and how many draws
broke a bound.

    python bench/bench_fault_draws.py [--draws 24] [--rng 20]

Writes its section of docs/faults.md (between the bench_fault_draws markers) and prints it. Not a timed
test: 2 x 25 plans of 10 faults take about 6 min on two cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from doc_section import write_section  # bench/: the script's own folder

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "faults.md"
START, END = "<!-- bench_fault_draws:start -->", "<!-- bench_fault_draws:end -->"
#: the [degraded] table of the rule before the holding torque (its defaults before issue 20)
BEFORE = "\n[degraded]\nholding_filter_periods = 0\nholding_ramp_periods = 400\nholding_periods = 0\n"
CTRL_FIELDS = ("w_c0", "alpha_iv", "beta_iv", "gamma_iv", "alpha_c", "fb", "fc", "fs")
PLANT_FIELDS = ("fb", "fc", "fs", "mass", "I_yy")


def _test_faults():
    spec = importlib.util.spec_from_file_location("mrm_bench_test_faults", ROOT / "tests" / "test_faults.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "tests"))
    spec.loader.exec_module(module)
    return module


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=24, help="random draws besides the shipped values")
    ap.add_argument("--rng", type=int, default=20, help="seed of the draws")
    args = ap.parse_args()

    import numpy as np

    from mrm_codegen.plant.layout import plant_param_layout
    from mrm_codegen.simulate import fault_report
    from mrm_codegen.simulate.c_loop import library_defaults
    from mrm_codegen.simulate.cli import collision_free
    from mrm_codegen.simulate.fault_loop import compiled_fault_loop, run_fault
    from mrm_codegen.simulate.scenario import make_scenario
    from mrm_codegen.spec.loader import parse_spec
    from mrm_codegen.symbolic.layout import param_layout

    tf = _test_faults()
    text = (ROOT / "specs" / "reference.toml").read_text()
    base = make_scenario(collision_free(parse_spec(text)), "proposed", tf.DURATION)
    names, pnames = param_layout(base.st).names(), plant_param_layout(base.st.n).names()
    cands = [("ctrl", k) for k, nm in enumerate(names) if nm.split("_", 1)[-1].rsplit("_", 1)[0] in CTRL_FIELDS
             or nm.split("_", 1)[-1] in CTRL_FIELDS]
    cands += [("plant", k) for k, nm in enumerate(pnames) if nm.split("_", 1)[-1] in PLANT_FIELDS]
    rng = np.random.default_rng(args.rng)
    draws = [((), 3)]
    for d in range(args.draws):
        picks = [cands[j] for j in rng.choice(len(cands), size=int(rng.integers(1, 4)), replace=False)]
        draws.append((tuple((w, k, int(rng.choice([-4, -3, -2, -1, 1, 2, 3, 4]))) for w, k in picks), (3, 11)[d % 2]))

    def values(s, draw):
        c, p = s.ctrl_params.copy(), s.plant_params.copy()
        for where, k, ulps in draw:
            a = c if where == "ctrl" else p
            for _ in range(abs(ulps)):
                a[k] = np.nextafter(a[k], np.inf if ulps > 0 else -np.inf)
        return c, p

    results = {}
    for label, table in (("before (ramp to 0 Nm)", BEFORE), ("holding torque (shipped)", "")):
        spec = parse_spec(text + table)
        s0 = make_scenario(collision_free(spec), "proposed", tf.DURATION)
        compiled_fault_loop(s0.st, s0.ps, library_defaults(s0), "double")
        bound, u_max = fault_report.recovery_bound(spec.gains.alpha_e), np.array(spec.model.u_max)
        jobs = []
        for draw, seed in draws:
            c, p = values(s0, draw)
            jobs += [(dataclasses.replace(s0, plant_params=p), c, seed, k, f) for k, f in enumerate(tf.PLAN.faults)]

        def one(job, bound=bound, u_max=u_max):
            s, c, seed, k, f = job
            mask = f.mask(s.T, s.K, seed, k)
            return fault_report.fault_measures(f, run_fault(s, f, mask, 4, "double", c), bound, u_max, int(mask.sum()))

        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=2) as pool:
            rows = list(pool.map(one, jobs))
        results[label] = rows
        print(f"{label}: {time.perf_counter() - t0:.0f} s", flush=True)

    def fmt(v):
        return ", ".join("—" if not math.isfinite(x) else f"{x:.3g}" for x in v)

    n = len(draws)
    lines = [START, f"The fault plan of `tests/simulate/test_faults.py` over {n} draws (the shipped values and "
             f"{n - 1} seeded "
             f"random draws of 1-3 parameters moved by 1-4 ulp, fault seeds 3 and 11; `python "
             f"bench/bench_fault_draws.py`), worst case per fault over the draws (joint 1, joint 2; — : not back "
             "in the band within T_rec):", "",
             "| fault | before: max \\|e\\| [rad] | before: recovery [s] | before: draws failing | holding torque: "
             "max \\|e\\| [rad] | holding torque: recovery [s] | holding torque: draws failing |",
             "|---|---|---|---|---|---|---|"]
    for k, f in enumerate(tf.PLAN.faults):
        cells = []
        for label in results:
            rs = results[label][k::len(tf.PLAN.faults)]
            e = [max(r.get("max_abs_e_rad", [math.inf] * 2)[j] for r in rs) for j in range(2)]
            rec = [max(math.inf if r.get("recovery_s") is None or r["recovery_s"][j] is None else r["recovery_s"][j]
                       for r in rs) for j in range(2)]
            cells += [fmt(e), fmt(rec), f"{sum(not r['pass'] for r in rs)} of {n}"]
        lines.append(f"| {f.name} | " + " | ".join(cells) + " |")
    lines.append(END)
    section = "\n".join(lines)
    print(section)
    write_section(DOC, START, END, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
