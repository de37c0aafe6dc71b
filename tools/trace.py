"""Traceability: generate ``docs/equations.md`` from the code, the tests and the equation map (:data:`ROLES`).

    python tools/trace.py            # rewrite docs/equations.md
    python tools/trace.py --check    # exit 1 if docs/equations.md is stale

A maintenance tool of the repository, not part of the installed package: it reads the checkout's
``mrm_codegen/``, ``tests/`` and ``docs/``, found from this file's own location.

Conventions the scan relies on (state them in docstrings, not in comments):

* **Implementation**: a function (or class) docstring anywhere in ``mrm_codegen/`` (outside ``spec/``)
  cites the equation as ``(24)``; a docstring that *starts* with the citation marks the function that
  implements it, a later citation one that uses or discretises it. IR intermediates count too: the
  equation tag of ``b.let(name, expr, "(24)", note)`` and the tuple passed to ``b.function(...)``.
* **Appendix equations** are cited as ``eq. (A5)`` / ``eqs. (B4), (B5)``: a bare ``(A5)`` in this
  code base means ambiguity A5 of ``docs/decisions.md``.
* **Tests**: a ``test_*`` function in ``tests/**/*.py`` checks the equations its docstring cites, and the
  errata/ambiguities (``E9``, ``A13``) it names.

The roles (what each equation is for: plant, estimator, controller, update law, or analysis only) are this
project's reading of the paper, kept in :data:`ROLES`; ``tests/project/test_traceability.py`` cross-checks them with
the implementation guide the project started from when that file is next to the repository.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # tools/ is a top-level folder of the repository
PACKAGE = ROOT / "mrm_codegen"
TESTS = ROOT / "tests"
OUTPUT = ROOT / "docs" / "equations.md"
DECISIONS = ROOT / "docs" / "decisions.md"
#: Not scanned for implementations: the spec layer only validates numbers.
EXCLUDED = ("spec/",)

ANALYSIS = "analysis-only"

#: Equation -> its role in the paper, shortened; ``analysis-only`` roles are never executed.
ROLES: dict[str, str] = {
    "(1)": "plant: torsion definitions for the simulated compliance",
    "(2)": "estimator: total torsion from the two encoders (E7)",
    "(3)": ANALYSIS + " (derivation)",
    "(4)": "plant and estimator: series compliance",
    "(5)": ANALYSIS + " (modelling step)",
    "(6)": "plant: flexspline stiffness law",
    "(7)": ANALYSIS + " (derivation)",
    "(8)": "plant: flexspline compliance; inverted by (13)",
    "(9)": "plant: wave-generator stiffness (E6)",
    "(10)": ANALYSIS + " (derivation)",
    "(11)": "plant and estimator: wave-generator torsion (E8)",
    "(12)": "utility: sgn with sgn(0) = 0",
    "(13)": "estimator: joint-torque estimate (E5, E9)",
    "(14)": "estimator input: τ_iW ≈ τ_im",
    "(15)": "plant: motor-side joint equation",
    "(16)": "plant: friction model (nominal part used by the controller)",
    "(17)": "plant: interconnection (IDC) torque",
    "(18)": "plant re-parametrisation, used only for the bounds in (20) (E14)",
    "(19)": "plant: disturbance d_i = d_ie + d_ic",
    "(20)": ANALYSIS + " (Property 2)",
    "(21)": "plant: design state space, B_i",
    "(22)": "controller, identifier and plant: φ_i (E1, E2)",
    "(23)": ANALYSIS + " (the objective; E12, A10)",
    "(24)": "controller: filtered error",
    "(25)": ANALYSIS + " (Hamiltonian; (56) is computed)",
    "(26)": "update law: utility U_i (A10, A11)",
    "(27)": ANALYSIS,
    "(28)": ANALYSIS + " (HJI)",
    "(29)": ANALYSIS + " (realised by (64), (65); E13)",
    "(30)": "controller structure: u = u_1 + u_2 + u_3",
    "(31)": ANALYSIS,
    "(32)": "controller: model compensation u_i1",
    "(33)": ANALYSIS + " (ideal NN)",
    "(34)": "identifier: Gaussian activation (A5)",
    "(35)": "definition: identified system, u_iv (A1)",
    "(36)": "identifier: state ODE",
    "(37)": "identifier: RISE feedback",
    "(38)": "identifier: RISE integral state",
    "(39)": ANALYSIS + " (error dynamics; ν̂ = ŵᵀσ + δ is computed)",
    "(40)": ANALYSIS + " (needs ė_iv)",
    "(41)": ANALYSIS + " (E15)",
    "(42)": "update law: identifier weights with projection (A4, A6)",
    "(43)": ANALYSIS,
    "(44)": ANALYSIS,
    "(45)": ANALYSIS + " (E16)",
    "(46)": ANALYSIS,
    "(47)": ANALYSIS + " (E17)",
    "(48)": ANALYSIS + " condition (E18)",
    "(49)": ANALYSIS,
    "(50)": "controller: learning compensation u_i2 (E4)",
    "(51)": ANALYSIS + " (ideal critic)",
    "(52)": ANALYSIS + " (∇σ_ic, A8)",
    "(53)": ANALYSIS,
    "(54)": ANALYSIS + " (E19)",
    "(55)": "critic output Ĵ_i (logged)",
    "(56)": "update law: Bellman residual inside (57)",
    "(57)": "update law: critic (A9)",
    "(58)": ANALYSIS,
    "(59)": ANALYSIS + " (ideal u-actor)",
    "(60)": ANALYSIS + " (ideal p-actor)",
    "(61)": "actor NN output û_i3 (not in (71), A12)",
    "(62)": "actor NN output p̂_i (A12)",
    "(63)": ANALYSIS,
    "(64)": "controller: zero-sum control û_i3",
    "(65)": "update-law input: worst-case disturbance p̂_i",
    "(66)": "update-law signals: actor errors",
    "(67)": "update law: u-actor",
    "(68)": "update law: p-actor",
    "(69)": ANALYSIS,
    "(70)": ANALYSIS,
    "(71)": "controller: the applied law (E3, E4)",
    **{f"(A{k})": ANALYSIS + " (Theorem 1)" for k in range(1, 8)},
    **{f"(B{k})": ANALYSIS + " (Theorem 2)" for k in range(1, 9)},
    **{f"(C{k})": ANALYSIS + " (Theorem 3)" for k in range(1, 5)},
}

#: Executed equations with no implementation yet, and why; a stale entry (one that is implemented
#: by now) fails tests/project/test_traceability.py, so this list can only shrink.
PENDING: dict[str, str] = {
    "(18)": "only the bounds (20) use the split U_iz + V_iz; the plant computes h_i by (17) directly",
}

#: Errata, ambiguities and structural items of docs/decisions.md; there is no E26–E28.
ERRATA = [f"E{k}" for k in range(1, 26)]
AMBIGUITIES = [f"A{k}" for k in range(1, 15)]
ITEMS = ["I1", "I2", "I3"]

_NUM = re.compile(r"\((\d{1,2})\)")
_LETTERED = re.compile(r"\b(?:eqs?\.|[Ee]quations?)\s*((?:\([ABC]\d\)(?:\s*(?:,|/|and|–|-)\s*)?)+)")
_LETTER_ITEM = re.compile(r"\(([ABC]\d)\)")
_ID = re.compile(r"\b([EAI]\d{1,2})\b")
_LEADING = re.compile(r"^\s*((?:\(\d{1,2}\)|\s|,|/|and|–|-)+)")


def equation_ids() -> list[str]:
    return list(ROLES)


def is_analysis(eq: str) -> bool:
    return ROLES[eq].startswith(ANALYSIS)


def cited_equations(text: str) -> list[str]:
    """Equation ids cited in ``text``: ``(n)`` for 1..71 and ``eq. (A5)`` for the appendices."""
    found = [f"({n})" for n in _NUM.findall(text) if 1 <= int(n) <= 71]
    for run in _LETTERED.findall(text):
        found += [f"({x})" for x in _LETTER_ITEM.findall(run)]
    return [eq for eq in dict.fromkeys(found) if eq in ROLES]


def leading_equations(text: str) -> set[str]:
    m = _LEADING.match(text)
    return set(cited_equations(m.group(1))) if m else set()


def cited_ids(text: str) -> list[str]:
    """Erratum / ambiguity / item ids (E9, A13, I2) in ``text``, appendix equation citations excluded."""
    text = _LETTERED.sub(" ", text)
    known = set(ERRATA) | set(AMBIGUITIES) | set(ITEMS)
    return [i for i in dict.fromkeys(_ID.findall(text)) if i in known]


@dataclass
class Scan:
    primary: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    uses: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    ir: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    tests: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    id_code: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    id_tests: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))

    def implemented(self, eq: str) -> bool:
        return bool(self.primary.get(eq) or self.uses.get(eq) or self.ir.get(eq))


def _module_name(path: Path) -> str:
    try:
        return ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
    except ValueError:  # a file outside the package (the tests scan planted modules)
        return path.stem


def _name_pattern(node: ast.expr) -> str:
    """An IR intermediate's name with its run-time parts as '*': J + "u1" -> '*u1', f"s{s}_dc{i}" -> 's*_dc*'."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _name_pattern(node.left) + _name_pattern(node.right)
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "*" for v in node.values)
    return "*"


def _source_files() -> list[Path]:
    files = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if not rel.startswith(EXCLUDED) and rel not in EXCLUDED:
            files.append(path)
    return files


class _Visitor(ast.NodeVisitor):
    def __init__(self, module: str, scan: Scan) -> None:
        self.module, self.scan, self.stack = module, scan, []

    def _definition(self, node: ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) -> None:
        self.stack.append(node.name)
        where = f"{self.module}.{'.'.join(self.stack)}"
        doc = ast.get_docstring(node) or ""
        lead = leading_equations(doc)
        for eq in cited_equations(doc):
            (self.scan.primary if eq in lead else self.scan.uses)[eq].append(where)
        for ident in cited_ids(doc):
            self.scan.id_code[ident].append(where)
        self.generic_visit(node)
        self.stack.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _definition

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Attribute) and len(node.args) >= 3:
            where = f"{self.module}.{'.'.join(self.stack) or '<module>'}"
            tag = node.args[2]
            if func.attr in ("let", "let_vector", "hoist_calls") and isinstance(tag, ast.Constant) \
                    and isinstance(tag.value, str):
                for eq in cited_equations(tag.value):
                    self.scan.ir[eq].append(f"{where}: {_name_pattern(node.args[0])}")
            if func.attr == "function" and isinstance(tag, ast.Tuple):
                name = _name_pattern(node.args[0])
                for elt in tag.elts:
                    if isinstance(elt, ast.Constant) and isinstance(elt.value, str):
                        for eq in cited_equations(elt.value):
                            self.scan.ir[eq].append(f"{where}: IR function '{name}'")
        self.generic_visit(node)


def scan(package_files: Iterable[Path] | None = None, test_files: Iterable[Path] | None = None) -> Scan:
    result = Scan()
    for path in package_files if package_files is not None else _source_files():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        _Visitor(_module_name(path), result).visit(tree)
    for path in test_files if test_files is not None else sorted(TESTS.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.name.startswith("test"):
                doc = ast.get_docstring(node) or ""
                where = f"{path.name}::{node.name}"
                for eq in cited_equations(doc):
                    result.tests[eq].append(where)
                for ident in cited_ids(doc):
                    result.id_tests[ident].append(where)
    return result


# --- document ------------------------------------------------------------------------------------------

def _code(items: Sequence[str]) -> str:
    return "<br>".join(f"`{x}`" for x in dict.fromkeys(items)) or "–"


def _ir(items: Sequence[str]) -> str:
    """IR tags grouped by the function that builds them: `module.func`: name, name."""
    groups: dict[str, list[str]] = defaultdict(list)
    for item in items:
        where, name = item.split(": ", 1)
        if name not in groups[where]:
            groups[where].append(name)
    return "<br>".join(f"`{w}`: " + ", ".join(f"`{n}`" for n in names) for w, names in groups.items())


def decision_titles(path: Path = DECISIONS) -> dict[str, str]:
    """Id -> title from the ``### <a id="E7"></a>E7. Title`` headings of docs/decisions.md."""
    titles = {}
    if path.exists():
        for m in re.finditer(r'^### <a id="([EAI]\d+)"></a>\1\. (.+)$', path.read_text(encoding="utf-8"), re.M):
            titles[m.group(1)] = m.group(2).strip()
    return titles


def spec_value_text(spec: object, path: str) -> str:
    """A spec field's value as the docs show it: SI, one value if all joints agree, strings bare."""
    obj = spec
    for part in path.split("."):
        obj = getattr(obj, part)
    if isinstance(obj, tuple) and obj and len(set(obj)) == 1 and not isinstance(obj[0], tuple):
        obj = obj[0]  # the same value for every joint
    if isinstance(obj, bool):
        return str(obj).lower()
    if isinstance(obj, float):
        return f"{obj:g}"
    if isinstance(obj, tuple):
        return "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in obj) + "]"
    return str(obj)


def shipped_specs() -> dict[str, object]:
    from mrm_codegen.spec import load_spec

    return {name: load_spec(ROOT / "specs" / f"{name}.toml") for name in ("reference", "paper")}


def _spec_fields_citing(ident: str) -> list[tuple[str, str, str]]:
    """(field path, value in reference.toml, value in paper.toml) for schema fields whose ref names ``ident``."""
    from mrm_codegen.spec.schema import iter_fields

    specs = shipped_specs()
    return [(path, spec_value_text(specs["reference"], path), spec_value_text(specs["paper"], path))
            for path, f in iter_fields() if re.search(rf"\b{ident}\b", str(f.metadata.get("ref", "")))]


def _layout_section() -> list[str]:
    from mrm_codegen.spec import load_spec
    from mrm_codegen.symbolic.layout import DIAG, JOINT_PARAMS, MEAS, REF, Structure

    st = Structure.from_spec(load_spec(ROOT / "specs" / "reference.toml"))
    out = ["## Controller ports (generated from `mrm_codegen/symbolic/layout.py`)", "",
           "Per joint i (element names `j<i>_<field>`, joints numbered from 1); sizes for `specs/reference.toml`.",
           "", "### State (in order; initial values: I2, `controller.build_init`)", "",
           "| field | size | unit | meaning |", "|---|---|---|---|"]
    out += [f"| `{f}` | {size} | {unit} | {meaning} |" for f, size, unit, meaning in st.state_fields()]
    for title, rows in (("Measurements", MEAS), ("Reference", REF), ("Diagnostics", DIAG),
                        ("Parameters (after the shared `T`)", JOINT_PARAMS)):
        out += ["", f"### {title}", "", "| field | unit | meaning |", "|---|---|---|"]
        out += [f"| `{name}` | {unit} | {meaning} |" for name, unit, meaning in rows]
    return out


def render(result: Scan | None = None) -> str:
    result = result if result is not None else scan()
    titles = decision_titles()
    executed = [eq for eq in ROLES if not is_analysis(eq)]
    done = [eq for eq in executed if result.implemented(eq)]
    lines = [
        "# Equations: implementation and tests",
        "",
        "<!-- GENERATED by `python tools/trace.py`; do not edit. "
        "tests/project/test_traceability.py fails when this file is stale. -->",
        "",
        "Every equation of the paper, its role (plant, estimator, controller, update law, analysis only), where",
        "the code implements it and which tests check it. **implemented by**: functions whose docstring starts",
        "with the equation number; **also cited by**: functions whose docstring cites it later (they use,",
        "discretise or explain it);",
        "**IR**: intermediates of the generated functions tagged with it (`b.let(name, expr, \"(n)\", …)`,",
        "`*` = joint index). Tests: a",
        "`test_*` docstring citing the number. Appendix equations are cited as `eq. (A5)`; a bare `(A5)` in the",
        "code means ambiguity A5. Errata and ambiguities: [decisions.md](decisions.md).",
        "",
        f"Executed equations (role not analysis-only): {len(executed)}, implemented: {len(done)}, "
        f"pending: {len(executed) - len(done)}. Equations with at least one test: "
        f"{sum(bool(result.tests.get(eq)) for eq in ROLES)} of {len(ROLES)}.",
        "",
        "| eq | role | implemented by | also cited by | IR | tests |",
        "|---|---|---|---|---|---|",
    ]
    for eq, role in ROLES.items():
        impl = _code(result.primary.get(eq, []))
        if eq in PENDING and not result.implemented(eq):
            impl = f"pending: {PENDING[eq]}"
        elif is_analysis(eq) and not result.implemented(eq):
            impl = "analysis only"
        lines.append(f"| {eq} | {role} | {impl} | {_code(result.uses.get(eq, []))} | "
                     f"{_ir(result.ir.get(eq, [])) or '–'} | {_code(result.tests.get(eq, []))} |")
    lines += [
        "",
        "## Errata, ambiguities and structural items",
        "",
        "Spec fields whose schema `ref` names the item, with their values in `specs/reference.toml` / "
        "`specs/paper.toml` (SI). The items are E1–E25, A1–A14 and I1–I3 (there is no E26–E28).",
        "",
        "| id | decision | spec fields (reference / paper) | cited in code | tests |",
        "|---|---|---|---|---|",
    ]
    for ident in ERRATA + AMBIGUITIES + ITEMS:
        title = titles.get(ident, "(missing from decisions.md)")
        fields = "<br>".join(f"`{p}` = {a} / {b}" for p, a, b in _spec_fields_citing(ident)) or "–"
        lines.append(f"| [{ident}](decisions.md#{ident}) | {title} | {fields} | "
                     f"{_code(result.id_code.get(ident, []))} | {_code(result.id_tests.get(ident, []))} |")
    lines += ["", *_layout_section()]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/trace.py", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if docs/equations.md is stale")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        current = OUTPUT.read_text(encoding="utf-8") if OUTPUT.exists() else ""
        if current != text:
            sys.stderr.write("docs/equations.md is stale: run python tools/trace.py\n")
            return 1
        return 0
    OUTPUT.parent.mkdir(exist_ok=True)
    OUTPUT.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
