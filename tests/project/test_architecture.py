"""The package's architecture (docs/architecture.md), checked statically on the checkout's sources.

* the module import graph of ``mrm_codegen`` (every ``import``, function-level ones included, read with
  ``ast``) has no cycle;
* every import goes down the layer order :data:`LAYERS` (the pipeline spec → symbolic → IR → back ends →
  generate/simulate/verify → CLI), never up and never sideways to a peer of the same layer; the back ends
  see the IR only (:data:`BACKENDS_SEE`); the few known exceptions are listed in :data:`EXCEPTIONS` with their
  reason;
* no module is longer than :data:`MAX_LINES` lines, except those in :data:`OVERSIZE`;
* no string constant outside ``backends/`` is C text (:func:`c_text_constants`): C is written in the back ends'
  templates and printers, never in a Python string of the layers that use them.

Both lists of exceptions can only shrink: an entry that no longer applies fails the test, so it is removed
when the module is fixed.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest
from tests_paths import ROOT

PACKAGE = ROOT / "mrm_codegen"

#: The layers, lowest first. A unit is a subpackage or a top-level module of ``mrm_codegen`` ("" the package
#: itself: ``__version__``). A module may import its own unit and any unit of a lower layer; units of the
#: same layer are peers and may not import each other. Derived from the code (issue 10): ``pipeline`` is the
#: shared build of the controller functions and the C library (issue 10, deliverable 4) that validation,
#: generate, simulate and verify use, so it sits below them; ``validation`` and ``output`` sit above the back
#: ends because one spec check includes the input contract (``backends.contract``) and the checked parameters
#: of the built functions.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("", "errors", "interrupts", "progress", "specs"),
    ("options",),
    ("spec",),
    ("symbolic",),
    ("backends", "plant"),
    ("pipeline",),
    ("validation", "output"),
    ("simulate", "generate", "fmu"),
    ("verify",),
    ("tune",),
    ("cli",),
    ("__main__",),
)

#: Outside their own package the back ends import only these modules: ``symbolic/ir.py`` says back ends never
#: see the spec, so a back end is given a ``Function`` and numbers, not a ``Spec``. The IR contract is the
#: Function (``ir``), its closed operator set (``operators``) and the interpreter base every consumer derives
#: its rules from (``interpret``). ``options``: the typed precision and math mode a back end prints in (issue 23:
#: the back ends take the enum, not a string they would re-check).
BACKENDS_SEE = frozenset({"mrm_codegen.symbolic.ir", "mrm_codegen.symbolic.operators",
                          "mrm_codegen.symbolic.interpret", "mrm_codegen.errors", "mrm_codegen.options"})

#: (importer, imported) → why it is still allowed. Remove an entry when its import is gone.
EXCEPTIONS: dict[tuple[str, str], str] = {}

MAX_LINES = 400

#: module (relative to the repository) → why it is still longer than MAX_LINES
OVERSIZE: dict[str, str] = {}


#: what marks a string as C text: a preprocessor line, a typed static/const declaration, a C function's
#: signature, a C for loop; or (:data:`_C_STATEMENT`) two statement lines ending in ``;``. Prose with a
#: semicolon, or a docstring saying "#include <math.h> only", matches none of them.
C_MARKERS: tuple[re.Pattern[str], ...] = (
    re.compile(r"(?m)^\s*#\s*(?:include|define|if|ifdef|ifndef|endif)\b"),
    re.compile(r"\b(?:static|const)\s+(?:unsigned\s+)?(?:double|float|int|long|char|void)\b[\s*]+\w+"),
    re.compile(r"\b(?:double|float|int|long|void)\s*\*?\s*\w+\s*\(\s*(?:const\s+)?(?:double|float|int|long|void|char)\b"),
    re.compile(r"\bfor\s*\(\s*(?:int|long)\s+\w+\s*="),
)
_C_STATEMENT = re.compile(r"(?m)^\s*(?:[A-Za-z_][\w\[\].>*-]*\s*[-+*/]?=\s*\S.*|return\b.*|\w+\(.*\))\s*;\s*$")


# --------------------------------------------------------------------------------------------------
# the graph


def module_files(package: Path = PACKAGE) -> dict[str, Path]:
    """Dotted module name → source file (a package is named by its ``__init__.py``)."""
    out = {}
    for f in sorted(package.rglob("*.py")):
        parts = list(f.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def _resolve(name: str, modules: Iterable[str]) -> str | None:
    """The module that ``name`` lives in (``a.b.func`` → ``a.b``), None if it is outside the package."""
    known = set(modules)
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, source: str, modules: Iterable[str], is_package: bool = False) -> set[str]:
    """Modules of the package that ``module`` imports anywhere in ``source`` (function bodies included)."""
    modules = set(modules)
    root = module.split(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(r for a in node.names if (r := _resolve(a.name, modules)))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the containing package (the package itself for an __init__)
                base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_package else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != root:
                continue
            for a in node.names:  # `from pkg import submodule` imports the submodule
                sub = f"{name}.{a.name}"
                out.add(sub if sub in modules else _resolve(name, modules) or name)
    out.discard(module)
    return out


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    files = module_files(package)
    return {m: imports_of(m, f.read_text(encoding="utf-8"), files, f.name == "__init__.py")
            for m, f in files.items()}


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def unit_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def layer_of(unit: str, layers: tuple[tuple[str, ...], ...] = LAYERS) -> int:
    for k, units in enumerate(layers):
        if unit in units:
            return k
    raise KeyError(f"mrm_codegen.{unit} is in no layer: add it to LAYERS in tests/project/test_architecture.py and to "
                   "docs/architecture.md")


def violations(graph: Mapping[str, Iterable[str]], layers: tuple[tuple[str, ...], ...] = LAYERS,
               backends_see: frozenset[str] = BACKENDS_SEE) -> list[tuple[str, str, str]]:
    """(importer, imported, rule) for every import against the layer order or the back ends' narrow view."""
    out = []
    for a in sorted(graph):
        ua = unit_of(a)
        for b in sorted(graph[a]):
            ub = unit_of(b)
            if ua == ub:
                continue
            la, lb = layer_of(ua, layers), layer_of(ub, layers)
            if lb > la:
                out.append((a, b, f"upward: layer {la} ({ua or 'mrm_codegen'}) imports layer {lb} ({ub})"))
            elif lb == la:
                out.append((a, b, f"sideways: {ua or 'mrm_codegen'} and {ub} are peers of layer {la}"))
            elif ua == "backends" and b not in backends_see:
                out.append((a, b, "a back end sees more than the IR"))
    return out


# --------------------------------------------------------------------------------------------------
# the checks on the package


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_package_has_no_import_cycle(graph):
    assert cycles(graph) == []


def test_every_unit_has_a_layer(graph):
    for m in graph:
        layer_of(unit_of(m))


def test_imports_follow_the_layer_order(graph):
    bad = [(a, b, why) for a, b, why in violations(graph) if (a, b) not in EXCEPTIONS]
    assert bad == [], "\n".join(f"{a} -> {b}: {why}" for a, b, why in bad)


def test_every_exception_is_still_needed(graph):
    """An exception whose import is gone is removed from EXCEPTIONS (the list only shrinks)."""
    used = {(a, b) for a, b, _ in violations(graph)}
    assert sorted(set(EXCEPTIONS) - used) == []


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_is_longer_than_the_limit():
    long = {str(f.relative_to(ROOT)): _lines(f) for f in module_files().values() if _lines(f) > MAX_LINES}
    assert sorted(set(long) - set(OVERSIZE)) == [], long


def test_every_oversize_exception_is_still_needed():
    """A module back under the limit leaves OVERSIZE (the list only shrinks)."""
    stale = [p for p in OVERSIZE if not (ROOT / p).is_file() or _lines(ROOT / p) <= MAX_LINES]
    assert stale == []


def c_text_constants(source: str) -> list[tuple[int, str]]:
    """(line, first characters) of every string constant of ``source`` (f-string parts included) that is C."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            s = node.value
            if any(m.search(s) for m in C_MARKERS) or len(_C_STATEMENT.findall(s)) >= 2:
                out.append((node.lineno, s.strip()[:60]))
    return out


def test_no_c_text_in_string_constants_outside_the_back_ends():
    """The C a command compiles (the simulation's loop and glue included) is a back end's: templates under
    ``backends/c/templates/`` and the printers; simulate/, verify/, generate, … only ask for it."""
    found = {m: hits for m, f in module_files().items()
             if unit_of(m) != "backends" and (hits := c_text_constants(f.read_text(encoding="utf-8")))}
    assert found == {}


def test_the_c_text_check_catches_planted_c_and_spares_prose():
    """Strings like those the simulation held before its C moved to the back end are caught; prose is not."""
    planted = [
        'GLUE = r"""\n#include "mrm_aci.h"\nstatic int f(void) { return 0; }\n"""',
        'BOUNDARY = """static void to_f32(float* dst, const double* src, int n)\n{\n}\n"""',
        'LOOP = """\n    for (long k = k0; k < k1; ++k) {\n    }\n"""',
        'BODY = """\n    x[i] = y[i];\n    return k;\n"""',
        'HEAD = [f"#define {k} {v}" for k, v in sizes.items()]',
        'PROTO = "long mrm_sim_run(long k0, long k1);"',
    ]
    for src in planted:
        assert c_text_constants(src), src
    prose = [
        '"""C99, #include <math.h> and <stdint.h> only; no heap, no mutable globals."""',
        '"""One run per fault; its measures against the bounds;\nthe figures; the report.\n"""',
        '"""The step (double precision) returns u; for (a) the law and (b) its ablation."""',
        'X = "static friction in double the time"',
    ]
    for src in prose:
        assert c_text_constants(src) == [], src


def test_docs_architecture_lists_the_layers():
    """docs/architecture.md states the same layer order as this test."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for k, units in enumerate(LAYERS):
        row = f"| {k} | " + ", ".join(f"`{u or 'mrm_codegen/__init__.py'}`" for u in units) + " |"
        assert row in text, row


def test_the_loop_condition_is_split_by_job(graph):
    """verify/: the spectral certificates are generic (ball arithmetic only, no spec, model or plant); the
    linearisation takes the link inertias from the plant (no second derivation of M(q)); the condition module
    builds on both."""
    assert graph["mrm_codegen.verify.spectral"] <= {"mrm_codegen.verify.ball"}
    assert "mrm_codegen.plant.parameters" in graph["mrm_codegen.verify.linearisation"]
    parts = {"mrm_codegen.verify.linearisation", "mrm_codegen.verify.spectral"}
    assert parts <= graph["mrm_codegen.verify.sampled_loop"]


# --------------------------------------------------------------------------------------------------
# the checker itself can fail


def test_checker_finds_a_cycle_hidden_in_a_function_body():
    mods = ["p", "p.a", "p.b", "p.c"]
    a = imports_of("p.a", "def f():\n    from p.b import g\n", mods)
    b = imports_of("p.b", "import p.c\n", mods)
    c = imports_of("p.c", "from p import a\n", mods)
    assert (a, b, c) == ({"p.b"}, {"p.c"}, {"p.a"})
    assert cycles({"p.a": a, "p.b": b, "p.c": c}) == [["p.a", "p.b", "p.c"]]
    assert cycles({"p.a": a, "p.b": b, "p.c": set()}) == []


def test_checker_resolves_relative_imports():
    mods = ["p", "p.x", "p.x.y", "p.z"]
    assert imports_of("p.x.y", "from ..z import q\nfrom . import y\n", mods) == {"p.z"}
    assert imports_of("p.x", "from .y import q\n", mods, is_package=True) == {"p.x.y"}


def test_checker_flags_upward_sideways_and_backend_imports():
    g = {
        "mrm_codegen.spec.loader": {"mrm_codegen.symbolic.layout"},        # up
        "mrm_codegen.plant.model": {"mrm_codegen.backends.c"},             # sideways
        "mrm_codegen.backends.c": {"mrm_codegen.symbolic.ir", "mrm_codegen.spec.schema"},  # IR fine, spec not
        "mrm_codegen.cli": {"mrm_codegen.verify", "mrm_codegen.errors"},   # down: fine
    }
    bad = {(a, b) for a, b, _ in violations(g)}
    assert bad == {("mrm_codegen.spec.loader", "mrm_codegen.symbolic.layout"),
                   ("mrm_codegen.plant.model", "mrm_codegen.backends.c"),
                   ("mrm_codegen.backends.c", "mrm_codegen.spec.schema")}
    with pytest.raises(KeyError, match="no layer"):
        violations({"mrm_codegen.newthing": {"mrm_codegen.errors"}})
