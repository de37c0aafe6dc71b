"""Benchmark of ``mrm-codegen verify`` (issue 5, Performance: the full report in < 60 s). Not a test.

Runs the full command (all conditions, the 20 s simulated run, figures, report) for the shipped specs in
a fresh process each (``--runs`` times) and records the wall time and the time per stage. It writes its
own section of ``docs/benchmarks.md`` between the markers below and leaves the rest of the file alone.

Usage: ``python bench/bench_verify.py [--runs 2] [--out docs/benchmarks.md]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
START = "<!-- bench_verify: start -->"
END = "<!-- bench_verify: end -->"
STAGES = ("theorem1", "loop", "constants", "simulation", "trajectory", "report")

CHILD = """
import json, sys, time
t0 = time.perf_counter()
from mrm_codegen.verify import run_verify
timings = {}
code = run_verify(sys.argv[1], sys.argv[2], quiet=True, timings=timings)
timings["total_in_process"] = time.perf_counter() - t0
print(json.dumps({"code": code, "timings": timings}))
"""


def one_run(spec: str, out: Path) -> dict:
    import time

    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", CHILD, spec, str(out)], capture_output=True, text=True, cwd=ROOT,
                         check=True)
    wall = time.perf_counter() - t
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    doc["wall"] = wall
    return doc


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("reference", "paper"):
            for k in range(args.runs):
                r = one_run(str(ROOT / "specs" / f"{name}.toml"), Path(tmp) / f"{name}{k}")
                rows.append({"spec": name, "run": k + 1, **r})
                print(name, k + 1, f"{r['wall']:.1f} s", r["timings"], file=sys.stderr)
    section = render(rows)
    path = Path(args.out)
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if START in text and END in text:
        head, rest = text.split(START, 1)
        text = head + section + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text)
    return 0


def render(rows: list[dict]) -> str:
    L = [START, "## `mrm-codegen verify` (bench/bench_verify.py)", "",
         f"Written by `python bench/bench_verify.py` (not a timed test). Machine: {_cpu()}, {os.cpu_count()} cores "
         "shared with other jobs. Each run is a fresh Python process running the full command for the spec "
         "(every condition, the 20 s simulated run of the compiled loop, figures, atomic report); wall time "
         "includes interpreter start and imports. Target: < 60 s.", "",
         "| spec | run | exit | wall (s) | " + " | ".join(f"{s} (s)" for s in STAGES) + " |",
         "|---|---:|---:|---:|" + "---:|" * len(STAGES)]
    for r in rows:
        t = r["timings"]
        L.append(f"| {r['spec']} | {r['run']} | {r['code']} | {r['wall']:.1f} | "
                 + " | ".join(f"{t.get(s, float('nan')):.1f}" for s in STAGES) + " |")
    L += ["", "Stages: `theorem1` the certified S' branch and bound for both joints (rel. width 1e-10); `loop` "
          "the CasADi Jacobian of the closed loop in ball arithmetic, the Stein certificates, the T* bisection, "
          "the radius sweep and the independent simulation; `simulation` the compiled closed-loop run (the "
          "first run of a new structure also compiles it; later runs hit the content-hash cache); "
          "`trajectory` (48), (B4)-(B5), PE and the sampled Properties on 80,000 samples per joint.", END]
    return "\n".join(L)


if __name__ == "__main__":
    raise SystemExit(main())
