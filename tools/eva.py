"""Absence of run-time errors in the generated C, by Frama-C's Eva (abstract interpretation).

    python tools/eva.py                  # run every analysis, print the summary
    python tools/eva.py --write          # and record it: docs/eva/report.{md,json}
    python tools/eva.py --only step_double --keep /tmp/eva   # one analysis, keep its driver and log

Each analysis is one ``frama-c -eva`` run over a generated driver (``tools/eva_driver.py``: the input
contract's boxes as the initial state) and one library (``generated/c/mrm_aci.c`` or ``mrm_aci_f32.c``):
the flat API (``aci_init``; ``aci_step`` from a state box; ``aci_init`` then ``aci_step``;
``aci_step_degraded`` from a state box with any degraded counter, and with T = 0 so that it takes the
hold/ramp/safe-torque rule) and every component law, in both precisions. Eva reports an alarm
wherever it cannot exclude a run-time error:
division by zero, a non-finite (overflowed or NaN) float value (``-warn-special-float non-finite``),
an invalid memory access, an uninitialised read, a signed overflow. 0 alarms over a box is a proof that
none of these can occur for any input in it (modulo the libm models of ``LIBM_MODELS``).

The runs with ``S`` = the largest finite number (``--beyond``, on by default) show what the contract's
"any finite state" admits beyond the box: their alarms are the overflows the flat API turns into
``ERR_RESULT`` (docs/reliability.md explains each). The record holds the sha256 of each analysed file,
so ``tests/backends/test_eva.py`` fails when generated/ changed after the last recorded run.

A maintenance tool of the repository, not part of the installed package (it needs ``frama-c``:
Debian ``frama-c-base``).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # tools/ is a top-level folder of the repository
sys.path.insert(0, str(ROOT / "tools"))
import eva_critic  # noqa: E402
from eva_driver import PRECISIONS, Driver, component_driver, flat_driver, largest  # noqa: E402

from mrm_codegen.backends.contract import joint_params  # noqa: E402

GENERATED = ROOT / "generated"
RECORD = ROOT / "docs" / "eva"
#: The state box of the recorded analyses, per precision: every state element without a bound of its
#: own (eva_driver.state_boxes) and every internal input of a component law in [-S, S]. Each is the
#: largest power of ten tried at which Eva leaves no unexplained alarm: the double step has 2 at 1e40;
#: the float step at 1e5 squares the projected weights of (42) (docs/reliability.md).
STATE_BOUND: dict[str, float] = {"double": 1e20, "single": 1e4}
#: Eva's options: every kind of alarm on (non-finite floats included), the bounded loops of the wrapper
#: (mrm_all_finite, check_params) unrolled so the status of each check stays exact.
EVA_OPTIONS: tuple[str, ...] = (
    "-eva", "-warn-special-float", "non-finite", "-eva-auto-loop-unroll", "256",
    "-eva-precision", "1", "-eva-warn-key", "libc:unsupported-spec=error",
)
#: Each message of Eva that would make "0 alarms" unsound or vacuous; any one fails the analysis.
UNSOUND = (re.compile(r"Neither code nor specification for function (\w+)"),
           re.compile(r"(NON TERMINATING FUNCTION)"), re.compile(r"(\[kernel\] User Error.*)"))


@dataclass
class Alarm:
    kind: str  # Eva's words, e.g. "non-finite double value", "division by zero"
    file: str  # relative to the repository
    line: int
    assertion: str
    explained: str = ""  # why it cannot occur, when a further analysis showed it (eva_critic)


@dataclass
class Result:
    name: str
    precision: str
    function: str
    boxes: dict[str, tuple[float, float]]
    state_bound: float
    beyond: bool  # S = the largest finite number: alarms expected (the ERR_RESULT path)
    alarms: list[Alarm] = field(default_factory=list)
    shown: dict[str, str] = field(default_factory=dict)  # Frama_C_show_each_<what> -> Eva's value set
    unsound: list[str] = field(default_factory=list)
    seconds: float = 0.0


def frama_c_version() -> str:
    out = subprocess.run(["frama-c", "-version"], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def manifest() -> dict:
    return json.loads((GENERATED / "manifest.json").read_text())


def default_params() -> tuple[list[str], list[float]]:
    """The params port's names (manifest) and the spec's values (the generated NumPy module)."""
    step = next(f for f in manifest()["functions"] if f["name"] == "step")
    names = [s["name"] for s in next(p for p in step["inputs"] if p["name"] == "params")["signals"]]
    spec = importlib.util.spec_from_file_location("mrm_aci_eva", GENERATED / "numpy" / "mrm_aci.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    values = [float(v) for v in module.DEFAULT_PARAMS]
    if len(values) != len(names):
        raise SystemExit(f"eva: generated/numpy/mrm_aci.py: {len(values)} DEFAULT_PARAMS for {len(names)} params")
    return names, values


def drivers(state_bound: dict[str, float], beyond: bool) -> list[tuple[Driver, float]]:
    """Every analysis: (driver, its state bound S); the runs beyond the contract box last."""
    m = manifest()
    names, values = default_params()
    fns = {f["name"]: f for f in m["functions"]}
    n = sum(1 for s in names if s.endswith("_gear"))
    state_names = [s["name"] for s in next(p for p in fns["step"]["inputs"] if p["name"] == "state")["signals"]]
    out: list[tuple[Driver, float]] = []
    for precision in PRECISIONS:
        S = state_bound[precision]
        for what in ("init", "init_step", "step", "step_prepared", "step_degraded", "step_degraded_error"):
            out.append((flat_driver(precision, what, n, names, values, state_names, S), S))
        for name, fn in fns.items():
            if name not in ("init", "step"):
                out.append((component_driver(precision, fn, n, names, values, S), S))
        if beyond:
            big = largest(PRECISIONS[precision][0])
            d = flat_driver(precision, "step", n, names, values, state_names, big)
            out.append((Driver(f"step_{precision}{BEYOND}", d.precision, d.function, d.source,
                               d.text, d.boxes), big))
    return out


BEYOND = "_any_finite_state"
ALARM = re.compile(r"\[eva:alarm\] (?P<file>[^\s:]+):(?P<line>\d+): Warning: *\n\s+(?P<kind>[^\n]+?)\.\s*"
                   r"(?:\n\s*)?assert (?P<assertion>[^;]+);")
#: a user assertion of a libm model that Eva could not prove (its status "unknown" or "invalid")
ASSERTION = re.compile(r"\[eva:alarm\] (?P<file>[^\s:]+):(?P<line>\d+): Warning: *\n?\s*"
                       r"assertion(?: '(?P<label>\w+)')? got status (?P<status>unknown|invalid)")
#: Eva's own count of the assertions it did not prove: a cross-check of the parsed alarms
UNPROVED = re.compile(r"Assertions\s+\d+ valid\s+(?P<unknown>\d+) unknown\s+(?P<invalid>\d+) invalid")
SHOW = re.compile(r"\[eva\] [^\n]*: *\n?\s*Frama_C_show_each_(?P<what>\w+):\s*(?P<value>[^\n]+)")


def parse(log: str, result: Result, workdir: Path) -> None:
    def where(file: str) -> str:
        path = (workdir / file).resolve()
        return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else path.name  # a driver

    for m in ALARM.finditer(log):
        result.alarms.append(Alarm(m["kind"], where(m["file"]), int(m["line"]), " ".join(m["assertion"].split())))
    for m in ASSERTION.finditer(log):
        result.alarms.append(Alarm(f"libm model assertion {m['label'] or ''} {m['status']}".replace("  ", " "),
                                   where(m["file"]), int(m["line"]), m["label"] or ""))
    for m in SHOW.finditer(log):
        prev = result.shown.get(m["what"])
        value = m["value"].strip()
        result.shown[m["what"]] = value if prev in (None, value) else f"{prev}; {value}"
    counted = sum(int(m["unknown"]) + int(m["invalid"]) for m in UNPROVED.finditer(log))
    if counted != sum(1 for a in result.alarms if a.kind.startswith("libm model assertion")):
        result.unsound.append(f"Eva counts {counted} unproved assertions, the log parse found another number")
    for pattern in UNSOUND:
        result.unsound += [m.group(1) for m in pattern.finditer(log)]
    if "Frama_C_show_each_" not in log:
        result.unsound.append("the driver's end is unreachable: Eva found no execution (vacuous)")


def analyse(driver: Driver, keep: Path | None) -> tuple[str, int, float, Path]:
    """Eva's log, exit code and time of one driver, and the folder it ran in."""
    with tempfile.TemporaryDirectory(prefix="mrm-eva-") as tmp:
        work = keep if keep is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        (work / f"{driver.name}.c").write_text(driver.text)
        cmd = ["frama-c", *EVA_OPTIONS, f"-cpp-extra-args=-I{GENERATED / 'c'}",
               str(work / f"{driver.name}.c"), str(GENERATED / "c" / driver.source)]
        t0 = time.monotonic()
        # frama-c names files relative to $PWD: the work folder, like the process's own
        proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True, env={**os.environ, "PWD": str(work)})
        seconds = round(time.monotonic() - t0, 1)
        log = proc.stdout + proc.stderr
        if keep is not None:
            (work / f"{driver.name}.log").write_text(log)
    return log, proc.returncode, seconds, work


def run_one(driver: Driver, state_bound: float, keep: Path | None) -> Result:
    result = Result(driver.name, driver.precision, driver.function, driver.boxes, state_bound,
                    driver.name.endswith(BEYOND))
    log, rc, result.seconds, work = analyse(driver, keep)
    parse(log, result, work)
    if rc != 0:
        result.unsound.append(f"frama-c exited with {rc}: {log.strip().splitlines()[-1:]}")
    return result


def run_all(selected: Sequence[tuple[Driver, float]], jobs: int, keep: Path | None) -> list[Result]:
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(run_one, d, s, keep) for d, s in selected]
        return [f.result() for f in futures]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()




def critic_inputs(r: Result, flat: Sequence[Result]) -> tuple[float, float, float] | None:
    """(|l|, |ldot|, |U|) bounds a run's critic update sees: Eva's enclosures from the flat-API runs
    of its precision, or a component law's own input box; None for another run."""
    if "l" in r.shown:
        return tuple(max(eva_critic.magnitude(f.shown[k]) for f in flat) for k in ("l", "ldot", "U"))
    if "critic" in r.boxes:  # w_c_update: critic = (l, ldot, U, ...), each in its box
        b = max(abs(x) for x in r.boxes["critic"])
        return (b, b, b)
    return None


def explain(results: Sequence[Result], keep: Path | None) -> list[dict]:
    """Decide every alarm of the contract-box runs that eva_critic knows, the (57) critic update's:
    its normalisation (1 + psi^T psi)^2 by a split analysis of grad_sigma_c, its weight step
    cse * psi_c,k by a bound that holds for any psi; an alarm is explained when its bound holds."""
    names, values = default_params()
    fn = next(f for f in manifest()["functions"] if f["name"] == "grad_sigma_c")
    found: dict[tuple, list[Alarm]] = {}
    for r in results:
        flat = [f for f in results if f.precision == r.precision and not f.beyond and "l" in f.shown]
        seen = None if r.beyond else critic_inputs(r, flat)
        for a in r.alarms if seen is not None else []:
            for rule, find in (("normalisation", eva_critic.normalisation_joint),
                               ("weight step", eva_critic.update_joint)):
                j = find(ROOT / a.file, a.line, a.assertion)
                if j is not None:
                    found.setdefault((rule, r.precision, j, seen, r.state_bound), []).append(a)
    out = []
    for (rule, precision, joint, (l_max, ldot_max, u_max), S), alarms in sorted(found.items()):
        ctype = PRECISIONS[precision][0]
        if rule == "normalisation":
            b = eva_critic.bound(precision, ctype, joint, l_max, ldot_max, fn, names, values,
                                 lambda d: analyse(d, keep)[0])
        else:
            jp = joint_params(names, values, joint - 1)
            n_wc = sum(1 for n in manifest_state_names() if n.startswith(f"j{joint}_w_c_"))
            b = eva_critic.update_bound(values[names.index("T")], jp["alpha_c"], u_max, n_wc**0.5 * S,
                                        largest(ctype))
            b["joint"] = joint
        b["precision"], b["rule"] = precision, rule
        for a in alarms:
            a.explained = f"(57) {rule} bounded: tools/eva_critic.py" if b["holds"] else ""
        out.append(b)
    return out


def manifest_state_names() -> list[str]:
    step = next(f for f in manifest()["functions"] if f["name"] == "step")
    return [s["name"] for s in next(p for p in step["inputs"] if p["name"] == "state")["signals"]]


def record(results: Sequence[Result], bounds: Sequence[dict]) -> dict:
    contract = [r for r in results if not r.beyond]
    return {
        "tool": "python tools/eva.py --write",
        "frama_c": frama_c_version(),
        "options": list(EVA_OPTIONS),
        "state_bound": dict(STATE_BOUND),
        "analysed": {f"generated/c/{f}": sha256(GENERATED / "c" / f)
                     for p in PRECISIONS.values() for f in (p[1], p[2])},
        "contract_alarms": sum(len(r.alarms) for r in contract),
        "unexplained_alarms": sum(1 for r in contract for a in r.alarms if not a.explained),
        "critic_normalisation": list(bounds),
        "runs": [asdict(r) for r in results],
    }


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def markdown(rec: dict) -> str:
    L = ["# Frama-C Eva over the generated C", "",
         "Generated by `python tools/eva.py --write`; do not edit. What it proves: docs/reliability.md.", "",
         f"{rec['frama_c']}, options `{' '.join(rec['options'])}`. Initial state: params = the spec's "
         "values, meas/ref = the whole contract box, pos_prev and w_iv within their own bounds, every other "
         "state element (and every internal input of a component law) in [-S, S].", "",
         f"**Over the contract box: {rec['contract_alarms']} alarms, {rec['unexplained_alarms']} unexplained.**", "",
         "| analysis | function | S | alarms | Eva's enclosure of the result | time (s) |",
         "|---|---|---|---|---|---|"]
    for r in rec["runs"]:
        shown = "; ".join(f"{k} ∈ {v}" for k, v in r["shown"].items() if k in ("status", "init_status", "u"))
        if not shown:
            shown = "; ".join(f"{k} ∈ {v}" for k, v in r["shown"].items())[:120]
        n = len(r["alarms"])
        done = sum(1 for a in r["alarms"] if a["explained"])
        cell = f"{n}" + (f" ({done} explained)" if n and not r["beyond"] else "")
        if r["unsound"]:
            cell += f" UNSOUND: {', '.join(r['unsound'])}"
        shown = shown.replace("|", "\\|")  # a pipe would end the table cell
        L.append(f"| `{r['name']}` | `{r['function']}` | {_fmt(r['state_bound'])} | {cell} | {shown} "
                 f"| {r['seconds']} |")
    L += ["", "## Alarms", ""]
    for r in rec["runs"]:
        kinds: dict[tuple[str, str, str], list[int]] = {}
        for a in r["alarms"]:
            kinds.setdefault((a["kind"], a["file"], a["explained"]), []).append(a["line"])
        for (kind, file, why), lines in kinds.items():
            ls = sorted(set(lines))
            at = ", ".join(str(x) for x in ls[:10]) + (" ..." if len(ls) > 10 else "")
            L.append(f"- `{r['name']}`: {len(lines)} × {kind}, `{file}` lines {at}"
                     + (f"; explained: {why}" if why else ""))
    L += ["", "## The (57) critic update: normalisation (split) and weight step", ""]
    for b in rec["critic_normalisation"]:
        if b["rule"] == "weight step":
            L.append(f"- {b['precision']}, joint {b['joint']}, weight step: |U| <= {_fmt(b['U_max'])} (Eva), "
                     f"||w_c|| <= {_fmt(b['w_c_norm_max'])} (state box); |cse * psi_c,k| <= {_fmt(b['step_max'])}: "
                     f"{'holds' if b['holds'] else 'DOES NOT HOLD'}")
            continue
        L.append(f"- {b['precision']}, joint {b['joint']}: |l| <= {_fmt(b['l_max'])}, |ldot| <= {_fmt(b['ldot_max'])} "
                 f"(Eva's enclosure, or the input box); {b['pieces']} pieces, {b['split_alarms']} alarms; "
                 "max |grad_sigma_c| = "
                 f"{', '.join(_fmt(g) for g in b['grad_sigma_c_max'])}; (1 + psi^T psi)^2 <= "
                 f"{_fmt(b['normalisation_square_max'])} vs {_fmt(b['largest_finite'])}: "
                 f"{'holds' if b['holds'] else 'DOES NOT HOLD'}")
    if not rec["critic_normalisation"]:
        L.append("Not needed (no such alarm).")
    L += ["", "Analysed files (sha256):", ""] + [f"- `{k}`: `{v}`" for k, v in rec["analysed"].items()]
    return "\n".join(L) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/eva.py", description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="record the result in docs/eva/report.{md,json}")
    parser.add_argument("--only", action="append", default=[], metavar="NAME", help="run only this analysis")
    parser.add_argument("--list", action="store_true", help="list the analyses and exit")
    parser.add_argument("--jobs", type=int, default=1, help="parallel frama-c runs (default 1: a shared machine)")
    parser.add_argument("--state-bound", type=float, metavar="S",
                        help=f"state box [-S, S] for both precisions (default {STATE_BOUND})")
    parser.add_argument("--no-beyond", dest="beyond", action="store_false",
                        help="skip the runs with S = the largest finite number")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="write the drivers and Eva's logs to DIR")
    args = parser.parse_args(argv)
    if shutil.which("frama-c") is None:
        print("eva: error: frama-c not found (Debian package frama-c-base)", file=sys.stderr)
        return 2
    S = dict(STATE_BOUND)
    if args.state_bound is not None:
        if not 0 < args.state_bound < float("inf"):
            print(f"eva: error: --state-bound = {args.state_bound}: expected a positive finite number",
                  file=sys.stderr)
            return 2
        S = {p: args.state_bound for p in S}
    if args.write and (args.only or args.state_bound is not None or not args.beyond):
        print("eva: error: --write records the full default run (no --only, --state-bound, --no-beyond)",
              file=sys.stderr)
        return 2
    selected = drivers(S, args.beyond)
    known = [d.name for d, _ in selected]
    if args.list:
        print("\n".join(known))
        return 0
    for name in args.only:
        if name not in known:
            print(f"eva: error: --only {name}: expected one of {', '.join(known)}", file=sys.stderr)
            return 2
    if args.only:
        selected = [(d, s) for d, s in selected if d.name in args.only]
    results = run_all(selected, max(1, args.jobs), args.keep)
    bounds = explain(results, args.keep)
    for r in results:
        flag = f"  UNSOUND: {'; '.join(r.unsound)}" if r.unsound else ""
        done = sum(1 for a in r.alarms if a.explained)
        print(f"{r.name:<34} S={r.state_bound:<8.3g} alarms={len(r.alarms):<4} explained={done:<3} {r.seconds:5.1f} s  "
              f"{'; '.join(f'{k} ∈ {v}' for k, v in r.shown.items() if k in ('status', 'u'))[:70]}{flag}")
    for b in bounds:
        value = b.get("normalisation_square_max", b.get("step_max"))
        print(f"(57) {b['rule']}, {b['precision']} joint {b['joint']}: <= {value:.3g}: {b['holds']}")
    rec = record(results, bounds)
    print(f"over the contract box: {rec['contract_alarms']} alarms, {rec['unexplained_alarms']} unexplained")
    if args.write:
        RECORD.mkdir(parents=True, exist_ok=True)
        (RECORD / "report.json").write_text(json.dumps(rec, indent=1) + "\n")
        (RECORD / "report.md").write_text(markdown(rec))
        print(f"wrote {RECORD.relative_to(ROOT)}/report.json and report.md")
    if any(r.unsound for r in results):
        return 1
    return 1 if rec["unexplained_alarms"] else 0


if __name__ == "__main__":
    sys.exit(main())
