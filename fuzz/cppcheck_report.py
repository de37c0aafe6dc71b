"""cppcheck over the generated C: general checks (no errors allowed) and the MISRA C:2012 addon counts.

    python fuzz/cppcheck_report.py            # print the summary
    python fuzz/cppcheck_report.py --write    # also write docs/misra.md

The sources are copied to a temporary folder first (cppcheck writes ``<file>.dump`` next to each
source for the addon, and generated/ may be rewritten while it runs). MISRA rule texts are
proprietary and not shipped with cppcheck, so findings are listed by rule number; the topic column
is our own short paraphrase, the disposition says why the generated code does this.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GEN = ROOT / "generated" / "c"
REPORT = ROOT / "docs" / "misra.md"
SOURCES = ("mrm_aci.c", "mrm_aci_f32.c", "main.c")
HEADERS = ("mrm_aci.h", "mrm_aci_f32.h")
TEMPLATE = "{file}|{line}|{severity}|{id}|{message}"
GENERAL = ["--std=c99", "--enable=warning,style,performance,portability", "--inconclusive", "--quiet"]

#: rule -> (topic, disposition); topics paraphrased (the rule texts are not ours to reproduce)
RULES: dict[str, tuple[str, str]] = {
    "2.2": ("no dead code (operations without effect)",
            "`w + 0` (the offset of the first NULL result) and `(void)iw; (void)mem;` in the CasADi entries: "
            "the ABI is fixed, the casts silence unused-parameter warnings"),
    "2.3": ("no unused type declarations", "the compile-time layout checks are `typedef char ...[cond ? 1 : -1]`"),
    "2.4": ("no unused tag declarations", "the anonymous status-code `enum` and the union tags, API for callers"),
    "2.5": ("no unused macros", "`MRM_N_*` sizes and `MRM_PARAMS_DEFAULT_INIT` are API for the caller"),
    "8.7": ("no external linkage for what one unit uses",
            "the CasADi metadata functions are API (called by CasADi/acados, not by the library)"),
    "8.9": ("objects used by one function at block scope", "file-scope `static const` tables (sparsity "
            "patterns, divisor indices) that one function happens to use"),
    "9.3": ("arrays fully initialised", "`mrm_zeros[153] = {0.0}` and `u_last[] = {0.0}` rely on zero fill"),
    "10.3": ("no assignment to a different essential type", "`ok &= (x > 0.0)`: a comparison into an int"),
    "10.4": ("operands of the same essential type", "mixed int/boolean in the finiteness accumulation"),
    "10.5": ("no casts to an inappropriate essential type", "the boolean comparisons of sgn cast to double"),
    "11.9": ("NULL as the only null pointer constant", "pointer checks are written `p == 0`"),
    "12.1": ("explicit precedence in expressions", "printed arithmetic relies on C precedence (`a*b + c`)"),
    "12.3": ("no comma operator", "several declarators in one declaration (`double s0 = 0.0, s1 = 0.0`)"),
    "14.4": ("Boolean controlling expressions", "`if (sz_arg)` pointer tests, `ok ? ... : ...` on an int"),
    "15.5": ("a single exit at the end of a function", "`switch` tables with `return` per case, early returns "
             "of the flat API's status checks"),
    "17.7": ("use the value returned by non-void functions", "the example program ignores printf's result"),
    "18.4": ("no +/- arithmetic on pointers",
             "`out->v + MRM_N_U`, `w + offset` and `fw + offset` in the CasADi entries"),
    "19.2": ("no unions", "the typed structs are unions of the vector `v` and the named fields `f`"),
    "21.6": ("no standard I/O", "the example program prints (the library does not use stdio)"),
}


@dataclass
class Result:
    version: str
    general: list[tuple[str, str, str, str, str]] = field(default_factory=list)
    misra: list[tuple[str, str, str, str, str]] = field(default_factory=list)
    seconds_general: float = 0.0
    seconds_misra: float = 0.0
    hashes: dict[str, str] = field(default_factory=dict)


def _parse(stderr: str) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for line in stderr.splitlines():
        parts = line.split("|", 4)
        if len(parts) == 5 and parts[1].isdigit():
            rows.append((Path(parts[0]).name, parts[1], parts[2], parts[3], parts[4]))
    return rows


def run(gen: Path = GEN, exe: str = "cppcheck", *, misra: bool = True,
        sources: Sequence[str] = SOURCES) -> Result:
    """Run the general checks (and the MISRA addon) on copies of the generated sources."""
    version = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout.strip()
    res = Result(version)
    with tempfile.TemporaryDirectory(prefix="mrm-cppcheck-") as tmp:
        t = Path(tmp)
        for name in SOURCES + HEADERS:
            data = (gen / name).read_bytes()
            (t / name).write_bytes(data)
            res.hashes[name] = hashlib.sha256(data).hexdigest()[:16]
        files = [str(t / s) for s in sources]
        t0 = time.perf_counter()
        g = subprocess.run([exe, *GENERAL, f"--template={TEMPLATE}", f"-I{t}", *files], capture_output=True,
                           text=True, timeout=900)
        res.seconds_general = time.perf_counter() - t0
        res.general = _parse(g.stderr)
        t0 = time.perf_counter()
        for f in files if misra else []:  # one file at a time: each gets its own dump
            m = subprocess.run([exe, "--std=c99", "--addon=misra", "--quiet", f"--template={TEMPLATE}", f"-I{t}", f],
                               capture_output=True, text=True, timeout=900)
            if "internal error" in m.stderr or "Traceback" in m.stderr:
                raise RuntimeError(f"cppcheck misra addon failed on {Path(f).name}:\n{m.stderr[-2000:]}")
            res.misra += [r for r in _parse(m.stderr) if r not in res.misra]  # a header once, not per includer
        res.seconds_misra = time.perf_counter() - t0
    return res


def rule_of(finding_id: str) -> str:
    m = re.fullmatch(r"misra-c2012-([0-9]+\.[0-9]+)", finding_id)
    return m.group(1) if m else finding_id


def _key(rule: str) -> tuple[int, ...]:
    return tuple(int(x) for x in rule.split(".")) if re.fullmatch(r"[0-9.]+", rule) else (999,)


def markdown(res: Result) -> str:
    by_rule: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    where: dict[str, list[str]] = collections.defaultdict(list)
    for f, line, _sev, fid, _msg in res.misra:
        r = rule_of(fid)
        by_rule[r][f] += 1
        if len(where[r]) < 3:
            where[r].append(f"{f}:{line}")
    files = sorted({f for c in by_rule.values() for f in c})
    total = sum(sum(c.values()) for c in by_rule.values())
    sev = collections.Counter(s for _, _, s, _, _ in res.general)
    L = [
        "# Static analysis of the generated C (cppcheck)",
        "",
        "<!-- generated by python fuzz/cppcheck_report.py --write; do not edit -->",
        "",
        f"Tool: {res.version}. Analysed copies of `generated/c/` "
        f"({', '.join(f'`{n}` {h}' for n, h in res.hashes.items())}; sha256 prefixes).",
        "",
        "## General checks",
        "",
        f"`cppcheck {' '.join(GENERAL)} mrm_aci.c mrm_aci_f32.c main.c`: "
        f"**{sev.get('error', 0)} errors**, {sev.get('warning', 0)} warnings, {sev.get('style', 0)} style, "
        f"{sev.get('performance', 0)} performance, {sev.get('portability', 0)} portability findings "
        f"({res.seconds_general:.1f} s). `tests/backends/test_cppcheck.py` fails on any error or warning.",
        "",
    ]
    if res.general:
        L += ["| file:line | severity | id | message |", "|---|---|---|---|"]
        L += [f"| {f}:{ln} | {s} | `{i}` | {m} |" for f, ln, s, i, m in res.general]
        L.append("")
    L += [
        "## MISRA C:2012 (cppcheck addon)",
        "",
        f"`cppcheck --std=c99 --addon=misra <file>` per source: **{total} findings, {len(by_rule)} rules** "
        f"({res.seconds_misra:.1f} s), each location once (a header's findings are not repeated per source that "
        "includes it). The rule texts are not shipped with cppcheck (they are licensed by MISRA), so the topic is our "
        "paraphrase. The generated code is not MISRA-compliant as emitted; the dispositions are the input for a "
        "deviation record, none is a defect found by the general checks, the sanitizers or the fuzzer.",
        "",
        "| rule | topic (paraphrase) | " + " | ".join(f"`{f}`" for f in files) + " | total | examples | "
        "why the generated code does this |",
        "|---|---|" + "---|" * len(files) + "---|---|---|",
    ]
    for r in sorted(by_rule, key=_key):
        topic, why = RULES.get(r, ("(not classified)", "to be reviewed"))
        counts = " | ".join(str(by_rule[r].get(f, 0)) for f in files)
        L.append(f"| {r} | {topic} | {counts} | {sum(by_rule[r].values())} | {', '.join(where[r])} | {why} |")
    L += ["", "Reproduce: `python fuzz/cppcheck_report.py --write` (this page), "
          "`pytest tests/backends/test_cppcheck.py`.", ""]
    return "\n".join(L)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"write {REPORT.relative_to(ROOT)}")
    ap.add_argument("--gen", type=Path, default=GEN, help="folder of the generated C (default generated/c)")
    args = ap.parse_args(argv)
    if shutil.which("cppcheck") is None:
        print("cppcheck not found", file=sys.stderr)
        return 2
    res = run(args.gen)
    text = markdown(res)
    if args.write:
        REPORT.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
